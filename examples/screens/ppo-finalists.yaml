# PPO, the learner that led examples/screens/learners.yaml (sampled from its policy), and the
# quickstart's DDPG given 7 more training seeds (3-9), so that with that screen's seeds 0-2 each
# has 10. Same cells, labels and evaluation (the 8 val rooms from 4 start poses, Phase 3, greedy
# and sampled), so the two screens join (PPO's seeds run first):
#
#   semx ablate examples/screens/ppo-finalists.yaml
#   python scripts/screen.py runs/ablations/screen-learners runs/ablations/screen-ppo-finalists \
#       --against results/screens/val-planners.jsonl
#
# A screen picks what deserves more seeds; it is not a result on `test` (docs/training.md).
name: screen-ppo-finalists
base: ../quickstart-ddpg.yaml
set:
  train.tensorboard: false
axes:
  learner:
    ppo: {agent.algo: ppo, info: "stable-baselines3's PPO (agent.ppo: SB3's defaults, n_steps 1024, entropy 0.01), gamma 0.9 as the quickstart"}
    ddpg: {info: "the quickstart as it ships (the paper's DDPG)"}
seeds: [3, 4, 5, 6, 7, 8, 9]
eval:
  scenes: val
  episodes: 4
  max_steps: 100
  detections: every_step
  acting: both
