"""The hardened YAML reader of spec and grid files: a safe, bounded loader that builds plain
JSON values only, and the dumper that writes them back so that they read the same.

What a spec may not hold is refused with the field path it was found at (:class:`YamlRefused`):
explicit tags, merge keys, duplicate keys, dates, YAML 1.1 octal and base-60 numbers, NaN, more
than one document, nesting deeper than :data:`MAX_SPEC_DEPTH`, more than :data:`MAX_SPEC_VALUES`
values (aliases counted at their expanded size), over-long numbers and files over
:data:`MAX_SPEC_BYTES`. :func:`read_yaml` and :func:`parse_text` turn every failure into a
:class:`~semx.errors.SpecError` naming the file.
"""

from __future__ import annotations

import errno
import re
from pathlib import Path
from typing import Any

import yaml

from semx.errors import Problem, SpecError, shorten

#: a spec file larger than this is refused before it is parsed
MAX_SPEC_BYTES = 1 << 20
#: mappings and lists nested deeper than this (counting what aliases bring in) are refused
MAX_SPEC_DEPTH = 32
#: values in a spec after expanding aliases; more is refused (an alias bomb stops here)
MAX_SPEC_VALUES = 20_000
#: a number written with more characters than this is refused (Python's int limit is 4300 digits)
MAX_NUMBER_CHARS = 40

_TAG = "tag:yaml.org,2002:"
# YAML 1.2 floats without a dot or a signed exponent (1e-4, 2E5), which PyYAML's 1.1 rules
# read as strings; a strict float field would then refuse a value that looks right
_EXP_FLOAT = re.compile(r"^[-+]?[0-9][0-9_]*(?:\.[0-9_]*)?[eE][-+]?[0-9]+$")


class _SpecResolver(yaml.resolver.Resolver):
    """PyYAML's resolver, plus YAML 1.2 exponent floats."""


_SpecResolver.add_implicit_resolver(_TAG + "float", _EXP_FLOAT, list("-+0123456789"))


class _SpecDumper(yaml.SafeDumper):
    """Quotes every string that :func:`parse_yaml` would read as another type."""


_SpecDumper.add_implicit_resolver(_TAG + "float", _EXP_FLOAT, list("-+0123456789"))

try:  # libyaml's parser is ~20x faster; the resolver and constructor stay in Python
    from yaml.cyaml import CParser as _CParser  # type: ignore[attr-defined]

    class _SpecLoader(_CParser, yaml.constructor.SafeConstructor, _SpecResolver):
        def __init__(self, stream: str):
            _CParser.__init__(self, stream)
            yaml.constructor.SafeConstructor.__init__(self)
            _SpecResolver.__init__(self)
except ImportError:  # pragma: no cover - PyYAML built without libyaml
    class _SpecLoader(yaml.reader.Reader, yaml.scanner.Scanner, yaml.parser.Parser,  # type: ignore[no-redef]
                      yaml.constructor.SafeConstructor, _SpecResolver):
        def __init__(self, stream: str):
            yaml.reader.Reader.__init__(self, stream)
            yaml.scanner.Scanner.__init__(self)
            yaml.parser.Parser.__init__(self)
            yaml.constructor.SafeConstructor.__init__(self)
            _SpecResolver.__init__(self)


class YamlRefused(Exception):
    """A YAML construct a spec may not hold; ``path`` is the field it was found at."""

    def __init__(self, path: str, message: str, line: int | None = None):
        self.path, self.line = path, line
        super().__init__(f"{message} (line {line})" if line else message)


def _join(path: str, key: Any) -> str:
    if isinstance(key, int):
        return f"{path}[{key}]"
    return f"{path}.{key}" if path else str(key)


class _YamlFrame:
    """One open mapping or list of the document being read: its value so far, its field path, its
    anchor, the key waiting for its value, and its height (levels of nesting inside it)."""

    __slots__ = ("anchor", "height", "key", "key_lines", "path", "start_values", "value")

    def __init__(self, value: Any, path: str, anchor: str | None, start_values: int):
        self.value, self.path, self.anchor = value, path, anchor
        self.key: str | None = None  # a mapping's key waiting for its value
        self.key_lines: dict[str, int] = {}
        self.height = 1
        self.start_values = start_values


def _line(event: Any) -> int | None:
    mark = getattr(event, "start_mark", None)
    return mark.line + 1 if mark is not None else None


