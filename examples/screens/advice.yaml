# A screen of the planner's advice in the state (env.observe_advice: frontier), on `val` at the
# quickstart's size: the quickstart with the repaired frontier explorer's next action appended to
# its state, trained by DDPG (the quickstart's learner) and by the double DQN with 3-step targets,
# 3 training seeds each, every seed's final policy (Phase 3) on the 8 val rooms from 4 start poses.
# Its reference is the quickstart's own cell of examples/screens/quickstart-options.yaml (same
# seeds, same poses), so the two join:
#
#   semx ablate examples/screens/advice.yaml
#   python scripts/screen.py results/screens/quickstart-options.jsonl runs/ablations/screen-advice
#
# A screen picks what deserves more seeds; it is not a result on `test` (docs/training.md).
name: screen-advice
base: ../../semx/examples/quickstart.yaml
set:
  train.tensorboard: false
axes:
  option:
    advice-frontier: {env.observe_advice: frontier, info: "the repaired frontier explorer's next action in the state"}
    advice-frontier-dqn-n-step-3:
      env.observe_advice: frontier
      agent.algo: dqn
      agent.n_step: 3
      info: "the frontier advice, learned by the double DQN with 3-step targets"
seeds: 3
eval:
  scenes: val
  episodes: 4
  max_steps: 100
  detections: every_step
