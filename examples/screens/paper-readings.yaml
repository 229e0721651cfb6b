# A screen of the paper's unstated settings, one at a time, on `val` at the quickstart's size:
# examples/paper-cpu.yaml's Phase 1 (geometric reward only) for 10 000 steps, as written and with
# one of its readings changed per cell, 3 training seeds each, every seed's final policy on the 8
# val rooms from 4 start poses. It asks which reading makes the paper's method move (the
# paper-cpu targets are about Phase 1: Max PL at least random's, coverage random + 5 points).
#
#   semx ablate examples/screens/paper-readings.yaml
#   semx eval --spec examples/paper-cpu.yaml --policy random --scenes val --episodes 4 \
#       --steps 100 --out runs/ablations/screen-paper-readings/random
#   python scripts/screen.py runs/ablations/screen-paper-readings \
#       --against runs/ablations/screen-paper-readings/random/episodes.jsonl
#
# A screen picks what deserves more seeds; it is not a result on `test` (docs/training.md).
name: screen-paper-readings
base: ../paper-cpu.yaml
set:
  curriculum:
    - {name: geometric, weights: {geometric: 1.0}, steps: 10000}
  # paper-cpu's noise decays over two thirds of its training; so it does here
  agent.noise.decay_steps: 6667
  train.checkpoint_every: 2500
  train.tensorboard: false
  # the reading paper-cpu.yaml had when this screen ran: r_geom = C_t / 40
  reward.layers.0.params.normalizer: 40
axes:
  reading:
    paper-cpu: {info: "examples/paper-cpu.yaml's readings when this screen ran (r_geom = C_t / 40)"}
    collision-0.25: {reward.collision_penalty: -0.25, info: "R_C = -0.25 instead of -1"}
    raw-count: {reward.layers.0.params.normalizer: 1, info: "r_geom = C_t, the raw count of new keypoints"}
    obstacles: {env.state_reduction: obstacles, info: "the state is the nearest obstacle per column over the whole frame"}
    gamma-0.9: {agent.gamma: 0.9, info: "gamma 0.9 instead of 0.99"}
    onehot-critic: {agent.critic_action: onehot, info: "the critic scores the executed action's one-hot"}
    world-keypoints: {reward.layers.0.params.mode: world, info: "r_geom counts keypoints at new 3-D voxels, not new pixels (beyond the paper)"}
    combined:
      reward.collision_penalty: -0.25
      env.state_reduction: obstacles
      agent.gamma: 0.9
      agent.critic_action: onehot
      info: "R_C -0.25, the obstacles state, gamma 0.9 and the one-hot critic together"
    raw-count-combined:
      reward.layers.0.params.normalizer: 1
      reward.collision_penalty: -0.25
      env.state_reduction: obstacles
      agent.gamma: 0.9
      agent.critic_action: onehot
      info: "the raw keypoint count with the four settings of `combined`"
seeds: 3
eval:
  scenes: val
  episodes: 4
  max_steps: 100
  detections: every_step
  acting: greedy   # paper-cpu.yaml's evaluation when this screen ran
