# A screen of the agent's own map as an egocentric image in the state (env.observe_grid: 512
# values, a 16 x 16 crop of seen floor and obstacles turned with the agent), on `val` at the
# quickstart's size: the quickstart with the grid appended to its state, trained by PPO
# (agent.algo: ppo, the learner that led examples/screens/learners.yaml), 3 training seeds, every
# seed's final policy (Phase 3) on the 8 val rooms from 4 start poses, greedy and sampled
# (`eval.acting: both`). Its reference is PPO without the grid in examples/screens/learners.yaml
# (same seeds, same poses), so the two join; the first label of the first source is the
# reference, so the PPO finalists' records (learner=ppo first) lead:
#
#   semx ablate examples/screens/grid.yaml
#   python scripts/screen.py results/screens/ppo-finalists.jsonl results/screens/learners.jsonl \
#       runs/ablations/screen-grid
#
# A screen picks what deserves more seeds; it is not a result on `test` (docs/training.md).
name: screen-grid
base: ../quickstart-ddpg.yaml
set:
  train.tensorboard: false
axes:
  learner:
    ppo-grid: {env.observe_grid: true, agent.algo: ppo, info: "PPO with the agent's own map as a 16 x 16 egocentric image in the state"}
seeds: 3
eval:
  scenes: val
  episodes: 4
  max_steps: 100
  detections: every_step
  acting: both
