# The quickstart's training seeds as a `semx ablate` grid: one cell, the protocol's 10 seeds, each
# trained as `semx train` trains it and every phase (acting sampled, as the spec says) evaluated
# on the evidence protocol: the 32 test rooms x 4 start poses x 100 steps, eval seed 1000,
# detections on every step. A stopped grid resumes, each unfinished trial from its last
# checkpoint; it runs on local workers (the default: one per core) or on a Ray cluster
# (--executor ray). About 11 minutes per trial, two side by side on a 2-core machine.
#
#   semx ablate examples/quickstart-seeds.yaml --dry-run     # the 10 trials
#   semx ablate examples/quickstart-seeds.yaml               # run it again to continue
#   python scripts/results.py collect quickstart runs/ablations/quickstart --commit REV
name: quickstart
base: quickstart.yaml
set:
  train.tensorboard: false
seeds: 10
eval:
  scenes: test
  episodes: 4
  max_steps: 100
  seed: 1000
  detections: every_step
  phases: all
