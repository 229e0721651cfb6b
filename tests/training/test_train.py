"""The curriculum runner on the fast test scene: three phases, relabelling, determinism."""

from pathlib import Path

import numpy as np
import pytest
import torch

from semx.rewards.stack import combine
from semx.spec import spec_from_mapping
from semx.training.events import Callback
from semx.training.trainer import Trainer

from tests.helpers.trainer import run_trainer
from tests.helpers.specs import boxes_scene, tiny_env

torch.set_num_threads(1)

PHASES = [
    {"name": "geometric", "weights": {"geometric": 1.0}, "steps": 80},
    {"name": "object-aware", "weights": {"geometric": 0.25, "objects": 0.75}, "steps": 80},
    {"name": "semantic", "weights": {"geometric": 0.25, "objects": 0.75, "semantic": 2.0}, "steps": 80, "max_steps": 20},
]


def tiny_spec(**agent):
    return spec_from_mapping({
        "seed": 7,
        "scene": boxes_scene(scenes=None, renderer=None),
        "env": tiny_env(max_steps=25),
        # FAST finds keypoints at 64×48 (ORB's border leaves almost none), so geometry earns
        "reward": {"collision_penalty": -2.0, "layers": [
            {"name": "geometric", "params": {"detector": "fast"}}, {"name": "objects"}, {"name": "semantic"}]},
        "agent": {"actor_hidden": [16], "critic_hidden": [16], "batch_size": 16, "learning_starts": 30,
                  "buffer_size": 1000, "torch_threads": 1, **agent},
        "curriculum": PHASES,
    })


class Recorder(Callback):
    def __init__(self):
        self.events, self.phases, self.buffers = [], [], []

    def on_phase_start(self, trainer, phase_index):
        b = trainer.buffer
        self.phases.append(("start", phase_index, trainer.global_step, trainer.env.max_steps))
        self.buffers.append((len(b), b.rewards[: len(b)].copy(), b.terms[: len(b)].copy(), b.collided[: len(b)].copy()))

    def on_step(self, trainer, event):
        self.events.append(event)
        return True

    def on_phase_end(self, trainer, phase_index):
        self.phases.append(("end", phase_index, trainer.global_step))
        b = trainer.buffer
        self.buffers.append((len(b), b.rewards[: len(b)].copy(), b.terms[: len(b)].copy(), b.collided[: len(b)].copy()))


def train(spec):
    rec = Recorder()
    trainer, result = run_trainer(spec, rec)
    return trainer, result, rec


@pytest.fixture(scope="module")
def relabel_run():
    return train(tiny_spec(relabel="relabel"))


def test_three_phases_in_order_with_their_episode_length(relabel_run):
    trainer, result, rec = relabel_run
    assert result.completed and not result.interrupted
    assert result.global_step == 240 and result.phase_index == 3
    assert [p[:3] for p in rec.phases] == [("start", 0, 0), ("end", 0, 80), ("start", 1, 80), ("end", 1, 160),
                                           ("start", 2, 160), ("end", 2, 240)]
    assert rec.phases[4][3] == 20 and rec.phases[0][3] == 25
    lengths = [e.result.episode.length for e in rec.events if e.result.episode and e.phase_index == 2]
    assert lengths and max(lengths) <= 20
    assert any(e.losses for e in rec.events) and not any(e.losses for e in rec.events[:29])
    assert len(trainer.buffer) == 240


def test_relabel_recomputes_stored_rewards_with_the_new_weights(relabel_run):
    trainer, _, rec = relabel_run
    for k in (1, 2):  # buffers[2k] is the start of phase k, after its relabelling
        n, rewards, terms, collided = rec.buffers[2 * k]
        assert n == 80 * k
        w = trainer.phase_weights(k)
        assert np.allclose(rewards, combine(terms, w, collided, -2.0), atol=1e-5)
    # the rewards really changed: geometry weighs 0.25 where it weighed 1, semantics 2 where 0
    for k, layer in ((1, 0), (2, 2)):
        _, before, terms, collided = rec.buffers[2 * k - 1]
        _, after, _, _ = rec.buffers[2 * k]
        moved = (terms[:, layer] != 0) & ~collided
        assert moved.any() and not np.allclose(before[moved], after[moved])
    # and the env summed its own rewards with the same formula
    n, rewards, terms, collided = rec.buffers[-1]
    assert np.allclose(rewards[160:], combine(terms[160:], trainer.phase_weights(2), collided[160:], -2.0), atol=1e-5)


