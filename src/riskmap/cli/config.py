"""The config system of `riskmap`: a command's settings are one object composed of the
components' frozen dataclasses, parsed by jsonargparse.

``config_parser(prog, description)`` is a jsonargparse parser with ``--config FILE.yaml``; a
command adds its dataclasses (``add_dataclass``), so every field is a dotted flag
(``--mppi.num_samples 4096 --model.hidden 64``) whose ``--help`` line is the field's docstring
and default. The order on the command line decides: a flag after ``--config`` overrides the
file. ``LegacyFlag`` keeps the flags the README documented before (``--ensemble 16``,
``--batch-size``) working as aliases of the fields.
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, fields, is_dataclass
from pathlib import Path
from typing import Any, get_type_hints

import jsonargparse

jsonargparse.set_parsing_settings(docstring_parse_attribute_docstrings=True)


class _HelpFormatter(argparse.RawDescriptionHelpFormatter, jsonargparse.DefaultHelpFormatter):
    """jsonargparse's help (each field's docstring, type and default), epilog kept as written."""


def config_parser(prog: str, description: str, epilog: str = "") -> jsonargparse.ArgumentParser:
    """A parser with ``--config`` (a YAML file of the command's config, e.g. a run's
    config.yaml) and ``--print_config`` (the resolved config, as YAML, then exit)."""
    parser = jsonargparse.ArgumentParser(
        prog=prog,
        description=description,
        epilog=epilog,
        formatter_class=_HelpFormatter,
        exit_on_error=True,
    )
    parser.add_argument(
        "--config",
        action=jsonargparse.ActionConfigFile,
        help="a YAML file of this command's settings (a run's config.yaml); flags after it "
        "override it",
    )
    return parser


def add_dataclass(
    parser: jsonargparse.ArgumentParser, cls: type, nested_key: str | None, default: Any = None
) -> None:
    """Every field of dataclass ``cls`` as a flag (``--<nested_key>.<field>``, or ``--<field>``
    for ``nested_key=None``), nested dataclasses as dotted groups; ``default``: an instance
    (a preset) whose values are the defaults."""
    parser.add_class_arguments(cls, nested_key=nested_key, fail_untyped=True, sub_configs=True)
    if default is not None:
        prefix = f"{nested_key}." if nested_key else ""
        parser.set_defaults({f"{prefix}{k}": v for k, v in _flat(default).items()})


def build_dataclass(cls: type, values: Any) -> Any:
    """An instance of ``cls`` from a parsed (and instantiated) namespace holding its fields; a
    field typed ``Path`` given as text becomes a ``Path``."""
    hints = get_type_hints(cls)
    kwargs: dict[str, Any] = {}
    for f in fields(cls):
        value = values[f.name]
        kwargs[f.name] = Path(value) if hints[f.name] is Path and isinstance(value, str) else value
    return cls(**kwargs)


def request_parser(
    cls: type,
    prog: str,
    description: str,
    positional: Mapping[str, str] | None = None,
    reals: Mapping[str, str] | None = None,
) -> jsonargparse.ArgumentParser:
    """A command's parser: ``--config`` and every field of the frozen request dataclass
    ``cls`` as a flag (its docstring and default in ``--help``), except the fields named in
    ``positional`` (name -> help line), which stay positional arguments, in that order, and
    those in ``reals`` (name -> help line): ``float | None`` fields (default None) read by
    ``real_number``, so that ``nan`` and ``inf`` reach the command's own check."""
    positional, reals = dict(positional or {}), dict(reals or {})
    parser = config_parser(prog, description)
    for name, help_line in positional.items():
        parser.add_argument(name, type=str, help=help_line)
    for name, help_line in reals.items():
        parser.add_argument(f"--{name}", type=real_number, default=None, help=help_line)
    skip = set(positional) | set(reals)
    parser.add_class_arguments(cls, nested_key=None, fail_untyped=True, skip=skip)
    return parser


