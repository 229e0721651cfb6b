"""The replay ring: next observations derived from the ring, episode ends, relabelling, state."""

import io

import numpy as np
import pytest
import torch

from semx.agent.buffer import ReplayBuffer
from semx.rewards.stack import combine

torch.set_num_threads(1)


def fill(buf, steps, episode_len, start=0):
    """Observation t is [t, -t]; episodes of ``episode_len`` steps, the last one truncated."""
    for t in range(start, start + steps):
        end = (t + 1) % episode_len == 0
        next_obs = np.array([t + 1000 if end else t + 1, 0.0])  # a final obs is marked +1000
        buf.add(np.array([t, 0.0]), np.full(2, t / 100), float(t), next_obs, False, end,
                terms=[t, 1.0, -1.0], collided=(t % 7 == 0))


def test_next_obs_comes_from_the_ring_and_final_obs_from_the_store():
    buf = ReplayBuffer(50, (2,), 2, ["a", "b", "c"], rng=np.random.default_rng(0))
    fill(buf, 37, episode_len=10)
    batch = buf.sample(500)
    obs, nxt = batch.obs[:, 0].numpy(), batch.next_obs[:, 0].numpy()
    ends = (obs + 1) % 10 == 0
    assert np.all(nxt[~ends] == obs[~ends] + 1)
    assert np.all(nxt[ends] == obs[ends] + 1000)
    assert set(obs.astype(int)) == set(range(37))  # the newest transition is sampleable too
    assert np.allclose(batch.actions[:, 0].numpy(), obs / 100)


def test_full_ring_never_samples_the_slot_being_overwritten():
    buf = ReplayBuffer(20, (2,), 2, ["a", "b", "c"], rng=np.random.default_rng(1))
    fill(buf, 47, episode_len=6)
    assert len(buf) == 20 and buf.sampleable == 19
    batch = buf.sample(2000)
    obs, nxt = batch.obs[:, 0].numpy(), batch.next_obs[:, 0].numpy()
    assert set(obs.astype(int)) == set(range(28, 47))  # the oldest (27) was overwritten
    ends = (obs + 1) % 6 == 0
    assert np.all(nxt[~ends] == obs[~ends] + 1) and np.all(nxt[ends] == obs[ends] + 1000)


def test_terminal_flag_is_kept_and_truncation_bootstraps():
    buf = ReplayBuffer(10, (1,), 1, rng=np.random.default_rng(2))
    buf.add([0], [0], 1.0, [9], True, False)
    buf.add([1], [0], 1.0, [8], False, True)
    b = buf.sample(100)
    assert set(zip(b.obs[:, 0].tolist(), b.dones.tolist(), b.next_obs[:, 0].tolist())) == {(0, 1.0, 9), (1, 0.0, 8)}


def test_truncate_last_moves_the_prewritten_next_obs_out_of_the_way():
    buf = ReplayBuffer(10, (1,), 1, rng=np.random.default_rng(3))
    buf.add([0], [0], 0.0, [1], False, False)
    buf.add([1], [0], 0.0, [2], False, False)
    buf.truncate_last()  # e.g. a phase change: the next add starts a new episode at obs 50
    buf.add([50], [0], 0.0, [51], False, False)
    b = buf.sample(300)
    pairs = set(zip(b.obs[:, 0].tolist(), b.next_obs[:, 0].tolist()))
    assert pairs == {(0, 1), (1, 2), (50, 51)}


def test_recycled_final_obs_drops_only_that_transition():
    buf = ReplayBuffer(30, (1,), 1, final_capacity=2, rng=np.random.default_rng(4))
    for t in range(9):  # one-step episodes: more ends alive than final slots
        buf.add([t], [0], 0.0, [t + 100], False, True)
    assert buf.dropped == 7
    b = buf.sample(200)
    assert set(b.obs[:, 0].tolist()) == {7, 8}
    assert np.all(b.next_obs[:, 0].numpy() == b.obs[:, 0].numpy() + 100)


@pytest.mark.parametrize("mode", ["relabel", "keep", "clear"])
def test_phase_change_modes(mode):
    buf = ReplayBuffer(64, (2,), 2, ["a", "b", "c"], rng=np.random.default_rng(5))
    fill(buf, 40, episode_len=8)
    before = buf.rewards[:40].copy()
    w = np.array([0.25, 0.75, 2.0])
    buf.apply_phase_change(mode, w, collision_penalty=-3.0)
    if mode == "clear":
        assert len(buf) == 0 and buf.sampleable == 0
        with pytest.raises(ValueError):
            buf.sample(1)
        return
    assert len(buf) == 40
    if mode == "keep":
        assert np.array_equal(buf.rewards[:40], before)
        return
    t = np.arange(40)
    expected = np.where(t % 7 == 0, -3.0, 0.25 * t + 0.75 - 2.0)
    assert np.allclose(buf.rewards[:40], expected)
    assert np.allclose(buf.rewards[:40], combine(buf.terms[:40], w, buf.collided[:40], -3.0))


def test_state_round_trip_with_weights_only_and_same_samples():
    a = ReplayBuffer(32, (2,), 2, ["a", "b", "c"], rng=np.random.default_rng(6))
    fill(a, 45, episode_len=5)
    raw = io.BytesIO()
    torch.save(a.state_dict(), raw)
    raw.seek(0)
    b = ReplayBuffer(32, (2,), 2, ["a", "b", "c"], rng=np.random.default_rng(99))
    b.load_state_dict(torch.load(raw, weights_only=True))
    x, y = a.sample(64), b.sample(64)
    for field in ("obs", "actions", "rewards", "next_obs", "dones"):
        assert torch.equal(getattr(x, field), getattr(y, field))
    with pytest.raises(ValueError, match="term_names"):
        ReplayBuffer(32, (2,), 2, ["a", "b"]).load_state_dict(a.state_dict())


