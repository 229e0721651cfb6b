"""Shared fixtures."""

from __future__ import annotations

import signal
from pathlib import Path

import pytest
import yaml

from tests.helpers import specs

ROOT = Path(__file__).resolve().parents[1]

# A test run started in the background without job control (`bash .ci/run &`, a nohup'd job)
# inherits SIGINT ignored, and so would every `semx` it starts: semx keeps an ignored signal
# ignored, as a background job expects, so the tests that press Ctrl-C on a child would see it
# run to the end. A Python-level handler here is reset to the default in every child at exec.
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)


def _tiny_quickstart(tmp: Path, steps: int = 40, max_steps: int = 20, buffer_size: int = 500) -> Path:
    """The quickstart's DDPG (examples/quickstart-ddpg.yaml, the paper's learner), shrunk: test-boxes
    at 64×48, three short phases, tiny networks."""
    data = yaml.safe_load((ROOT / "examples" / "quickstart-ddpg.yaml").read_text())
    data["scene"] = specs.boxes_scene()
    data["env"].update(width=64, height=48, state_size=16, max_steps=max_steps)
    data["agent"].update(actor_hidden=[16], critic_hidden=[16], batch_size=8, buffer_size=buffer_size,
                         learning_starts=10)
    for phase in data["curriculum"]:
        phase["steps"] = steps
    data["train"].update(checkpoint_every=1000, log_every=max(steps // 2, 1), tensorboard=False)
    path = tmp / "tiny.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.fixture(scope="session")
def tiny_quickstart():
    """A factory ``tiny_quickstart(tmp, steps=40, max_steps=20, buffer_size=500) -> spec path``."""
    return _tiny_quickstart


@pytest.fixture
def tiny_spec_dict() -> dict:
    """A whole small run spec as a mapping (``tests.helpers.specs.tiny_spec``), fresh per test."""
    return specs.tiny_spec()


@pytest.fixture
def tiny_spec(tiny_spec_dict):
    from semx.spec import spec_from_mapping

    return spec_from_mapping(tiny_spec_dict)
