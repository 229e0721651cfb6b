"""Baselines: policies that need no training, evaluated beside the agent's phases.

Each baseline is a plugin of the ``semx.baselines`` entry-point group, exactly like scenes,
reward layers, detectors and VLM backends: a class with a strict pydantic ``Params`` model,
built as ``factory(params, ctx)`` (:class:`semx.protocols.Baseline`). semx's own ship in this
package and are registered in its ``pyproject.toml``; ``semx plugins list`` shows them all.

:func:`baseline_context` is the context the evaluator builds them with, and
:func:`make_baseline` builds one by name through a registry.
"""

from __future__ import annotations

from typing import Any, Mapping, Sequence

from semx.errors import SemxError
from semx.protocols import CameraIntrinsics, PluginContext


def baseline_context(
    camera: CameraIntrinsics | None,
    *,
    step_size_m: float = 0.25,
    rotation_deg: float = 30.0,
    visibility_m: float = 3.0,
    max_steps: int = 100,
    seed: int = 0,
) -> PluginContext:
    """The context a baseline is built with: the env's camera and motion, the coverage radius."""
    return PluginContext(seed=seed, camera=camera, extras={
        "step_size_m": float(step_size_m), "rotation_deg": float(rotation_deg),
        "visibility_m": float(visibility_m), "max_steps": int(max_steps)})


def make_baseline(
    name: str,
    params: Mapping[str, Any] | None = None,
    ctx: PluginContext | None = None,
    *,
    registry: Any = None,
    label: str | None = None,
    source: str = "<spec>",
    path: str = "params",
) -> Any:
    """Build baseline ``name`` with ``params`` (validated by its ``Params``); ``label`` names its rows."""
    from semx.registry import Registry

    reg = registry or Registry()
    policy = reg.create("baseline", name, params, ctx or baseline_context(None), source=source, path=path)
    if label is not None:
        policy.name = label
    return policy


def split_policies(text: str) -> list[str]:
    """``"agent,frontier(turn_cost=0.5,legacy=true),nbv"`` → its items; commas inside ``( )`` stay."""
    items, depth, cur = [], 0, ""
    for ch in text:
        if ch == "," and depth == 0:
            items.append(cur.strip())
            cur = ""
            continue
        depth += (ch == "(") - (ch == ")")
        if depth < 0:
            raise SemxError(f"--policy: unbalanced ')' in {text!r}")
        cur += ch
    if depth:
        raise SemxError(f"--policy: unclosed '(' in {text!r}")
    items.append(cur.strip())
    return [i for i in items if i]


def parse_policy(item: str) -> tuple[str, dict[str, Any]]:
    """``"frontier(turn_cost=0.5,legacy=true)"`` → ``("frontier", {"turn_cost": 0.5, "legacy": True})``;
    each value is read as YAML (numbers, booleans, strings)."""
    import yaml

    name, _, rest = item.partition("(")
    name = name.strip()
    if not name:
        raise SemxError(f"--policy: {item!r} has no name before '('")
    params: dict[str, Any] = {}
    if rest:
        if not rest.endswith(")"):
            raise SemxError(f"--policy: {item!r}: options end with ')'")
        for pair in split_policies(rest[:-1]):
            key, eq, value = pair.partition("=")
            if not eq or not key.strip():
                raise SemxError(f"--policy: {item!r}: option {pair!r} is not key=value")
            try:
                params[key.strip()] = yaml.safe_load(value) if value.strip() else ""
            except yaml.YAMLError:
                params[key.strip()] = value
    return name, params


def choose_baselines(spec: Any, policy: str | None, *, default_agent: bool) -> tuple[bool, list[Any]]:
    """What ``--policy`` asks for: (whether the agent's phases are evaluated, the baselines).

    Without ``policy``: the agent when ``default_agent`` (a run folder was given), else the spec's
    ``eval.baselines``. Each item is ``agent``, a row label of ``eval.baselines`` (that entry
    with its params), or a baseline plugin name with options in parentheses."""
    from semx.spec import BaselineSpec

    if policy is None:
        return (True, []) if default_agent else (False, list(spec.eval.baselines))
    by_row = {b.row: b for b in spec.eval.baselines}
    agent, chosen = False, []
    for item in split_policies(policy):
        if item == "agent":
            agent = True
        elif item in by_row:
            chosen.append(by_row[item])
        else:
            name, params = parse_policy(item)
            chosen.append(BaselineSpec(name=name, label=item if params else None, params=params))
    if not agent and not chosen:
        raise SemxError(f"--policy: {policy!r} names no policy")
    return agent, chosen


def check_baselines(baselines: Sequence[Any], registry: Any = None, *, source: str = "--policy") -> None:
    """Load each baseline and validate its params before anything runs (one clear error each)."""
    from semx.errors import PluginError, Problem, SpecError
    from semx.registry import Registry

    reg = registry or Registry()
    problems: list[Problem] = []
    rows = [b.row for b in baselines]
    for b in baselines:
        if rows.count(b.row) > 1:
            problems.append(Problem(source, b.row, "named twice; give each row its own label"))
            break
    for b in baselines:
        try:
            reg.validate_params("baseline", b.name, b.params, source=source, path=b.row)
        except SpecError as err:
            problems.extend(err.problems)
        except PluginError as err:
            problems.append(Problem(source, b.row, str(err)))
    if problems:
        raise SpecError(problems)
