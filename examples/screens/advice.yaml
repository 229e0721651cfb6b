# A screen of the planner's advice in the state (env.observe_advice: frontier), on `val` at the
# quickstart's size: the quickstart with the repaired frontier explorer's next action appended to
# its state, trained by DDPG (the quickstart's learner) and by PPO (agent.algo: ppo), 3 training
# seeds each, every seed's final policy (Phase 3) on the 8 val rooms from 4 start poses, greedy
# and sampled (`eval.acting: both`). Its references are the same learners without the advice in
# examples/screens/learners.yaml (same seeds, same poses, cells named alike), so the two join:
#
#   semx ablate examples/screens/advice.yaml
#   python scripts/screen.py runs/ablations/screen-learners runs/ablations/screen-advice
#
# A screen picks what deserves more seeds; it is not a result on `test` (docs/training.md).
name: screen-advice
base: ../quickstart-ddpg.yaml
set:
  train.tensorboard: false
axes:
  learner:
    ppo-advice: {env.observe_advice: frontier, agent.algo: ppo, info: "PPO with the frontier's next action in the state"}
    ddpg-advice: {env.observe_advice: frontier, info: "DDPG with the repaired frontier explorer's next action in the state"}
seeds: 3
eval:
  scenes: val
  episodes: 4
  max_steps: 100
  detections: every_step
  acting: both
