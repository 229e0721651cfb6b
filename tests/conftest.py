"""Shared fixtures."""

from __future__ import annotations

import pytest


@pytest.fixture
def tiny_spec_dict() -> dict:
    return {
        "seed": 7,
        "scene": {"plugin": "test-boxes", "scenes": "train"},
        "env": {"width": 64, "height": 48, "state_size": 16, "max_steps": 20, "renderer": "tiny"},
        "reward": {"layers": []},
        "curriculum": [{"name": "only", "weights": {}, "steps": 100}],
    }


@pytest.fixture
def tiny_spec(tiny_spec_dict):
    from semx.spec import spec_from_mapping

    return spec_from_mapping(tiny_spec_dict)
