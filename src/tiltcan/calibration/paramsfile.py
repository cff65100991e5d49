"""Write the parameter file ``--params`` reads (schema: config/params.toml).

Only numbers, booleans, strings and flat lists/tables of them occur, so a small writer
does (tomllib reads, it does not write). Strings are TOML basic strings: ``json.dumps``
escapes are valid in them.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from tiltcan.errors import TiltcanError


def _value(v: Any) -> str:
    if isinstance(v, np.generic):
        v = v.item()  # numpy scalars: their repr is not TOML
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {type(v).__name__} to TOML")


def _table(lines: list[str], name: str, table: Mapping[str, Any]) -> None:
    values = {k: v for k, v in table.items() if not isinstance(v, Mapping) and not _is_table_list(v)}
    if values or not table:
        lines.append(f"[{name}]")
        lines += [f"{k} = {_value(v)}" for k, v in values.items()]
        lines.append("")
    for k, v in table.items():
        if isinstance(v, Mapping):
            _table(lines, f"{name}.{k}", v)
        elif _is_table_list(v):
            for item in v:
                lines.append(f"[[{name}.{k}]]")
                lines += [f"{ik} = {_value(iv)}" for ik, iv in item.items()]
                lines.append("")


def _is_table_list(v: Any) -> bool:
    return isinstance(v, (list, tuple)) and bool(v) and all(isinstance(x, Mapping) for x in v)


def dumps(doc: Mapping[str, Mapping[str, Any]], header: str = "") -> str:
    lines = [f"# {h}" if h else "#" for h in header.splitlines()] if header else []
    if lines:
        lines.append("")
    for name, table in doc.items():
        _table(lines, name, table)
    return "\n".join(lines).rstrip() + "\n"


def write_params(path: Path | str, doc: Mapping[str, Mapping[str, Any]], header: str = "") -> Path:
    """Write atomically (a temporary file renamed over ``path``): nothing half-written."""
    path = Path(path)
    if not path.parent.is_dir():
        raise TiltcanError(f"params file {path}: folder {path.parent} does not exist")
    text = dumps(doc, header)
    tmp = None
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)  # EACCES, ENOSPC: one line too
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
        os.replace(tmp, path)
    except OSError as exc:
        if tmp is not None:
            Path(tmp).unlink(missing_ok=True)
        raise TiltcanError(f"params file {path}: cannot write: {exc.strerror or exc}") from exc
    return path