def test_keep_leaves_the_old_sums():
    trainer, _, rec = train(tiny_spec(relabel="keep"))
    for k in (1, 2):
        _, end_prev, _, _ = rec.buffers[2 * k - 1]
        _, start, _, _ = rec.buffers[2 * k]
        assert np.array_equal(end_prev, start)


def test_clear_empties_the_buffer_at_each_phase():
    trainer, result, rec = train(tiny_spec(relabel="clear"))
    assert [b[0] for b in rec.buffers] == [0, 80, 0, 80, 0, 80]
    assert result.global_step == 240


def test_same_spec_and_seed_give_the_same_losses_and_returns(relabel_run):
    def trace(rec):
        losses = [e.losses for e in rec.events if e.losses][:60]
        returns = [e.result.episode.reward for e in rec.events if e.result.episode][:5]
        return losses, returns

    _, _, again = train(tiny_spec(relabel="relabel"))
    first, second = trace(relabel_run[2]), trace(again)
    assert len(first[0]) == 60 and len(first[1]) == 5
    assert first == second
    _, _, other = train(tiny_spec(relabel="relabel").model_copy(update={"seed": 8}))
    assert trace(other) != first


def test_n_step_reaches_the_critic_and_one_step_is_the_spec_as_before(relabel_run):
    """``agent.n_step`` changes what the critic learns; ``n_step: 1`` is the same run, and the
    same spec hash, as a spec without the field."""
    from semx.config.base import hash_view

    base = tiny_spec(relabel="relabel")
    one = tiny_spec(relabel="relabel", n_step=1)
    assert hash_view(one) == hash_view(base) and hash_view(tiny_spec(relabel="relabel", n_step=3)) != hash_view(base)
    _, _, three = train(tiny_spec(relabel="relabel", n_step=3))
    first = [e.losses["critic"] for e in relabel_run[2].events if e.losses][:40]
    other = [e.losses["critic"] for e in three.events if e.losses][:40]
    assert len(first) == len(other) == 40 and first != other
    assert all(np.isfinite(other))


def test_on_step_false_stops_after_that_step():
    class StopAt(Callback):
        def on_step(self, trainer, event):
            return event.global_step < 100

    trainer = Trainer(tiny_spec(), callbacks=[StopAt()])
    try:
        result = trainer.run()
    finally:
        trainer.close()
    assert result.interrupted and not result.completed
    assert (trainer.global_step, trainer.phase_index, trainer.phase_step) == (100, 1, 20)


def test_packaged_quickstart_is_the_example_with_the_papers_three_phases():

    from semx.spec import load_spec, quickstart_path

    root = Path(__file__).resolve().parents[2]
    shipped = quickstart_path()
    assert shipped.read_bytes() == (root / "examples" / "quickstart.yaml").read_bytes()
    spec = load_spec(shipped)
    assert [p.name for p in spec.curriculum] == ["geometric", "object-aware", "semantic"]
    assert spec.scene.plugin == "rooms" and spec.vlm.plugin == "scene-oracle" and spec.detector.plugin == "oracle-seg"
    assert 1000 <= spec.total_steps() <= 10_000
    assert spec.agent.algo == "ppo" and spec.agent.imitation is not None and spec.agent.imitation.teacher == "nbv"
    assert spec.eval.acting == "sampled" and spec.env.observe_grid
    ddpg = load_spec(root / "examples" / "quickstart-ddpg.yaml")  # the base of the val screens
    assert ddpg.agent.algo == "ddpg" and ddpg.agent.imitation is None
    assert [p.model_dump() for p in ddpg.curriculum] == [p.model_dump() for p in spec.curriculum]
    paper = load_spec(root / "examples" / "paper.yaml")
    assert [dict(p.weights) for p in paper.curriculum] == [
        {"geometric": 1.0}, {"geometric": 0.25, "objects": 0.75},
        {"geometric": 0.25, "objects": 0.75, "semantic": 2.0}]
    assert (paper.env.width, paper.env.height, paper.env.state_size) == (640, 480, 128)


