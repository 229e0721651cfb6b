# The two finalists of examples/screens/paper-readings.yaml at paper-cpu's size: Phase 1
# (geometric reward only) for paper-cpu's 30 000 steps instead of 10 000, 3 training seeds each,
# every seed's final policy on the 8 val rooms from 4 start poses. It asks whether either reading
# reaches the paper-cpu targets on `val` (Phase 1 Max PL at least random's, coverage random + 5
# points) before paper-cpu.yaml adopts one.
#
#   semx ablate examples/screens/paper-finalists.yaml
#   semx eval --spec examples/paper-cpu.yaml --policy random --scenes val --episodes 4 \
#       --steps 100 --set eval.detections=every_step --out runs/ablations/screen-paper-finalists/random
#   python scripts/screen.py runs/ablations/screen-paper-finalists \
#       --against runs/ablations/screen-paper-finalists/random/episodes.jsonl
#
# A screen picks what deserves more seeds; it is not a result on `test` (docs/training.md).
name: screen-paper-finalists
base: ../paper-cpu.yaml
set:
  curriculum:
    - {name: geometric, weights: {geometric: 1.0}, steps: 30000}
  # paper-cpu's noise decays over two thirds of its training; so it does here
  agent.noise.decay_steps: 20000
  train.checkpoint_every: 2500
  train.tensorboard: false
  # the reading paper-cpu.yaml had when this screen ran: r_geom = C_t / 40
  reward.layers.0.params.normalizer: 40
axes:
  reading:
    raw-count: {reward.layers.0.params.normalizer: 1, info: "r_geom = C_t, the raw count of new keypoints"}
    combined:
      reward.collision_penalty: -0.25
      env.state_reduction: obstacles
      agent.gamma: 0.9
      agent.critic_action: onehot
      info: "R_C -0.25, the obstacles state, gamma 0.9 and the one-hot critic together"
seeds: 3
eval:
  scenes: val
  episodes: 4
  max_steps: 100
  detections: every_step
  acting: greedy   # paper-cpu.yaml's evaluation when this screen ran
