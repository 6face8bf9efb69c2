"""Command-line options that set a dataclass field, with the dataclass as the one default.

Such an option defaults to None, and the command passes on only the options given (`given`),
so that the field's own default holds where one is left out. Its --help shows that default,
read from the dataclass only when the help is printed: the dataclasses live in modules that
import torch, which `padai`'s other commands must not wait for.

    field_option(p, '--epochs', owner='padai.learning.predictor_training:TrainConfig.epochs',
                 type=int, help='passes over the training split')
    TrainConfig(**given(args, 'epochs', 'seed'))
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib
from collections.abc import Callable, Iterable
from typing import Any


def field_default(owner: str) -> Any:
    """The default of the dataclass field `owner`, 'package.module:Class.field'."""
    module, _, path = owner.partition(':')
    cls_name, _, name = path.partition('.')
    cls = getattr(importlib.import_module(module), cls_name)
    f = {f.name: f for f in dataclasses.fields(cls)}[name]
    if f.default is not dataclasses.MISSING:
        return f.default
    if f.default_factory is not dataclasses.MISSING:
        return f.default_factory()
    raise ValueError(f'{owner}: the field has no default')


class Deferred:
    """A value of a help text computed when the help is printed: argparse fills `%(name)s`
    in an option's help from the option's attributes, `str()` of each."""

    def __init__(self, compute: Callable[[], Any]):
        self.compute = compute

    def __str__(self) -> str:
        return str(self.compute())


def defer(action: argparse.Action, name: str, compute: Callable[[], Any]) -> argparse.Action:
    """Let `%(name)s` in the help of `action` say what `compute()` returns, at --help time."""
    setattr(action, name, Deferred(compute))
    return action


def seeds_text(seeds: Iterable[int]) -> str:
    """Seeds as `padai.learning.prediction_data.parse_seeds` reads them: (0, 1, 2, 7) ->
    '0:3,7'."""
    parts, run = [], []
    for seed in seeds:
        if run and seed != run[-1] + 1:
            parts.append(_run_text(run))
            run = []
        run.append(seed)
    if run:
        parts.append(_run_text(run))
    return ','.join(parts)


def _run_text(run: list[int]) -> str:
    return str(run[0]) if len(run) == 1 else f'{run[0]}:{run[-1] + 1}'


def value_text(value: Any) -> str:
    """How --help shows a default: a tuple of strings comma-separated, as they are given."""
    if isinstance(value, tuple) and all(isinstance(v, str) for v in value):
        return ','.join(value) if value else "''"
    return str(value)


def field_option(parser: argparse.ArgumentParser | argparse._ArgumentGroup, *flags: str,
                 owner: str, help: str,  # noqa: A002 (argparse's name)
                 show: Callable[[Any], str] = value_text, **kwargs: Any) -> argparse.Action:
    """An option setting the dataclass field `owner` ('package.module:Class.field'): default
    None (`given` leaves it out, so the field's default holds), the help ending in
    '(default: <the field's default>)', `show` formatting it."""
    action = parser.add_argument(*flags, default=None, help=f'{help} (default: %(field_default)s)',
                                 **kwargs)
    return defer(action, 'field_default', lambda: show(field_default(owner)))


def given(args: argparse.Namespace, *dests: str, **renamed: str) -> dict[str, Any]:
    """The options among `dests` (and `field=dest` in `renamed`) that were given (not None), by
    field name: keyword arguments for the dataclass, which keeps its defaults for the others."""
    pairs = [(d, d) for d in dests] + list(renamed.items())
    return {f: getattr(args, d) for f, d in pairs if getattr(args, d) is not None}
