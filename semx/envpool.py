"""Environments in worker processes: :class:`EnvPool` for the trainer, :func:`to_sb3` for others.

:class:`EnvPool` holds ``n`` worker processes, each with one env built by a picklable factory.
Requests are sent without waiting (:meth:`EnvPool.send_step`, :meth:`EnvPool.send_reset`) and
their replies received later (:meth:`EnvPool.receive`), so the caller can do other work (the
learner's updates) while the envs render. Replies come back in the order the requests were
sent, per worker; a control call (:meth:`EnvPool.call`) waits for the replies queued before it
and keeps them for :meth:`receive`.

Only env steps cross the pipe: observations, rewards, flags and the small part of ``info`` a
collector reads (reward terms and metrics, collided, VLM result, detector flags, repaired
counts, scene id). Detections and frames stay in the worker. Policy weights never travel: the
caller computes actions in its own process.

Workers ignore SIGINT and SIGTERM (a Ctrl-C at the terminal reaches the whole process group;
the parent decides when to stop) and exit when the parent closes the pool or disappears.

:func:`to_sb3` wraps a ``gymnasium.vector.VectorEnv`` (``gymnasium.make_vec("semx/Explore-v0",
num_envs=N, vectorization_mode="async", vector_kwargs={"autoreset_mode": SAME_STEP})``) as a
stable-baselines3 ``VecEnv``.
"""

from __future__ import annotations

import collections
import multiprocessing as mp
import os
import pickle
import signal
from typing import Any, Callable, Sequence

import numpy as np

from semx.errors import SemxError


#: the exit code of a spawned worker that was about to start workers of its own while it still
#: imported its parent's main script: the script has no ``if __name__ == "__main__":`` guard
UNGUARDED_EXIT = 86


#: what a worker that exited with :data:`UNGUARDED_EXIT` tells the user to do
UNGUARDED_HINT = ("the script that started it runs semx's workers at import time; spawn imports that script "
                  "again in every worker, so put the script's work under `if __name__ == \"__main__\":` "
                  "(docs/training.md, Env workers)")


def worker_stopped(what: str, code: int | None, when: str) -> str:
    """The one line for a worker that stopped with exit code ``code``: ``what`` names the worker
    (``env worker 0 stopped``), ``when`` the moment (``before it replied``)."""
    if code == UNGUARDED_EXIT:
        return f"{what} {when}: {UNGUARDED_HINT}"
    return f"{what} (exit code {code}) {when}"


def start_ignoring_sigint(proc: Any) -> None:
    """Start ``proc`` with SIGINT ignored from its first instruction: a Ctrl-C to the process
    group must not kill a worker while it still imports (before its own handler is set). A
    blocked signal mask does not survive multiprocessing's spawn (``fork_exec`` resets it), an
    ignored disposition does, and Python then keeps it ignored. This process ignores SIGINT only
    for the fork and exec of ``start()``.

    Called in a spawned worker that is still importing its parent's main script (a script
    without the ``__main__`` guard, run again by spawn), it ends that worker at once with
    :data:`UNGUARDED_EXIT` instead of multiprocessing's page-long RuntimeError; the parent then
    says what to do in one line (:func:`worker_stopped`)."""
    if getattr(mp.current_process(), "_inheriting", False):  # spawn's own test (spawn._check_not_importing_main)
        raise SystemExit(UNGUARDED_EXIT)
    try:
        previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    except ValueError:  # not the main thread: signals are the main thread's to change
        proc.start()
        return
    try:
        proc.start()
    finally:
        signal.signal(signal.SIGINT, previous)

#: the keys of ``info`` a step reply carries (everything a collector reads)
INFO_KEYS = ("reward_terms", "reward_metrics", "collided", "vlm_queried", "vlm", "detector_called",
             "detector_ran", "repaired", "scene_id", "action")


