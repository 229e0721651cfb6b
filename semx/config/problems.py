"""pydantic's validation errors as semx problems: one ``file: field.path: message`` line each.

Type errors say what was expected and what was given (``expected an integer, not a boolean
(true); true and false are not numbers``); the members of a union that all refuse a value's
type make one line; a :class:`~semx.config.base.CrossFieldError` gives each of its problems at
its own field path.
"""

from __future__ import annotations

from typing import Any, Mapping, Sequence

from pydantic import ValidationError

from semx.config.base import CrossFieldError
from semx.errors import Problem, shorten

_UNION_TAGS = {"str", "list[str]", "int", "float", "none", "constrained-str", "list[constrained-str]"}


def _loc_to_path(loc: Sequence[Any]) -> str:
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += ("." if out else "") + str(part)
    return out


#: what a type error expected, in words
_EXPECTED = {
    "int_type": "an integer", "float_type": "a number", "bool_type": "true or false",
    "string_type": "a string", "list_type": "a list", "dict_type": "a mapping", "model_type": "a mapping",
    "model_attributes_type": "a mapping",
}


def _input_words(value: Any) -> str:
    if isinstance(value, bool):
        return f"a boolean ({str(value).lower()})"
    if value is None:
        return "null"
    if isinstance(value, str):
        return f"the string {shorten(repr(value), 60)}"
    if isinstance(value, (int, float)):
        return repr(value)
    if isinstance(value, list):
        return "a list"
    if isinstance(value, Mapping):
        return "a mapping"
    return type(value).__name__


def _type_message(expected: Sequence[str], value: Any) -> str:
    msg = f"expected {' or '.join(expected)}, not {_input_words(value)}"
    if isinstance(value, bool) and any(e in ("an integer", "a number") for e in expected):
        msg += "; true and false are not numbers"
    elif isinstance(value, float) and expected == ["an integer"] and value.is_integer():
        msg += f" (write {int(value)})"
    elif isinstance(value, str) and any(e in ("an integer", "a number", "true or false") for e in expected):
        msg += "; remove the quotes if you mean the value"
    return msg


def problems_from_validation(err: ValidationError, source: str, prefix: str = "") -> list[Problem]:
    """Turn a pydantic ValidationError into one :class:`Problem` per error, with field paths.

    Type errors say what was expected and what was given (``expected an integer, not a boolean
    (true)``); the members of a union that all refuse a value's type make one line.
    """
    problems: list[Problem] = []
    unions: dict[str, tuple[int, list[str]]] = {}  # path -> (index in problems, expected types)
    for e in err.errors(include_url=False):
        # pydantic adds union-member tags ("str", "list[str]") to the loc of union errors
        loc = [p for p in e["loc"] if not (isinstance(p, str) and p in _UNION_TAGS)]
        in_union = len(loc) != len(e["loc"])
        path = _loc_to_path(loc)
        if prefix:
            path = f"{prefix}.{path}" if path else prefix
        msg = e["msg"]
        if msg.startswith("Value error, "):
            msg = msg[len("Value error, ") :]
        if e["type"] == "extra_forbidden":
            msg = "unknown field"
        elif e["type"] == "finite_number":
            msg = "NaN and infinities are not allowed here"
        elif e["type"] in _EXPECTED:
            expected = _EXPECTED[e["type"]]
            if in_union and path in unions:  # another member of the same union: one line for both
                index, words = unions[path]
                if expected not in words:
                    words.append(expected)
                problems[index] = Problem(source, path, _type_message(words, e.get("input")))
                continue
            msg = _type_message([expected], e.get("input"))
            if in_union:
                unions[path] = (len(problems), [expected])
        cross = (e.get("ctx") or {}).get("error")
        if isinstance(cross, CrossFieldError):  # several problems, each at its own path
            problems += [Problem(source, f"{path}.{p.path}" if path else p.path, p.message) for p in cross.problems]
            continue
        problems += [Problem(source, path, line) for line in msg.split("\n")]
    # a union member that got inside the value (a list with one bad item, or too many) says
    # more than the member that refused its type: drop the latter
    drop = {index for path, (index, _) in unions.items()
            if any(i != index and (p.path == path or p.path.startswith((path + "[", path + ".")))
                   for i, p in enumerate(problems))}
    return [p for i, p in enumerate(problems) if i not in drop]
