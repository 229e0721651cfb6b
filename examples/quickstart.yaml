# The quickstart: the paper's three-phase curriculum, small enough for a laptop CPU.
#
# `semx train` with no spec runs this file (a copy ships inside the package). It trains on the
# built-in pybullet `rooms` at a low resolution, with the oracle detector and the scene-oracle
# VLM (no network, no API key): 5 000 steps of learning from the nbv planner, then the
# curriculum's 10 000 env steps, then its closing summary, in 3 to 4 minutes on 2 CPU cores.
# The settings marked "beyond the paper" differ from the paper's so that the trained agent
# explores; docs/training.md gives the measured rows that chose each. The paper's own learner
# (DDPG) at this size is examples/quickstart-ddpg.yaml; examples/paper.yaml is the paper's
# configuration at full size.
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
  # beyond the paper: the last action and its collision join the depth state: a query or a
  # blocked move leaves the depth unchanged, and a memoryless policy would repeat it forever
  observe_last_action: true
  # beyond the paper: the agent's own map of the episode, built from its depth and odometry
  # only (frontier and remembered obstacles per 45° sector, visits; docs/state.md); without it
  # the policy cannot tell where it has been and loops
  observe_map: true
  # beyond the paper: that map as a 16 x 16 egocentric image of seen floor and obstacles (512
  # values); it is what lets the policy follow the planner it imitates
  observe_grid: true
reward:
  collision_penalty: -1.0
  layers:
    # ORB finds about 40 keypoints in a 128x96 frame (500 at 640x480): normalising by 40 keeps a
    # wholly new view's term near 1, on the scale of R_C, as max_features does at full size
    - {name: geometric, params: {normalizer: 40}}
    # beyond the paper: new object instances, not classes (one turn fills a class memory)
    - {name: objects, params: {count: instances}}
    - {name: semantic}
detector:
  plugin: oracle-seg
vlm:
  plugin: scene-oracle
agent:
  # beyond the paper: stable-baselines3's PPO (agent.ppo: SB3's defaults, entropy bonus 0.01);
  # it beat the paper's DDPG at this size on val by 10 points of coverage (examples/quickstart-ddpg.yaml)
  algo: ppo
  # beyond the paper (gamma unstated): 0.9 rather than 0.99, so that waiting costs something
  gamma: 0.9
  # beyond the paper: 5 000 steps of DAgger from the nbv planner (on the agent's own map, never
  # ground truth) before the curriculum; its steps are extra to the curriculum's
  imitation: {teacher: nbv, steps: 5000}
  torch_threads: 1
curriculum:
  - name: geometric
    weights: {geometric: 1.0}
    steps: 4000
  - name: object-aware
    weights: {geometric: 0.25, objects: 0.75}
    steps: 3000
    # beyond the paper (R_C unstated): with alpha at 0.25 a collision at -1 costs four times a
    # good geometric step and the agent learns to stand still; -0.5 keeps it moving
    collision_penalty: -0.5
  - name: semantic
    weights: {geometric: 0.25, objects: 0.75, semantic: 2.0}
    steps: 3000
    collision_penalty: -0.5
train:
  checkpoint_every: 1000
  keep_checkpoints: 2
  log_every: 100
  tensorboard: true
eval:
  scenes: test
  episodes: 2
  # beyond the paper: act by sampling from the policy (seeded per episode); PPO's most probable
  # action turns on the spot where its distribution moves on (docs/training.md)
  acting: sampled
