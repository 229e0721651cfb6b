"""A soak: 1 000 training episodes across the rooms scenes, the process's RSS sampled as it goes.

Slow tier, and only when asked for: ``python -m pytest -m slow tests/training/test_reliability_soak.py -s``
(prints the samples), or ``SEMX_SOAK=1`` with any selection.
"""

from __future__ import annotations

import os
import time

import pytest
import torch

from semx.spec import spec_from_mapping
from semx.training.events import Callback

from tests.helpers.specs import tiny_env
from tests.helpers.trainer import run_trainer

EPISODES = 1000
EPISODE_STEPS = 10
#: RSS may grow at most this much from the sample after the warm-up to the end
GROWTH_BOUND_MB = 32.0
WARMUP_EPISODES = 100


def rss_mb() -> float:
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    raise RuntimeError("no VmRSS")


class Sampler(Callback):
    def __init__(self, every=50):
        self.every, self.samples, self.scenes = every, [], set()

    def on_step(self, trainer, event):
        ep = event.result.episode
        if ep is not None:
            self.scenes.add(ep.scene)
            if (ep.index + 1) % self.every == 0:
                self.samples.append((ep.index + 1, round(rss_mb(), 1), round(time.perf_counter(), 1)))
        return True


@pytest.mark.slow
@pytest.mark.skipif(not os.path.exists("/proc/self/status"), reason="reads RSS from /proc")
def test_a_thousand_episodes_across_scenes_keep_memory_bounded(request):
    # minutes long: only when the slow tier is asked for by itself (`-m slow`; a plain `pytest`
    # deselects slow tests, and a wider -m such as `slow or not slow` skips this one), or with SEMX_SOAK=1
    if request.config.getoption("markexpr", "").strip() != "slow" and not os.environ.get("SEMX_SOAK"):
        pytest.skip("the soak runs with `python -m pytest -m slow` or SEMX_SOAK=1")
    torch.set_num_threads(1)
    spec = spec_from_mapping({
        "seed": 21,
        "scene": {"plugin": "rooms", "scenes": "all"},
        "env": tiny_env(state_size=32, max_steps=EPISODE_STEPS, renderer="tiny"),
        "agent": {"actor_hidden": [32], "critic_hidden": [32], "batch_size": 16, "learning_starts": 200,
                  "buffer_size": 2000, "torch_threads": 1, "updates_per_step": 0.25},
        "curriculum": [
            {"name": "geometric", "weights": {"geometric": 1.0}, "steps": EPISODES * EPISODE_STEPS // 2},
            {"name": "semantic", "weights": {"geometric": 0.25, "objects": 0.75, "semantic": 2.0},
             "steps": EPISODES * EPISODE_STEPS // 2},
        ],
    })
    sampler = Sampler()
    t0 = time.perf_counter()
    start = rss_mb()
    trainer, result = run_trainer(spec, sampler)
    wall = time.perf_counter() - t0
    assert result.completed and result.episodes >= EPISODES
    warm = next(rss for ep, rss, _ in sampler.samples if ep >= WARMUP_EPISODES)
    end = sampler.samples[-1][1]
    print(f"\nsoak: {result.episodes} episodes, {len(sampler.scenes)} scenes, {wall:.0f} s; RSS {start:.0f} MB "
          f"at start, {warm:.0f} MB after {WARMUP_EPISODES} episodes, {end:.0f} MB at the end, "
          f"max {max(r for _, r, _ in sampler.samples):.0f} MB; samples {sampler.samples}")
    assert len(sampler.scenes) >= 100
    assert end - warm < GROWTH_BOUND_MB
