# A screen of learning from a planner before the curriculum (agent.imitation: DAgger with the
# nbv planner as the teacher, on the agent's own map, then one value-only PPO rollout, then the
# curriculum), on `val` at the quickstart's size: PPO as in examples/screens/learners.yaml (the
# quickstart's env, observation, reward and curriculum, 10 000 steps) after 5 000 imitation steps
# (extra to the curriculum's), with and without the own map's image in the state
# (env.observe_grid). 3 training seeds each, every seed's final policy (Phase 3) on the 8 val
# rooms from 4 start poses, greedy and sampled (`eval.acting: both`). Its reference is PPO as it
# is, at the same seeds and poses in the learners and PPO-finalists screens, so they join, PPO
# first:
#
#   semx ablate examples/screens/imitation.yaml
#   python scripts/screen.py results/screens/ppo-finalists.jsonl results/screens/learners.jsonl \
#       results/screens/grid.jsonl runs/ablations/screen-imitation --against results/screens/val-planners.jsonl
#
# A screen picks what deserves more seeds; it is not a result on `test` (docs/training.md).
name: screen-imitation
base: ../quickstart-ddpg.yaml
set:
  train.tensorboard: false
  agent.algo: ppo
axes:
  learner:
    ppo-imitate-nbv: {agent.imitation: {teacher: nbv, steps: 5000}, info: "PPO after 5 000 steps of DAgger from nbv (4 rounds, then 1 value-only rollout)"}
    ppo-grid-imitate-nbv: {env.observe_grid: true, agent.imitation: {teacher: nbv, steps: 5000}, info: "the same with the own map's 16 x 16 image in the state"}
seeds: 3
eval:
  scenes: val
  episodes: 4
  max_steps: 100
  detections: every_step
  acting: both