def usable_cpus() -> int:
    """Cores this process may run on (its affinity mask, else the machine's count)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def resolve_workers(value: int | str, cpus: int | None = None) -> int:
    """``env_workers`` as a count: ``auto`` is one worker per core and two more (≤ 16).

    A worker waits for its next action while the learner updates, so one per core leaves the
    cores idle part of the time; two more keep them rendering (benchmarks.md)."""
    if value == "auto":
        n = usable_cpus() if cpus is None else int(cpus)
        return max(1, min(16, n + 2))
    return int(value)


def reap(procs: Sequence[Any], conns: Sequence[Any], *, grace_s: float, terminate: bool = False) -> None:
    """End worker processes: wait up to ``grace_s`` for each to exit by itself, then (with
    ``terminate``) send SIGTERM and wait 5 s more, kill whatever still runs, and close the pipes."""
    for proc in procs:
        proc.join(timeout=grace_s)
    if terminate:
        for proc in procs:
            if proc.is_alive():
                proc.terminate()
        for proc in procs:
            proc.join(timeout=5)
    for proc in procs:
        if proc.is_alive():
            proc.kill()
            proc.join(timeout=5)
    for conn in conns:
        conn.close()


def default_env(spec: Any, run_dir: str | None, index: int, count: int = 1, *, detect_always: bool = False,
                wrappers: Any = None) -> Any:
    """The factory a trainer's workers use: :func:`semx.env.make_env` of the run, as env ``index``
    of ``count`` (the count gives each worker's VLM backend its share of a budget), under the
    same observation wrappers as the env of a run without workers."""
    from semx.env import make_env

    return make_env(spec, run_dir, env_index=index, env_count=count, detect_always=detect_always, wrappers=wrappers)


def _slim(info: Any) -> dict[str, Any]:
    if not isinstance(info, dict):
        return {}
    return {k: info[k] for k in INFO_KEYS if k in info}


def _portable(err: BaseException) -> BaseException:
    """``err`` if it survives pickling, else a SemxError with its text."""
    try:
        restored: BaseException = pickle.loads(pickle.dumps(err))
        return restored
    except Exception:  # noqa: BLE001 - an exception with an unpicklable signature or payload
        return SemxError(f"{type(err).__name__}: {str(err)[:500]}")


def _worker_main(conn: Any, factory: Callable[..., Any], args: tuple[Any, ...]) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    try:
        from semx.env import unwrap_env

        env = factory(*args)
        base = unwrap_env(env)
        conn.send(("ok", {
            "observation_space": env.observation_space, "action_space": env.action_space,
            "reward_names": getattr(base, "reward_names", None), "renderer": getattr(base, "renderer", None),
            "renderer_reason": getattr(base, "renderer_reason", ""),
            "renderer_fallback": getattr(base, "renderer_fallback", None),
            "has_set_phase": hasattr(base, "set_phase"),
        }))
    except BaseException as err:  # noqa: BLE001 - reported to the parent, which raises it
        conn.send(("err", _portable(err)))
        return
    vlm_before: Any = None  # the VLM state before the newest step (what a checkpoint taken then holds)
    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError):  # the parent is gone
            break
        kind = msg[0]
        try:
            if kind == "step":
                get = getattr(base, "vlm_state_dict", None)
                vlm_before = get() if callable(get) and getattr(base, "vlm", None) is not None else None
                obs, reward, terminated, truncated, info = env.step(msg[1])
                reply: Any = (obs, float(reward), bool(terminated), bool(truncated), _slim(info))
            elif kind == "reset":
                obs, info = env.reset(seed=msg[1])
                reply = (obs, _slim(info))
            elif kind == "call":
                reply = getattr(base, msg[1])(*msg[2])
            elif kind == "vlm_state":  # ("vlm_state", before_newest_step)
                get = getattr(base, "vlm_state_dict", None)
                now = get() if callable(get) else {}
                reply = vlm_before if msg[1] and vlm_before is not None else now
            elif kind == "vlm_stats":
                vlm = getattr(base, "vlm", None)
                stats = getattr(vlm, "stats", None)
                reply = dict(stats()) if callable(stats) else None
            elif kind == "close":
                env.close()
                conn.send(("ok", None))
                break
            else:
                raise SemxError(f"env worker: unknown request {kind!r}")
            conn.send(("ok", reply))
        except BaseException as err:  # noqa: BLE001 - the parent raises it where it waits
            conn.send(("err", _portable(err)))
    conn.close()


class EnvPool:
    """``n`` env worker processes (see the module doc). ``args_for(i)`` are worker ``i``'s factory args."""

    def __init__(self, factory: Callable[..., Any], n: int, args_for: Callable[[int], tuple[Any, ...]],
                 start_method: str = "spawn"):
        if n < 1:
            raise SemxError(f"env_workers: an env pool needs at least 1 worker, not {n}")
        ctx: Any = mp.get_context(start_method)
        self.n = int(n)
        self._conns: list[Any] = []
        self._procs: list[Any] = []
        self._queued: list[collections.deque[Any]] = [collections.deque() for _ in range(self.n)]
        self._inbox: list[collections.deque[Any]] = [collections.deque() for _ in range(self.n)]
        self.closed = False
        try:
            for i in range(self.n):
                parent, child = ctx.Pipe()
                proc = ctx.Process(target=_worker_main, args=(child, factory, args_for(i)),
                                   name=f"semx-env-{i}", daemon=True)
                start_ignoring_sigint(proc)
                child.close()
                self._conns.append(parent)
                self._procs.append(proc)
            self.meta = [self._reply(i) for i in range(self.n)]
        except BaseException:
            self.close()
            raise

    # the wire ------------------------------------------------------------------------------

    def _reply(self, i: int) -> Any:
        try:
            status, value = self._conns[i].recv()
        except (EOFError, OSError):
            self._procs[i].join(timeout=5)
            raise SemxError(worker_stopped(f"env worker {i} stopped", self._procs[i].exitcode, "before it replied")) from None
        if status == "err":
            raise value
        return value

    def _send(self, i: int, msg: tuple[Any, ...], queued: str | None) -> None:
        if self.closed:
            raise SemxError("env pool: used after close()")
        self._conns[i].send(msg)
        if queued is not None:
            self._queued[i].append(queued)

    def send_step(self, i: int, action: np.ndarray) -> None:
        self._send(i, ("step", action), "step")

    def send_reset(self, i: int, seed: int | None) -> None:
        self._send(i, ("reset", seed), "reset")

    def pending(self, i: int) -> int:
        """Requests sent to worker ``i`` whose replies :meth:`receive` has not returned yet."""
        return len(self._queued[i]) + len(self._inbox[i])

    def receive(self, i: int) -> tuple[str, Any]:
        """The oldest outstanding step or reset reply of worker ``i``: ``(kind, value)``."""
        if self._inbox[i]:
            reply: tuple[str, Any] = self._inbox[i].popleft()
            return reply
        if not self._queued[i]:
            raise SemxError(f"env pool: nothing outstanding on worker {i}")
        kind = self._queued[i].popleft()
        return kind, self._reply(i)

    def call(self, i: int, msg: tuple[Any, ...]) -> Any:
        """A control request answered at once (earlier step replies are kept for :meth:`receive`)."""
        self._send(i, msg, None)
        while self._queued[i]:
            kind = self._queued[i].popleft()
            self._inbox[i].append((kind, self._reply(i)))
        return self._reply(i)

    def call_all(self, method: str, *args: Any) -> list[Any]:
        return [self.call(i, ("call", method, args)) for i in range(self.n)]

    def drain(self) -> None:
        """Receive and drop every outstanding reply (a step in flight when the run stops)."""
        for i in range(self.n):
            while self.pending(i):
                self.receive(i)

    def close(self) -> None:
        if self.closed:
            return
        self.closed = True
        for i, conn in enumerate(self._conns):
            try:
                if self._procs[i].is_alive():
                    conn.send(("close",))
            except (OSError, BrokenPipeError):
                pass
        reap(self._procs, self._conns, grace_s=10)


class RemoteEnv:
    """What a :class:`~semx.training.trainer.Trainer` needs of its env, answered by an :class:`EnvPool`.

    Spaces, reward names and the renderer come from worker 0; ``set_phase`` and the VLM state
    go to every worker. ``vlm`` is a stand-in whose ``stats()`` sums the workers' backends.
    """

    def __init__(self, pool: EnvPool):
        self.pool = pool
        meta = pool.meta[0]
        self.observation_space = meta["observation_space"]
        self.action_space = meta["action_space"]
        self.renderer = meta["renderer"]
        self.renderer_reason = meta.get("renderer_reason", "")
        self.renderer_fallback = meta.get("renderer_fallback")
        self.unwrapped = self
        names = meta["reward_names"]
        if names is not None:
            self.reward_names = list(names)
        if meta["has_set_phase"]:
            self.set_phase = self._set_phase
        self.vlm = _RemoteVlm(pool)

    def _set_phase(self, weights: Any, scenes: Any = None, max_steps: Any = None,
                   collision_penalty: Any = None) -> Any:
        """Every worker's ``set_phase``; worker 0's answer (whether the phase masks the query)."""
        return self.pool.call_all("set_phase", dict(weights), scenes, max_steps, collision_penalty)[0]

    def vlm_state_dict(self) -> dict[str, Any]:
        """Worker 0's VLM state with one worker; ``{"workers": [...]}`` with several.

        A step in flight is not in it: each worker answers with its state before that step."""
        states = [self.pool.call(i, ("vlm_state", self.pool.pending(i) > 0)) or {} for i in range(self.pool.n)]
        if self.pool.n == 1:
            return dict(states[0])
        return {"workers": states} if any(states) else {}

    def load_vlm_state(self, state: Any) -> None:
        if not state:
            return
        states = list(state["workers"]) if "workers" in state else [state] * self.pool.n
        for i, s in enumerate(states[: self.pool.n]):
            self.pool.call(i, ("call", "load_vlm_state", (s,)))

    def close(self) -> None:
        self.pool.close()


class _RemoteVlm:
    def __init__(self, pool: EnvPool):
        self.pool = pool

    def stats(self) -> dict[str, float]:
        total: dict[str, float] = {}
        for i in range(self.pool.n):
            for k, v in dict(self.pool.call(i, ("vlm_stats",)) or {}).items():
                try:
                    total[k] = total.get(k, 0.0) + float(v)
                except (TypeError, ValueError):
                    continue
        return total


# --------------------------------------------------------------------------------------------
# gymnasium vector envs for stable-baselines3
# --------------------------------------------------------------------------------------------


def to_sb3(venv: Any, seed: int = 0) -> Any:
    """A stable-baselines3 ``VecEnv`` over a gymnasium ``VectorEnv`` built with
    ``autoreset_mode=SAME_STEP`` (:class:`semx.sb3.GymVectorAsSB3`; needs stable-baselines3).

    The first reset is seeded (``seed``, ``seed + 1``, ... per sub-env, or what ``seed()`` set),
    so that the sub-envs, built from one spec, do not all play the same episodes.
    """
    from gymnasium.vector import AutoresetMode

    mode = getattr(venv, "metadata", {}).get("autoreset_mode")
    if mode is not None and mode != AutoresetMode.SAME_STEP:
        raise SemxError("to_sb3: build the vector env with vector_kwargs={'autoreset_mode': "
                        "gymnasium.vector.AutoresetMode.SAME_STEP}")
    try:
        from semx.sb3 import GymVectorAsSB3
    except ImportError as err:
        raise SemxError(f"to_sb3 needs stable-baselines3 ({err}); pip install stable-baselines3") from None
    return GymVectorAsSB3(venv, seed)
