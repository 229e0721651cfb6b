# semx's best configuration for a CPU: the paper's method (three-phase curriculum, layered
# reward, DDPG, VLM-Query as an action) with the changes that made the trained agent explore,
# at a size that trains in under 30 minutes on 2 CPU cores (30 000 env steps).
#
# It is the quickstart's DDPG (examples/quickstart-ddpg.yaml) trained three times as long, with a
# larger replay buffer. Every departure from the paper is marked; docs/training.md gives the
# measured before/after row of each, chosen on the val scenes.
#
#   semx train examples/explore-cpu.yaml
#   python benchmarks/learning.py examples/explore-cpu.yaml      # 3 seeds vs random and frontier
seed: 0
scene:
  plugin: rooms
  scenes: train
env:
  width: 128
  height: 96
  state_size: 128
  max_steps: 100
  renderer: auto
  # beyond the paper: the last action and its collision join the state (docs/state.md)
  observe_last_action: true
  # beyond the paper: the agent's own map of the episode, from its depth and odometry only
  # (frontier and remembered obstacles per 45° sector, visits): without it the deterministic
  # policy loops (docs/training.md)
  observe_map: true
reward:
  collision_penalty: -1.0
  layers:
    - {name: geometric, params: {normalizer: 40}}
    # beyond the paper: new object instances, not classes (one turn fills a class memory)
    - {name: objects, params: {count: instances}}
    - {name: semantic}
detector:
  plugin: oracle-seg
vlm:
  plugin: scene-oracle
agent:
  actor_hidden: [128, 128]
  critic_hidden: [128, 128]
  actor_lr: 0.0003
  critic_lr: 0.001
  batch_size: 64
  buffer_size: 50000
  learning_starts: 300
  action_l2: 0.01
  # beyond the paper (gamma unstated): 0.9 rather than 0.99, so that waiting costs something; with
  # 0.99 and time-limit bootstrapping a no-op (a query in phases 1-2) is nearly free (docs/training.md)
  gamma: 0.9
  updates_per_step: 1.0
  noise: {kind: gaussian, sigma: 0.3, sigma_final: 0.1, decay_steps: 9000}
  torch_threads: 1
curriculum:
  - name: geometric
    weights: {geometric: 1.0}
    steps: 12000
  - name: object-aware
    weights: {geometric: 0.25, objects: 0.75}
    steps: 9000
    # beyond the paper (R_C unstated): with alpha at 0.25 a collision at -1 costs four times a
    # good geometric step and the agent learns to stand still; -0.5 keeps it moving
    collision_penalty: -0.5
  - name: semantic
    weights: {geometric: 0.25, objects: 0.75, semantic: 2.0}
    steps: 9000
    collision_penalty: -0.5
train:
  checkpoint_every: 2000
  keep_checkpoints: 2
  log_every: 500
  tensorboard: true
eval:
  scenes: test
  episodes: 2
