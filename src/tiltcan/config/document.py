"""Render settings as documented TOML: every key with its doc, unit and allowed values.

``config/tiltcan.toml`` is this rendering of the defaults (a test keeps them equal), and
``tiltcan config`` prints it for the effective, merged settings.
"""

from __future__ import annotations

import dataclasses
import inspect
import textwrap
import typing

from tiltcan.config.model import Settings

HEADER = """\
# tiltcan configuration. Every key is optional; shown here with its default.
# Precedence: built-in defaults < this file (--config) < params file (--params)
# < --set KEY=VALUE < command-line flags (--channel, ...), merged once.
# An unknown key or an out-of-range value is an error naming the key.
# Generated from the settings' declarations: `tiltcan config --defaults`.
"""


def _toml_value(value: object) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, tuple):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, float):
        return repr(value)
    return str(value)


def _allowed(meta: typing.Mapping[str, object]) -> str:
    unit = ""
    if meta.get("choices"):
        return "one of " + ", ".join(map(str, meta["choices"]))  # type: ignore[arg-type]
    lo, hi = meta.get("min"), meta.get("max")
    if lo is None and hi is None:
        return ""
    if meta.get("exclusive_min"):
        return f"> {lo:g}{unit}" + (f", <= {hi:g}{unit}" if hi is not None else "")
    if lo is not None and hi is not None:
        return f"{lo:g} .. {hi:g}{unit}"
    return f">= {lo:g}{unit}" if lo is not None else f"<= {hi:g}{unit}"


def _table_doc(cls: type) -> str:
    doc = inspect.getdoc(cls) or ""
    own = doc and not doc.startswith(cls.__name__ + "(")  # dataclasses invent one
    return doc.strip() if own else ""


def _comment(text: str) -> list[str]:
    return ["# " + line if line else "#" for line in textwrap.wrap(text, 86)]


def _render(obj: object, path: str, lines: list[str]) -> None:
    cls = type(obj)
    hints = typing.get_type_hints(cls)
    values, tables = [], []
    for f in dataclasses.fields(cls):
        (tables if dataclasses.is_dataclass(hints[f.name]) else values).append(f)
    if path:
        lines.append("")
        lines.append(f"[{path}]")
        doc = _table_doc(cls)
        if doc:
            lines += _comment(doc)
    for f in values:
        meta = f.metadata
        doc = str(meta.get("doc", ""))
        unit = f" [{meta['unit']}]" if meta.get("unit") else ""
        allowed = _allowed(meta)
        if hints[f.name] == bool | str:  # a switch with named modes
            allowed = "true, false or " + ", ".join(map(str, meta["choices"]))  # type: ignore[arg-type]
        lines += _comment(doc + unit + (f"; {allowed}" if allowed else "") + ".")
        lines.append(f"{f.name} = {_toml_value(getattr(obj, f.name))}")
    for f in tables:
        _render(getattr(obj, f.name), f"{path}.{f.name}" if path else f.name, lines)


def render_toml(settings: Settings | None = None) -> str:
    """``settings`` (default: the built-in defaults) as documented TOML."""
    lines = [HEADER.rstrip("\n")]
    _render(settings if settings is not None else Settings(), "", lines)
    return "\n".join(lines) + "\n"
