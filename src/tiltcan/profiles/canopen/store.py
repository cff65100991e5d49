"""0x1010/0x1011: the stored parameters, a tiltcan params file (as ``calibrate --zero`` writes).

``[estimation] mount_offset`` is the set-zero (0x6012 preset), readable by ``--params``
too; the CANopen parameters go in ``[meta.canopen]``, which ``--params`` ignores.
"""

from __future__ import annotations

import logging
import tomllib
from pathlib import Path
from typing import Any

from tiltcan.errors import ConfigError, TiltcanError

log = logging.getLogger(__name__)

HEADER = ("tiltcan parameter file written by CANopen 0x1010 (store parameters); read at start-up,\n"
          "and by --params. estimation.mount_offset is subtracted from every output angle (0x6012 preset).")


def load(path: Path | None) -> tuple[float | None, dict[str, int]]:
    """(mount offset or None, stored objects 'IIII_SS' -> value); nothing stored: (None, {})."""
    if path is None or not path.exists():
        return None, {}
    try:
        doc = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise ConfigError(f"CANopen store {path}: cannot read: {exc}") from exc
    mount = doc.get("estimation", {}).get("mount_offset")
    objects = doc.get("meta", {}).get("canopen", {})
    if mount is not None and not isinstance(mount, (int, float)) or not isinstance(objects, dict):
        raise ConfigError(f"CANopen store {path}: 'estimation.mount_offset' or 'meta.canopen' malformed")
    return (None if mount is None else float(mount)), {k: int(v) for k, v in objects.items()}


def save(path: Path, mount: float, objects: dict[str, int]) -> None:
    """Atomically (write_params); raises TiltcanError if it cannot."""
    from tiltcan import __version__
    from tiltcan.calibration.paramsfile import write_params

    doc: dict[str, Any] = {"meta": {"source": "CANopen 0x1010 store parameters", "tiltcan_version": __version__,
                                    "canopen": dict(objects)},
                           "estimation": {"mount_offset": float(mount)}}
    write_params(path, doc, HEADER)
    log.info("CANopen: parameters stored in %s (mount offset %.4f deg)", path, mount)


def clear(path: Path) -> None:
    try:
        path.unlink(missing_ok=True)
    except OSError as exc:
        raise TiltcanError(f"CANopen store {path}: cannot remove: {exc.strerror or exc}") from exc