def test_memory_per_transition_is_well_under_storing_next_obs_twice():
    buf = ReplayBuffer(10_000, (128,), 4, ["g", "o", "s"], final_capacity=10_000 // 100 + 19)
    naive = 2 * 128 * 4 + 4 * 4 + 4 + 3 * 4 + 2
    assert buf.bytes_per_transition() < 0.6 * naive
    half = ReplayBuffer(10_000, (128,), 4, ["g", "o", "s"], final_capacity=119, obs_dtype="float16")
    assert half.bytes_per_transition() < 0.6 * buf.bytes_per_transition()


# -- n-step returns ---------------------------------------------------------------------------


def naive_n_step(t, n, gamma, episode_len, newest):
    """Transition t's n-step target from fill()'s layout: reward t, episodes of episode_len."""
    episode_end = (t // episode_len + 1) * episode_len - 1
    m = min(n, episode_end - t + 1, newest - t + 1)
    ret = sum(gamma ** k * (t + k) for k in range(m))
    last = t + m - 1
    nxt = last + 1000 if last == episode_end else last + 1
    return ret, nxt, gamma ** m


@pytest.mark.parametrize("n", [2, 3, 5])
def test_n_step_sums_within_the_episode_and_stops_at_the_write_head(n):
    buf = ReplayBuffer(20, (2,), 2, ["a", "b", "c"], rng=np.random.default_rng(7))
    fill(buf, 47, episode_len=6)  # a full ring: 28..46 sampleable, 46 the newest
    b = buf.sample(2000, n_step=n, gamma=0.9)
    seen = set()
    for t, r, nxt, disc in zip(b.obs[:, 0].tolist(), b.rewards.tolist(), b.next_obs[:, 0].tolist(),
                               b.discounts.tolist()):
        ret, want_next, want_disc = naive_n_step(int(t), n, 0.9, 6, newest=46)
        assert r == pytest.approx(ret, rel=1e-5) and nxt == want_next and disc == pytest.approx(want_disc)
        seen.add(int(t))
    assert seen == set(range(28, 47))


def test_n_step_one_is_the_one_step_batch_draw_for_draw():
    a = ReplayBuffer(50, (2,), 2, ["a", "b", "c"], rng=np.random.default_rng(8))
    b = ReplayBuffer(50, (2,), 2, ["a", "b", "c"], rng=np.random.default_rng(8))
    fill(a, 37, episode_len=10)
    fill(b, 37, episode_len=10)
    x, y = a.sample(64), b.sample(64, n_step=1, gamma=0.5)
    for f in ("obs", "actions", "rewards", "next_obs", "dones"):
        assert torch.equal(getattr(x, f), getattr(y, f))
    assert y.discounts is None


def test_n_step_stops_at_a_terminal_state_and_does_not_bootstrap_from_it():
    buf = ReplayBuffer(10, (1,), 1, rng=np.random.default_rng(9))
    buf.add([0], [0], 1.0, [1], False, False)
    buf.add([1], [0], 2.0, [99], True, False)  # terminal: the episode ends here
    buf.add([5], [0], 4.0, [6], False, False)
    b = buf.sample(200, n_step=3, gamma=0.5)
    rows = set(zip(b.obs[:, 0].tolist(), b.rewards.tolist(), b.next_obs[:, 0].tolist(), b.dones.tolist(),
                   b.discounts.tolist()))
    assert rows == {(0, 1.0 + 0.5 * 2.0, 99, 1.0, 0.25), (1, 2.0, 99, 1.0, 0.5), (5, 4.0, 6, 0.0, 0.5)}


def test_n_step_stops_before_a_transition_whose_final_obs_was_recycled():
    buf = ReplayBuffer(30, (1,), 1, final_capacity=1, rng=np.random.default_rng(10))
    buf.add([0], [0], 1.0, [1], False, False)
    buf.add([1], [0], 1.0, [101], False, True)  # its final obs is recycled by the next episode end
    buf.add([2], [0], 1.0, [102], False, True)
    assert buf.dropped == 1
    b = buf.sample(200, n_step=4, gamma=1.0)
    rows = set(zip(b.obs[:, 0].tolist(), b.rewards.tolist(), b.next_obs[:, 0].tolist(), b.discounts.tolist()))
    assert rows == {(0, 1.0, 1, 1.0), (2, 1.0, 102, 1.0)}


def test_n_step_returns_follow_a_phase_relabel():
    buf = ReplayBuffer(64, (2,), 2, ["a", "b", "c"], rng=np.random.default_rng(11))
    fill(buf, 40, episode_len=8)
    w = np.array([0.0, 2.0, 0.0], dtype=np.float32)
    buf.apply_phase_change("relabel", w, collision_penalty=-3.0)
    b = buf.sample(500, n_step=2, gamma=0.5)
    r = combine(buf.terms[:40], w, buf.collided[:40], -3.0)
    for t, got in zip(b.obs[:, 0].numpy().astype(int), b.rewards.tolist()):
        want = r[t] + (0.5 * r[t + 1] if (t + 1) % 8 and t + 1 < 40 else 0.0)
        assert got == pytest.approx(want)
