# examples/explore-ppo.yaml on `val` (PPO at explore-cpu's 30 000 steps), with and without the
# agent's own map as an egocentric image in the state (env.observe_grid), 3 training seeds each:
# the grid did not help PPO at the quickstart's 10 000 steps (examples/screens/grid.yaml), and a
# 512-value input may need more steps to pay. Every seed's final policy (Phase 3) is evaluated on
# the 8 val rooms from 4 start poses, greedy and sampled (`eval.acting: both`):
#
#   semx ablate examples/screens/ppo-grid-30k.yaml
#   python scripts/screen.py runs/ablations/screen-ppo-grid-30k --against results/screens/val-planners.jsonl
#
# A screen picks what deserves more seeds; it is not a result on `test` (docs/training.md).
name: screen-ppo-grid-30k
base: ../explore-ppo.yaml
set:
  train.tensorboard: false
axes:
  state:
    explore-ppo: {info: "examples/explore-ppo.yaml as it ships"}
    grid: {env.observe_grid: true, info: "with the own map as a 16 x 16 egocentric image in the state"}
seeds: 3
eval:
  scenes: val
  episodes: 4
  max_steps: 100
  detections: every_step
  acting: both
