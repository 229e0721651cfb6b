# explore-ppo (explore-cpu's env, reward and curriculum, learned by PPO and evaluated sampled) with
# two options beyond the paper that led the val screen examples/screens/imitation.yaml: the
# agent's own map as a 16 x 16 egocentric image in the state (env.observe_grid), and 5 000 steps
# of DAgger from the nbv planner before the curriculum (agent.imitation: nbv plans on the agent's
# own map and never reads ground truth; docs/training.md). The imitation's steps are extra to the
# curriculum's 30 000; the whole run trains in about 15 minutes on one core.
#
#   semx train examples/explore-imitate.yaml
#   python benchmarks/learning.py examples/explore-imitate.yaml --no-baselines --targets none
seed: 0
scene:
  plugin: rooms
  scenes: train
env:
  width: 128
  height: 96
  state_size: 128
  max_steps: 100
  renderer: auto
  # beyond the paper: the last action and its collision join the state (docs/state.md)
  observe_last_action: true
  # beyond the paper: the agent's own map of the episode, from its depth and odometry only
  observe_map: true
  # beyond the paper: that map as a 16 x 16 egocentric image of seen floor and obstacles (512 values)
  observe_grid: true
reward:
  collision_penalty: -1.0
  layers:
    - {name: geometric, params: {normalizer: 40}}
    # beyond the paper: new object instances, not classes
    - {name: objects, params: {count: instances}}
    - {name: semantic}
detector:
  plugin: oracle-seg
vlm:
  plugin: scene-oracle
agent:
  # beyond the paper: stable-baselines3's PPO (agent.ppo: SB3's defaults, entropy bonus 0.01)
  algo: ppo
  # beyond the paper (gamma unstated): 0.9, as explore-cpu; SB3's 0.99 was worse on val
  gamma: 0.9
  # beyond the paper: 5 000 steps of DAgger from nbv (on the agent's own map) before the curriculum
  imitation: {teacher: nbv, steps: 5000}
  torch_threads: 1
curriculum:
  - name: geometric
    weights: {geometric: 1.0}
    steps: 12000
  - name: object-aware
    weights: {geometric: 0.25, objects: 0.75}
    steps: 9000
    collision_penalty: -0.5
  - name: semantic
    weights: {geometric: 0.25, objects: 0.75, semantic: 2.0}
    steps: 9000
    collision_penalty: -0.5
train:
  checkpoint_every: 2000
  keep_checkpoints: 2
  log_every: 500
  tensorboard: true
eval:
  scenes: test
  episodes: 2
  # beyond the paper: act by sampling from the policy (seeded per episode); its greedy policy
  # turns on the spot more often (docs/training.md)
  acting: sampled
