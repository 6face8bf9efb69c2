"""Strict reading of YAML mappings into typed values, with errors that name file and key.

Every error is one line: `<file>: <key.path>: expected <what>, got <value>`, the value quoted
in at most QUOTE_LIMIT characters. A YAML file is read in bounded time and memory: nesting
deeper than MAX_DEPTH, more than MAX_VALUES values once its aliases are expanded (the "billion
laughs"), an alias inside its own anchor and a key given twice in one mapping are refused
where they are found, with the line and column.
"""

from __future__ import annotations

import dataclasses
import enum
import math
import reprlib
import typing
from pathlib import Path
from typing import Any, Callable, TypeVar

import yaml

QUOTE_LIMIT = 80  # characters of a value that an error message quotes
MAX_DEPTH = 32  # nesting levels of a YAML file (the shipped files use 6)
MAX_VALUES = 100_000  # values of a YAML file, aliases expanded (the shipped files hold < 1000)


class ConfigError(ValueError):
    """A configuration file is missing a key, has a wrong type or value, or an unknown key."""


_SHORT = reprlib.Repr()  # walks at most a few levels and items of a value, however big
_SHORT.maxlevel, _SHORT.maxlist, _SHORT.maxtuple, _SHORT.maxdict = 3, 6, 6, 4
_SHORT.maxstring = _SHORT.maxother = _SHORT.maxlong = QUOTE_LIMIT


def clip(text: str, limit: int = QUOTE_LIMIT) -> str:
    """`text` on one line, cut to `limit` characters ('...' marks a cut)."""
    text = ' '.join(str(text).split())
    return text if len(text) <= limit else text[:limit - 3] + '...'


def quote(value: Any, limit: int = QUOTE_LIMIT) -> str:
    """The repr of a value for an error message: one line of at most `limit` characters,
    made without walking more than a few levels and items of it."""
    try:
        return clip(_SHORT.repr(value), limit)
    except ValueError:  # an int of more digits than Python writes out
        return f'<{type(value).__name__}>'


def read_text(path: Path) -> str:
    """A configuration or results file's text (UTF-8); an unreadable file is a ConfigError."""
    try:
        return Path(path).read_text(encoding='utf-8')
    except OSError as err:
        raise ConfigError(f'{path}: cannot read: {err.strerror}') from None
    except UnicodeDecodeError as err:
        raise ConfigError(f'{path}: not UTF-8 text (byte {err.start}: {err.reason})') from None


class _Loader(yaml.SafeLoader):
    """`yaml.safe_load`'s loader with the bounds of the module docstring, checked while the
    file is composed (before any value is built), so that every refusal names its key."""

    def __init__(self, text: str, file: Path):
        super().__init__(text)
        self.file = file
        self.steps: list[str] = []  # where the node being composed lies: '.key' or '[i]'
        self.values: dict[int, int] = {}  # id(node) -> values in it, aliases expanded
        self.open_anchors: set[str] = set()  # anchors of the nodes being composed

    def refuse(self, problem: str, mark: yaml.Mark) -> None:
        key = clip(''.join(self.steps).lstrip('.'), 2 * QUOTE_LIMIT) or '<top>'
        raise ConfigError(f'{self.file}: {key}: {problem} (line {mark.line + 1}, column '
                          f'{mark.column + 1})')

    def compose_node(self, parent: yaml.Node | None, index: Any) -> yaml.Node:
        event = self.peek_event()
        if isinstance(event, yaml.AliasEvent):
            if event.anchor in self.open_anchors:
                self.refuse(f'alias *{clip(event.anchor)} inside its own anchor (a value that '
                            'holds itself)', event.start_mark)
            return super().compose_node(parent, index)
        step = (f'[{index}]' if isinstance(index, int) else
                f'.{clip(index.value)}' if isinstance(index, yaml.ScalarNode) else '')
        self.steps.append(step)
        if len(self.steps) > MAX_DEPTH:
            self.refuse(f'nested deeper than {MAX_DEPTH} levels', event.start_mark)
        if event.anchor is not None:
            self.open_anchors.add(event.anchor)
        node = super().compose_node(parent, index)
        self.open_anchors.discard(event.anchor)
        if isinstance(node, yaml.MappingNode):
            children = [n for pair in node.value for n in pair]
        else:
            children = node.value if isinstance(node, yaml.SequenceNode) else []
        # An alias adds its anchor's count again: counted, not built, so a billion laughs
        # stops here at the first node over the bound.
        count = 1 + sum(self.values[id(child)] for child in children)
        if count > MAX_VALUES:
            self.refuse(f'more than {MAX_VALUES} values with its aliases expanded',
                        node.start_mark)
        self.values[id(node)] = count
        self.steps.pop()
        return node

    def compose_mapping_node(self, anchor: str | None) -> yaml.MappingNode:
        node = super().compose_mapping_node(anchor)
        first: dict[Any, yaml.Node] = {}
        for key, _ in node.value:
            # Keys merged in with `<<` may be overridden; keys written out may not.
            if not isinstance(key, yaml.ScalarNode) or key.tag == 'tag:yaml.org,2002:merge':
                continue
            name = self.construct_object(key)
            seen = first.setdefault(name, key)
            if seen is not key:
                self.steps.append(f'.{clip(str(name))}')
                self.refuse(f'key given twice, first on line {seen.start_mark.line + 1}',
                            key.start_mark)
        return node


