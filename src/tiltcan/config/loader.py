"""One layered merge into the frozen :class:`Settings`, validated once.

Layers, lowest first: the dataclass defaults, the config file, the params file,
command-line overrides. Each layer is a nested dict; every key is checked against the
dataclass tree when its layer is read, so an error names the file and the dotted key.
"""

from __future__ import annotations

import dataclasses
import math
import typing
from pathlib import Path
from typing import Any, Mapping

from tiltcan.config.model import PARAMS_TABLES, Settings
from tiltcan.errors import ConfigError
from tiltcan.tomlfile import read_toml

META_TABLE = "meta"  # free-form provenance in params files; not a setting


def _fields(cls: type) -> dict[str, dataclasses.Field]:
    return {f.name: f for f in dataclasses.fields(cls)}





def _resolve(cls: type) -> dict[str, tuple[dataclasses.Field, type | None]]:
    """Fields of ``cls`` with the dataclass type of each nested table (or None)."""
    hints = typing.get_type_hints(cls)
    out = {}
    for name, f in _fields(cls).items():
        t = hints[name]
        out[name] = (f, t if dataclasses.is_dataclass(t) else None)
    return out


class _Layer:
    """One source of settings: a nested dict plus a name for messages."""

    def __init__(self, source: str, values: Mapping[str, Any]) -> None:
        self.source = source
        self.values = values


def _check_keys(cls: type, values: Mapping[str, Any], prefix: str, source: str) -> None:
    known = _resolve(cls)
    for key, value in values.items():
        dotted = f"{prefix}{key}"
        if key not in known:
            allowed = ", ".join(sorted(known))
            raise ConfigError(f"{source}: unknown key '{dotted}' (allowed here: {allowed})")
        _, table = known[key]
        if table is not None:
            if not isinstance(value, Mapping):
                raise ConfigError(f"{source}: '{dotted}' must be a table [{dotted}], not a value")
            _check_keys(table, value, f"{dotted}.", source)
        elif isinstance(value, Mapping):
            raise ConfigError(f"{source}: '{dotted}' is a value, not a table")


def _restrict_params(values: Mapping[str, Any], source: str) -> dict[str, Any]:
    """A params file may set only the calibrated tables (and carry ``[meta]``)."""
    out: dict[str, Any] = {}
    for top, sub in values.items():
        if top == META_TABLE:
            continue
        if top != "estimation" or not isinstance(sub, Mapping):
            raise ConfigError(
                f"{source}: '{top}' cannot be set in a params file "
                f"(allowed: {', '.join(PARAMS_TABLES)}, {META_TABLE})"
            )
        for name in sub:
            if f"estimation.{name}" not in PARAMS_TABLES:
                raise ConfigError(
                    f"{source}: 'estimation.{name}' cannot be set in a params file "
                    f"(allowed: {', '.join(PARAMS_TABLES)}, {META_TABLE})"
                )
        out["estimation"] = dict(sub)
    return out


