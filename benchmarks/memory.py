"""Memory: replay-buffer bytes per transition, and resident memory over 1 000 training episodes.

1. Bytes per transition of the trainer's replay buffer for a 128-value state (``state_size: 128``,
   nothing appended), as :meth:`ReplayBuffer.bytes_per_transition` counts them (final-observation
   store included), for float32 and float16 observations, with 0–1 env workers (episodes in
   ring order) and with 2 or more (every transition keeps its next observation), and what a
   1 M-transition buffer takes.
2. A training run of ``--episodes`` short episodes (5 steps, rooms at 128×96, geometric +
   objects + semantic layers, oracle detector and VLM, one update per step) on 4 rooms that the
   first 10 episodes all visit; resident memory (this process and its env workers) after
   episode 10 against after the last. The buffer (2 000 transitions) is written once in full
   before training, so that its pages count from the start (a buffer filling up is not a leak).
   Target: growth < 5 %.

    python benchmarks/memory.py                 # 1 000 episodes
    python benchmarks/memory.py --quick         # 200 episodes (a check of the script)
"""

from __future__ import annotations

import argparse
import sys

TARGET_GROWTH = 5.0
SCENES = "kitchen-01,bedroom-01,bathroom-01,living_room-01"


def spec_data(episodes: int, workers: int, buffer_dtype: str = "float32") -> dict:
    return {
        "seed": 0,
        "scene": {"plugin": "rooms", "scenes": SCENES},
        "env": {"width": 128, "height": 96, "state_size": 128, "max_steps": 5},
        "reward": {"layers": [{"name": "geometric", "params": {"detector": "fast"}}, {"name": "objects"},
                              {"name": "semantic"}]},
        "agent": {"actor_hidden": [64, 64], "critic_hidden": [64, 64], "batch_size": 32, "buffer_size": 2000,
                  "buffer_obs_dtype": buffer_dtype, "learning_starts": 20, "torch_threads": 1},
        "curriculum": [{"name": "all", "weights": {"geometric": 1.0, "objects": 1.0, "semantic": 1.0},
                        "steps": episodes * 5}],
        "train": {"env_workers": workers},
    }


def bytes_per_transition() -> list[tuple[str, float]]:
    from semx.agent.buffer import ReplayBuffer

    rows = []
    n = 100_000
    for dtype in ("float32", "float16"):
        # final-observation slots as the trainer sizes them for 100-step episodes, and for
        # interleaved episodes (2+ env workers): one per transition
        for label, k in (("0-1 env workers", -(-n // 100) + 3 + 16), ("2+ env workers", n)):
            buf = ReplayBuffer(n, (128,), 4, ["geometric", "objects", "semantic"], final_capacity=k, obs_dtype=dtype)
            rows.append((f"{dtype}, {label}", buf.bytes_per_transition()))
    return rows


def rss_tree() -> int:
    import psutil

    me = psutil.Process()
    total = me.memory_info().rss
    for child in me.children(recursive=True):
        try:
            total += child.memory_info().rss
        except psutil.Error:
            pass
    return total


def soak(episodes: int, workers: int) -> tuple[float, float, float, int]:
    from semx.spec import spec_from_mapping
    from semx.training.events import Callback
    from semx.training.trainer import Trainer

    marks: dict[int, int] = {}

    class Rss(Callback):
        def on_step(self, trainer, event):
            ep = event.result.episode
            if ep is not None and len(marks) < 2 and trainer.collector.episodes >= (10 if not marks else episodes):
                marks[len(marks)] = rss_tree()
            return True

    trainer = Trainer(spec_from_mapping(spec_data(episodes, workers)), callbacks=[Rss()])
    try:
        b = trainer.buffer
        for arr in (b.obs, b.actions, b.rewards, b.terms, b.final_obs):
            arr.fill(0)  # touch every page now: a filling buffer is not a leak
        result = trainer.run()
    finally:
        trainer.close()
    base, end = marks.get(0, 0), marks.get(1, rss_tree())
    return base / 2**20, end / 2**20, 100.0 * (end - base) / max(base, 1), result.episodes


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=1000, help="training episodes in the soak (≥ 20)")
    ap.add_argument("--workers", type=int, default=0, help="train.env_workers of the soak")
    ap.add_argument("--quick", action="store_true", help="200 episodes: checks the script")
    args = ap.parse_args()
    if args.quick:
        args.episodes = 200
    if args.episodes < 20:
        print(f"--episodes: must be at least 20, not {args.episodes}", file=sys.stderr)
        return 2
    if args.workers < 0:
        print(f"--workers: must be 0 or more, not {args.workers}", file=sys.stderr)
        return 2
    print("replay buffer, state of 128 values, 4 action values, 3 reward terms:")
    for label, b in bytes_per_transition():
        print(f"  {label:<26} {b:7.1f} bytes/transition   1 M transitions: {b * 1e6 / 2**30:5.2f} GiB")
    base, end, growth, eps = soak(args.episodes, args.workers)
    ok = growth < TARGET_GROWTH
    print(f"soak: {eps} episodes, env_workers {args.workers}: RSS after 10 episodes {base:.1f} MiB, "
          f"after {args.episodes} {end:.1f} MiB")
    print(f"growth {growth:+.2f} %  {'PASS' if ok else 'FAIL'} (target < {TARGET_GROWTH:g} %)")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
