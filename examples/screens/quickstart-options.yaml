# A screen of options beyond the paper, one at a time, on `val` at the quickstart's size: the
# quickstart as it is and with one option switched on per cell, 3 training seeds each, every
# seed's final policy (Phase 3) on the 8 val rooms from 4 start poses.
#
#   semx ablate examples/screens/quickstart-options.yaml
#   semx eval --policy random --scenes val --episodes 4 --steps 100 \
#       --out runs/ablations/screen-quickstart-options/random
#   python scripts/screen.py runs/ablations/screen-quickstart-options \
#       --against runs/ablations/screen-quickstart-options/random/episodes.jsonl
#
# A screen picks what deserves more seeds; it is not a result on `test` (docs/training.md).
name: screen-quickstart-options
base: ../quickstart-ddpg.yaml
set:
  train.tensorboard: false
axes:
  option:
    quickstart: {info: "the quickstart as it ships"}
    observe-loop: {env.observe_loop: true, info: "steps since the last move, repeats of the last action, visits (unsaturated) in the state"}
    n-step-3: {agent.n_step: 3, info: "3-step critic targets"}
    floor-reward:
      reward.layers.0: {name: floor}
      # the quickstart's phases with floor in geometric's place (a mapping would merge into the weights)
      curriculum:
        - {name: geometric, weights: {floor: 1.0}, steps: 4000}
        - {name: object-aware, weights: {floor: 0.25, objects: 0.75}, steps: 3000, collision_penalty: -0.5}
        - {name: semantic, weights: {floor: 0.25, objects: 0.75, semantic: 2.0}, steps: 3000, collision_penalty: -0.5}
      info: "the geometric term is new floor seen on the agent's own map (1 m² = 1), not new keypoints"
    dqn: {agent.algo: dqn, info: "a double DQN over the four actions instead of DDPG"}
    dqn-n-step-3: {agent.algo: dqn, agent.n_step: 3, info: "the double DQN with 3-step targets"}
seeds: 3
eval:
  scenes: val
  episodes: 4
  max_steps: 100
  detections: every_step
