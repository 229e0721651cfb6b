# A screen of three options on top of the imitation screen's leader (examples/screens/imitation.yaml,
# cell ppo-grid-imitate-nbv: PPO at the quickstart's size with the own map's image, after 5 000
# DAgger steps from nbv), on `val`. explore-imitate loses coverage from Phase 1 to Phase 3 as it
# starts to ask (docs/results.md), so two cells make a query dearer in the semantic layer, one
# knob each, and one cell imitates for twice as long:
#   - query_cost 0.25: every query pays 0.25 less (before the semantic weight);
#   - paid_per_episode 3: only the first 3 paying queries of an episode can earn +1;
#   - 10 000 imitation steps instead of 5 000 (the same 4 rounds).
# 3 training seeds each (0-2, the reference's), every seed's final policy (Phase 3) on the 8 val
# rooms from 4 start poses, greedy and sampled (`eval.acting: both`). The reference is the leader
# at the same seeds and poses in results/screens/imitation.jsonl, so they join:
#
#   semx ablate examples/screens/imitate-options.yaml
#   python scripts/screen.py results/screens/imitation.jsonl runs/ablations/screen-imitate-options \
#       --against results/screens/val-planners.jsonl
#
# A screen picks what deserves more seeds; it is not a result on `test` (docs/training.md).
name: screen-imitate-options
base: ../quickstart-ddpg.yaml
set:
  train.tensorboard: false
  agent.algo: ppo
  env.observe_grid: true
  agent.imitation: {teacher: nbv, steps: 5000}
axes:
  option:
    query-cost: {reward.layers.2.params.query_cost: 0.25, info: "every query pays 0.25 less (semantic.query_cost)"}
    paid-cap: {reward.layers.2.params.paid_per_episode: 3, info: "at most 3 queries an episode can earn +1 (semantic.paid_per_episode)"}
    imitate-10k: {agent.imitation: {teacher: nbv, steps: 10000}, info: "10 000 imitation steps instead of 5 000"}
seeds: 3
eval:
  scenes: val
  episodes: 4
  max_steps: 100
  detections: every_step
  acting: both
