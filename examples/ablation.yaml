# The paper's ablation (its Table 3 and Fig. 5), at a budget that 2 CPU cores train in well
# under an hour:
#
#   semx ablate examples/ablation.yaml --dry-run     # the five cells and their 15 trials
#   semx ablate examples/ablation.yaml               # train, evaluate, tabulate, plot
#
# In these runs the query action calls the detector instead of the VLM (the paper: "detector
# calls replacing VLM-Query"), so TDC counts the agent's own detector calls. The detector runs
# only on those calls, and evaluation counts only its detections (TDO), which is how the paper's
# TDO/TDC ratio stays near 2 across its rows (docs/metrics.md). Values the paper does not state
# (steps, seeds, the accuracy weight, which scenes are "few") are assumptions, listed with their
# reasons in docs/defaults.md. The output goes to runs/ablations/paper-table3/ (docs/ablation.md).
name: paper-table3
base: quickstart-ddpg.yaml       # the quickstart's DDPG: rooms at 128x96, its agent and noise
set:
  env.query_target: detector
  env.detector_runs: on_query
  train.checkpoint_every: 2000
  train.tensorboard: false
axes:
  # the depth state vector, the paper's "Input Shape"
  input_shape: {path: env.state_size, values: [37, 73, 128]}
  # the paper's "Reward Type": two phases, geometric then geometric + objects (+ accuracy)
  reward:
    geom+obj:
      reward.layers:
        - {name: geometric, params: {normalizer: 40}}
        - {name: objects}
      curriculum:
        - {name: geometric, weights: {geometric: 1.0}, steps: 3000}
        - {name: object-aware, weights: {geometric: 0.25, objects: 0.75}, steps: 3000}
    geom+obj+acc:
      reward.layers:
        - {name: geometric, params: {normalizer: 40}}
        - {name: objects}
        - {name: accuracy}
      curriculum:
        - {name: geometric, weights: {geometric: 1.0}, steps: 3000}
        - {name: object-aware, weights: {geometric: 0.25, objects: 0.75, accuracy: 0.75}, steps: 3000}
  # "few AI2-THOR scenes" vs "increased scenes with domain randomization"
  scenes:
    few:
      scene.scenes: "*-0[1-2]"   # 8 rooms: 2 of each type
    more+dr:
      scene.scenes: train        # all 80 training rooms
      env.domain_randomization: {textures: true, lights: true, small_objects: true, furniture_jitter_m: 0.1}
# the paper's five rows, in its order (not the full 3 x 2 x 2 product)
cells:
  - {input_shape: 37, reward: geom+obj, scenes: few, info: Few scenes}
  - {input_shape: 73, reward: geom+obj, scenes: few, info: Increased state}
  - {input_shape: 37, reward: geom+obj+acc, scenes: few, info: Added accuracy component}
  - {input_shape: 73, reward: geom+obj+acc, scenes: more+dr, info: Increased state/scenes with domain randomization}
  - {input_shape: 128, reward: geom+obj, scenes: few, info: Increased state vector}
seeds: 3
eval:
  scenes: test                   # the 32 test rooms, one 100-step episode each
  episodes: 1
  max_steps: 100
  detections: as_run
