# The paper's method, at a size one CPU core trains in about 8 minutes (and evaluates on the
# protocol, greedy and sampled, in about 8 more).
#
# It is examples/paper.yaml with the paper's settings (640x480 -> 128x96 frames aside), changed
# only in size, in its perception and in the readings of what the paper leaves unstated: the
# oracle detector and the scene-oracle VLM replace YOLO-World and GPT-4o, so it runs with no
# network and no weights, and r_geom is the raw count of new keypoints, the reading the `val`
# screens chose (docs/training.md). Each change and its reason is in docs/results.md
# ("Configurations"). It keeps everything the quickstarts change "beyond the paper": no map in
# the state, no last action, class (not instance) novelty, R_C = -1 in every phase, gamma 0.99
# and queries paid on repeated views.
#
#   semx train examples/paper-cpu.yaml
#   semx ablate examples/paper-cpu-seeds.yaml      # the protocol's 10 seeds on test (docs/results.md)
seed: 0
scene:
  plugin: rooms
  scenes: train
env:
  # size: 128x96 instead of 640x480 (a frame renders in a few ms rather than ~110 ms)
  width: 128
  height: 96
  state_size: 128
  # size: 100 steps per episode instead of 200, the evaluation episode of docs/results.md
  max_steps: 100
  renderer: auto
reward:
  collision_penalty: -1.0
  layers:
    # r_geom = C_t, the raw count of newly seen keypoints (the paper's normaliser is not stated):
    # with it, and the noise below, Phase 1 explores on `test` (docs/training.md, "The paper's
    # method acting with its own noise"); `normalizer: 40` is the reading that never moved
    - {name: geometric, params: {normalizer: 1}}
    - name: objects
    - name: semantic
      params: {repeats: pay}
detector:
  plugin: oracle-seg
vlm:
  plugin: scene-oracle
agent:
  actor_hidden: [256, 256]
  critic_hidden: [256, 256]
  actor_lr: 0.0001
  critic_lr: 0.001
  gamma: 0.99
  tau: 0.005
  batch_size: 128
  buffer_size: 100000
  learning_starts: 1000
  action_l2: 0.01
  updates_per_step: 1.0
  # size: the noise decays over the first two thirds of Phase 1 (paper.yaml: of the whole
  # run, 100 000 of 150 000 steps), then stays at sigma_final, as in the screens that chose it
  noise: {kind: gaussian, sigma: 0.3, sigma_final: 0.05, decay_steps: 6667}
  relabel: relabel
  torch_threads: 1
curriculum:
  # size: 10 000 steps per phase instead of 50 000 (the quickstart's budget per phase; at 30 000
  # the chosen reading fell back towards random on `val`)
  - name: geometric
    weights: {geometric: 1.0}
    steps: 10000
  - name: object-aware
    weights: {geometric: 0.25, objects: 0.75}
    steps: 10000
  - name: semantic
    weights: {geometric: 0.25, objects: 0.75, semantic: 2.0}
    steps: 10000
train:
  checkpoint_every: 2500
  keep_checkpoints: 2
  log_every: 500
  tensorboard: false
eval:
  scenes: test
  episodes: 1
  # each phase twice: greedy (the actor's argmax, as the paper evaluates DDPG) and sampled (its
  # Gaussian noise at sigma_final, seeded per episode), in rows of their own
  acting: both
