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

Rows, alternating A/B/C/D per repeat (the median over repeats is reported):

* ``sb3``: stable-baselines3 ``DDPG``, env in the process;
* ``semx-0``: ``semx`` with ``train.env_workers: 0`` (env in the process);
* ``semx-N``: ``semx`` with ``train.env_workers: N`` (``--workers``, default ``auto``);
* with ``--scan 1,2,4``: one more ``semx-N`` row per count, reported but not judged;
* ``sb3-N``: stable-baselines3 ``DDPG`` on its own ``SubprocVecEnv`` of ``N`` envs (the same
  ``N`` as ``semx-N``; ``start_method="spawn"``), each built as the ``sb3`` row builds its env,
  with ``train_freq=1`` and ``gradient_steps=N``: each step of the vector env collects ``N``
  transitions and is followed by ``N`` updates, one per transition. Env ``i`` resets its
  episode ``k`` with ``derive(seed, "episode", i + N·k)``, so the ``N`` envs play different
  episodes (the reset seeds are not semx-N's, which hands the next seed to whichever worker
  resets next). What an SB3 user does to use more than one core.

Only the training loop is timed (``learn()`` / ``Trainer.run()``), not building the env or
starting the workers. The rows' rates are transitions per second (one env step of one env is
one transition). Every row renders with ``--renderer`` (``auto``: pybullet's EGL plugin, on a
CPU through Mesa's llvmpipe, from 320×240; TinyRenderer below; see
``semx/scenes/rendering.py``), and the script prints the renderer each row's env got.

Targets:

1. semx-N ≥ 1.5 × sb3 at every resolution (an SB3 user who stays on one env).
2. semx-N / sb3-N ≥ 90 % of the **overlap ceiling** at every resolution. In the same run the
   script measures ``r``, the time of one ``env.step`` of one env alone in the process (resets
   not counted), and ``u``, the time of one gradient update at batch 256 of semx's learner
   (a buffer sample and ``DDPG.update``, one torch thread; SB3's ``train()`` per update is
   printed beside it). With ``C`` cores, SB3 renders its ``N`` envs side by side, ``r / min(C, N)``
   per transition, and then runs the ``N`` updates while its envs wait, ``u`` per transition:
   ``r / min(C, N) + u``. semx renders while the learner updates, so at best the cores share all
   the work: ``max((r + u) / C, r / min(C, N), u)`` per transition. The ceiling is the ratio of
   the two. On 2 cores with ``N ≥ 2`` and ``u ≤ r`` it is

       ceiling = (r / 2 + u) / ((r + u) / 2) = (r + 2u) / (r + u)

   Once SB3 also renders ``N`` envs in parallel, the renders cost both frameworks the same, and
   the only thing semx can still win is running the updates while the envs render instead of
   after them; the ceiling is what that overlap is worth, and the target asks semx to get 90 %
   of it. A cheaper update (smaller ``u``) lowers the ceiling towards 1. Where ``u > r`` (small
   frames, or a loaded machine) semx is bound by its serial updates and the ceiling is
   ``(r / 2 + u) / u``; the script prints the formula of the case it is in. The ceiling is per
   transition with an update; the first 100 steps of a run have none, and there both frameworks
   only render, so the bound over a whole run is a little lower (printed beside it, not judged:
   at ``r`` = 40 ms, ``u`` = 12 ms and 400 steps, 1.18 against a ceiling of 1.23).

    python benchmarks/train_throughput.py                      # 640x480 and 320x240, 400 steps, 3 repeats
    python benchmarks/train_throughput.py --scan 1,2,4         # and a row for each of 1, 2 and 4 workers
    python benchmarks/train_throughput.py --renderer tiny      # every row with TinyRenderer
    python benchmarks/train_throughput.py --quick              # 160x120, 150 steps, 1 repeat (a check)
