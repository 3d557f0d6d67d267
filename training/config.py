"""Command-line options generated from a config dataclass, so that defaults and choices exist once.

A field is an option when its ``metadata`` has ``help`` (write it with :func:`option`); its name
``n_envs`` gives ``--n-envs`` (``metadata["flag"]`` overrides the spelling), its type the
option's ``type`` (``tuple[int, ...]`` or ``list[int]``: ``nargs="+"``), its default the default.
A bool that defaults to False is ``--x`` (store_true), one that defaults to True ``--no-x``
(store_false). Every other key of ``metadata`` (``choices``, ``metavar``, ``nargs``, ``action``)
goes to :meth:`argparse.ArgumentParser.add_argument` as it is. Values are checked in the
config's ``__post_init__`` (a :class:`ValueError` naming the option; the CLI exits with 2): an
integer option given a range (``option(..., lo=1)``) by :class:`Checked`'s, the others by the
config's own.
An option's ``help`` documents its field: a config's Attributes section holds the other fields
and what a help leaves out.

:func:`command` adds a sub-command whose config is imported only when that sub-command is
parsed (``hfm --help`` and the other commands do not import torch or casadi for it).
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import importlib
import math
import types
import typing
from typing import Any

#: keys of a field's metadata that are not add_argument's
_OWN = ("flag", "range")


def option(
    default: Any = dataclasses.MISSING, help: str = "", lo: int | None = None, hi: float = math.inf, **argparse_kw: Any
) -> Any:
    """A dataclass field that is also a command-line option (``help`` may use ``%(default)s``).

    With ``lo``, the option is an integer in ``[lo, hi]`` (None allowed), checked by :class:`Checked`.

    Examples
    --------
    >>> @dataclasses.dataclass
    ... class C:
    ...     n: int = option(3, "count (default %(default)s)")
    >>> C().n
    3
    """
    bounds = {} if lo is None else {"range": (lo, hi)}
    return dataclasses.field(default=default, metadata={"help": help, **bounds, **argparse_kw})


def _base(hint: Any) -> tuple[Any, bool]:
    """The element type of a hint and whether it is a sequence: ``tuple[int, ...] | None`` -> (int, True)."""
    if typing.get_origin(hint) in (typing.Union, types.UnionType):
        hint = next(a for a in typing.get_args(hint) if a is not type(None))
    if typing.get_origin(hint) in (tuple, list):
        return typing.get_args(hint)[0], True
    return hint, False


def add_options(parser: argparse.ArgumentParser, config: type, track_given: bool = False) -> None:
    """Add an option to ``parser`` for each option field of the dataclass ``config``.

    With ``track_given``, each option given on the command line is also added to the parsed
    namespace's ``given`` set (a preset may then fill in the others).
    """
    hints = typing.get_type_hints(config)
    for f in dataclasses.fields(config):
        if "help" not in f.metadata:
            continue
        kw = {k: v for k, v in f.metadata.items() if k not in _OWN}
        kind, many = _base(hints[f.name])
        flag = f"--{f.name.replace('_', '-')}"
        if kind is bool:
            flag = f"--no-{f.name.replace('_', '-')}" if f.default else flag
            kw.update(action="store_false" if f.default else "store_true")
        else:
            kw.setdefault("type", kind if kind in (int, float) else str)
            if many and "action" not in kw:
                kw.setdefault("nargs", "+")
        if track_given:
            kw.update(action=_Given, **({"nargs": 0, "const": not f.default} if kind is bool else {}))
        if f.default is not dataclasses.MISSING:
            kw["default"] = list(f.default) if many and f.default is not None else f.default  # argparse appends
        parser.add_argument(f.metadata.get("flag", flag), dest=f.name, **kw)


def from_args(config: type, args: argparse.Namespace, **overrides: Any) -> Any:
    """The ``config`` of a parsed command line (its lists as tuples), with ``overrides``."""
    values = {f.name: getattr(args, f.name) for f in dataclasses.fields(config) if hasattr(args, f.name)}
    return config(**{**{k: tuple(v) if isinstance(v, list) else v for k, v in values.items()}, **overrides})


def check_range(config: Any, *names: str, lo: int = 1, hi: float = math.inf) -> None:
    """Refuse (ValueError naming the option, the range and the value) an integer field outside ``[lo, hi]``.

    Examples
    --------
    >>> check_range(argparse.Namespace(n=0), "n")
    Traceback (most recent call last):
    ...
    ValueError: --n must be an integer in [1, inf); got 0
    """
    for name in names:
        value = getattr(config, name)
        if value is not None and not lo <= value <= hi:
            top = "inf)" if hi == math.inf else f"{hi}]"
            raise ValueError(f"--{name.replace('_', '-')} must be an integer in [{lo}, {top}; got {value}")


class Checked:
    """Base of a config dataclass: its ``__post_init__`` checks every option given a range by :func:`option`."""

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):  # type: ignore[arg-type]
            if "range" in f.metadata:
                lo, hi = f.metadata["range"]
                check_range(self, f.name, lo=lo, hi=hi)


class _Given(argparse.Action):
    """Store an option's value and note that it was given."""

    def __call__(self, parser: Any, namespace: Any, values: Any, option_string: Any = None) -> None:
        setattr(namespace, self.dest, self.const if self.nargs == 0 else values)
        namespace.given = {*getattr(namespace, "given", ()), self.dest}


def widths(text: str) -> tuple[int, ...]:
    """Comma-separated layer widths, each at least 1: ``"128,128"`` -> ``(128, 128)`` (an option's ``type``).

    Examples
    --------
    >>> widths("256,64")
    (256, 64)
    """
    try:
        out = tuple(int(h) for h in text.split(","))
    except ValueError:
        out = ()
    if not out or min(out) < 1:
        raise argparse.ArgumentTypeError(f"must be comma-separated widths >= 1; got {text!r}")
    return out


def load(path: str) -> Any:
    """The object at ``"package.module:name"``."""
    module, name = path.split(":")
    return getattr(importlib.import_module(module), name)


class ConfigParser(argparse.ArgumentParser):
    """A sub-command's parser whose options come from ``config`` (``"module:Class"``), added when it first parses."""

    def __init__(self, *args: Any, config: str | None = None, track_given: bool = False, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._config, self._track_given = config, track_given

    def add_config_options(self) -> None:
        """Add the config's options now (else when the parser first parses; once)."""
        if self._config is not None:
            config, self._config = self._config, None
            add_options(self, load(config), self._track_given)

    def parse_known_args(self, args: Any = None, namespace: Any = None) -> Any:
        self.add_config_options()
        return super().parse_known_args(args, namespace)


def _run(config: str, run: str, args: argparse.Namespace) -> int:
    load(run)(from_args(load(config), args))
    return 0


def command(
    sub: argparse._SubParsersAction, name: str, help: str, config: str, run: str | None = None, **kwargs: Any
) -> argparse.ArgumentParser:
    """Add the sub-command ``name`` (``sub`` made with ``parser_class=ConfigParser``) with the options of ``config``.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The sub-parsers to add to.
    name, help : str
        The sub-command and its one-line description.
    config : str
        ``"module:Class"``, the config dataclass (imported when the sub-command is parsed).
    run : str, optional
        ``"module:function"``, called on the config; the command exits with 0. None: the caller
        sets ``func``.
    **kwargs
        More keyword arguments of :class:`ConfigParser` (``track_given``, ``description``).
    """
    p = sub.add_parser(name, help=help, config=config, **kwargs)
    if run is not None:
        p.set_defaults(func=functools.partial(_run, config, run))
    return p
