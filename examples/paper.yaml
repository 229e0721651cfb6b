# The paper's configuration at full size ("Curriculum-Based Multi-Tier Semantic Exploration via
# Deep Reinforcement Learning"): 640×480 frames, a 128-value depth state, DDPG, and the three
# curriculum phases with the weights of its Table 2. Values the paper does not state are semx's
# assumptions, each listed with its reason in docs/defaults.md.
#
# The paper used YOLO-World and GPT-4o. This spec asks GPT-4o through the `openai` backend
# (key from $OPENAI_API_KEY; answers recorded in <run>/vlm_cache.sqlite) and YOLO-World through
# the `yolo-world` plugin (pip install ./plugins/semx-yoloworld; set detector.params.weights
# below). Without them, set `detector.plugin: oracle-seg` (and drop its params) and
# `vlm.plugin: scene-oracle`: the same run, no network.
seed: 0
scene:
  plugin: rooms
  scenes: train
env:
  width: 640
  height: 480
  state_size: 128
  max_steps: 200
  renderer: auto
reward:
  collision_penalty: -1.0
  layers:
    - name: geometric
    - name: objects
    - name: semantic
      # the paper penalises consecutive queries and says nothing of repeated views; semx's
      # default (`no_gain`) stops a deterministic VLM from paying the same view twice
      params: {repeats: pay}
detector:
  plugin: yolo-world
  params:
    # Set this to your local YOLO-World weights file (e.g. yolov8s-worldv2.pt from Ultralytics);
    # nothing is downloaded, and `semx validate` refuses the placeholder until it is replaced.
    weights: <path to yolov8s-worldv2.pt>
vlm:
  plugin: openai
  params:
    model: gpt-4o
  cache:
    mode: record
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
  action_l2: 0.01            # keeps the actor's tanh out of saturation (docs/training.md)
  updates_per_step: 1.0
  noise: {kind: gaussian, sigma: 0.3, sigma_final: 0.05, decay_steps: 100000}
  relabel: relabel
curriculum:
  - name: geometric           # Phase 1: α = 1
    weights: {geometric: 1.0}
    steps: 50000
  - name: object-aware        # Phase 2: α = 0.25, β = 0.75
    weights: {geometric: 0.25, objects: 0.75}
    steps: 50000
  - name: semantic            # Phase 3: α = 0.25, β = 0.75, δ = 2.0
    weights: {geometric: 0.25, objects: 0.75, semantic: 2.0}
    steps: 50000
train:
  checkpoint_every: 5000
  keep_checkpoints: 3
  save_buffer: true
  log_every: 500
  tensorboard: true
eval:
  scenes: test
  episodes: 4
