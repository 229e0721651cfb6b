# The raw keypoint count (r_geom = C_t) acting with its own exploration noise at paper-cpu's size:
# examples/paper-cpu.yaml's Phase 1 (geometric reward only) for its 30 000 steps with
# `normalizer: 1`, evaluated greedy and sampled (its Gaussian noise at sigma_final 0.05, seeded
# per episode: `eval.acting: both`) on the same 32 val episodes. At 10 000 steps
# (examples/screens/paper-sampled.yaml) the sampled rows of this reading were the first of the
# paper's method to pass the paper-cpu targets on `val`; this asks whether they still do at the
# size paper-cpu trains. 3 training seeds, the seeds and training of the `raw-count` cell of
# examples/screens/paper-finalists.yaml, so its greedy rows should repeat those records.
#
#   semx ablate examples/screens/paper-sampled-30k.yaml --workers 2
#   python scripts/screen.py runs/ablations/screen-paper-sampled-30k \
#       --against runs/ablations/screen-paper-finalists/random/episodes.jsonl
#
# A screen picks what deserves more seeds; it is not a result on `test` (docs/training.md).
name: screen-paper-sampled-30k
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
seeds: 3
eval:
  scenes: val
  episodes: 4
  max_steps: 100
  detections: every_step
  acting: both