def parse_request(
    cls: type,
    parser: jsonargparse.ArgumentParser,
    argv: Sequence[str],
    legacy: Sequence[LegacyFlag] = (),
) -> Any:
    """The ``cls`` instance of a command's arguments (``--a-b`` read as ``--a_b``; ``legacy``
    flags translated; a field typed ``Path`` is a ``Path``); a bad flag exits 2 with the
    parser's message."""
    translated, _ = translate_legacy(parser.prog or "riskmap", argv, legacy)
    return build_dataclass(cls, parser.instantiate(parser.parse_args(translated)))


def _flat(instance: Any, prefix: str = "") -> dict[str, Any]:
    """``{"a.b": value}`` for every leaf field of a dataclass instance."""
    flat: dict[str, Any] = {}
    for f in fields(instance):
        value = getattr(instance, f.name)
        if is_dataclass(value) and not isinstance(value, type):
            flat |= _flat(value, f"{prefix}{f.name}.")
        else:
            flat[f"{prefix}{f.name}"] = value
    return flat


@dataclass(frozen=True)
class LegacyFlag:
    """A flag of the argparse CLI kept as an alias of a config field."""

    flag: str
    """As typed (``--ensemble``)."""
    field: str
    """The dotted field it sets (``model.members``)."""
    type: Callable[[str], Any] = str
    """Parses the value (argparse's usage error for a bad one, as before)."""
    choices: Sequence[str] | None = None
    """Allowed values, if a fixed set."""
    convert: Callable[[Any], str] = str
    """The parsed value -> the field's command-line text."""
    applies: Callable[[str], bool] | None = None
    """Whether a value is this alias's (else the flag passes through: ``--model FILE``); None:
    every value is."""


def translate_legacy(
    prog: str, argv: Sequence[str], legacy: Sequence[LegacyFlag]
) -> tuple[list[str], dict[str, Any]]:
    """(argv with each legacy flag replaced by its field's flag, appended after the rest, and
    the parsed legacy values by flag). Dashes in any other ``--flag`` become underscores
    (``--val-data`` is ``--val_data``). A bad value exits 2 with argparse's message."""
    parser = argparse.ArgumentParser(prog=prog, add_help=False, allow_abbrev=False)
    for item in legacy:
        parser.add_argument(item.flag, type=item.type, choices=item.choices, default=None)
    known, rest = parser.parse_known_args(list(argv))
    out = [_underscored(token) for token in rest]
    parsed: dict[str, Any] = {}
    for item in legacy:
        value = getattr(known, item.flag.lstrip("-").replace("-", "_"))
        if value is None:
            continue
        parsed[item.flag] = value
        if item.applies is None or item.applies(str(value)):
            out += [f"--{item.field}", item.convert(value)]
        else:
            out += [item.flag, str(value)]
    return out, parsed


class _RealNumber:
    """``float(text)``, ``nan`` and ``inf`` included (jsonargparse's ``float`` refuses them), so
    that the command's own check names the flag and the allowed range; ``--help`` shows it as
    ``float``."""

    def __call__(self, text: str) -> float:
        return float(text)

    def __repr__(self) -> str:
        return "float"


real_number = _RealNumber()
"""The type of a float flag that the command checks itself (``--nu``)."""


def gather_list_flag(argv: Sequence[str], flag: str) -> list[str]:
    """argv with ``FLAG A B C`` (several values up to the next ``--option``) written as
    ``FLAG ["A", "B", "C"]``, the list form jsonargparse reads for a ``str | list[str]`` field
    (one value, and a list in a ``--config`` file, are read as they are)."""
    out: list[str] = []
    tokens = list(argv)
    i = 0
    while i < len(tokens):
        out.append(tokens[i])
        if tokens[i] != flag:
            i += 1
            continue
        j = i + 1
        while j < len(tokens) and not tokens[j].startswith("--"):
            j += 1
        values = tokens[i + 1 : j]
        out += [json.dumps(values)] if len(values) > 1 else values
        i = j
    return out


def _underscored(token: str) -> str:
    if not token.startswith("--") or len(token) <= 2:
        return token
    name, sep, value = token[2:].partition("=")
    return "--" + name.replace("-", "_") + sep + value


__all__ = [
    "LegacyFlag",
    "add_dataclass",
    "build_dataclass",
    "config_parser",
    "gather_list_flag",
    "parse_request",
    "real_number",
    "request_parser",
    "translate_legacy",
]