"""

from __future__ import annotations

import argparse
import functools
import os
import statistics
import sys
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

TARGET = 1.5
#: semx-N / sb3-N must reach this share of the overlap ceiling (module docstring)
CEILING_SHARE = 0.9
SEED = 0
STARTS = 100
BATCH = 256
RENDERERS = ("auto", "tiny", "egl")
#: env steps timed for r and updates timed for u, per repeat (--quick: 30 of each)
COST_STEPS, COST_UPDATES = 100, 100


def spec_data(width: int, height: int, steps: int, workers: int | str, renderer: str = "auto") -> dict[str, Any]:
    return {
        "seed": SEED,
        "scene": {"plugin": "rooms", "scenes": "train"},
        "env": {"width": width, "height": height, "state_size": 128, "max_steps": 100, "renderer": renderer},
        "reward": {"collision_penalty": -1.0, "layers": [{"name": "geometric"}, {"name": "objects"}]},
        "detector": {"plugin": "oracle-seg"},
        "agent": {"actor_hidden": [256, 256], "critic_hidden": [256, 256], "batch_size": BATCH,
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


def renderer_label(env: Any) -> str:
    """The renderer an env got: its ``renderer``, with its ``renderer_reason`` where it has one."""
    name = str(getattr(env, "renderer", "") or "?")
    reason = str(getattr(env, "renderer_reason", "") or "")
    return f"{name} ({reason})" if reason else name


def ceiling(r: float, u: float, cores: int, n: int) -> float:
    """The best semx-N / sb3-N that overlapping updates with renders can give (module docstring):
    ``(r + 2u) / (r + u)`` on 2 cores with ``N ≥ 2`` and ``u ≤ r``."""
    c = max(1, min(cores, n))
    sb3 = r / c + u
    semx = max((r + u) / max(1, cores), r / c, u)
    return sb3 / semx


def run_bound(r: float, u: float, cores: int, n: int, transitions: int, updates: int) -> float:
    """:func:`ceiling` over a whole run whose first ``transitions - updates`` transitions carry no
    update (before ``learning_starts``), where both frameworks only render: informative, not judged."""
    c, k = max(1, min(cores, n)), max(1, cores)
    plain = max(0, transitions - updates)
    sb3 = transitions * r / c + updates * u
    semx = plain * r / c + updates * max((r + u) / k, r / c, u)
    return sb3 / semx


def ceiling_formula(r: float, u: float, cores: int, n: int) -> str:
    """The ceiling's formula in the case ``r``, ``u``, ``cores`` and ``n`` fall in, as printed."""
    c, k = max(1, min(cores, n)), max(1, cores)
    sb3 = "r + u" if c == 1 else f"r / {c} + u"
    semx = max(((r + u) / k, "r + u" if k == 1 else f"(r + u) / {k}"), (r / c, "r" if c == 1 else f"r / {c}"),
               (u, "u"))[1]
    if k == 2 and c == 2 and semx == "(r + u) / 2":
        return "(r + 2u) / (r + u)"
    return f"({sb3}) / ({semx})" if " " in semx else f"({sb3}) / {semx}"


def sb3_env(width: int, height: int, steps: int, renderer: str, index: int = 0, stride: int = 1,
            monitor: bool = False) -> Any:
    """The env of the SB3 rows: ``ExploreEnv`` of the benchmark's spec whose episode ``k`` resets
    with ``derive(SEED, "episode", index + stride·k)`` (one env in the process: ``k``, as semx).

    Module level, so that ``SubprocVecEnv`` can build it in a spawned process; ``monitor`` wraps
    it in SB3's ``Monitor``, which SB3 adds itself around a single env."""
    import gymnasium as gym

    from semx.env import ExploreEnv
    from semx.seeding import derive
    from semx.spec import spec_from_mapping

    class SemxResets(gym.Wrapper):
        """Episode k starts as semx's does: reset(seed=derive(seed, "episode", index + stride·k))."""

        def __init__(self, env: Any):
            super().__init__(env)
            self.k = 0
            self.renderer = getattr(env, "renderer", "?")
            self.renderer_reason = getattr(env, "renderer_reason", "")

        def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> Any:
            self.k += 1
            return self.env.reset(seed=derive(SEED, "episode", index + stride * (self.k - 1)), options=options)

    env: Any = SemxResets(ExploreEnv(spec_from_mapping(spec_data(width, height, steps, 0, renderer))))
    if monitor:
        from stable_baselines3.common.monitor import Monitor

        env = Monitor(env)
    return env


