# The reference learner for the quickstart: stable-baselines3's PPO on the quickstart's own env,
# observation (the own map's image included), reward, curriculum and acting (sampled), without
# the imitation of nbv that the quickstart adds. Two budgets: the quickstart's curriculum as it
# is (10 000 steps), and the same curriculum scaled to the 15 000 env steps the quickstart takes
# with its 5 000 imitation steps. 10 training seeds each, every seed's last phase evaluated on
# the evidence protocol: the 32 test rooms x 4 start poses x 100 steps, eval seed 1000,
# detections on every step, the same start poses as examples/quickstart-seeds.yaml, so the two
# pair up by seed (`benchmarks/learning.py ... --reference results/quickstart-ppo/episodes.csv`,
# docs/results.md). A stopped grid resumes; it runs on local workers or on a Ray cluster
# (--executor ray). 3 to 5 minutes per trial, two side by side on a 2-core machine.
#
#   semx ablate examples/quickstart-ppo-seeds.yaml --dry-run     # the 20 trials
#   semx ablate examples/quickstart-ppo-seeds.yaml               # run it again to continue
#   python scripts/results.py collect-grid quickstart-ppo runs/ablations/quickstart-ppo
name: quickstart-ppo
base: quickstart.yaml
set:
  train.tensorboard: false
  agent.imitation: null
axes:
  budget:
    ppo: {info: "PPO on the quickstart's curriculum (4 000 + 3 000 + 3 000 steps), no imitation"}
    ppo-15k:
      curriculum.0.steps: 6000
      curriculum.1.steps: 4500
      curriculum.2.steps: 4500
      info: "the same with the quickstart's 15 000 env steps (6 000 + 4 500 + 4 500)"
seeds: 10
eval:
  scenes: test
  episodes: 4
  max_steps: 100
  seed: 1000
  detections: every_step
