# The finalists of examples/screens/quickstart-options.yaml given 7 more training seeds (3-9), so
# that with that screen's seeds 0-2 each has 10: 3-step returns, and the double DQN with them
# (plain DQN looped more and found fewer instances there, so it is left out to fit the CPU
# budget). Same evaluation (the 8 val rooms from 4 start poses, Phase 3). Their reference, the
# quickstart as it ships at seeds 0-9, is the DDPG cell of the learners screens (the same
# training; its greedy rows are this screen's evaluation), so it is not trained again here:
#
#   semx ablate examples/screens/quickstart-finalists.yaml
#   python scripts/screen.py results/screens/learners.jsonl results/screens/ppo-finalists.jsonl \
#       results/screens/quickstart-options.jsonl runs/ablations/screen-quickstart-finalists
#
# (the first label, learner=ddpg, is the reference; read its greedy rows). A screen picks what
# deserves more seeds; it is not a result on `test` (docs/training.md).
name: screen-quickstart-finalists
base: ../quickstart-ddpg.yaml
set:
  train.tensorboard: false
axes:
  option:
    n-step-3: {agent.n_step: 3, info: "3-step critic targets"}
    dqn-n-step-3: {agent.algo: dqn, agent.n_step: 3, info: "the double DQN with 3-step targets"}
seeds: [3, 4, 5, 6, 7, 8, 9]
eval:
  scenes: val
  episodes: 4
  max_steps: 100
  detections: every_step