def run_semx(width: int, height: int, steps: int, workers: int | str,
             renderer: str = "auto") -> tuple[float, np.ndarray, dict[str, Any]]:
    from semx.spec import spec_from_mapping
    from semx.training.trainer import Trainer

    actions = fixed_actions(steps)
    trainer = Trainer(spec_from_mapping(spec_data(width, height, steps, workers, renderer)))
    try:
        it = iter(actions)
        real_act = trainer.agent.act

        def act(obs: np.ndarray, noise: np.ndarray | None = None) -> np.ndarray:
            real_act(obs, noise)  # the policy's forward pass is paid for, then the fixed action is taken
            return next(it)

        trainer.agent.act = act  # type: ignore[method-assign]
        trainer.collector.random_action = lambda: next(it)  # type: ignore[method-assign]
        result = trainer.run()
        taken = trainer.buffer.actions[: len(trainer.buffer)].copy()
        facts = {"renderer": renderer_label(trainer.env), "updates": int(trainer.agent.updates)}
    finally:
        trainer.close()
    return result.global_step / result.wall_s, taken, facts


def _fixed_ddpg(actions: np.ndarray, n_envs: int) -> Any:
    """SB3's DDPG that computes its policy's action, then executes the next ``n_envs`` actions of
    ``actions`` instead."""
    from stable_baselines3 import DDPG

    class FixedDDPG(DDPG):
        step_i = 0

        def _sample_action(self, learning_starts: int, action_noise: Any = None,
                           n_envs: int = 1) -> tuple[np.ndarray, np.ndarray]:
            super()._sample_action(learning_starts, action_noise, n_envs)  # the policy's forward pass
            a = actions[self.step_i * n_envs:(self.step_i + 1) * n_envs]
            self.step_i += 1
            return a, a

    return FixedDDPG


def _sb3_model(cls: Any, env: Any, buffer_size: int, gradient_steps: int) -> Any:
    return cls("MlpPolicy", env, learning_rate=1e-3, buffer_size=buffer_size, learning_starts=STARTS,
               batch_size=BATCH, train_freq=1, gradient_steps=gradient_steps, seed=SEED, device="cpu",
               policy_kwargs={"net_arch": [256, 256]}, verbose=0)


def run_sb3(width: int, height: int, steps: int, renderer: str = "auto") -> tuple[float, np.ndarray, dict[str, Any]]:
    import torch

    torch.set_num_threads(1)
    env = sb3_env(width, height, steps, renderer)
    facts: dict[str, Any] = {"renderer": renderer_label(env)}
    model = _sb3_model(_fixed_ddpg(fixed_actions(steps), 1), env, max(1000, steps + 10), 1)
    t0 = time.perf_counter()
    model.learn(steps)
    wall = time.perf_counter() - t0
    taken = model.replay_buffer.actions[:steps, 0].copy()
    facts["updates"] = int(model._n_updates)
    env.close()
    return steps / wall, taken, facts


