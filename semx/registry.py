"""The plugin registry: find plugins without importing them, load one by name, check it.

Plugins are entry points in five groups (see :mod:`semx.protocols`). Discovery reads only the
installed distributions' metadata, so a plugin whose import raises costs nothing until a run
asks for it by name; then the failure is wrapped in a :class:`~semx.errors.PluginError` that
names the distribution and the entry point (``semx-foo 1.0 [semx.scenes] foo = pkg.mod:Cls``).

semx's own built-ins are registered in semx's ``pyproject.toml`` exactly like third-party ones.
A :class:`Registry` is created per run and passed down; there is no module-level state.
"""

from __future__ import annotations

import inspect
from dataclasses import dataclass
from importlib import metadata
from typing import Any, Iterable, Mapping

from pydantic import BaseModel, ValidationError

from semx.errors import PluginError, PluginNotFoundError, SemxError, SpecError, did_you_mean, shorten
from semx.protocols import ENTRY_POINT_GROUPS, PROTOCOLS, PluginContext
from semx.validation import check_context, close_quietly, spec_plugin_problems

__all__ = [
    "KINDS",
    "LAYER_REQUIREMENTS",
    "REPO_PLUGINS",
    "PluginInfo",
    "PluginStatus",
    "Registry",
    "check_context",
    "close_quietly",
    "install_hint",
    "protocol_problems",
    "spec_plugin_problems",
]

KINDS = tuple(ENTRY_POINT_GROUPS)

#: plugins that ship in this repository's ``plugins/`` folder, by (kind, name): their folder
REPO_PLUGINS: dict[tuple[str, str], str] = {
    ("scene", "ai2thor"): "plugins/semx-ai2thor",
    ("detector", "yolo-world"): "plugins/semx-yoloworld",
    ("reward_layer", "visited-cells"): "plugins/semx-example",
    ("vlm_backend", "constant"): "plugins/semx-example",
}


def install_hint(kind: str, name: str) -> str:
    """``"; install it: pip install ./plugins/..."`` for a plugin that ships with semx, else ``""``."""
    folder = REPO_PLUGINS.get((kind, name))
    if folder is None:
        return ""
    return f"; it ships in semx's repository, install it from a checkout: pip install ./{folder}"


@dataclass(frozen=True)
class PluginInfo:
    """What the metadata says about one plugin, before anything is imported."""

    kind: str
    name: str
    value: str  # "module:attr"
    dist: str
    version: str

    @property
    def group(self) -> str:
        return ENTRY_POINT_GROUPS[self.kind]

    @property
    def origin(self) -> str:
        return f"{self.dist} {self.version} [{self.group}] {self.name} = {self.value}"


@dataclass(frozen=True)
class PluginStatus:
    """The result of loading and checking one plugin."""

    info: PluginInfo
    ok: bool
    error: str = ""
    note: str = ""  # ok, but the instance could not be built here (required params, a missing key)


def _required_members(protocol: type) -> list[str]:
    """Names a protocol requires (methods and annotated attributes), without dunder names."""
    names: set[str] = set()
    for klass in protocol.__mro__:
        if klass in (object,) or klass.__name__ in ("Protocol", "Generic"):
            continue
        names.update(getattr(klass, "__annotations__", {}).keys())
        names.update(
            n for n, v in vars(klass).items() if callable(v) and not n.startswith("_")
        )
    return sorted(names)


def protocol_problems(kind: str, obj: Any) -> list[str]:
    """What ``obj`` (a factory class or an instance) lacks to honour ``kind``'s protocol.

    For a class, only methods and class attributes are checked (instance attributes appear only
    once it is built); for an instance, everything is.
    """
    protocol = PROTOCOLS[kind]
    is_class = inspect.isclass(obj)
    problems = []
    params = getattr(obj, "Params", None)
    if not (inspect.isclass(params) and issubclass(params, BaseModel)):
        problems.append("has no `Params` pydantic model")
    for name in _required_members(protocol):
        if name == "Params":
            continue
        member = inspect.getattr_static(protocol, name, None)
        wants_method = callable(member)
        if is_class and not wants_method:
            continue  # an instance attribute, set in __init__
        if not hasattr(obj, name):
            problems.append(f"lacks {'method' if wants_method else 'attribute'} `{name}`")
        elif wants_method and not callable(getattr(obj, name)):
            problems.append(f"`{name}` is not callable")
    if not is_class:
        problems += _attribute_problems(kind, obj)
    return problems


#: what ``RewardLayer.requires`` may hold
LAYER_REQUIREMENTS = frozenset({"detections", "vlm"})


