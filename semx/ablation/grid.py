"""Ablation grids: a base run spec and axes to vary, expanded into run specs.

A grid file (YAML) names a base spec and its axes::

    base: quickstart.yaml            # a spec file (relative to the grid file), or a mapping
    set: {env.width: 128}            # dotted paths set in every cell
    axes:
      env.state_size: [37, 73, 128]  # a dotted path and its values
      reward:                        # named variants, each setting several fields
        geom+obj: {reward.layers: [...], info: "..."}
        geom+obj+acc: {reward.layers: [...]}
    cells:                           # optional: only these combinations, not the product
      - {env.state_size: 37, reward: geom+obj, info: Few scenes}
    seeds: 2                         # per cell: the base seed, +1, … (or a list of seeds)
    eval: {scenes: test, episodes: 1, max_steps: 100}

:func:`load_grid` reads the files and checks the grid's own shape; :func:`expand` is a pure
function from a :class:`Grid` to its :class:`Cell` list, each with one validated
:class:`~semx.spec.RunSpec` per seed. Every problem is a :class:`~semx.errors.Problem`
(``file: field.path: message``), raised together in one :class:`~semx.errors.SpecError`.

Paths (``curriculum.0.steps`` or ``curriculum[0].steps``), how a value is laid over what is
there, and how ``--set`` values are read are :mod:`semx.config.paths`'s rules, the same as for a
spec's ``--set``.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

from pydantic import Field, ValidationError, field_validator

from semx.config.base import StrictModel
from semx.config.loading import load_spec, spec_from_mapping
from semx.config.paths import merge, parse_overrides, set_path, shown
from semx.config.problems import problems_from_validation
from semx.config.runspec import RunSpec
from semx.config.yamlsafe import read_yaml
from semx.errors import Problem, SpecError, did_you_mean

#: the key of a variant (or of an entry of ``cells``) that holds its description, not a field
INFO_KEY = "info"

#: short names of reward layers in the "Reward Type" column (the paper's Table 3 wording)
LAYER_ABBREVIATIONS = {"geometric": "geom", "objects": "obj", "accuracy": "acc", "semantic": "sem"}


# --------------------------------------------------------------------------------------------
# The file
# --------------------------------------------------------------------------------------------


class GridFile(StrictModel):
    """The shape of a grid file (the cells' run specs are validated by the spec loader)."""

    name: str | None = Field(
        None, pattern=r"^[A-Za-z0-9_.\-]+$",
        description="Grid name; the default output folder is `runs/ablations/<name>` (else the file's stem).",
    )
    base: Any = Field(
        ..., description="Base run spec: a YAML file (relative to the grid file) or an inline mapping."
    )
    set: dict[str, Any] = Field(
        default_factory=dict, description="Dotted paths set in every cell, e.g. `env.width: 64`."
    )
    axes: dict[str, Any] = Field(
        default_factory=dict,
        description="Axis name → values. A list: the values of the dotted path the axis is named "
        "after. `{path: P, values: [...]}`: the values of path P. Any other mapping: named variants, "
        "each a mapping of dotted paths to values (and an optional `info`).",
    )
    cells: list[dict[str, Any]] | None = Field(
        None,
        description="Only these combinations, each `{axis: value or variant name, ..., info: ...}`; "
        "null runs the full product of the axes.",
    )
    seeds: Any = Field(
        1, description="Seeds per cell: a count n (the base seed, +1, …, +n−1) or a list of seeds."
    )
    eval: dict[str, Any] = Field(
        default_factory=dict,
        description="Laid over each cell's `eval` section (scenes, episodes, max_steps, seed, …).",
    )
    output_dir: str | None = Field(
        None, min_length=1, description="Output folder, relative to the current directory; "
        "default `runs/ablations/<name>`.",
    )

    @field_validator("base")
    @classmethod
    def _base(cls, v: Any) -> Any:
        if isinstance(v, str) and v.strip():
            return v
        if isinstance(v, Mapping):
            return dict(v)
        raise ValueError("expected a spec file (a path relative to the grid file) or an inline spec mapping")

    @field_validator("seeds")
    @classmethod
    def _seeds(cls, v: Any) -> Any:
        if isinstance(v, bool) or not isinstance(v, (int, list)):
            raise ValueError("expected a seed count (1..1000) or a list of distinct seeds ≥ 0")
        if isinstance(v, int):
            if not 1 <= v <= 1000:
                raise ValueError("a seed count must be 1..1000")
            return v
        if not v:
            raise ValueError("give at least one seed")
        if any(isinstance(s, bool) or not isinstance(s, int) or s < 0 for s in v):
            raise ValueError("seeds must be integers ≥ 0")
        if len(set(v)) != len(v):
            raise ValueError("seeds must be distinct")
        return v


# --------------------------------------------------------------------------------------------
# What a grid is made of
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Choice:
    """One value of an axis: a label and the fields it sets."""

    label: str
    sets: tuple[tuple[str, Any], ...]
    info: str | None = None
    value: Any = None  # the raw value of a value axis (None for a variant)


@dataclass(frozen=True)
class Axis:
    name: str
    choices: tuple[Choice, ...]
    path: str | None = None  # the dotted path of a value axis


@dataclass
class Grid:
    """A grid file read and checked, its base spec loaded (as a mapping)."""

    source: str
    name: str
    base: dict[str, Any]
    sets: dict[str, Any]
    axes: list[Axis]
    seeds: list[int] | int
    eval: dict[str, Any]
    cells: list[dict[str, Any]] | None = None
    output_dir: str | None = None
    overrides: dict[str, Any] = field(default_factory=dict)  # --set: after the axes, so they win

    def default_output_dir(self) -> Path:
        return Path(self.output_dir) if self.output_dir else Path("runs") / "ablations" / self.name


@dataclass(frozen=True)
class Trial:
    """One training of one cell: a seed and its resolved spec, keyed by the spec's hash."""

    cell_id: int
    seed: int
    spec: RunSpec
    key: str


@dataclass
class Cell:
    """One row of Table 3: a combination of axis choices, trained once per seed."""

    id: int  # 1-based, the paper's "Experiment ID"
    choices: dict[str, str]  # axis name → choice label
    info: str
    trials: list[Trial] = field(default_factory=list)

    @property
    def label(self) -> str:
        return ", ".join(f"{k}={v}" for k, v in self.choices.items()) or "base"

    @property
    def spec(self) -> RunSpec:
        """The first seed's spec (every seed's spec differs only in ``seed``)."""
        return self.trials[0].spec

    @property
    def input_shape(self) -> int:
        return self.spec.env.state_size

    @property
    def reward_type(self) -> str:
        return reward_type(self.spec)


def reward_type(spec: RunSpec) -> str:
    """The layers the last phase weights, abbreviated as in the paper: ``geom + obj + acc``."""
    weights = spec.curriculum[-1].weights
    names = [layer.name for layer in spec.reward.layers if float(weights.get(layer.name, 0.0)) != 0.0]
    return " + ".join(LAYER_ABBREVIATIONS.get(n, n) for n in names) or "none"


# --------------------------------------------------------------------------------------------
# Reading a grid
# --------------------------------------------------------------------------------------------


def _parse_axis(name: str, raw: Any, source: str) -> tuple[Axis | None, list[Problem]]:
    at = f"axes.{name}"
    if isinstance(raw, list):
        path, values = name, raw
    elif isinstance(raw, Mapping) and set(raw) <= {"path", "values"} and "values" in raw:
        path, values = raw.get("path", name), raw["values"]
        if not isinstance(path, str) or not isinstance(values, list):
            return None, [Problem(source, at, "`path` must be a dotted field path and `values` a list")]
    elif isinstance(raw, Mapping):
        choices, problems = [], []
        if not raw:
            return None, [Problem(source, at, "an axis needs at least one variant")]
        for label, body in raw.items():
            if body is None:
                body = {}
            if not isinstance(body, Mapping):
                problems.append(Problem(source, f"{at}.{label}", "a variant is a mapping of dotted field "
                                        "paths to values (and an optional `info`)"))
                continue
            info = body.get(INFO_KEY)
            if info is not None and not isinstance(info, str):
                problems.append(Problem(source, f"{at}.{label}.{INFO_KEY}", "must be a string"))
                info = None
            sets = tuple((str(k), v) for k, v in body.items() if k != INFO_KEY)
            choices.append(Choice(str(label), sets, info))
        return (Axis(name, tuple(choices)) if not problems else None), problems
    else:
        return None, [Problem(source, at, "an axis is a list of values for the dotted path it is named "
                              "after, `{path: ..., values: [...]}`, or a mapping of named variants")]
    if not values:
        return None, [Problem(source, at, "an axis needs at least one value")]
    choices = [Choice(shown(v), ((path, v),), None, v) for v in values]
    labels = [c.label for c in choices]
    dupes = sorted({x for x in labels if labels.count(x) > 1})
    if dupes:
        return None, [Problem(source, at, f"repeated values: {', '.join(dupes)}")]
    return Axis(name, tuple(choices), path), []


def grid_from_mapping(data: Any, source: str = "<grid>", base_dir: str | Path = ".") -> Grid:
    """Check a grid mapping and load its base spec (a file is read relative to ``base_dir``)."""
    if not isinstance(data, Mapping):
        raise SpecError([Problem(source, "", "a grid must be a YAML mapping at the top level")])
    try:
        g = GridFile.model_validate(dict(data))
    except ValidationError as err:
        raise SpecError(problems_from_validation(err, source)) from None
    problems: list[Problem] = []
    if isinstance(g.base, str):
        base_path = Path(g.base) if Path(g.base).is_absolute() else Path(base_dir) / g.base
        try:
            load_spec(base_path)  # the base alone first, so its problems name its own file
        except SpecError as err:
            if [p.message for p in err.problems] == ["no such file"]:
                raise SpecError([Problem(source, "base", f"{base_path}: no such file")]) from None
            raise
        base = dict(read_yaml(base_path) or {})
    else:
        base = dict(g.base)
    axes = []
    for name, raw in g.axes.items():
        axis, found = _parse_axis(str(name), raw, source)
        problems += found
        if axis is not None:
            axes.append(axis)
    if problems:
        raise SpecError(problems)
    name = g.name or Path(source).stem or "grid"
    return Grid(source, name, base, dict(g.set), axes, g.seeds, dict(g.eval), g.cells, g.output_dir)


def load_grid(path: str | Path, overrides: Sequence[str] = ()) -> Grid:
    """Read a grid file. ``overrides`` (``KEY.PATH=VALUE``, as ``--set``) are set in every cell
    after its axis values, so they win over the grid's own settings."""
    extra = parse_overrides(overrides)
    data = read_yaml(path)
    if not isinstance(data, Mapping):
        raise SpecError([Problem(str(path), "", "a grid must be a YAML mapping at the top level")])
    grid = grid_from_mapping(data, str(path), Path(path).parent)
    grid.overrides = extra
    return grid


# --------------------------------------------------------------------------------------------
# Expanding it (pure)
# --------------------------------------------------------------------------------------------


def _combinations(grid: Grid) -> tuple[list[tuple[dict[str, Choice], str | None]], list[Problem]]:
    """The chosen combinations (axis → choice) and each entry's own info, in order."""
    if grid.cells is None:
        combos: list[dict[str, Choice]] = [{}]
        for ax in grid.axes:
            combos = [{**c, ax.name: ch} for c in combos for ch in ax.choices]
        return [(c, None) for c in combos], []
    by_name = {a.name: a for a in grid.axes}
    out, problems = [], []
    for i, entry in enumerate(grid.cells):
        at = f"cells[{i}]"
        combo: dict[str, Choice] = {}
        info = entry.get(INFO_KEY)
        if info is not None and not isinstance(info, str):
            problems.append(Problem(grid.source, f"{at}.{INFO_KEY}", "must be a string"))
        for key, want in entry.items():
            if key == INFO_KEY:
                continue
            axis = by_name.get(str(key))
            if axis is None:
                problems.append(Problem(grid.source, f"{at}.{key}", f"no axis named {key!r}"
                                        f"{did_you_mean(str(key), by_name)}; axes: {', '.join(by_name) or 'none'}"))
                continue
            match = [c for c in axis.choices if (c.value is not None and c.value == want and
                                                 type(c.value) is type(want)) or c.label == shown(want)]
            if not match:
                labels = [c.label for c in axis.choices]
                problems.append(Problem(grid.source, f"{at}.{key}", f"{shown(want)!r} is not one of the "
                                        f"axis's values ({', '.join(labels)}){did_you_mean(shown(want), labels)}"))
                continue
            combo[axis.name] = match[0]
        missing = [a.name for a in grid.axes if a.name not in combo and a.name not in entry]
        if missing:
            problems.append(Problem(grid.source, at, f"no value for axis {', '.join(missing)}"))
        out.append(({a.name: combo[a.name] for a in grid.axes if a.name in combo}, info))
    return out, problems


def _seeds(grid: Grid, base_seed: int) -> list[int]:
    if isinstance(grid.seeds, int):
        return [base_seed + i for i in range(grid.seeds)]
    return list(grid.seeds)


def expand(grid: Grid) -> list[Cell]:
    """The grid's cells, each with one validated run spec per seed. Pure: reads no file.

    Each cell's spec is the defaults, then the base, the grid's ``set``, its ``eval``, then each
    axis's choice in axis order, then the command line's overrides, then the seed; the result is validated by the project's own
    spec loader, and a problem is reported at its field path with the cell it arose in.
    """
    combos, problems = _combinations(grid)
    if problems:
        raise SpecError(problems)
    common = _common_data(grid, problems)
    if problems:
        raise SpecError(problems)
    first = grid.overrides.get("seed", common.get("seed"))  # `--set seed=N` moves the first seed
    base_seed = first if isinstance(first, int) and not isinstance(first, bool) else 0
    seeds = _seeds(grid, base_seed)
    if "seed" in grid.overrides and not isinstance(grid.seeds, int):
        raise SpecError([Problem("--set", "seed", "the grid lists its seeds; change `seeds` in the grid instead")])
    cells: list[Cell] = []
    reported: set[tuple[str, str]] = set()
    owner: dict[str, int] = {}
    for index, (combo, entry_info) in enumerate(combos, start=1):
        data = _cell_data(grid, common, combo, problems)
        infos = [c.info for c in combo.values() if c.info]
        info = entry_info or "; ".join(infos) or ", ".join(f"{k}={c.label}" for k, c in combo.items())
        cell = Cell(index, {k: c.label for k, c in combo.items()}, info)
        _add_trials(grid, cell, data, seeds, reported, owner, problems)
        cells.append(cell)
    if problems:
        raise SpecError(list(dict.fromkeys(problems)))  # a --set problem arises in every cell
    return cells


def _common_data(grid: Grid, problems: list[Problem]) -> dict[str, Any]:
    """What every cell shares: the defaults, the base, the grid's ``set`` and its ``eval``."""
    defaults = RunSpec().model_dump(mode="json")
    common: dict[str, Any] = merge(defaults, grid.base)
    for path, value in grid.sets.items():
        msg = set_path(common, path, value)
        if msg:
            problems.append(Problem(grid.source, f"set.{path}", msg))
    if grid.eval:
        common["eval"] = merge(common.get("eval") or {}, grid.eval)
    return common


def _cell_data(grid: Grid, common: dict[str, Any], combo: dict[str, Choice], problems: list[Problem]) -> dict[str, Any]:
    """One cell's raw spec: ``common``, then each axis's choice in axis order, then the command line's overrides."""
    data = copy.deepcopy(common)
    for axis_name, choice in combo.items():
        for path, value in choice.sets:
            msg = set_path(data, path, value)
            if msg:
                problems.append(Problem(grid.source, f"axes.{axis_name}.{choice.label}.{path}", msg))
    for path, value in grid.overrides.items():
        msg = set_path(data, path, value)
        if msg:
            problems.append(Problem("--set", path, msg))
    return data


def _add_trials(grid: Grid, cell: Cell, data: dict[str, Any], seeds: list[int], reported: set[tuple[str, str]],
                owner: dict[str, int], problems: list[Problem]) -> None:
    """Validate ``data`` once per seed and append the cell's trials; a spec problem is reported once
    across cells, and a spec another cell already resolves to is a problem of the grid."""
    index, label = cell.id, cell.label
    for seed in seeds:
        d = copy.deepcopy(data)
        d["seed"] = seed
        try:
            spec = spec_from_mapping(d, source=grid.source, run=True)
        except SpecError as err:
            for p in err.problems:
                if (p.path, p.message) not in reported:
                    reported.add((p.path, p.message))
                    problems.append(Problem(p.source, p.path, f"{p.message} (in cell {index}: {label})"))
            break
        key = spec.spec_hash()
        if key in owner:
            problems.append(Problem(grid.source, "cells" if grid.cells is not None else "axes",
                                    f"cells {owner[key]} and {index} resolve to the same run spec "
                                    f"(seed {seed}); an axis value changes nothing"))
            break
        owner[key] = index
        cell.trials.append(Trial(index, seed, spec, key))