def load_yaml(path: Path) -> dict:
    """Read a YAML file that must hold a mapping (safe_load's types, the module's bounds)."""
    loader = _Loader(read_text(path), path)
    try:
        data = loader.get_single_data()
    except ConfigError:
        raise
    except yaml.MarkedYAMLError as err:
        mark = err.problem_mark or err.context_mark
        where = f'line {mark.line + 1}, column {mark.column + 1}: ' if mark else ''
        problem = clip(err.problem or err.context, 2 * QUOTE_LIMIT)
        if err.problem and err.context and err.context_mark:  # where the broken part began
            problem += (f' ({err.context} from line {err.context_mark.line + 1}, column '
                        f'{err.context_mark.column + 1})')
        raise ConfigError(f'{path}: {where}not valid YAML: {problem}') from None
    except (yaml.YAMLError, ValueError) as err:  # a bad character; an int of 5000 digits
        raise ConfigError(f'{path}: not valid YAML: {clip(err, 2 * QUOTE_LIMIT)}') from None
    finally:
        loader.dispose()
    if not isinstance(data, dict):
        raise ConfigError(f'{path}: expected a mapping at the top level, '
                          f'got {type(data).__name__}')
    return data


_MISSING = object()


class Reader:
    """Reads one mapping; `done()` rejects keys nobody asked for."""

    def __init__(self, file: Path | str, data: Any, path: str = ''):
        self.file, self.path = str(file), path
        if not isinstance(data, dict):
            self.fail(path or '<top>', 'a mapping', data)
        self.data = data
        self.used: set[str] = set()

    def fail(self, key: str, expected: str, got: Any) -> None:
        raise ConfigError(f'{self.file}: {key}: expected {expected}, got {quote(got)}')

    def key(self, name: str) -> str:
        name = clip(name)  # a key from the file may be long
        return f'{self.path}.{name}' if self.path else name

    def raw(self, name: str, default: Any = _MISSING) -> Any:
        self.used.add(name)
        if name not in self.data:
            if default is _MISSING:
                raise ConfigError(f'{self.file}: {self.key(name)}: missing (required)')
            return default
        return self.data[name]

    def child(self, name: str, default: Any = _MISSING) -> 'Reader':
        return Reader(self.file, self.raw(name, default), self.key(name))

    def items(self, name: str, default: Any = _MISSING) -> list['Reader']:
        value = self.raw(name, default)
        if not isinstance(value, list):
            self.fail(self.key(name), 'a list', value)
        return [Reader(self.file, v, f'{self.key(name)}[{i}]') for i, v in enumerate(value)]

    def number(self, name: str, default: Any = _MISSING, lo: float = -math.inf,
               hi: float = math.inf) -> float:
        value = self.raw(name, default)
        return self._number(self.key(name), value, lo, hi)

    def _number(self, key: str, value: Any, lo: float, hi: float) -> float:
        if not _finite(value) or not lo <= value <= hi:
            self.fail(key, f'a number in [{lo}, {hi}]', value)
        return float(value)

    def integer(self, name: str, default: Any = _MISSING, lo: int = 0,
                hi: float = math.inf) -> int:
        """An integer (no float, however round) in [lo, hi]."""
        value = self.raw(name, default)
        if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
            span = f'>= {lo}' if hi == math.inf else f'in [{lo}, {hi}]'
            self.fail(self.key(name), f'an integer {span}', value)
        return value

    def range(self, name: str, default: Any = _MISSING, lo: float = -math.inf,
              hi: float = math.inf) -> tuple[float, float]:
        """A number or a [low, high] pair, both within [lo, hi]."""
        value = self.raw(name, default)
        key = self.key(name)
        if isinstance(value, list):
            if len(value) != 2:
                self.fail(key, 'a number or a [low, high] pair', value)
            a, b = (self._number(key, v, lo, hi) for v in value)
            if a > b:
                self.fail(key, 'low <= high', value)
            return a, b
        v = self._number(key, value, lo, hi)
        return v, v

    def string(self, name: str, default: Any = _MISSING,
               choices: tuple[str, ...] | None = None) -> str:
        value = self.raw(name, default)
        if not isinstance(value, str):
            self.fail(self.key(name), 'a string', value)
        if choices is not None and value not in choices:
            self.fail(self.key(name), f'one of {", ".join(choices)}', value)
        return value

    def boolean(self, name: str, default: Any = _MISSING) -> bool:
        value = self.raw(name, default)
        if not isinstance(value, bool):
            self.fail(self.key(name), 'true or false', value)
        return value

    def strings(self, name: str, default: Any = _MISSING) -> tuple[str, ...]:
        value = self.raw(name, default)
        if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
            self.fail(self.key(name), 'a list of strings', value)
        return tuple(value)

    def points(self, name: str, min_count: int = 2,
               limit_m: float = math.inf) -> tuple[tuple[float, float], ...]:
        """At least `min_count` [x, y] points [m], every coordinate within +-`limit_m`."""
        value = self.raw(name)
        key = self.key(name)
        if not isinstance(value, list) or len(value) < min_count:
            self.fail(key, f'a list of at least {min_count} [x, y] points', value)
        for i, p in enumerate(value):
            if not isinstance(p, list) or len(p) != 2 or not all(_finite(c) for c in p):
                self.fail(f'{key}[{i}]', 'an [x, y] point of two numbers', p)
            if not all(abs(c) <= limit_m for c in p):
                self.fail(f'{key}[{i}]', f'coordinates within +-{limit_m:g} m', p)
        return tuple((float(p[0]), float(p[1])) for p in value)

    def done(self) -> None:
        unknown = sorted(set(self.data) - self.used, key=str)  # keys need not be strings
        if unknown:
            raise ConfigError(f'{self.file}: {self.key(unknown[0])}: unknown key '
                              f'(known: {", ".join(sorted(self.used))})')


