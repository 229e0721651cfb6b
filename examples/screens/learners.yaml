# A screen of the learners beside the paper's DDPG, on `val` at the quickstart's size: the
# quickstart's env, observation, reward and curriculum, trained by each learner for the
# quickstart's 10 000 steps, 3 training seeds each. Every seed's final policy (Phase 3) is
# evaluated on the 8 val rooms from 4 start poses twice: greedy, and sampled from the policy
# (`eval.acting: both`; scripts/screen.py keeps the sampled rows apart).
#
#   semx ablate examples/screens/learners.yaml          # MaskablePPO and QR-DQN need pip install 'semx[sb3]'
#   semx eval --policy random --scenes val --episodes 4 --steps 100 \
#       --set eval.detections=every_step --out runs/ablations/screen-learners/random
#   python scripts/screen.py runs/ablations/screen-learners \
#       --against runs/ablations/screen-learners/random/episodes.jsonl
#
# A screen picks what deserves more seeds; it is not a result on `test` (docs/training.md).
name: screen-learners
base: ../quickstart-ddpg.yaml
set:
  train.tensorboard: false
axes:
  learner:
    ddpg: {info: "the quickstart as it ships (the paper's DDPG)"}
    ppo: {agent.algo: ppo, info: "stable-baselines3's PPO (agent.ppo: SB3's defaults, n_steps 1024, entropy 0.01), gamma 0.9 as the quickstart"}
    ppo-gamma-0.99: {agent.algo: ppo, agent.gamma: 0.99, info: "PPO with SB3's gamma 0.99"}
    maskable-ppo: {agent.algo: maskable-ppo, env.mask_query: true, info: "sb3-contrib's MaskablePPO, the query masked in phases 1-2"}
    qrdqn: {agent.algo: qrdqn, info: "QR-DQN: sb3-contrib's quantile network and loss on semx's buffer"}
seeds: 3
eval:
  scenes: val
  episodes: 4
  max_steps: 100
  detections: every_step
  acting: both
