"""Generate the Markdown reference of the run-spec format from the pydantic models: per field
its type, default, unit, constraints, description and source (where the paper states the
default, or the reason for semx's assumption)."""

from __future__ import annotations

import json
import typing
from typing import Any

from pydantic import BaseModel
from pydantic.fields import FieldInfo
from pydantic_core import PydanticUndefined

from semx.spec import RunSpec, field_source


def _type_name(annotation: Any) -> str:
    origin = typing.get_origin(annotation)
    if origin is typing.Annotated:
        return _type_name(typing.get_args(annotation)[0])
    if origin is typing.Literal:
        return " \\| ".join(f"`{a}`" for a in typing.get_args(annotation))
    if origin in (typing.Union, getattr(__import__("types"), "UnionType", None)):
        return " or ".join(_type_name(a) for a in typing.get_args(annotation))
    if origin in (list, dict):
        args = ", ".join(_type_name(a) for a in typing.get_args(annotation))
        return f"{origin.__name__}[{args}]"
    if annotation is type(None):
        return "null"
    if isinstance(annotation, type):
        return annotation.__name__
    return str(annotation).replace("typing.", "")


def _default(field: Any) -> str:
    if field.default is not PydanticUndefined:
        value = field.default
    elif field.default_factory is not None:
        value = field.default_factory()
    else:
        return "**required**"
    if isinstance(value, BaseModel):
        return "(see below)"
    if isinstance(value, list) and value and isinstance(value[0], BaseModel):
        value = [v.model_dump(mode="json") for v in value]
    return f"`{json.dumps(value)}`"


_CONSTRAINTS = (("ge", "≥"), ("gt", ">"), ("le", "≤"), ("lt", "<"), ("min_length", "min length"),
                ("max_length", "max length"), ("pattern", "pattern"))


def _meta_constraints(metadata: Any) -> list[str]:
    out = []
    for meta in metadata:
        for inner in (meta.metadata if isinstance(meta, FieldInfo) else [meta]):
            for attr, sym in _CONSTRAINTS:
                if getattr(inner, attr, None) is not None:
                    out.append(f"{sym} {getattr(inner, attr)}")
    return out


def _annotation_constraints(annotation: Any) -> list[str]:
    """Constraints inside a type: list items, dict keys and values, union members."""
    origin = typing.get_origin(annotation)
    args = typing.get_args(annotation)
    if origin is typing.Annotated:
        return _meta_constraints(args[1:]) + _annotation_constraints(args[0])
    if origin is list:
        inner = _annotation_constraints(args[0])
        return [f"items {', '.join(inner)}"] if inner else []
    if origin is dict:
        out = []
        for what, arg in (("keys", args[0]), ("values", args[1])):
            inner = _annotation_constraints(arg)
            if inner:
                out.append(f"{what} {', '.join(inner)}")
        return out
    if origin in (typing.Union, getattr(__import__("types"), "UnionType", None)):
        members = [(a, _annotation_constraints(a)) for a in args if a is not type(None)]
        constrained = [(a, c) for a, c in members if c]
        if len(constrained) == 1:
            return constrained[0][1]
        return [f"{_type_name(a)}: {', '.join(c)}" for a, c in constrained]
    return []


def _constraints(field: Any) -> str:
    return "; ".join(_meta_constraints(field.metadata) + _annotation_constraints(field.annotation))


def _models(model: type[BaseModel], prefix: str, seen: list[tuple[str, type[BaseModel]]]) -> None:
    seen.append((prefix, model))
    for name, field in model.model_fields.items():
        for arg in [field.annotation, *typing.get_args(field.annotation)]:
            if isinstance(arg, type) and issubclass(arg, BaseModel):
                path = f"{prefix}.{name}" if prefix else name
                if typing.get_origin(field.annotation) is list:
                    path += "[]"
                _models(arg, path, seen)


def _is_section(field: FieldInfo) -> bool:
    """A field that holds one nested model: its own fields carry the sources."""
    return isinstance(field.annotation, type) and issubclass(field.annotation, BaseModel)


def _source_cell(field: FieldInfo) -> str:
    src = field_source(field)
    if src is None:
        return ""
    if src.source == "paper":
        return f"**paper** ({src.where})" + (f". {src.why}" if src.why else "")
    return f"assumption: {src.why}"


def fields_without_source() -> list[str]:
    """Every spec field (nested models included) without :func:`~semx.spec.paper` or
    :func:`~semx.spec.assumed` metadata, by path; a field that holds a nested model needs none."""
    seen: list[tuple[str, type[BaseModel]]] = []
    _models(RunSpec, "", seen)
    return [f"{prefix}.{name}" if prefix else name
            for prefix, model in seen for name, field in model.model_fields.items()
            if not _is_section(field) and field_source(field) is None]


def _cell(text: str) -> str:
    return text.replace("|", "\\|")


def spec_markdown() -> str:
    """The reference page for every field of :class:`~semx.spec.RunSpec`."""
    seen: list[tuple[str, type[BaseModel]]] = []
    _models(RunSpec, "", seen)
    lines = [
        "# Run spec reference",
        "",
        "Generated by `semx spec docs` from the models in `semx/config/`; a test checks that this",
        "page matches them. Every model forbids unknown keys. Plugin `params` are validated by the",
        "plugin itself when it is loaded (see `docs/plugins.md` and each plugin's docs).",
        "",
        "Each field's *Source* says where its default comes from: **paper** and the place that",
        "states it, or assumption and the reason semx chose it. What the paper leaves open beyond",
        "the spec's fields (scene generation, plugin params, evaluation details, validation bounds)",
        "is in `docs/defaults.md`.",
        "",
    ]
    for path, model in seen:
        title = f"`{path}`" if path else "Top level"
        lines += [f"## {title}", "", (model.__doc__ or "").strip().splitlines()[0], ""]
        lines += ["| Field | Type | Default | Unit | Constraints | Description | Source |",
                  "|---|---|---|---|---|---|---|"]
        for name, field in model.model_fields.items():
            src = field_source(field)
            lines.append(
                f"| `{name}` | {_type_name(field.annotation)} | {_default(field)} | {src.unit if src else ''} | "
                f"{_constraints(field)} | {_cell(field.description or '')} | {_cell(_source_cell(field))} |"
            )
        lines.append("")
    return "\n".join(lines)