def test_packaged_quickstart_trains_its_three_phases_at_a_tiny_budget(tmp_path):
    import json

    from semx.training.run_training import train

    tiny = ["env.width=32", "env.height=24", "env.state_size=16", "env.max_steps=5", "env.renderer=tiny",
            "curriculum.0.steps=4", "curriculum.1.steps=4", "curriculum.2.steps=4",
            "agent.imitation.steps=8", "agent.ppo.n_steps=8", "agent.ppo.batch_size=4",
            "train.checkpoint_every=4", "train.tensorboard=false", "train.log_every=4"]
    run = train(None, name="quickstart", output_dir=tmp_path, overrides=tiny, handle_signals=False)
    assert run.result is not None and not run.result.error and not run.result.interrupted
    assert run.result.global_step == 12
    assert [p.name for p in run.spec.curriculum] == ["geometric", "object-aware", "semantic"]
    checkpoints = run.path / "checkpoints"
    assert all((checkpoints / f"phase-{k}.pt").is_file() for k in (1, 2, 3))
    assert json.loads((run.path / "metadata.json").read_text(encoding="utf-8"))["status"] == "completed"
    metrics = [json.loads(line) for line in (run.path / "metrics.jsonl").read_text(encoding="utf-8").splitlines()]
    assert sum(m["steps"] for m in metrics if m.get("type") == "imitation") == 8  # the planner first
    scalars = [m for m in metrics if m.get("type") == "scalars"]
    assert len(scalars) == 3 and all("charts/steps_per_second" in m for m in scalars)
    assert not any("charts/noise_sigma" in m for m in scalars)  # PPO samples: it has no noise to log


def test_trainer_puts_process_wide_settings_back_on_close():
    import random

    torch.set_num_threads(2)
    random.seed(123)
    np.random.seed(123)
    torch.manual_seed(123)
    expected = (random.random(), np.random.random(), torch.rand(1).item())
    random.seed(123)
    np.random.seed(123)
    torch.manual_seed(123)
    trainer = Trainer(tiny_spec())  # torch_threads 1 and seed 7 while it lives
    try:
        assert torch.get_num_threads() == 1
    finally:
        trainer.close()
    try:
        assert torch.get_num_threads() == 2
        assert (random.random(), np.random.random(), torch.rand(1).item()) == expected
    finally:
        torch.set_num_threads(1)


def test_vlm_stats_are_logged_each_interval(tmp_path):
    import json

    from semx.training.callbacks import run_callbacks
    from semx.training.run_folder import RunFolder, vlm_stats

    spec = spec_from_mapping({
        "seed": 5,
        "scene": boxes_scene(scenes=None, renderer=None),
        "env": tiny_env(max_steps=25),
        "reward": {"layers": [{"name": "semantic"}]},
        "vlm": {"plugin": "scene-oracle"},
        "agent": {"actor_hidden": [16], "critic_hidden": [16], "batch_size": 16, "learning_starts": 1000,
                  "buffer_size": 500, "torch_threads": 1},
        "curriculum": [{"name": "semantic", "weights": {"semantic": 1.0}, "steps": 120}],
        "train": {"log_every": 40, "tensorboard": False},
    })
    run = RunFolder.create(spec, "oracle", tmp_path)
    trainer = Trainer(spec, callbacks=run_callbacks(run, spec))
    try:
        trainer.run()
        final = vlm_stats(trainer)
    finally:
        trainer.close()
    scalars = [json.loads(line) for line in run.metrics_path.read_text().splitlines()]
    scalars = [r for r in scalars if r["type"] == "scalars"]
    assert [r["step"] for r in scalars] == [40, 80, 120]
    assert all(0 < r["charts/noise_sigma"] <= 1 for r in scalars)  # DDPG's exploration noise
    for r in scalars:
        for key in ("queries", "failures", "retries", "cost_usd", "latency_mean_s"):
            assert f"vlm/{key}" in r, key
    queries = [r["vlm/queries"] for r in scalars]
    assert queries == sorted(queries) and 0 < queries[-1] == final["queries"]
