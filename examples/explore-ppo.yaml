# explore-cpu's env, reward and curriculum, learned by stable-baselines3's PPO instead of the
# paper's DDPG, and evaluated by sampling from its policy: the learner and the acting mode that led
# the val screens (examples/screens/learners.yaml, then ppo-finalists.yaml at 10 seeds: PPO sampled
# 73.3 % coverage against the quickstart's DDPG at 63.2 %; docs/training.md). Everything but the
# learner and the acting mode is explore-cpu.yaml's; 30 000 env steps train in about 7 minutes on
# one core.
#
#   semx train examples/explore-ppo.yaml
#   python benchmarks/learning.py examples/explore-ppo.yaml --no-baselines --targets none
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