class _Builder:
    """Builds plain values from the parser's events, without recursion, checking as it goes:
    no explicit tags, only JSON types, no duplicate keys, bounded depth, values and numbers,
    and aliases counted at their expanded size (never expanded into new objects)."""

    def __init__(self, loader: Any):
        self.loader = loader
        self.stack: list[_YamlFrame] = []
        self.anchors: dict[str, tuple[Any, int, int]] = {}  # name -> (value, values, height)
        self.open_anchors: set[str] = set()
        self.values = 0
        self.documents = 0
        self.root: Any = None

    # where the parser is: the path of the value being read
    def here(self) -> str:
        if not self.stack:
            return ""
        top = self.stack[-1]
        if isinstance(top.value, list):
            return _join(top.path, len(top.value))
        return _join(top.path, top.key) if top.key is not None else top.path

    def run(self) -> Any:
        ev_types = yaml.events
        while self.loader.check_event():
            ev = self.loader.get_event()
            if isinstance(ev, ev_types.ScalarEvent):
                self.scalar(ev)
            elif isinstance(ev, (ev_types.MappingStartEvent, ev_types.SequenceStartEvent)):
                self.start(ev, {} if isinstance(ev, ev_types.MappingStartEvent) else [])
            elif isinstance(ev, (ev_types.MappingEndEvent, ev_types.SequenceEndEvent)):
                self.end()
            elif isinstance(ev, ev_types.AliasEvent):
                self.alias(ev)
            elif isinstance(ev, ev_types.DocumentStartEvent):
                self.documents += 1
                if self.documents > 1:
                    raise YamlRefused("", "a spec file holds one YAML document; found a second `---`", _line(ev))
        return self.root

    def count(self, n: int, event: Any) -> None:
        self.values += n
        if self.values > MAX_SPEC_VALUES:
            raise YamlRefused(self.here(), f"more than {MAX_SPEC_VALUES} values (aliases counted at their "
                                           "expanded size); a spec is far smaller", _line(event))

    def no_tag(self, event: Any) -> None:
        tag = getattr(event, "tag", None)
        if tag is not None:
            shown = "!!" + tag[len(_TAG):] if tag.startswith(_TAG) else tag
            raise YamlRefused(self.here(), f"explicit YAML tags ({shorten(shown, 40)}) are not allowed; "
                                           "write the plain value", _line(event))

    def waiting_for_key(self) -> bool:
        return bool(self.stack) and isinstance(self.stack[-1].value, dict) and self.stack[-1].key is None

    def scalar(self, ev: Any) -> None:
        self.no_tag(ev)
        if self.waiting_for_key():
            self.key(ev)
            return
        self.count(1, ev)
        tag = self.loader.resolve(yaml.ScalarNode, ev.value, ev.implicit)
        kind = tag[len(_TAG):] if tag.startswith(_TAG) else tag
        node = yaml.ScalarNode(tag, ev.value, ev.start_mark, ev.end_mark, ev.style)
        if kind in ("int", "float") and len(ev.value) > MAX_NUMBER_CHARS:
            raise YamlRefused(self.here(), f"a number of {len(ev.value)} characters is not accepted "
                                           f"(at most {MAX_NUMBER_CHARS})", _line(ev))
        if kind in ("int", "float"):
            digits = ev.value.lstrip("+-").replace("_", "")
            if ":" in ev.value:  # YAML 1.1 base 60: `1:30` is 90
                raise YamlRefused(self.here(), f"{shorten(ev.value, 40)!r} reads as a YAML 1.1 base-60 number; "
                                               "write the number, or quote it to make it a string", _line(ev))
            if kind == "int" and len(digits) > 1 and digits[0] == "0" and digits[1].isdigit():
                raise YamlRefused(self.here(), f"{shorten(ev.value, 40)!r} is octal in YAML 1.1 and decimal in "
                                               "YAML 1.2; write it without the leading zero", _line(ev))
        if kind == "null":
            value: Any = None
        elif kind == "bool":
            value = self.loader.construct_yaml_bool(node)
        elif kind in ("int", "float"):
            try:
                value = (self.loader.construct_yaml_int if kind == "int" else self.loader.construct_yaml_float)(node)
            except (ValueError, OverflowError):  # `0x_`: the resolver's pattern, not a number
                raise YamlRefused(self.here(), f"{shorten(ev.value, 40)!r} is not a valid number", _line(ev)) from None
            if value != value:
                raise YamlRefused(self.here(), "NaN is never a valid value", _line(ev))
        elif kind == "timestamp":
            raise YamlRefused(self.here(), f"{shorten(ev.value, 40)!r} reads as a YAML date/time, which a "
                                           "spec cannot hold; quote it to make it a string", _line(ev))
        else:  # str, and PyYAML's "value" tag for a lone `=`
            value = ev.value
        if ev.anchor is not None:
            self.anchors[ev.anchor] = (value, 1, 0)
        self.add(value, 0, ev)

    def key(self, ev: Any) -> None:
        top = self.stack[-1]
        tag = self.loader.resolve(yaml.ScalarNode, ev.value, ev.implicit)
        if tag == _TAG + "merge":
            raise YamlRefused(top.path, "merge keys (<<) are not supported; write the keys out", _line(ev))
        key = ev.value  # keys are strings, as in JSON: `on:` and `1:` are the keys "on" and "1"
        line = _line(ev) or 0
        if key in top.key_lines:
            raise YamlRefused(_join(top.path, key), f"duplicate key {shorten(key, 60)!r} on lines "
                                                     f"{top.key_lines[key]} and {line}; a key may appear once")
        top.key_lines[key] = line
        top.key = key

    def start(self, ev: Any, value: Any) -> None:
        self.no_tag(ev)
        if self.waiting_for_key():
            raise YamlRefused(self.stack[-1].path, "a key must be a plain string, not a list or mapping", _line(ev))
        self.count(1, ev)
        if len(self.stack) + 1 > MAX_SPEC_DEPTH:
            raise YamlRefused(self.here(), f"nested deeper than {MAX_SPEC_DEPTH} levels", _line(ev))
        anchor = getattr(ev, "anchor", None)
        frame = _YamlFrame(value, self.here(), anchor, self.values - 1)
        if anchor is not None:
            self.open_anchors.add(anchor)
        self.stack.append(frame)

    def end(self) -> None:
        frame = self.stack.pop()
        if frame.anchor is not None:
            self.open_anchors.discard(frame.anchor)
            self.anchors[frame.anchor] = (frame.value, self.values - frame.start_values, frame.height)
        self.add(frame.value, frame.height, None)

    def alias(self, ev: Any) -> None:
        name = ev.anchor
        if self.waiting_for_key():
            raise YamlRefused(self.stack[-1].path, "a key must be a plain string, not an alias", _line(ev))
        if name in self.open_anchors:
            raise YamlRefused(self.here(), f"alias *{shorten(name, 40)} refers to the value that holds it "
                                           "(a self-referencing alias)", _line(ev))
        if name not in self.anchors:
            raise YamlRefused(self.here(), f"alias *{shorten(name, 40)} has no anchor &{shorten(name, 40)} "
                                           "before it", _line(ev))
        value, values, height = self.anchors[name]
        self.count(values, ev)
        if len(self.stack) + height > MAX_SPEC_DEPTH:
            raise YamlRefused(self.here(), f"nested deeper than {MAX_SPEC_DEPTH} levels (through alias "
                                           f"*{shorten(name, 40)})", _line(ev))
        self.add(value, height, ev)

    def add(self, value: Any, height: int, ev: Any) -> None:
        if not self.stack:
            self.root = value
            return
        top = self.stack[-1]
        top.height = max(top.height, height + 1)
        if isinstance(top.value, list):
            top.value.append(value)
        else:
            top.value[top.key] = value
            top.key = None


