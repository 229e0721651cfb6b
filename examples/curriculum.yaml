# The paper's first claim as an experiment: does the three-phase curriculum find more objects
# than training on the geometric reward alone, or on every layer from the start? Three arms on
# examples/explore-cpu.yaml at the same total budget (30 000 env steps), 10 training seeds each,
# each seed's final policy evaluated on the 32 test rooms from 4 start poses (docs/results.md).
#
#   semx ablate examples/curriculum.yaml --dry-run     # the 3 arms and their 30 trials
#   semx ablate examples/curriculum.yaml               # resumable: run it again to continue
#
# The claim holds if the curriculum minus each other arm is above 0 on unique instances and on
# instance-weighted confidence, with the 95 % interval over training seeds excluding 0.
name: curriculum
base: explore-cpu.yaml
set:
  train.tensorboard: false
axes:
  arm:
    geometric-only:
      curriculum:
        - {name: geometric, weights: {geometric: 1.0}, steps: 30000}
      info: geometric reward only, 30 000 steps
    curriculum:
      curriculum:
        - {name: geometric, weights: {geometric: 1.0}, steps: 12000}
        - {name: object-aware, weights: {geometric: 0.25, objects: 0.75}, steps: 9000, collision_penalty: -0.5}
        - {name: semantic, weights: {geometric: 0.25, objects: 0.75, semantic: 2.0}, steps: 9000, collision_penalty: -0.5}
      info: explore-cpu's curriculum, 12 000 + 9 000 + 9 000 steps
    all-layers:
      curriculum:
        - {name: all-layers, weights: {geometric: 0.25, objects: 0.75, semantic: 2.0}, steps: 30000, collision_penalty: -0.5}
      info: every layer from the start, 30 000 steps
seeds: 10
eval:
  scenes: test                   # the 32 test rooms, 4 start poses each, 100 steps
  episodes: 4
  max_steps: 100
  detections: every_step         # the evaluator measures detections on every step of every arm
