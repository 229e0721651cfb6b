"""A preallocated replay ring that stores each transition's raw reward terms.

Memory layout (``N`` = capacity, ``K`` = final-observation slots, ``O`` = bytes of one
observation, ``A`` = action size, ``L`` = reward layers):

=================  ==============  ==========================================================
array              shape           why
=================  ==============  ==========================================================
``obs``            ``[N, *obs]``   each observation once; the next observation of slot ``i``
                                   is ``obs[i+1]`` while the episode goes on
``actions``        ``[N, A]``      float32, the continuous action that was executed
``rewards``        ``[N]``         float32, the summed reward under the current weights
``terms``          ``[N, L]``      float32, raw per-layer terms, re-weighted on a phase change
``collided``       ``[N]``         bool, the step collided (its reward is ``R_C``)
``terminated``     ``[N]``         bool, a true terminal state: no bootstrap
``final_slot``     ``[N]``         int32: -1 next obs in the ring, ``j ≥ 0`` next obs is
                                   ``final_obs[j]``, -2 dropped (its final obs was recycled)
``final_obs``      ``[K, *obs]``   the last observation of each episode (terminated or
                                   truncated), which the ring does not hold because the next
                                   slot starts the following episode
``final_owner``    ``[K]``         int64, which slot a final observation belongs to
=================  ==============  ==========================================================

Bytes per transition: ``O·(1 + K/N) + 4A + 4 + 4L + 1 + 1 + 4 + 8K/N``, against ``2·O + …``
for a buffer that stores the next observation again (:meth:`ReplayBuffer.bytes_per_transition`).

When ``add`` gets a transition that continues its episode, it writes the next observation
into the following ring slot at once, so the newest transition can be sampled. When the ring
is full that slot is the oldest transition, whose observation has just been replaced, so it is
never sampled (the effective capacity is ``N − 1``). Final observations are recycled oldest
first; if more than ``K`` episode ends are alive in the ring, the oldest loses its final
observation and is no longer sampled (counted in ``dropped``). Size ``K`` to
``⌈N / shortest episode⌉`` plus a few and this never happens.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal, Sequence

import numpy as np
from numpy.typing import DTypeLike
import torch

from semx.rewards.stack import combine

RelabelMode = Literal["relabel", "keep", "clear"]


@dataclass
class Batch:
    """A sampled minibatch, as float32 tensors; ``dones`` is 1.0 for terminal states only.

    With n-step returns ``rewards`` is the discounted sum of up to ``n`` rewards, ``next_obs``
    the observation after the last of them and ``discounts`` the factor ``γ^m`` (``m`` the
    rewards summed) that the bootstrapped value gets; ``None`` means one step, factor ``γ``."""

    obs: torch.Tensor
    actions: torch.Tensor
    rewards: torch.Tensor
    next_obs: torch.Tensor
    dones: torch.Tensor
    discounts: torch.Tensor | None = None


class ReplayBuffer:
    """Uniform replay over a preallocated ring with its own seeded Generator."""

    def __init__(
        self,
        capacity: int,
        obs_shape: Sequence[int],
        action_dim: int,
        term_names: Sequence[str] = ("reward",),
        *,
        final_capacity: int | None = None,
        obs_dtype: DTypeLike = np.float32,
        rng: np.random.Generator | None = None,
    ):
        if capacity < 2:
            raise ValueError("a replay buffer needs a capacity of at least 2")
        self.capacity = int(capacity)
        self.obs_shape = tuple(int(s) for s in obs_shape)
        self.action_dim = int(action_dim)
        self.term_names = list(term_names)
        k = final_capacity if final_capacity is not None else max(16, -(-self.capacity // 16))
        self.final_capacity = int(min(max(k, 1), self.capacity))
        self.rng = rng if rng is not None else np.random.default_rng()
        n, L = self.capacity, len(self.term_names)
        self.obs = np.zeros((n, *self.obs_shape), dtype=obs_dtype)
        self.actions = np.zeros((n, self.action_dim), dtype=np.float32)
        self.rewards = np.zeros(n, dtype=np.float32)
        self.terms = np.zeros((n, L), dtype=np.float32)
        self.collided = np.zeros(n, dtype=bool)
        self.terminated = np.zeros(n, dtype=bool)
        self.final_slot = np.full(n, -1, dtype=np.int32)
        self.final_obs = np.zeros((self.final_capacity, *self.obs_shape), dtype=obs_dtype)
        self.final_owner = np.full(self.final_capacity, -1, dtype=np.int64)
        self.pos = 0  # next slot to write
        self.size = 0  # transitions stored (≤ capacity)
        self.final_pos = 0
        self.dropped = 0

    # -- memory ---------------------------------------------------------------------------

    def bytes_per_transition(self) -> float:
        """Bytes of storage per transition, final-observation slots included."""
        per_slot = sum(a.nbytes for a in (self.obs, self.actions, self.rewards, self.terms,
                                          self.collided, self.terminated, self.final_slot))
        extra = self.final_obs.nbytes + self.final_owner.nbytes
        return (per_slot + extra) / self.capacity

    @property
    def nbytes(self) -> int:
        return int(self.bytes_per_transition() * self.capacity)

    def __len__(self) -> int:
        return self.size

    @property
    def sampleable(self) -> int:
        """Transitions :meth:`sample` can return (the slot being overwritten is excluded)."""
        return self.size - 1 if self.size == self.capacity else self.size

    # -- writing --------------------------------------------------------------------------

    def add(
        self,
        obs: np.ndarray,
        action: np.ndarray,
        reward: float,
        next_obs: np.ndarray,
        terminated: bool,
        truncated: bool,
        terms: Sequence[float] | np.ndarray | None = None,
        collided: bool = False,
    ) -> None:
        """Store one transition. ``next_obs`` is the final observation when the episode ended."""
        i = self.pos
        self.obs[i] = obs
        self.actions[i] = action
        self.rewards[i] = reward
        self.terms[i] = reward if terms is None else np.asarray(terms, dtype=np.float32)
        self.collided[i] = bool(collided)
        self.terminated[i] = bool(terminated)
        self.final_slot[i] = -1
        self.pos = (i + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)
        if terminated or truncated:
            self._store_final(i, next_obs)
        else:
            self.obs[self.pos] = next_obs  # the next transition's obs; makes slot i sampleable

    def _store_final(self, slot: int, next_obs: np.ndarray) -> None:
        j = self.final_pos
        owner = int(self.final_owner[j])
        if owner >= 0 and owner != slot and self.final_slot[owner] == j:
            self.final_slot[owner] = -2  # its final observation is about to be recycled
            self.dropped += 1
        self.final_obs[j] = next_obs
        self.final_owner[j] = slot
        self.final_slot[slot] = j
        self.final_pos = (j + 1) % self.final_capacity

    def last(self) -> tuple[np.ndarray, np.ndarray, float, np.ndarray, bool, bool]:
        """The newest transition: ``(obs, action, reward, next_obs, terminated, ended)``, where
        ``ended`` says its episode ended there (terminated, truncated or cut)."""
        if self.size == 0:
            raise IndexError("the buffer is empty")
        i = (self.pos - 1) % self.capacity
        fs = int(self.final_slot[i])
        next_obs = self.final_obs[fs] if fs >= 0 else self.obs[self.pos]
        return (self.obs[i].copy(), self.actions[i].copy(), float(self.rewards[i]), np.array(next_obs),
                bool(self.terminated[i]), fs != -1)

    def truncate_last(self) -> None:
        """End the newest transition's episode here (a phase change, a resume).

        Its next observation, already in the ring, moves to the final-observation store so
        that the reset observation of the next episode can take its slot. It still bootstraps.
        """
        if self.size == 0:
            return
        last = (self.pos - 1) % self.capacity
        if self.final_slot[last] == -1:
            self._store_final(last, self.obs[self.pos].copy())

    def apply_phase_change(self, mode: RelabelMode, weights: np.ndarray, collision_penalty: float) -> None:
        """What a new curriculum phase does to stored rewards.

        ``relabel`` recomputes every stored reward from its raw terms with the new weights
        (:func:`semx.rewards.stack.combine`, the env's own formula); ``keep`` leaves the old
        sums; ``clear`` empties the buffer.
        """
        if mode == "clear":
            self.clear()
        elif mode == "relabel":
            n = self.size
            if n:
                self.rewards[:n] = combine(self.terms[:n], weights, self.collided[:n], collision_penalty)
        elif mode != "keep":
            raise ValueError(f"unknown relabel mode {mode!r}")

    def clear(self) -> None:
        self.pos = self.size = self.final_pos = self.dropped = 0
        self.final_slot[:] = -1
        self.final_owner[:] = -1

    # -- sampling -------------------------------------------------------------------------

    def _indices(self, batch_size: int) -> np.ndarray:
        n = self.sampleable
        if n <= 0:
            raise ValueError("cannot sample from an empty replay buffer")
        start = (self.pos + 1) % self.capacity if self.size == self.capacity else 0
        idx = (start + self.rng.integers(0, n, size=batch_size)) % self.capacity
        for _ in range(100):  # rare: transitions whose final observation was recycled
            bad = self.final_slot[idx] == -2
            if not bad.any():
                break
            idx[bad] = (start + self.rng.integers(0, n, size=int(bad.sum()))) % self.capacity
        return idx

    def sample(self, batch_size: int, device: str | torch.device = "cpu", *, n_step: int = 1,
               gamma: float = 1.0) -> Batch:
        """A uniform minibatch. ``n_step > 1``: each transition's return is summed over up to
        ``n_step`` steps of its episode (:meth:`_n_step`), from the rewards as they are stored
        now, so a phase change that re-weights them (``relabel``) re-weights the returns too."""
        idx = self._indices(batch_size)

        def t(x: np.ndarray) -> torch.Tensor:
            return torch.as_tensor(np.asarray(x, dtype=np.float32), device=device)

        if n_step > 1:
            rewards, last, discounts = self._n_step(idx, int(n_step), float(gamma))
        else:
            rewards, last, discounts = self.rewards[idx], idx, None
        fs = self.final_slot[last]
        next_obs = self.obs[(last + 1) % self.capacity].copy()
        ended = fs >= 0
        if ended.any():
            next_obs[ended] = self.final_obs[fs[ended]]
        return Batch(
            obs=t(self.obs[idx]),
            actions=t(self.actions[idx]),
            rewards=t(rewards),
            next_obs=t(next_obs),
            dones=t(self.terminated[last]),
            discounts=None if discounts is None else t(discounts),
        )

    def _n_step(self, idx: np.ndarray, n: int, gamma: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``Σ_{k<m} γ^k r_{i+k}``, the last slot ``i+m−1`` and ``γ^m`` for each start slot ``i``.

        ``m ≤ n`` stops early where the episode ends (terminated or truncated: slot ``i+m−1``
        holds its final observation), where the next slot is the write head (not yet written),
        and before a slot whose final observation was recycled (it could not be bootstrapped
        from; the return stops at the one before, whose next observation is in the ring)."""
        ret = self.rewards[idx].astype(np.float64)
        last = idx.copy()
        m = np.ones(len(idx), dtype=np.int64)
        going = self.final_slot[idx] == -1
        for k in range(1, n):
            j = (idx + k) % self.capacity
            going &= (j != self.pos) & (self.final_slot[j] != -2)
            if not going.any():
                break
            ret[going] += gamma ** k * self.rewards[j[going]]
            last[going] = j[going]
            m[going] += 1
            going &= self.final_slot[j] == -1
        return ret.astype(np.float32), last, (gamma ** m).astype(np.float32)

    # -- checkpointing --------------------------------------------------------------------

    _ARRAYS = ("obs", "actions", "rewards", "terms", "collided", "terminated", "final_slot", "final_obs", "final_owner")

    def state_dict(self) -> dict[str, Any]:
        """Tensors and primitives only (loadable with ``torch.load(weights_only=True)``).

        Only the filled part of the ring is saved."""
        n = self.size
        state: dict[str, Any] = {
            "capacity": self.capacity,
            "obs_shape": list(self.obs_shape),
            "action_dim": self.action_dim,
            "term_names": list(self.term_names),
            "final_capacity": self.final_capacity,
            "pos": self.pos,
            "size": n,
            "final_pos": self.final_pos,
            "dropped": self.dropped,
            "rng": self.rng.bit_generator.state,
        }
        for name in self._ARRAYS:
            arr = getattr(self, name)
            if arr.shape[0] == self.capacity:
                # a full ring keeps its pre-written next obs in slot `pos`; save it too
                arr = arr[: min(n + 1, self.capacity)] if name == "obs" else arr[:n]
            state[name] = torch.from_numpy(np.ascontiguousarray(arr).copy())
        return state

    def load_state_dict(self, state: dict[str, Any]) -> None:
        for key, mine in (("capacity", self.capacity), ("obs_shape", list(self.obs_shape)),
                          ("action_dim", self.action_dim), ("term_names", list(self.term_names)),
                          ("final_capacity", self.final_capacity)):
            if state[key] != mine:
                raise ValueError(f"replay buffer {key} differs: saved {state[key]!r}, expected {mine!r}")
        for name in self._ARRAYS:
            arr = state[name].numpy()
            getattr(self, name)[: arr.shape[0]] = arr
        self.pos, self.size = int(state["pos"]), int(state["size"])
        self.final_pos, self.dropped = int(state["final_pos"]), int(state["dropped"])
        self.rng.bit_generator.state = state["rng"]
