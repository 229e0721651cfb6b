"""Run specs in and out: a mapping or a YAML file validated into a :class:`RunSpec`, with every
problem as one ``file: field.path: message`` line, and the resolved spec written back as YAML
so that a run folder records exactly what ran."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping, Sequence

from pydantic import ValidationError

from semx.config.paths import apply_overrides, merge
from semx.config.problems import problems_from_validation
from semx.config.runspec import RUN_CONTEXT, RunSpec, cross_field_problems
from semx.config.yamlsafe import dump_yaml, read_yaml
from semx.errors import Problem, SpecError


def spec_from_mapping(data: Any, source: str = "<spec>", *, run: bool = False) -> RunSpec:
    """Validate a mapping as a :class:`RunSpec`; raise :class:`SpecError` listing every problem.

    With ``run`` the spec is one semx is to run, and combinations its trainer cannot run are
    refused too (:func:`~semx.config.runspec.run_problems`).
    """
    if data is None:
        data = {}
    if not isinstance(data, Mapping):
        raise SpecError([Problem(source, "", f"a spec must be a mapping, not {type(data).__name__}")])
    try:
        return RunSpec.model_validate(dict(data), context={RUN_CONTEXT: run})
    except ValidationError as err:
        problems = problems_from_validation(err, source)
        seen = {(p.path, p.message) for p in problems}
        for p in cross_field_problems(data):
            if (p.path, p.message) not in seen:
                problems.append(Problem(source, p.path, p.message))
        raise SpecError(problems) from None


def quickstart_path() -> Path:
    """The quickstart spec shipped inside the package (``semx train`` with no spec trains it)."""
    from importlib import resources

    return Path(str(resources.files("semx") / "examples" / "quickstart.yaml"))


def load_spec(path: str | Path, overrides: Sequence[str] = ()) -> RunSpec:
    """Load and validate a YAML run spec, applying ``key.path=value`` overrides first.

    A spec file describes a run of semx's own, so it is held to :func:`~semx.config.runspec.run_problems`
    too (``semx validate``, ``semx train``, ``semx train --resume`` and ``semx eval`` read specs here).
    """
    data = read_yaml(path)
    if data is not None and not isinstance(data, Mapping):
        raise SpecError([Problem(str(path), "", "a spec must be a YAML mapping at the top level")])
    data = dict(data or {})
    if overrides:
        # override the file laid over the defaults, so that a default list (the curriculum) or
        # part (agent.noise) can be reached by its path
        data = apply_overrides(merge(RunSpec().model_dump(mode="json"), data), overrides, str(path))
    return spec_from_mapping(data, source=str(path), run=True)


def dump_spec(spec: RunSpec, path: str | Path | None = None) -> str:
    """The fully resolved spec as YAML; written to ``path`` when given."""
    text = dump_yaml(spec.model_dump(mode="json"))
    if path is not None:
        Path(path).write_text(text, encoding="utf-8")
    return text


def json_schema() -> dict[str, Any]:
    """The JSON Schema of :class:`RunSpec`."""
    return RunSpec.model_json_schema()
