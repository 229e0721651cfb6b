# A screen of PPO's own settings and of one state option, on `val` at the quickstart's size: PPO
# as in examples/screens/learners.yaml (the quickstart's env, observation, reward and curriculum,
# 10 000 steps) with one change per cell, 3 training seeds each, every seed's final policy
# (Phase 3) on the 8 val rooms from 4 start poses, greedy and sampled (`eval.acting: both`). Its
# reference is PPO as it is, at the same seeds and poses in the learners and PPO-finalists
# screens (cells named alike), so they join, PPO first:
#
#   semx ablate examples/screens/ppo-options.yaml
#   python scripts/screen.py results/screens/ppo-finalists.jsonl results/screens/learners.jsonl \
#       runs/ablations/screen-ppo-options --against results/screens/val-planners.jsonl
#
# A screen picks what deserves more seeds; it is not a result on `test` (docs/training.md).
name: screen-ppo-options
base: ../quickstart-ddpg.yaml
set:
  train.tensorboard: false
  agent.algo: ppo
axes:
  learner:
    ppo-ent-0.03: {agent.ppo.ent_coef: 0.03, info: "entropy bonus 0.03 rather than 0.01"}
    ppo-n-steps-512: {agent.ppo.n_steps: 512, info: "rollouts of 512 steps rather than 1024: twice the updates"}
    ppo-hidden-128: {agent.ppo.hidden: [128, 128], info: "policy and value MLPs of [128, 128] rather than [64, 64]"}
    ppo-lr-1e-3: {agent.ppo.lr: 0.001, info: "learning rate 1e-3 rather than 3e-4"}
    ppo-gamma-0.95: {agent.gamma: 0.95, info: "gamma 0.95 rather than the quickstart's 0.9"}
    ppo-loop: {env.observe_loop: true, info: "the loop values in the state (env.observe_loop)"}
    ppo-floor-reward:
      reward.layers.0: {name: floor}
      # the quickstart's phases with floor in geometric's place (a mapping would merge into the weights)
      curriculum:
        - {name: geometric, weights: {floor: 1.0}, steps: 4000}
        - {name: object-aware, weights: {floor: 0.25, objects: 0.75}, steps: 3000, collision_penalty: -0.5}
        - {name: semantic, weights: {floor: 0.25, objects: 0.75, semantic: 2.0}, steps: 3000, collision_penalty: -0.5}
      info: "the geometric term is new floor seen on the agent's own map (1 m² = 1), not new keypoints"
seeds: 3
eval:
  scenes: val
  episodes: 4
  max_steps: 100
  detections: every_step
  acting: both