def parse_yaml(text: str) -> Any:
    """Plain values (dict, list, str, int, float, bool, None) from YAML text.

    Raises :class:`YamlRefused` (with the field path) for what a spec may not hold, and
    ``yaml.YAMLError`` for a syntax error.
    """
    loader = _SpecLoader(text)
    builder = _Builder(loader)
    try:
        return builder.run()
    except yaml.MarkedYAMLError as err:
        err.semx_path = builder.here()  # type: ignore[attr-defined]
        raise
    finally:
        loader.dispose()


def _os_message(err: OSError) -> str:
    if err.errno == errno.ENAMETOOLONG:
        return "file name too long"
    return err.strerror or type(err).__name__


def read_yaml(path: str | Path) -> Any:
    """Read a YAML spec file with :func:`parse_yaml`; every failure is a :class:`SpecError`
    naming the file (and the field where one is known)."""
    p = Path(path)
    src = str(p)
    try:
        if not p.exists():
            raise SpecError([Problem(src, "", "no such file")])
        if p.is_dir():
            raise SpecError([Problem(src, "", "is a folder, not a YAML file")])
        with open(p, "rb") as fh:
            raw = fh.read(MAX_SPEC_BYTES + 1)
    except OSError as err:
        raise SpecError([Problem(src, "", f"cannot read: {_os_message(err)}")]) from None
    if len(raw) > MAX_SPEC_BYTES:
        raise SpecError([Problem(src, "", f"larger than {MAX_SPEC_BYTES // 1024} KiB; a spec is a few kB")])
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as err:
        raise SpecError([Problem(src, "", f"cannot read: not UTF-8 text (byte {err.start})")]) from None
    return parse_text(text, src)


def parse_text(text: str, source: str) -> Any:
    """:func:`parse_yaml` with its failures as a :class:`SpecError` naming ``source``."""
    try:
        return parse_yaml(text)
    except YamlRefused as err:
        raise SpecError([Problem(source, err.path, str(err))]) from None
    except yaml.MarkedYAMLError as err:
        mark = err.problem_mark
        where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark else ""
        problem = err.problem or str(err).splitlines()[0]
        if "maximum nesting depth" in problem:  # libyaml's own limit (1000), met while reading ahead
            problem = f"nested deeper than {MAX_SPEC_DEPTH} levels"
        raise SpecError([Problem(source, getattr(err, "semx_path", ""), f"invalid YAML: {where}{problem}")]) from None
    except yaml.YAMLError as err:  # the reader: a character YAML does not allow
        position = getattr(err, "position", None)
        what = f"character {position + 1}: " if isinstance(position, int) else ""
        reason = getattr(err, "reason", None) or str(err).splitlines()[0]
        raise SpecError([Problem(source, "", f"invalid YAML: {what}{reason}")]) from None


def dump_yaml(data: Any) -> str:
    """Plain values as YAML that :func:`parse_yaml` reads back the same (keys in their order)."""
    return yaml.dump(data, Dumper=_SpecDumper, sort_keys=False, allow_unicode=True)