def run_sb3_vec(width: int, height: int, steps: int, n: int,
                renderer: str = "auto") -> tuple[float, np.ndarray, dict[str, Any]]:
    """SB3's DDPG on a ``SubprocVecEnv`` of ``n`` envs, one update per transition; the rate is
    transitions per second. ``steps`` is rounded up to whole steps of the vector env."""
    import torch
    from stable_baselines3.common.vec_env import SubprocVecEnv

    torch.set_num_threads(1)
    vec_steps = -(-steps // n)
    transitions = vec_steps * n
    venv = SubprocVecEnv([functools.partial(sb3_env, width, height, steps, renderer, i, n, True) for i in range(n)],
                         start_method="spawn")
    try:
        labels = [renderer_label(_Attrs(name, reason)) for name, reason in
                  zip(venv.get_attr("renderer"), venv.get_attr("renderer_reason"))]
        facts: dict[str, Any] = {"renderer": labels[0] if len(set(labels)) == 1 else " / ".join(labels),
                                 "transitions": transitions}
        # SB3's buffer keeps buffer_size // n rows of n transitions: room for every step here
        buffer_size = max(1000, steps + 10, (vec_steps + 1) * n)
        model = _sb3_model(_fixed_ddpg(fixed_actions(transitions), n), venv, buffer_size, n)
        t0 = time.perf_counter()
        model.learn(transitions)
        wall = time.perf_counter() - t0
        taken = model.replay_buffer.actions[:vec_steps].reshape(-1, 4).copy()
        facts["updates"] = int(model._n_updates)
    finally:
        venv.close()
    return transitions / wall, taken, facts


class _Attrs:
    def __init__(self, renderer: Any, renderer_reason: Any):
        self.renderer, self.renderer_reason = renderer, renderer_reason


def measure_costs(width: int, height: int, renderer: str, n_steps: int, n_updates: int) -> dict[str, Any]:
    """``r``: seconds per ``env.step`` of one env alone in the process (resets not timed);
    ``u``: seconds per gradient update at batch 256 of semx's learner (buffer sample and
    ``DDPG.update``) and ``u_sb3`` of SB3's (``DDPG.train``), one torch thread."""
    import torch
    from stable_baselines3 import DDPG as SB3DDPG
    from stable_baselines3.common.logger import Logger

    from semx.agent.buffer import ReplayBuffer
    from semx.agent.ddpg import DDPG
    from semx.spec import spec_from_mapping

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    env = sb3_env(width, height, n_steps + 10, renderer)
    try:
        label = renderer_label(env)
        actions = fixed_actions(n_steps + 3)
        env.reset()
        for a in actions[:3]:  # warm-up: the room's first frames
            env.step(a)
        spent = 0.0
        for a in actions[3:]:
            t0 = time.perf_counter()
            _, _, terminated, truncated, _ = env.step(a)
            spent += time.perf_counter() - t0
            if terminated or truncated:
                env.reset()
        r = spent / n_steps

        rng = np.random.default_rng(0)
        obs_dim, size = int(np.prod(env.observation_space.shape)), 1000
        obs = rng.uniform(0.0, 1.0, size=(size + 1, obs_dim)).astype(np.float32)
        acts = rng.uniform(-1.0, 1.0, size=(size, 4)).astype(np.float32)
        rewards = rng.normal(size=size).astype(np.float32)

        spec = spec_from_mapping(spec_data(width, height, n_steps, 0, renderer))
        agent = DDPG.from_spaces(env.observation_space, env.action_space, spec.agent)
        names = list(getattr(env.unwrapped, "reward_names", None) or ["reward"])
        buf = ReplayBuffer(size + 10, env.observation_space.shape, 4, names, rng=np.random.default_rng(0))
        for i in range(size):
            buf.add(obs[i], acts[i], float(rewards[i]), obs[i + 1], False, False)
        for _ in range(5):
            agent.update(buf.sample(BATCH, agent.device))
        t0 = time.perf_counter()
        for _ in range(n_updates):
            agent.update(buf.sample(BATCH, agent.device))
        u = (time.perf_counter() - t0) / n_updates

        model = _sb3_model(SB3DDPG, env, size + 10, 1)
        model.set_logger(Logger(None, []))
        for i in range(size):
            model.replay_buffer.add(obs[i][None], obs[i + 1][None], acts[i][None], rewards[i:i + 1],
                                    np.zeros(1, dtype=bool), [{}])
        model.train(gradient_steps=5, batch_size=BATCH)
        t0 = time.perf_counter()
        model.train(gradient_steps=n_updates, batch_size=BATCH)
        u_sb3 = (time.perf_counter() - t0) / n_updates
    finally:
        env.close()
        torch.set_num_threads(threads)
    return {"r": r, "u": u, "u_sb3": u_sb3, "renderer": label}


@dataclass
class Options:
    sizes: list[tuple[int, int]]
    steps: int
    repeats: int
    workers: int
    scan: list[int]
    renderer: str
    cost_steps: int = COST_STEPS
    cost_updates: int = COST_UPDATES


def parse_args(argv: list[str] | None = None) -> Options | int:
    """The options, or the exit code 2 after one line on stderr naming the bad one."""
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--sizes", default="640x480,320x240", help="comma-separated WxH rows")
    ap.add_argument("--steps", default="400", help="env steps per timed run")
    ap.add_argument("--repeats", default="3", help="A/B/C/D rounds (the median is reported)")
    ap.add_argument("--workers", default="auto",
                    help="train.env_workers of the semx-N row and the envs of the sb3-N row (the ones judged)")
    ap.add_argument("--scan", default="", help="more worker counts, comma-separated, each an extra row (not judged)")
    ap.add_argument("--renderer", default="auto", help="env.renderer of every row: auto, tiny or egl")
    ap.add_argument("--quick", action="store_true", help="160x120, 150 steps, 1 repeat: checks the script")
    args = ap.parse_args(argv)
    if args.quick:
        args.sizes, args.steps, args.repeats = "160x120", "150", "1"

    def bad(line: str) -> int:
        print(line, file=sys.stderr)
        return 2

    try:
        sizes = [(int(a), int(b)) for a, b in (s.lower().split("x") for s in args.sizes.split(","))]
        assert all(w > 0 and h > 0 for w, h in sizes)
    except (ValueError, AssertionError):
        return bad(f"--sizes: expected WxH[,WxH...], not {args.sizes!r}")
    steps = int(args.steps) if args.steps.strip().isdigit() else -1
    if steps <= STARTS:
        return bad(f"--steps: must be more than the {STARTS} steps before learning starts, not {args.steps!r}")
    if not args.repeats.strip().isdigit() or int(args.repeats) < 1:
        return bad(f"--repeats: expected a count of at least 1, not {args.repeats!r}")
    if args.renderer not in RENDERERS:
        return bad(f"--renderer: expected auto, tiny or egl, not {args.renderer!r}")
    from semx.envpool import resolve_workers

    try:
        workers = resolve_workers(args.workers if args.workers == "auto" else int(args.workers))
        assert workers >= 1
    except (ValueError, AssertionError):
        return bad(f"--workers: expected a count of at least 1 or 'auto', not {args.workers!r}")
    try:
        scan = [int(v) for v in args.scan.split(",") if v.strip()]
        assert all(n >= 0 for n in scan)
    except (ValueError, AssertionError):
        return bad(f"--scan: expected worker counts such as 1,2,4, not {args.scan!r}")
    scan = [n for n in dict.fromkeys(scan) if n not in (0, workers)]
    opts = Options(sizes, steps, int(args.repeats), workers, scan, args.renderer)
    if args.quick:
        opts.cost_steps, opts.cost_updates = 30, 30
    return opts


def bench_size(w: int, h: int, o: Options, cpus: int) -> dict[str, Any] | None:
    """Every row at one resolution, ``o.repeats`` rounds, and r and u: prints the rows and
    returns the medians' ratios (None when the rows did not do the same env work)."""
    size, workers, steps, renderer = f"{w}x{h}", o.workers, o.steps, o.renderer
    sem, vec = f"semx-{workers}", f"sb3-{workers}"
    rates: dict[str, list[float]] = {"sb3": [], "semx-0": [], sem: []}
    rates.update({f"semx-{n}": [] for n in o.scan})
    rates[vec] = []
    facts: dict[str, list[dict[str, Any]]] = {k: [] for k in rates}
    costs: list[dict[str, Any]] = []
    same = True

    def keep(row: str, rate: float, f: dict[str, Any]) -> None:
        rates[row].append(rate)
        facts[row].append(f)

    for _ in range(o.repeats):
        rate, sb3_actions, f = run_sb3(w, h, steps, renderer)
        keep("sb3", rate, f)
        rate, a0, f = run_semx(w, h, steps, 0, renderer)
        keep("semx-0", rate, f)
        same &= same_work(sb3_actions, a0, 0)
        for n in (workers, *o.scan):
            rate, an, f = run_semx(w, h, steps, n, renderer)
            keep(f"semx-{n}", rate, f)
            same &= same_work(an, a0, n)
        rate, av, f = run_sb3_vec(w, h, steps, workers, renderer)
        keep(vec, rate, f)
        same &= same_work(av, fixed_actions(f["transitions"]), workers)
        costs.append(measure_costs(w, h, renderer, o.cost_steps, o.cost_updates))
    med = {k: statistics.median(v) for k, v in rates.items()}
    for k, v in rates.items():
        print(f"{size:>10} {k:>8} {' '.join(f'{x:6.1f}' for x in v):>28} {med[k]:8.1f}")
    print(f"{size:>10} same env work in every row (executed actions; their mix with 2+ workers): {same}")
    if not same:
        return None
    played = facts[vec][0]["transitions"]
    if played != steps:
        print(f"{size:>10} {vec} played {played} transitions ({played // workers} steps of {workers} envs); "
              "its rate is per transition")
    labels = {k: sorted({f["renderer"] for f in v}) for k, v in facts.items()}
    labels["r, u"] = sorted({c["renderer"] for c in costs})
    every = {lab for names in labels.values() for lab in names}
    if len(every) == 1:
        print(f"{size:>10} renderer of every row: {every.pop()}")
    else:
        for k, names in labels.items():
            print(f"{size:>10} renderer of {k}: {' | '.join(names)}")
    counts = {k: "/".join(str(n) for n in sorted({f["updates"] for f in fs})) for k, fs in facts.items()}
    print(f"{size:>10} gradient updates per run: " + ", ".join(f"{k} {c}" for k, c in counts.items()))
    r = statistics.median(c["r"] for c in costs)
    u = statistics.median(c["u"] for c in costs)
    u_sb3 = statistics.median(c["u_sb3"] for c in costs)
    top = ceiling(r, u, cpus, workers)
    whole = run_bound(r, u, cpus, workers, steps, int(facts[sem][0]["updates"]))
    print(f"{size:>10} r {1e3 * r:.1f} ms per env step (one env alone), u {1e3 * u:.2f} ms per update "
          f"(semx's learner; SB3's {1e3 * u_sb3:.2f} ms): ceiling {top:.2f} on {cpus} cores "
          f"({whole:.2f} over the run, whose first {STARTS} steps have no update)")
    return {"size": size, "ratio": med[sem] / med["sb3"], "r0": med["semx-0"] / med["sb3"],
            "vec_ratio": med[sem] / med[vec], "ceiling": top, "r": r, "u": u}


def main(argv: list[str] | None = None) -> int:
    o = parse_args(argv)
    if isinstance(o, int):
        return o
    from semx.envpool import usable_cpus

    cpus = usable_cpus()
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    workers = o.workers
    sem, vec = f"semx-{workers}", f"sb3-{workers}"
    print(f"{cpus} CPUs, load {load:.2f}; {o.steps} steps per run, {o.repeats} repeat(s), "
          f"semx-N = {workers} env worker(s), {vec} = {workers} SubprocVecEnv envs; renderer {o.renderer}")
    print(f"{'resolution':>10} {'row':>8} {'steps/s runs':>28} {'median':>8}")
    results = []
    for w, h in o.sizes:
        res = bench_size(w, h, o, cpus)
        if res is None:
            print("FAIL  the rows did not do the same env work", file=sys.stderr)
            return 1
        results.append(res)
    ok = True
    for res in results:
        ok &= res["ratio"] >= TARGET
        print(f"{'PASS' if res['ratio'] >= TARGET else 'FAIL'}  {res['size']}: {sem} / sb3 = {res['ratio']:.2f} "
              f"(target >= {TARGET}); semx-0 / sb3 = {res['r0']:.2f}")
    print(f"ratio {sem} / sb3: " + ", ".join(f"{res['size']} {res['ratio']:.2f}" for res in results)
          + f"  {'PASS' if ok else 'FAIL'} (target >= {TARGET} at every resolution)")
    ok_vec = True
    for res in results:
        formula = ceiling_formula(res["r"], res["u"], cpus, workers)
        good = res["vec_ratio"] >= CEILING_SHARE * res["ceiling"]
        ok_vec &= good
        print(f"{'PASS' if good else 'FAIL'}  {res['size']}: {sem} / {vec} = {res['vec_ratio']:.2f}, ceiling "
              f"{formula} = {res['ceiling']:.2f} (r {1e3 * res['r']:.1f} ms, u {1e3 * res['u']:.2f} ms): "
              f"{100 * res['vec_ratio'] / res['ceiling']:.0f} % of it (target >= {100 * CEILING_SHARE:.0f} %)")
    print(f"ratio {sem} / {vec} against the ceiling: "
          + ", ".join(f"{res['size']} {res['vec_ratio']:.2f} / {res['ceiling']:.2f}" for res in results)
          + f"  {'PASS' if ok_vec else 'FAIL'} (target >= {100 * CEILING_SHARE:.0f} % of the ceiling "
            "at every resolution)")
    return 0 if ok and ok_vec else 1


if __name__ == "__main__":
    sys.exit(main())
