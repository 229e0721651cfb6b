# The quickstart: the paper's three-phase curriculum, small enough for a laptop CPU.
#
# `semx train` with no spec runs this file (a copy ships inside the package). It trains on the
# built-in pybullet `rooms` at a low resolution, with the oracle detector and the scene-oracle
# VLM (no network, no API key), for a few thousand env steps in all: minutes on 2 CPU cores.
# examples/paper.yaml is the same method at the paper's size.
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
reward:
  collision_penalty: -1.0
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
  buffer_size: 20000
  learning_starts: 300
  action_l2: 0.01            # keeps the actor's tanh out of saturation (docs/training.md)
  updates_per_step: 1.0
  noise: {kind: gaussian, sigma: 0.3, sigma_final: 0.1, decay_steps: 3000}
  torch_threads: 1
curriculum:
  - name: geometric
    weights: {geometric: 1.0}
    steps: 2000
  - name: object-aware
    weights: {geometric: 0.25, objects: 0.75}
    steps: 2000
  - name: semantic
    weights: {geometric: 0.25, objects: 0.75, semantic: 2.0}
    steps: 2000
train:
  checkpoint_every: 1000
  keep_checkpoints: 2
  log_every: 100
  tensorboard: true
eval:
  scenes: test
  episodes: 2
