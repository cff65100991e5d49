"""Shared fixtures of the input-map tests: logs of a VW MQB car built once per session."""

from __future__ import annotations

from pathlib import Path

import pytest

pytest.importorskip("opendbc.can", reason="needs the vehicle extra (opendbc): pip install -e '.[test]'")

from tests.vehicle.cartraffic import VW_MAP  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="session")
def vw_map() -> Path:
    return VW_MAP


def outputs(log: Path) -> dict[str, list[tuple[float, dict[str, float]]]]:
    """tiltcan's output frames of ``log`` decoded by cantools with tiltcan's DBC (a peer's view)."""
    import can
    import cantools

    db = cantools.database.load_file(str(ROOT / "dbc" / "tiltcan.dbc"))
    by_id = {m.frame_id: m for m in db.messages if m.senders and m.senders[0] == "TILTCAN"}
    out: dict[str, list[tuple[float, dict[str, float]]]] = {}
    for msg in can.LogReader(str(log)):
        m = by_id.get(msg.arbitration_id)
        if m is None:
            continue
        out.setdefault(m.name, []).append((msg.timestamp, m.decode(msg.data, decode_choices=False)))
    return out
