"""What every configuration model shares: the limits, the strict base models, the source
metadata every spec field carries, and the error a model validator raises to put each
cross-field problem on its own field path."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated, Any, Sequence, Union

from pydantic import BaseModel, ConfigDict, Field
from pydantic.fields import FieldInfo

#: upper bounds of fields that have no natural one: far above any real run, low enough that a
#: value that passes cannot crash training by size alone
MAX_STEPS = 1_000_000_000  # env steps of a phase, decay and warm-up lengths, intervals
MAX_BUFFER = 10_000_000  # replay-buffer transitions
MAX_HIDDEN = 4096  # units of one hidden layer
MAX_HIDDEN_LAYERS = 16
MAX_SEED = 2**32 - 1
MAX_NAME = 100  # phase, layer and run names
MAX_PLUGIN_NAME = 200
MAX_PATH = 4096
MAX_WEIGHT = 1000.0  # |phase weight| and |R_C|
MAX_LIST = 1000  # phases, layers, scene-selector items
#: the longest string a plugin param takes unless its field sets its own ``max_length``
MAX_PARAM_STRING = 4096

Name = Annotated[str, Field(min_length=1, max_length=MAX_NAME)]
PluginName = Annotated[str, Field(min_length=1, max_length=MAX_PLUGIN_NAME)]
Selector = Annotated[str, Field(max_length=10_000)]
SceneSelector = Union[Selector, Annotated[list[Selector], Field(max_length=MAX_LIST)]]
Weight = Annotated[float, Field(ge=-MAX_WEIGHT, le=MAX_WEIGHT)]
HiddenSizes = Annotated[list[Annotated[int, Field(ge=1, le=MAX_HIDDEN)]],
                        Field(min_length=1, max_length=MAX_HIDDEN_LAYERS)]


def paper(where: str, note: str = "", *, unit: str | None = None, added: bool = False) -> dict[str, Any]:
    """Field keywords for a default the paper states, and where: ``Field(..., **paper("§3.2"))``.

    ``note`` says what semx adds around it (the other choices a field offers, say). The
    metadata lands in the field's ``json_schema_extra`` (so in ``semx spec schema`` and
    docs/spec.md), never in a dumped spec or its hash.

    ``added`` marks a field added after specs were already hashed, whose default does what semx
    did before it existed: :func:`hash_view` leaves it out of a spec's hash while it has that
    default, so the trials of a grid keep their keys (and stay completed) when the option
    arrives. Its default must never change: a new default is a new field.
    """
    return _source("paper", where=where, why=note, unit=unit, added=added)


def assumed(why: str, *, unit: str | None = None, added: bool = False) -> dict[str, Any]:
    """Field keywords for a default the paper does not state: semx's assumption and its reason
    (``added``: as for :func:`paper`)."""
    return _source("assumption", why=why, unit=unit, added=added)


def _source(source: str, *, where: str = "", why: str = "", unit: str | None = None,
            added: bool = False) -> dict[str, Any]:
    if not (where if source == "paper" else why):
        raise ValueError(f"a {source} source needs {'where the paper states it' if source == 'paper' else 'a reason'}")
    extra: dict[str, Any] = {"source": source}
    if where:
        extra["where"] = where
    if why:
        extra["why"] = why
    if unit:
        extra["unit"] = unit
    if added:
        extra["added"] = True
    return {"json_schema_extra": extra}


def hash_view(model: BaseModel) -> Any:
    """``model`` dumped as JSON data for hashing: every field, except fields marked ``added``
    (:func:`paper`, :func:`assumed`) that hold their default, in nested models and lists too."""
    return _hash_view(model, model.model_dump(mode="json"))


def _hash_view(value: Any, dumped: Any) -> Any:
    if isinstance(value, BaseModel) and isinstance(dumped, dict):
        out = {}
        for name, field in type(value).model_fields.items():
            if name not in dumped:
                continue
            extra = field.json_schema_extra if isinstance(field.json_schema_extra, dict) else {}
            item = getattr(value, name)
            if extra.get("added") and item == field.get_default(call_default_factory=True):
                continue
            out[name] = _hash_view(item, dumped[name])
        return out
    if isinstance(value, (list, tuple)) and isinstance(dumped, list) and len(value) == len(dumped):
        return [_hash_view(v, d) for v, d in zip(value, dumped)]
    if isinstance(value, dict) and isinstance(dumped, dict):
        return {k: _hash_view(value[k], d) if k in value else d for k, d in dumped.items()}
    return dumped


@dataclass(frozen=True)
class FieldSource:
    """What a field's metadata says of its default: ``paper`` (and ``where``) or ``assumption``
    (and ``why``), and the field's unit ("" when it has none)."""

    source: str
    where: str = ""
    why: str = ""
    unit: str = ""


def field_source(field: FieldInfo) -> FieldSource | None:
    """The source metadata :func:`paper` or :func:`assumed` put on a field; None when it has none."""
    extra = field.json_schema_extra
    if not isinstance(extra, dict) or extra.get("source") not in ("paper", "assumption"):
        return None
    return FieldSource(**{k: str(extra[k]) for k in ("source", "where", "why", "unit") if k in extra})


class StrictModel(BaseModel):
    """Base of every spec model: unknown keys are errors, defaults are validated too.

    Numbers are strict: a boolean is not a number, a string is never converted to one, an int
    field refuses 64.0 (a float field takes 64), and NaN and infinities are refused.
    """

    model_config = ConfigDict(extra="forbid", validate_default=True, validate_assignment=True,
                              strict=True, allow_inf_nan=False)


class PluginParams(BaseModel):
    """Base of a plugin's ``Params`` model: the run spec's own rules for the spec's ``params:``.

    Unknown keys are errors and defaults are validated too; numbers are strict (a boolean is not
    a number, a string is never converted to one, a float field takes an int, NaN and infinities
    are refused); a string is at most :data:`MAX_PARAM_STRING` characters unless its field sets
    its own ``max_length``. Every error names the field, e.g. ``spec.yaml: scene.params.layout_cache:
    expected an integer, not a boolean (true); true and false are not numbers (plugin scene 'rooms')``.
    """

    model_config = ConfigDict(extra="forbid", validate_default=True, strict=True, allow_inf_nan=False,
                              str_max_length=MAX_PARAM_STRING)


def worker_count(value: Any) -> Any:
    """A worker-count field's value: a whole number from 0 to 64, or ``"auto"``."""
    if value == "auto" or (isinstance(value, int) and not isinstance(value, bool) and 0 <= value <= 64):
        return value
    raise ValueError(f"must be a whole number from 0 to 64 or 'auto', not {value!r}")


@dataclass(frozen=True)
class FieldProblem:
    """One problem of a spec at its field path (relative to the model that found it)."""

    path: str
    message: str


class CrossFieldError(ValueError):
    """Every cross-field problem a model validator found, each with its field path.

    pydantic keeps the exception in the error's context, and
    :func:`semx.config.problems.problems_from_validation` reads the problems from it as they
    are: nothing travels as text.
    """

    def __init__(self, problems: Sequence[FieldProblem]):
        self.problems = list(problems)
        super().__init__("; ".join(f"{p.path}: {p.message}" for p in self.problems))