def _attribute_problems(kind: str, obj: Any) -> list[str]:
    """The values of a built instance's protocol attributes (only those it has)."""
    problems = []
    strings = {"scene": ("renderer",), "vlm_backend": ("backend_name", "model")}.get(kind, ())
    for name in strings:
        if hasattr(obj, name) and not isinstance(getattr(obj, name), str):
            problems.append(f"`{name}` is {type(getattr(obj, name)).__name__}, not a string")
    if kind == "baseline" and not callable(obj):
        problems.append("is not callable (a baseline is called once per step)")
    if kind == "reward_layer" and hasattr(obj, "requires"):
        req = obj.requires
        if not isinstance(req, (set, frozenset)) or not all(isinstance(r, str) for r in req):
            problems.append(f"`requires` is {type(req).__name__}, not a set of strings")
        elif not req <= LAYER_REQUIREMENTS:
            problems.append(f"`requires` names {', '.join(sorted(req - LAYER_REQUIREMENTS))}; a layer may "
                            f"require only {', '.join(sorted(LAYER_REQUIREMENTS))}")
    return problems


class Registry:
    """Plugins of every kind, discovered from entry points.

    ``extra`` maps ``(kind, name)`` to factories registered in-process (tests, notebooks);
    they shadow nothing: a name already provided by a distribution is an error.
    """

    def __init__(self, entry_points: Iterable[metadata.EntryPoint] | None = None):
        self._infos: dict[str, dict[str, list[PluginInfo]]] = {k: {} for k in KINDS}
        self._eps: dict[tuple[str, str, str], metadata.EntryPoint] = {}
        self._loaded: dict[tuple[str, str], Any] = {}
        self._extra: dict[tuple[str, str], Any] = {}
        self._selector_memo: dict[str, str | None] = {}  # resolved scene selectors, see spec_plugin_problems
        groups = {g: k for k, g in ENTRY_POINT_GROUPS.items()}
        eps = entry_points if entry_points is not None else self._all_entry_points()
        seen: set[tuple[str, str, str]] = set()
        for ep in eps:
            kind = groups.get(ep.group)
            if kind is None:
                continue
            dist = getattr(ep, "dist", None)
            dist_name = dist.metadata["Name"] if dist is not None else "unknown"
            version = dist.version if dist is not None else "?"
            key = (kind, ep.name, dist_name)
            if key in seen:  # the same distribution found twice on sys.path
                continue
            seen.add(key)
            info = PluginInfo(kind, ep.name, ep.value, dist_name, version)
            self._infos[kind].setdefault(ep.name, []).append(info)
            self._eps[key] = ep

    @staticmethod
    def _all_entry_points() -> list[metadata.EntryPoint]:
        out: list[metadata.EntryPoint] = []
        for group in ENTRY_POINT_GROUPS.values():
            out.extend(metadata.entry_points(group=group))
        return out

    # discovery -----------------------------------------------------------------------------

    def names(self, kind: str) -> list[str]:
        self._check_kind(kind)
        return sorted(set(self._infos[kind]) | {n for k, n in self._extra if k == kind})

    def available(self, kind: str | None = None) -> list[PluginInfo]:
        """Every discovered plugin (of one kind, or all), without importing any."""
        kinds = [kind] if kind else list(KINDS)
        out: list[PluginInfo] = []
        for k in kinds:
            self._check_kind(k)
            for name in sorted(self._infos[k]):
                out.extend(self._infos[k][name])
            for (ek, en), factory in sorted(self._extra.items()):
                if ek == k:
                    out.append(PluginInfo(k, en, _qualname(factory), "<in-process>", "-"))
        return out

    def info(self, kind: str, name: str) -> PluginInfo:
        self._check_kind(kind)
        infos = self._infos[kind].get(name)
        if not infos:
            if (kind, name) in self._extra:
                return PluginInfo(kind, name, _qualname(self._extra[(kind, name)]), "<in-process>", "-")
            installed = self.names(kind)
            raise PluginNotFoundError(
                f"no {kind.replace('_', ' ')} plugin named {name!r}{did_you_mean(name, installed)}; "
                f"installed: {', '.join(installed) or 'none'}{install_hint(kind, name)}",
                kind=kind,
                name=name,
            )
        if len(infos) > 1:
            raise PluginError(
                f"{kind.replace('_', ' ')} plugin {name!r} is provided by several distributions: "
                + "; ".join(i.origin for i in infos),
                kind=kind,
                name=name,
            )
        return infos[0]

    def origin(self, kind: str, name: str) -> str:
        """``distribution[entry]`` of a plugin, or its bare name when it cannot be looked up."""
        try:
            return self.info(kind, name).origin
        except SemxError:
            return name

    def plugin_error(self, kind: str, name: str, what: str) -> PluginError:
        """A :class:`PluginError` ``<kind> plugin <origin> <what>``: one line naming the plugin at
        fault (a plugin that raised, or returned what its protocol forbids)."""
        origin = self.origin(kind, name)
        return PluginError(f"{kind.replace('_', ' ')} plugin {origin} {what}", kind=kind, name=name, origin=origin)

    def register(self, kind: str, name: str, factory: Any) -> None:
        """Register a factory in-process (for tests and notebooks; prefer entry points)."""
        self._check_kind(kind)
        if name in self._infos[kind]:
            raise PluginError(f"{kind} plugin {name!r} is already provided by an installed distribution")
        self._extra[(kind, name)] = factory
        self._loaded.pop((kind, name), None)

    # loading -------------------------------------------------------------------------------

    def load(self, kind: str, name: str) -> Any:
        """Import the factory of plugin ``name`` and check it against the kind's protocol."""
        key = (kind, name)
        if key in self._loaded:
            return self._loaded[key]
        info = self.info(kind, name)
        if key in self._extra:
            factory = self._extra[key]
        else:
            ep = self._eps[(kind, name, info.dist)]
            try:
                factory = ep.load()
            except Exception as err:  # noqa: BLE001 - any import failure is the plugin's
                raise PluginError(
                    f"plugin {info.origin} failed to import: {type(err).__name__}: {err}",
                    kind=kind,
                    name=name,
                    origin=info.origin,
                ) from err
        problems = protocol_problems(kind, factory)
        if problems:
            raise PluginError(
                f"plugin {info.origin} does not honour the {kind} protocol: " + "; ".join(problems),
                kind=kind,
                name=name,
                origin=info.origin,
            )
        self._loaded[key] = factory
        return factory

    def validate_params(
        self, kind: str, name: str, params: Mapping[str, Any] | None, *, source: str = "<spec>",
        path: str = "params",
    ) -> BaseModel:
        """Validate ``params`` against the plugin's ``Params``; errors name the plugin."""
        factory = self.load(kind, name)
        try:
            validated: BaseModel = factory.Params.model_validate(dict(params or {}))
            return validated
        except ValidationError as err:
            from semx.spec import problems_from_validation

            problems = problems_from_validation(err, source, prefix=path)
            for i, p in enumerate(problems):
                problems[i] = type(p)(p.source, p.path, f"{p.message} (plugin {kind} {name!r})")
            raise SpecError(problems) from None

    def create(
        self,
        kind: str,
        name: str,
        params: Mapping[str, Any] | None = None,
        ctx: PluginContext | None = None,
        *,
        source: str = "<spec>",
        path: str = "params",
    ) -> Any:
        """Validate params, build the plugin and check the instance honours its protocol."""
        model = self.validate_params(kind, name, params, source=source, path=path)
        factory = self.load(kind, name)
        info = self.info(kind, name)
        try:
            obj = factory(model, ctx or PluginContext())
        except (SpecError, PluginError):
            raise
        except Exception as err:  # noqa: BLE001
            from semx.errors import SemxError

            if isinstance(err, SemxError):
                raise
            raise PluginError(
                f"plugin {info.origin} failed to start: {type(err).__name__}: {err}",
                kind=kind, name=name, origin=info.origin,
            ) from err
        problems = protocol_problems(kind, obj)
        if problems:
            raise PluginError(
                f"plugin {info.origin} built an object that does not honour the {kind} protocol: "
                + "; ".join(problems),
                kind=kind, name=name, origin=info.origin,
            )
        return obj

    def check(self, kind: str | None = None, build: bool = True) -> list[PluginStatus]:
        """Load every plugin (of one kind, or all) and report each one's status.

        With ``build``, each is also built with its default params and the instance checked
        against its protocol. A plugin that cannot be built here for a reason it states itself
        (a :class:`~semx.errors.SemxError`: a missing API key or weights file) or whose params
        have required fields is ok with a note; one that raises anything else, or builds an
        instance that breaks its protocol, is broken.
        """
        out = []
        for info in self.available(kind):
            try:
                factory = self.load(info.kind, info.name)
            except PluginError as err:
                out.append(PluginStatus(info, False, str(err)))
                continue
            if not build:
                out.append(PluginStatus(info, True))
                continue
            out.append(self._check_instance(info, factory))
        return out

    def _check_instance(self, info: PluginInfo, factory: Any) -> PluginStatus:
        from semx.errors import SemxError

        try:
            params = factory.Params()
        except ValidationError as err:
            from semx.spec import problems_from_validation

            first = problems_from_validation(err, "", prefix="params")[0]
            return PluginStatus(info, True, note=shorten(f"not built: its default {first.path} is refused: "
                                                         f"{first.message}", 160))
        except Exception as err:  # noqa: BLE001
            return PluginStatus(info, False, f"plugin {info.origin}: its default params fail: "
                                             f"{type(err).__name__}: {err}")
        try:
            obj = factory(params, check_context())
        except SemxError as err:
            return PluginStatus(info, True, note=shorten(f"not built here: {err}", 160))
        except Exception as err:  # noqa: BLE001 - a plugin bug, reported as such
            return PluginStatus(info, False, f"plugin {info.origin} failed to start with its default "
                                             f"params: {type(err).__name__}: {err}")
        try:
            problems = protocol_problems(info.kind, obj)
        finally:
            close_quietly(obj)
        if problems:
            return PluginStatus(info, False, f"plugin {info.origin} built an object that does not honour "
                                             f"the {info.kind} protocol: " + "; ".join(problems))
        return PluginStatus(info, True)

    def _check_kind(self, kind: str) -> None:
        if kind not in self._infos:
            raise PluginError(f"unknown plugin kind {kind!r}{did_you_mean(kind, KINDS)}; kinds: {', '.join(KINDS)}")


def _qualname(obj: Any) -> str:
    return f"{getattr(obj, '__module__', '?')}:{getattr(obj, '__qualname__', repr(obj))}"
