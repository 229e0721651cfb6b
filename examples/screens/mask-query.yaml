# A screen of one option on `val` at the quickstart's size: the quickstart with and without
# env.mask_query (the VLM-Query action unavailable in phases 1-2, where nothing reads it),
# 3 training seeds each, every seed's final policy on the 8 val rooms from 4 start poses.
#
#   semx ablate examples/screens/mask-query.yaml
#   python scripts/screen.py runs/ablations/screen-mask-query     # the paired difference
#
# A screen picks what deserves more seeds; it is not a result on `test` (docs/training.md).
name: screen-mask-query
base: ../quickstart-ddpg.yaml
set:
  train.tensorboard: false
axes:
  mask_query: {path: env.mask_query, values: [false, true]}
seeds: 3
eval:
  scenes: val
  episodes: 4
  max_steps: 100
  detections: every_step
