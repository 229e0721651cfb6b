"""Field paths, overrides and merging: the one engine behind ``--set``, ``semx.make(...,
overrides)``, a spec laid over the defaults, and an ablation grid's ``set``, axes and cells.

The rules, the same everywhere:

- a path is dotted field names, a list item by its index written either way:
  ``curriculum.0.steps`` or ``curriculum[0].steps``;
- a value laid at a path merges into what is there when both are mappings (key by key, at any
  depth), except a plugin's ``params``, which a new mapping replaces whole; anything else
  replaces what is there. Missing (or null) mappings on the way are created; a list item must
  exist;
- an override ``KEY.PATH=VALUE`` reads its value with the spec files' own hardened YAML reader
  (:func:`~semx.config.yamlsafe.parse_yaml`): what a spec file may not hold, an override may not
  either, and text that is not YAML at all is taken as the string it is.
"""

from __future__ import annotations

import copy
import re
from typing import Any, Mapping, Sequence

import yaml

from semx.config.yamlsafe import YamlRefused, parse_yaml
from semx.errors import Problem, SpecError

#: the source named by an override's problems
OVERRIDE_SOURCE = "--set"
#: the key whose mapping a new mapping replaces whole instead of merging into
REPLACED_WHOLE = "params"


def split_path(path: str) -> list[str]:
    """``curriculum[1].steps`` or ``curriculum.1.steps`` → ``["curriculum", "1", "steps"]``."""
    return [p for p in re.sub(r"\[(\d+)\]", r".\1", path.strip()).split(".") if p != ""]


def merge(base: Any, top: Any, key: str = "") -> Any:
    """``top`` laid over ``base`` (a new value; neither is changed): mappings merge key by key,
    except under ``params`` (replaced whole); anything else is replaced by a copy of ``top``."""
    if isinstance(base, dict) and isinstance(top, Mapping) and key != REPLACED_WHOLE:
        out = dict(base)
        for k, v in top.items():
            out[k] = merge(out.get(k), v, str(k)) if k in out else copy.deepcopy(v)
        return out
    return copy.deepcopy(top)


def shown(value: Any) -> str:
    """A value as it would be written in a spec, on one line (``[1, 2]``, ``{a: 1}``, ``x``)."""
    if isinstance(value, str):
        return value
    return yaml.safe_dump(value, default_flow_style=True, width=10_000).strip().removesuffix("...").strip()


def set_path(data: dict[str, Any], path: str, value: Any) -> str | None:
    """Lay ``value`` at a path of a nested mapping (see the module's rules), in place; ``None``
    when done, else what stopped it."""
    parts = split_path(path)
    if not parts:
        return "empty field path"
    node: Any = data
    for i, part in enumerate(parts):
        last = i == len(parts) - 1
        if isinstance(node, list):
            if not part.isdigit() or int(part) >= len(node):
                where = ".".join(parts[:i]) or "the spec"
                return f"{where} is a list of {len(node)}; {part!r} is not an index into it"
            if last:
                node[int(part)] = merge(node[int(part)], value)
                return None
            node = node[int(part)]
        elif isinstance(node, dict):
            if last:
                node[part] = merge(node[part], value, part) if part in node else copy.deepcopy(value)
                return None
            if node.get(part) is None:
                node[part] = {}
            elif not isinstance(node[part], (dict, list)):
                return (f"{'.'.join(parts[:i + 1])} is {shown(node[part])!r}, not a mapping; "
                        f"it cannot hold {parts[i + 1]!r}")
            node = node[part]
        else:  # pragma: no cover - only dicts and lists are walked into
            return f"{'.'.join(parts[:i])} is not a mapping, it cannot hold {part!r}"
    return None


def parse_value(raw: str) -> Any:
    """An override's value: YAML read by the spec files' reader, or the text itself where it is not
    YAML at all. Raises :class:`~semx.config.yamlsafe.YamlRefused` for what a spec may not hold."""
    try:
        return parse_yaml(raw)
    except yaml.YAMLError:
        return raw


def _parse_item(item: str, problems: list[Problem]) -> tuple[str, Any] | None:
    key, sep, raw = item.partition("=")
    key = key.strip()
    if not sep or not key:
        problems.append(Problem(OVERRIDE_SOURCE, item, "expected KEY.PATH=VALUE"))
        return None
    try:
        return key, parse_value(raw)
    except YamlRefused as err:
        problems.append(Problem(OVERRIDE_SOURCE, key, str(err)))
        return None


def parse_overrides(overrides: Sequence[str]) -> dict[str, Any]:
    """``KEY.PATH=VALUE`` strings as a path → value mapping (a later one for a path wins); every
    malformed or refused item is a problem, raised together in one :class:`SpecError`."""
    out: dict[str, Any] = {}
    problems: list[Problem] = []
    for item in overrides:
        parsed = _parse_item(item, problems)
        if parsed is not None:
            out[parsed[0]] = parsed[1]
    if problems:
        raise SpecError(problems)
    return out


def apply_overrides(data: dict[str, Any], overrides: Sequence[str], source: str = OVERRIDE_SOURCE) -> dict[str, Any]:
    """Apply ``KEY.PATH=VALUE`` overrides to a nested mapping, in place and in order; return it.

    Every problem names ``--set`` and the key as given (``source`` is the spec they apply to,
    kept for callers); all are raised together in one :class:`SpecError`.
    """
    problems: list[Problem] = []
    for item in overrides:
        parsed = _parse_item(item, problems)
        if parsed is None:
            continue
        key, value = parsed
        message = set_path(data, key, value)
        if message:
            problems.append(Problem(OVERRIDE_SOURCE, key, message))
    if problems:
        raise SpecError(problems)
    return data