def _nest(dotted: Mapping[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in dotted.items():
        if value is None:
            continue
        node = out
        *parents, leaf = key.split(".")
        for p in parents:
            node = node.setdefault(p, {})
        node[leaf] = value
    return out


def _lookup(layers: list[_Layer], path: tuple[str, ...]) -> tuple[Any, str] | None:
    """The highest layer's value at ``path``, with that layer's name."""
    for layer in reversed(layers):
        node: Any = layer.values
        for key in path:
            if not isinstance(node, Mapping) or key not in node:
                break
            node = node[key]
        else:
            return node, layer.source
    return None


def _coerce(f: dataclasses.Field, kind: type, value: Any, dotted: str, source: str) -> Any:
    meta = f.metadata
    where = f"{source}: '{dotted}'"
    if typing.get_origin(kind) is tuple:  # a list of whole numbers (tuple[int, ...])
        if not isinstance(value, (list, tuple)) or any(isinstance(v, bool) or not isinstance(v, int) for v in value):
            raise ConfigError(f"{where} must be a list of whole numbers, not {value!r}")
        return tuple(value)
    if kind == bool | str:  # a switch with named modes besides true and false (choices)
        choices = meta.get("choices") or ()
        if isinstance(value, bool) or value in choices:
            return value
        raise ConfigError(f"{where} must be true, false or one of {', '.join(map(str, choices))}, not {value!r}")
    if kind is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{where} must be true or false, not {value!r}")
        return value
    if kind is int:
        if isinstance(value, bool) or not isinstance(value, int):
            if isinstance(value, float) and value.is_integer():
                value = int(value)
            else:
                raise ConfigError(f"{where} must be a whole number, not {value!r}")
    elif kind is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{where} must be a number, not {value!r}")
        value = float(value)
        if not math.isfinite(value):
            raise ConfigError(f"{where} must be finite, not {value!r}")
    elif kind is str:
        if not isinstance(value, str):
            raise ConfigError(f"{where} must be a string, not {value!r}")
        choices = meta.get("choices")
        if choices and value not in choices:
            raise ConfigError(f"{where} is {value!r}; allowed: {', '.join(map(str, choices))}")
        return value
    if meta.get("choices") and value not in meta["choices"]:
        raise ConfigError(f"{where} is {value!r}; allowed: {', '.join(map(str, meta['choices']))}")
    lo, hi, unit = meta.get("min"), meta.get("max"), meta.get("unit", "")
    u = f" {unit}" if unit else ""
    if lo is not None and (value <= lo if meta.get("exclusive_min") else value < lo):
        op = ">" if meta.get("exclusive_min") else ">="
        raise ConfigError(f"{where} is {value}{u}; must be {op} {lo}{u}")
    if hi is not None and value > hi:
        raise ConfigError(f"{where} is {value}{u}; must be <= {hi}{u}")
    return value


def _build(cls: type, layers: list[_Layer], prefix: tuple[str, ...]) -> Any:
    hints = typing.get_type_hints(cls)
    kwargs = {}
    for name, (f, table) in _resolve(cls).items():
        path = prefix + (name,)
        if table is not None:
            kwargs[name] = _build(table, layers, path)
            continue
        found = _lookup(layers, path)
        if found is None:
            continue
        value, source = found
        kwargs[name] = _coerce(f, hints[name], value, ".".join(path), source)
    return cls(**kwargs)


def load_settings(
    config: Path | str | None = None,
    params: Path | str | None = None,
    overrides: Mapping[str, Any] | None = None,
) -> Settings:
    """Merge defaults < ``config`` < ``params`` < ``overrides`` into a validated Settings.

    ``overrides`` maps dotted keys (``"bus.channel"``) to values; ``None`` values are
    ignored, so unset command-line flags can be passed through as they are.
    """
    layers: list[_Layer] = []
    if config is not None:
        path = Path(config)
        values = read_toml(path, "config file")
        _check_keys(Settings, values, "", f"config file {path}")
        layers.append(_Layer(f"config file {path}", values))
    if params is not None:
        path = Path(params)
        source = f"params file {path}"
        values = _restrict_params(read_toml(path, "params file"), source)
        _check_keys(Settings, values, "", source)
        layers.append(_Layer(source, values))
    if overrides:
        values = _nest(overrides)
        _check_keys(Settings, values, "", "command line")
        layers.append(_Layer("command line", values))
    settings = _build(Settings, layers, ())
    from tiltcan.vehicle.wiring import is_default, validate

    if not is_default(settings):  # the vehicle DBC, the input map and the IDs, checked at start-up
        validate(settings, lambda dotted: _source_of(layers, dotted))
    return settings


def _source_of(layers: list[_Layer], dotted: str) -> str:
    """The layer a dotted key was set in, or the defaults."""
    found = _lookup(layers, tuple(dotted.split(".")))
    return found[1] if found is not None else "defaults"


def describe(cls: type = Settings, prefix: str = "") -> list[tuple[str, Any, str, str]]:
    """Every setting as (dotted key, default, unit, doc), for docs and tests."""
    rows = []
    defaults = cls()
    for name, (f, table) in _resolve(cls).items():
        dotted = f"{prefix}{name}"
        if table is not None:
            rows += describe(table, f"{dotted}.")
        else:
            rows.append((dotted, getattr(defaults, name), f.metadata.get("unit", ""), f.metadata.get("doc", "")))
    return rows
