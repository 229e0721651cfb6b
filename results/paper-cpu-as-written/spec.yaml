name: null
seed: 0
output_dir: runs
scene:
  plugin: rooms
  params: {}
  scenes: train
  max_repaired_share: 0.5
env:
  width: 128
  height: 96
  fov_deg: 90.0
  camera_height_m: 1.5
  step_size_m: 0.25
  rotation_deg: 30.0
  max_steps: 100
  state_size: 128
  depth_max_m: 5.0
  state_reduction: band
  action_space: continuous
  renderer: auto
  query_target: vlm
  detector_runs: every_step
  terminate_on_collision: false
  observe_last_action: false
  observe_map: false
  mask_query: false
  observe_loop: false
  observe_advice: null
  domain_randomization:
    textures: false
    lights: false
    small_objects: false
    furniture_jitter_m: 0.0
reward:
  collision_penalty: -1.0
  layers:
  - name: geometric
    plugin: null
    params:
      normalizer: 40
  - name: objects
    plugin: null
    params: {}
  - name: semantic
    plugin: null
    params:
      repeats: pay
detector:
  plugin: oracle-seg
  params: {}
vlm:
  plugin: scene-oracle
  params: {}
  prompt: null
  cache:
    mode: 'off'
    path: null
  max_failure_share: 0.5
agent:
  algo: ddpg
  actor_hidden:
  - 256
  - 256
  critic_hidden:
  - 256
  - 256
  actor_lr: 0.0001
  critic_lr: 0.001
  gamma: 0.99
  tau: 0.005
  batch_size: 128
  buffer_size: 100000
  buffer_obs_dtype: float32
  learning_starts: 1000
  action_l2: 0.01
  updates_per_step: 1.0
  n_step: 1
  critic_action: continuous
  actor_gradient: straight_through
  noise:
    kind: gaussian
    sigma: 0.3
    sigma_final: 0.05
    decay_steps: 60000
    theta: 0.15
    epsilon: 0.2
    epsilon_final: 0.05
    schedule: run
  ppo:
    n_steps: 1024
    batch_size: 64
    n_epochs: 10
    lr: 0.0003
    gae_lambda: 0.95
    clip_range: 0.2
    ent_coef: 0.01
    vf_coef: 0.5
    max_grad_norm: 0.5
    hidden:
    - 64
    - 64
  quantiles: 50
  relabel: relabel
  device: cpu
  torch_threads: 1
curriculum:
- name: geometric
  weights:
    geometric: 1.0
  steps: 30000
  scenes: null
  max_steps: null
  collision_penalty: null
- name: object-aware
  weights:
    geometric: 0.25
    objects: 0.75
  steps: 30000
  scenes: null
  max_steps: null
  collision_penalty: null
- name: semantic
  weights:
    geometric: 0.25
    objects: 0.75
    semantic: 2.0
  steps: 30000
  scenes: null
  max_steps: null
  collision_penalty: null
train:
  checkpoint_every: 2500
  keep_checkpoints: 2
  save_buffer: true
  log_every: 500
  tensorboard: false
  env_workers: 0
  val_every: 0
  val_episodes: 1
  val_measure: coverage
  val_video: true
eval:
  scenes: test
  episodes: 1
  max_steps: null
  seed: 1000
  visibility_m: 3.0
  detections: every_step
  acting: greedy
  baselines:
  - name: random
    label: null
    params: {}
  - name: frontier
    label: null
    params: {}
  workers: auto
