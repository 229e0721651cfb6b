# The quickstart before it learned from a planner: the paper's learner (DDPG) on the quickstart's
# env, reward and three-phase curriculum, 10 000 env steps in all (a few minutes on 2 CPU cores).
#
# It is the base of the val screens in examples/screens/ (their records were trained on it) and
# of the tests that train DDPG at a tiny size. examples/quickstart.yaml, what `semx train` runs
# with no spec, is this run learned by PPO after imitating the nbv planner (docs/training.md).
# examples/paper.yaml is the same method at the paper's size, and examples/explore-cpu.yaml this
# one trained longer. The settings marked "beyond the paper" differ from the paper's so that the
# trained agent explores; docs/training.md gives the measured before/after row of each.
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
  # beyond the paper: the last action and its collision join the depth state: a query or a
  # blocked move leaves the depth unchanged, and a memoryless policy would repeat it forever
  observe_last_action: true
  # beyond the paper: the agent's own map of the episode, built from its depth and odometry
  # only (frontier and remembered obstacles per 45° sector, visits; docs/state.md); without it
  # the deterministic policy cannot tell where it has been and loops
  observe_map: true
reward:
  collision_penalty: -1.0
  layers:
    # ORB finds about 40 keypoints in a 128x96 frame (500 at 640x480): normalising by 40 keeps a
    # wholly new view's term near 1, on the scale of R_C, as max_features does at full size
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
  buffer_size: 20000
  learning_starts: 300
  action_l2: 0.01            # keeps the actor's tanh out of saturation (docs/training.md)
  # beyond the paper (gamma unstated): 0.9 rather than 0.99, so that waiting costs something; with
  # 0.99 and time-limit bootstrapping a no-op (a query in phases 1-2) is nearly free (docs/training.md)
  gamma: 0.9
  updates_per_step: 1.0
  noise: {kind: gaussian, sigma: 0.3, sigma_final: 0.1, decay_steps: 3000}
  torch_threads: 1
curriculum:
  - name: geometric
    weights: {geometric: 1.0}
    steps: 4000
  - name: object-aware
    weights: {geometric: 0.25, objects: 0.75}
    steps: 3000
    # beyond the paper (R_C unstated): with alpha at 0.25 a collision at -1 costs four times a
    # good geometric step and the agent learns to stand still; -0.5 keeps it moving
    collision_penalty: -0.5
  - name: semantic
    weights: {geometric: 0.25, objects: 0.75, semantic: 2.0}
    steps: 3000
    collision_penalty: -0.5
train:
  checkpoint_every: 1000
  keep_checkpoints: 2
  log_every: 100
  tensorboard: true
eval:
  scenes: test
  episodes: 2
