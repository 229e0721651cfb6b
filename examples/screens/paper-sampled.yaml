# The paper's method acting with its own exploration noise: examples/paper-cpu.yaml's Phase 1
# (geometric reward only) for 10 000 steps, as written and with the two readings that moved it in
# examples/screens/paper-readings.yaml, each evaluated twice on the same 32 val episodes: greedy
# (the actor's argmax, as every paper-cpu row so far) and sampled (its Gaussian noise at
# sigma_final 0.05, seeded per episode: `eval.acting: both`). The greedy policy of a state without
# memory turns on the spot wherever a turn has paid before; the question is whether the noise it
# trained with breaks those loops enough to reach the paper-cpu targets on `val` (Phase 1 Max PL at
# least random's, coverage random + 5 points). 3 training seeds per cell, the seeds and training of
# paper-readings.yaml's cells of the same name, so their greedy rows should repeat those records.
#
#   semx ablate examples/screens/paper-sampled.yaml --workers 2
#   python scripts/screen.py runs/ablations/screen-paper-sampled --against results/screens/val-planners.jsonl
#
# A screen picks what deserves more seeds; it is not a result on `test` (docs/training.md).
name: screen-paper-sampled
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
  acting: both
