"""Training steps/s: semx's trainer against stable-baselines3's DDPG on the same env work.

Both train on ``semx/Explore-v0`` (``rooms``, scene set ``train``) with actor and critic
[256, 256], batch 256, one gradient update per env step after 100 steps, one torch thread, and
the geometric + objects layers with the oracle detector. Both play the **same actions**: each
computes its own policy's action (so acting costs what it costs) and then executes the next
action of one fixed random sequence instead, and both reset episode ``k`` with the seed semx
uses, ``derive(seed, "episode", k)``. In-process and with one env worker both render the same
frames and score the same steps, and the script checks that the executed actions match. With
``N ≥ 2`` workers the sequence is dealt out to ``N`` envs that play episodes side by side (the
same reset seeds, the same count of each action, so the same number of renders and queries,
though not the same frames), and the script checks the action mix.

Rows, alternating A/B/C per repeat (the median over repeats is reported):

* ``sb3``: stable-baselines3 ``DDPG``, env in the process;
* ``semx-0``: ``semx`` with ``train.env_workers: 0`` (env in the process);
* ``semx-N``: ``semx`` with ``train.env_workers: N`` (``--workers``, default ``auto``);
* with ``--scan 1,2,4``: one more ``semx-N`` row per count, reported but not judged.

Only the training loop is timed (``learn()`` / ``Trainer.run()``), not building the env or
starting the workers. Target: semx-N ≥ 1.5 × sb3 at every resolution.

    python benchmarks/train_throughput.py                      # 640x480 and 320x240, 400 steps, 3 repeats
    python benchmarks/train_throughput.py --scan 1,2,4         # and a row for each of 1, 2 and 4 workers
    python benchmarks/train_throughput.py --quick              # 160x120, 150 steps, 1 repeat (a check)
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time

import numpy as np

TARGET = 1.5
SEED = 0
STARTS = 100


def spec_data(width: int, height: int, steps: int, workers: int | str) -> dict:
    return {
        "seed": SEED,
        "scene": {"plugin": "rooms", "scenes": "train"},
        "env": {"width": width, "height": height, "state_size": 128, "max_steps": 100, "renderer": "auto"},
        "reward": {"collision_penalty": -1.0, "layers": [{"name": "geometric"}, {"name": "objects"}]},
        "detector": {"plugin": "oracle-seg"},
        "agent": {"actor_hidden": [256, 256], "critic_hidden": [256, 256], "batch_size": 256,
                  "buffer_size": max(1000, steps + 10), "learning_starts": STARTS, "updates_per_step": 1.0,
                  "torch_threads": 1},
        "curriculum": [{"name": "bench", "weights": {"geometric": 1.0, "objects": 1.0}, "steps": steps}],
        "train": {"env_workers": workers},
    }


def fixed_actions(n: int) -> np.ndarray:
    return np.random.default_rng(1234).uniform(-1.0, 1.0, size=(n, 4)).astype(np.float32)


def same_work(actions: np.ndarray, reference: np.ndarray, workers: int) -> bool:
    """Whether a row executed the reference's env work.

    In-process and with one worker the transitions are stored in the order they were played, so
    the executed actions must be the very sequence. With ``N ≥ 2`` workers the fixed sequence is
    dealt out to ``N`` envs in the order their actions were asked for (a worker whose episode
    ended waits for its reset first) and the buffer holds the steps in the order they
    returned, so the check is the action mix: every discrete action executed as often."""
    a, ref = actions.argmax(1), reference.argmax(1)
    if workers <= 1:
        return bool(np.array_equal(a, ref))
    return bool(np.array_equal(np.bincount(a, minlength=4), np.bincount(ref, minlength=4)))


def run_semx(width: int, height: int, steps: int, workers: int | str) -> tuple[float, np.ndarray]:
    from semx.spec import spec_from_mapping
    from semx.training.trainer import Trainer

    actions = fixed_actions(steps)
    trainer = Trainer(spec_from_mapping(spec_data(width, height, steps, workers)))
    try:
        it = iter(actions)
        real_act = trainer.agent.act

        def act(obs, noise=None):
            real_act(obs, noise)  # the policy's forward pass is paid for, then the fixed action is taken
            return next(it)

        trainer.agent.act = act
        trainer.collector.random_action = lambda: next(it)
        result = trainer.run()
        taken = trainer.buffer.actions[: len(trainer.buffer)].copy()
    finally:
        trainer.close()
    return result.global_step / result.wall_s, taken


def run_sb3(width: int, height: int, steps: int) -> tuple[float, np.ndarray]:
    import gymnasium as gym
    import torch
    from stable_baselines3 import DDPG

    from semx.env import ExploreEnv
    from semx.seeding import derive
    from semx.spec import spec_from_mapping

    class SemxResets(gym.Wrapper):
        """Episode k starts as semx's does: reset(seed=derive(seed, "episode", k))."""

        def __init__(self, env):
            super().__init__(env)
            self.k = 0

        def reset(self, *, seed=None, options=None):
            self.k += 1
            return self.env.reset(seed=derive(SEED, "episode", self.k - 1), options=options)

    torch.set_num_threads(1)
    env = SemxResets(ExploreEnv(spec_from_mapping(spec_data(width, height, steps, 0))))
    actions = fixed_actions(steps)

    class FixedDDPG(DDPG):
        step_i = 0

        def _sample_action(self, learning_starts, action_noise=None, n_envs=1):
            super()._sample_action(learning_starts, action_noise, n_envs)  # the policy's forward pass
            a = actions[self.step_i][None, :]
            self.step_i += 1
            return a, a

    model = FixedDDPG("MlpPolicy", env, learning_rate=1e-3, buffer_size=max(1000, steps + 10),
                      learning_starts=STARTS, batch_size=256, train_freq=1, gradient_steps=1, seed=SEED,
                      device="cpu", policy_kwargs={"net_arch": [256, 256]}, verbose=0)
    t0 = time.perf_counter()
    model.learn(steps)
    wall = time.perf_counter() - t0
    taken = model.replay_buffer.actions[:steps, 0].copy()
    env.close()
    return steps / wall, taken


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="640x480,320x240", help="comma-separated WxH rows")
    ap.add_argument("--steps", type=int, default=400, help="env steps per timed run")
    ap.add_argument("--repeats", type=int, default=3, help="A/B/C rounds (the median is reported)")
    ap.add_argument("--workers", default="auto", help="train.env_workers of the semx-N row (the one judged)")
    ap.add_argument("--scan", default="", help="more worker counts, comma-separated, each an extra row (not judged)")
    ap.add_argument("--quick", action="store_true", help="160x120, 150 steps, 1 repeat: checks the script")
    args = ap.parse_args()
    if args.quick:
        args.sizes, args.steps, args.repeats = "160x120", 150, 1
    try:
        sizes = [tuple(int(v) for v in s.lower().split("x")) for s in args.sizes.split(",")]
        assert all(len(s) == 2 and s[0] > 0 and s[1] > 0 for s in sizes)
    except (ValueError, AssertionError):
        print(f"--sizes: expected WxH[,WxH...], not {args.sizes!r}", file=sys.stderr)
        return 2
    if args.steps <= STARTS:
        print(f"--steps: must be more than the {STARTS} steps before learning starts, not {args.steps}", file=sys.stderr)
        return 2
    from semx.envpool import resolve_workers, usable_cpus

    try:
        workers = resolve_workers(args.workers if args.workers == "auto" else int(args.workers))
    except ValueError:
        print(f"--workers: expected a count or 'auto', not {args.workers!r}", file=sys.stderr)
        return 2
    try:
        scan = [int(v) for v in args.scan.split(",") if v.strip()]
        assert all(n >= 0 for n in scan)
    except (ValueError, AssertionError):
        print(f"--scan: expected worker counts such as 1,2,4, not {args.scan!r}", file=sys.stderr)
        return 2
    scan = [n for n in dict.fromkeys(scan) if n not in (0, workers)]
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"{usable_cpus()} CPUs, load {load:.2f}; {args.steps} steps per run, {args.repeats} repeat(s), "
          f"semx-N = {workers} env worker(s)")
    print(f"{'resolution':>10} {'row':>8} {'steps/s runs':>28} {'median':>8}")
    ratios = []
    for w, h in sizes:
        rates: dict[str, list[float]] = {"sb3": [], "semx-0": [], f"semx-{workers}": []}
        rates.update({f"semx-{n}": [] for n in scan})
        same = True
        for _ in range(args.repeats):
            r, sb3_actions = run_sb3(w, h, args.steps)
            rates["sb3"].append(r)
            r, a0 = run_semx(w, h, args.steps, 0)
            rates["semx-0"].append(r)
            same &= same_work(sb3_actions, a0, 0)
            for n in (workers, *scan):
                r, an = run_semx(w, h, args.steps, n)
                rates[f"semx-{n}"].append(r)
                same &= same_work(an, a0, n)
        med = {k: statistics.median(v) for k, v in rates.items()}
        for k, v in rates.items():
            print(f"{f'{w}x{h}':>10} {k:>8} {' '.join(f'{x:6.1f}' for x in v):>28} {med[k]:8.1f}")
        ratio = med[f"semx-{workers}"] / med["sb3"]
        ratios.append((f"{w}x{h}", ratio, med["semx-0"] / med["sb3"]))
        print(f"{f'{w}x{h}':>10} same env work in every row (executed actions; their mix with 2+ workers): {same}")
        if not same:
            print("FAIL  the rows did not do the same env work", file=sys.stderr)
            return 1
    ok = True
    for size, ratio, r0 in ratios:
        verdict = "PASS" if ratio >= TARGET else "FAIL"
        ok &= ratio >= TARGET
        print(f"{verdict}  {size}: semx-{workers} / sb3 = {ratio:.2f} (target >= {TARGET}); semx-0 / sb3 = {r0:.2f}")
    print(f"ratio semx-{workers} / sb3: " + ", ".join(f"{s} {r:.2f}" for s, r, _ in ratios)
          + f"  {'PASS' if ok else 'FAIL'} (target >= {TARGET} at every resolution)")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
