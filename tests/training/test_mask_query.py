"""``env.mask_query``: the query is unavailable in phases where no weighted layer reads it; the
env, the learner and the replay buffer agree on what was executed, and off changes nothing."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from semx.agent.buffer import Batch
from semx.agent.ddpg import DDPG
from semx.env import make_env
from semx.env.actions import action_mask, decode_action, executed_vector
from semx.errors import SemxError
from semx.protocols import Action
from semx.spec import load_spec


STEPS = 60  # per phase


@pytest.fixture(scope="module")
def executed(tmp_path_factory, tiny_quickstart):
    """For mask_query off and on: the executed action of every step (the buffer's argmax, in
    order: 60 steps per phase, no wrap-around), after a three-phase run."""
    from semx.training import Trainer

    out = {}
    for on in (False, True):
        tmp = tmp_path_factory.mktemp(f"mask-{on}")
        spec = load_spec(tiny_quickstart(tmp, steps=STEPS), overrides=[f"env.mask_query={str(on).lower()}"])
        trainer = Trainer(spec, run_dir=str(tmp / "run"))
        try:
            trainer.run()
            buf = trainer.buffer
            assert buf.size == 3 * STEPS
            out[on] = buf.actions[: buf.size].argmax(axis=1)
        finally:
            trainer.close()
    return out


def test_a_masked_run_never_queries_before_the_semantic_phase(executed):
    query = int(Action.QUERY)
    off, on = executed[False], executed[True]
    assert (off[: 2 * STEPS] == query).sum() > 0  # unmasked, phases 1-2 spend steps on no-op queries
    assert (on[: 2 * STEPS] == query).sum() == 0
    assert (on[2 * STEPS:] == query).sum() > 0  # the semantic phase may query


def test_off_is_the_run_it_was(tmp_path, tiny_quickstart):
    plain = load_spec(tiny_quickstart(tmp_path))
    off = load_spec(tiny_quickstart(tmp_path), overrides=["env.mask_query=false"])
    on = load_spec(tiny_quickstart(tmp_path), overrides=["env.mask_query=true"])
    assert plain.spec_hash() == off.spec_hash() != on.spec_hash()


def test_the_env_masks_and_says_so(tmp_path, tiny_quickstart):
    spec = load_spec(tiny_quickstart(tmp_path), overrides=["env.mask_query=true"])
    env = make_env(spec, str(tmp_path))
    base = env.unwrapped
    assert base.query_masked and not base.action_masks()[3]
    env.reset(seed=1)
    _, _, _, _, info = env.step(np.array([0.0, 0.2, 0.1, 0.9], np.float32))
    assert info["action"] == int(Action.MOVE_FORWARD)
    assert base.set_phase(dict(spec.curriculum[2].weights)) is False and base.action_masks().all()
    env.close()


def test_decoding_and_the_stored_vector():
    from gymnasium import spaces

    box, disc = spaces.Box(-1, 1, (4,)), spaces.Discrete(4)
    assert decode_action(box, [0.0, 0.1, 0.2, 0.9], False) == Action.QUERY
    assert decode_action(box, [0.0, 0.1, 0.2, 0.9], True) == Action.ROTATE_RIGHT
    with pytest.raises(SemxError, match="masked"):
        decode_action(disc, 3, True)
    assert decode_action(disc, 3, False) == Action.QUERY
    assert action_mask(True).tolist() == [True, True, True, False]
    a = np.array([0.0, 0.1, 0.2, 0.9], np.float32)
    stored = executed_vector(a, int(Action.ROTATE_RIGHT))
    assert stored.argmax() == int(Action.ROTATE_RIGHT) and stored[3] == -1.0 and a[3] == np.float32(0.9)
    assert executed_vector(a, int(Action.QUERY)) is a  # unmasked: unchanged


def test_a_masked_learner_never_acts_or_learns_through_the_query():
    torch.manual_seed(0)
    agent = DDPG(8, 4, -np.ones(4, np.float32), np.ones(4, np.float32), actor_hidden=[16], critic_hidden=[16],
                 critic_action="onehot")
    with torch.no_grad():  # an actor that always prefers the query
        agent.actor.net[-1].bias[:] = torch.tensor([0.0, 0.0, 0.0, 3.0])
    obs = np.zeros(8, np.float32)
    assert agent.act(obs).argmax() == 3
    agent.query_masked = True
    assert agent.act(obs).argmax() != 3 and agent.act(obs, np.ones(4))[3] == -1.0
    n = 16
    batch = Batch(obs=torch.randn(n, 8), actions=torch.tensor([[1.0, -1, -1, -1]] * n), rewards=torch.ones(n),
                  next_obs=torch.randn(n, 8), dones=torch.zeros(n))
    agent.update(batch)
    grad = agent.actor.net[-1].bias.grad
    assert grad is not None and grad[3] == 0.0 and grad[:3].abs().sum() > 0
