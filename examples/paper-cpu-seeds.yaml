# paper-cpu's training seeds as a `semx ablate` grid: one cell, the protocol's 10 seeds, each
# trained through its three phases and every phase evaluated (`phases: all`), greedy and sampled
# (the spec's `acting: both`), on the evidence protocol: the 32 test rooms x 4 start poses x 100
# steps, eval seed 1000, detections on every step. A stopped grid resumes, each unfinished trial
# from its last checkpoint; it runs on local workers (the default: one per core) or on a Ray
# cluster (--executor ray).
#
#   semx ablate examples/paper-cpu-seeds.yaml --dry-run     # the 10 trials
#   semx ablate examples/paper-cpu-seeds.yaml               # run it again to continue
#   python scripts/results.py collect paper-cpu runs/ablations/paper-cpu
name: paper-cpu
base: paper-cpu.yaml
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
