"""The tests' small run specs, as plain mappings: a 64×48 camera on the test-boxes scene.

Each factory returns a fresh dict; keyword overrides replace (or add) keys, so a test that needs a
variant says only what differs: ``tiny_env(max_steps=30)``, ``boxes_scene(scenes="all")``,
``tiny_spec(reward={"layers": [{"name": "geometric"}]})``.
"""

from __future__ import annotations

from typing import Any


def tiny_env(**overrides: Any) -> dict[str, Any]:
    """The ``env`` section: 64×48 frames, a 16-value state, 20-step episodes."""
    return {"width": 64, "height": 48, "state_size": 16, "max_steps": 20, **overrides}


def boxes_scene(scenes: str | None = "train", renderer: str | None = "tiny", **params: Any) -> dict[str, Any]:
    """The ``scene`` section on test-boxes: ``scenes`` and the renderer param left out when None."""
    scene: dict[str, Any] = {"plugin": "test-boxes"}
    if scenes is not None:
        scene["scenes"] = scenes
    if renderer is not None:
        params = {"renderer": renderer, **params}
    if params:
        scene["params"] = params
    return scene


def tiny_spec(**overrides: Any) -> dict[str, Any]:
    """A whole run spec: test-boxes, the tiny env on TinyRenderer, no reward layers, one phase."""
    return {
        "seed": 7,
        "scene": boxes_scene(renderer=None),
        "env": tiny_env(renderer="tiny"),
        "reward": {"layers": []},
        "curriculum": [{"name": "only", "weights": {}, "steps": 100}],
        **overrides,
    }