def _finite(value: Any) -> bool:
    """A finite int or float (a bool is no number here)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return False
    try:
        return math.isfinite(value)
    except OverflowError:  # an int beyond the floats
        return False


def read_each(readers: list[Reader], fn: Callable[[Reader], Any]) -> tuple:
    """Apply `fn` to each reader and check that each one consumed all its keys."""
    out = []
    for r in readers:
        out.append(fn(r))
        r.done()
    return tuple(out)


# -- dataclasses <-> plain data (checkpoints, results) ------------------------------------------
def to_plain(value: Any) -> Any:
    """Dataclasses, tuples, paths and enums -> dicts, lists, strings, so that the weights-only
    unpickler takes them; other unknown objects become their repr."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: to_plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, dict):
        return {str(k): to_plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [to_plain(v) for v in value]
    if isinstance(value, enum.Enum):
        return value.name.lower()
    if isinstance(value, Path):
        return str(value)
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    return repr(value)


T = TypeVar('T')
# Field types that `from_plain` checks: the plain types that stand for them, and their names.
_PLAIN_TYPES = {bool: (bool, 'true or false'), int: (int, 'an integer'),
                float: ((int, float), 'a number'), str: (str, 'a string'),
                tuple: (tuple, 'a list')}


def from_plain(cls: type[T], data: Any, key: str = '') -> T:
    """The inverse of `to_plain` for a dataclass: nested dataclass fields are rebuilt and lists
    become tuples where the field is a tuple. ValueError, naming the field by its path from
    `key`, for an unknown field, a value of the wrong type where the field is a bool, int,
    float, str, tuple or dataclass, or a value the dataclass refuses."""
    if not isinstance(data, dict):
        raise ValueError(f'{key or cls.__name__}: expected a mapping of {cls.__name__} fields, '
                         f'got {quote(data)}')
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - names, key=str)
    if unknown:
        raise ValueError(f'{key or cls.__name__}: unknown fields {quote(unknown)} (known: '
                         f'{", ".join(sorted(names))})')
    kwargs = {}
    for name, value in data.items():
        hint, field = hints[name], f'{key}.{name}' if key else name
        if dataclasses.is_dataclass(hint) and not isinstance(value, hint):
            value = from_plain(hint, value, field)
        elif typing.get_origin(hint) is tuple and isinstance(value, list):
            value = tuple(value)
        expected = _PLAIN_TYPES.get(typing.get_origin(hint) or hint)
        if expected is not None and (not isinstance(value, expected[0]) or (
                isinstance(value, bool) and hint is not bool)):
            raise ValueError(f'{field}: expected {expected[1]}, got {quote(value)}')
        kwargs[name] = value
    try:
        return cls(**kwargs)
    except (TypeError, ValueError) as err:  # a check of the dataclass (__post_init__)
        raise ValueError(f'{key or cls.__name__}: {clip(err, 2 * QUOTE_LIMIT)}') from None
