"""Training works: a trained phase-1 policy covers more floor than the random policy.

Real pybullet rooms, a real DDPG run, the evaluator's own protocol (same start poses for both
policies). The fast variant runs in CI; the slow one (``-m slow``) trains longer on more scenes.
"""

from __future__ import annotations

from pathlib import Path

import pytest


def _spec(steps: int, scenes: str):
    from semx.spec import spec_from_mapping

    return spec_from_mapping({
        "seed": 0,
        "scene": {"plugin": "rooms", "scenes": scenes},
        "env": {"width": 96, "height": 72, "state_size": 64, "max_steps": 100,
                "observe_last_action": True, "observe_map": True},
        "reward": {"layers": [{"name": "geometric", "params": {"normalizer": 30}}]},
        "agent": {"actor_hidden": [128, 128], "critic_hidden": [128, 128], "actor_lr": 3e-4, "critic_lr": 1e-3,
                  "batch_size": 64, "buffer_size": 20_000, "learning_starts": 300, "action_l2": 0.01,
                  "torch_threads": 1, "noise": {"sigma": 0.3, "sigma_final": 0.1, "decay_steps": steps}},
        "curriculum": [{"name": "geometric", "weights": {"geometric": 1.0}, "steps": steps}],
        "train": {"checkpoint_every": steps, "log_every": steps, "tensorboard": False},
        "eval": {"detections": "as_run"},
    })


def _train_and_compare(tmp_path: Path, steps: int, train_scenes: str, eval_scenes: str, episodes: int):
    from semx.evaluation.evaluator import evaluate
    from semx.evaluation.metrics import estimate, group
    from semx.training.callbacks import run_callbacks
    from semx.training.run_folder import RunFolder
    from semx.training.trainer import Trainer

    spec = _spec(steps, train_scenes)
    run = RunFolder.create(spec, "learn", tmp_path)
    trainer = Trainer(spec, run_dir=str(run.path))
    try:
        trainer.callbacks = run_callbacks(run, spec)
        assert trainer.run().completed
    finally:
        trainer.close()
    result = evaluate(spec, run_dir=run.path, phases=[1], baselines=["random"], scenes=eval_scenes,
                      episodes=episodes, steps=100, seed=1000)
    by = group(result.records, "label")
    agent = estimate(r.coverage for r in by[("Phase 1 (geometric)",)])
    rand = estimate(r.coverage for r in by[("random",)])
    return agent, rand, by


def test_trained_phase1_policy_covers_more_floor_than_random(tmp_path):
    agent, rand, by = _train_and_compare(tmp_path, steps=3000, train_scenes="train", eval_scenes="val",
                                         episodes=1)
    assert agent.mean > rand.mean, (agent, rand)


@pytest.mark.slow
def test_trained_phase1_policy_covers_clearly_more_than_random_on_test(tmp_path):
    agent, rand, by = _train_and_compare(tmp_path, steps=6000, train_scenes="train", eval_scenes="test",
                                         episodes=1)
    assert agent.mean > rand.mean + 0.05, (agent, rand)
    pl = sum(r.path_length_m for r in by[("Phase 1 (geometric)",)]) / len(by[("Phase 1 (geometric)",)])
    assert pl > 1.0  # it moves, it does not turn in place
