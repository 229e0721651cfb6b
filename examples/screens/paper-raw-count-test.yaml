# The paper's method with the raw keypoint count (r_geom = C_t), acting with its own exploration
# noise, on `test`: the one reading of examples/screens/paper-sampled.yaml whose sampled rows
# passed the paper-cpu Phase 1 targets on `val` at 10 000 steps (coverage random + 13.4 ± 11.0
# points, Max PL 6.84 m against random's 3.94 m, 3 seeds). The same training as that cell
# (examples/paper-cpu.yaml's Phase 1, geometric reward only, 10 000 steps, `normalizer: 1`, the
# noise decaying over 6 667 steps), for the protocol's 10 seeds, each evaluated greedy and
# sampled on the evidence protocol: the 32 test rooms x 4 start poses x 100 steps, eval seed
# 1000, detections on every step. Nothing here was chosen on `test`.
#
#   semx ablate examples/screens/paper-raw-count-test.yaml --workers 2
#   python scripts/screen.py runs/ablations/screen-paper-raw-count-test \
#       --against results/baselines/test-4ep/episodes.jsonl
name: screen-paper-raw-count-test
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
    raw-count: {reward.layers.0.params.normalizer: 1, info: "r_geom = C_t, the raw count of new keypoints"}
seeds: 10
eval:
  scenes: test
  episodes: 4
  max_steps: 100
  seed: 1000
  detections: every_step
  acting: both
