"""Strict reading of YAML mappings into typed values, with errors that name file and key.

Every error is one line: `<file>: <key.path>: expected <what>, got <value>`.
"""

from __future__ import annotations

import dataclasses
import enum
import math
import typing
from pathlib import Path
from typing import Any, Callable, TypeVar

import yaml


class ConfigError(ValueError):
    """A configuration file is missing a key, has a wrong type or value, or an unknown key."""


def read_text(path: Path) -> str:
    """A configuration or results file's text; an unreadable file is a ConfigError."""
    try:
        return Path(path).read_text()
    except OSError as err:
        raise ConfigError(f'{path}: cannot read: {err.strerror}') from None


def load_yaml(path: Path) -> dict:
    """Read a YAML file that must hold a mapping."""
    text = read_text(path)
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as err:
        raise ConfigError(f'{path}: not valid YAML: {str(err).splitlines()[0]}') from None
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
        raise ConfigError(f'{self.file}: {key}: expected {expected}, got {got!r}')

    def key(self, name: str) -> str:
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
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(
                value):
            self.fail(key, f'a number in [{lo}, {hi}]', value)
        if not lo <= value <= hi:
            self.fail(key, f'a number in [{lo}, {hi}]', value)
        return float(value)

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

    def points(self, name: str, min_count: int = 2) -> tuple[tuple[float, float], ...]:
        value = self.raw(name)
        key = self.key(name)
        ok = isinstance(value, list) and len(value) >= min_count and all(
            isinstance(p, list) and len(p) == 2 and all(
                isinstance(c, (int, float)) and not isinstance(c, bool) and math.isfinite(c)
                for c in p) for p in value)
        if not ok:
            self.fail(key, f'a list of at least {min_count} [x, y] points', value)
        return tuple((float(p[0]), float(p[1])) for p in value)

    def done(self) -> None:
        unknown = sorted(set(self.data) - self.used)
        if unknown:
            raise ConfigError(f'{self.file}: {self.key(unknown[0])}: unknown key '
                              f'(known: {", ".join(sorted(self.used))})')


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


def from_plain(cls: type[T], data: dict) -> T:
    """The inverse of `to_plain` for a dataclass: nested dataclass fields are rebuilt and lists
    become tuples where the field is a tuple; unknown keys raise ValueError."""
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - names)
    if unknown:
        raise ValueError(f'{cls.__name__}: unknown fields {unknown}')
    kwargs = {}
    for name, value in data.items():
        hint = hints[name]
        if dataclasses.is_dataclass(hint) and isinstance(value, dict):
            value = from_plain(hint, value)
        elif isinstance(value, list) and typing.get_origin(hint) is tuple:
            value = tuple(value)
        kwargs[name] = value
    return cls(**kwargs)
