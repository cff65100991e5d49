"""Frames: decodable with the DBC, E2E-valid, counters from the sender, sorted, faults as specified."""

from __future__ import annotations

from pathlib import Path

import can
import numpy as np
import pytest

from tiltcan.errors import LogFormatError, SimulationError
from tiltcan.sim import simulate
from tiltcan.sim.logwriter import protect_payloads, truth_path, write_log
from tiltcan.wire import e2e
from tiltcan.wire.codec import Codec


@pytest.fixture(scope="module")
def sigmoid():  # type: ignore[no-untyped-def]
    return simulate("sigmoid", seconds=2.0, seed=1)


def test_vectorised_crc_matches_wire_e2e() -> None:
    rng = np.random.default_rng(0)
    payloads = rng.integers(0, 256, (200, 8), dtype=np.uint8)
    for can_id in (0x100, 0x123, 0x7FF):
        work = payloads.copy()
        protect_payloads(can_id, work)
        for row in work:
            assert e2e.crc_ok(can_id, bytes(row))


@pytest.mark.parametrize("ext", [".log", ".asc", ".blf", ".csv"])
def test_log_roundtrip_decodes_to_the_samples(tmp_path: Path, sigmoid, ext: str) -> None:  # type: ignore[no-untyped-def]
    out = tmp_path / f"sim{ext}"
    summary = write_log(sigmoid, out)
    codec = Codec()
    frames = list(can.LogReader(str(out)))
    assert len(frames) == summary.total
    stamps = [f.timestamp for f in frames]
    assert stamps == sorted(stamps)
    pend = [codec.decode(f) for f in frames if f.arbitration_id == 0x100]
    assert all(d.crc_ok for d in pend)
    values = np.array([d.values["PendulumAngle"] for d in pend])
    assert values == pytest.approx(sigmoid.pendulum_deg, abs=0.0006)
    assert [d.counter for d in pend] == list(sigmoid.pendulum_seq % 15)
    accel = [codec.decode(f) for f in frames if f.arbitration_id == 0x102]
    assert np.array([d.values["AccelY"] for d in accel]) == pytest.approx(sigmoid.accel_y, abs=6e-5)
    assert truth_path(out).is_file()


def test_candump_log_lines_name_the_channel(tmp_path: Path, sigmoid) -> None:  # type: ignore[no-untyped-def]
    out = tmp_path / "sim.log"
    write_log(sigmoid, out, channel="can7")
    first = out.read_text().splitlines()[0]
    assert first.startswith("(") and " can7 " in first and "#" in first


def test_truth_sidecar_holds_the_truth_and_the_rig(tmp_path: Path, sigmoid) -> None:  # type: ignore[no-untyped-def]
    write_log(sigmoid, tmp_path / "sim.log")
    with np.load(tmp_path / "sim.log.truth.npz") as truth:
        assert truth["theta_deg"] == pytest.approx(sigmoid.theta_deg)
        assert truth["phi_deg"] == pytest.approx(sigmoid.phi_deg)
        assert float(truth["normalised_inertia"]) == pytest.approx(sigmoid.rig.normalised()["inertia"])
        assert float(truth["rig_l12"]) == sigmoid.rig.l12
        assert str(truth["scenario"]) == "sigmoid"


def test_faults_corrupt_frames_as_announced(tmp_path: Path) -> None:
    result = simulate("faults", seconds=6.0, seed=2)
    out = tmp_path / "faults.log"
    summary = write_log(result, out)
    assert set(summary.corrupted) == {"bad_crc", "counter_jump", "garbage"}
    bad = sum(1 for f in can.LogReader(str(out)) if len(f.data) != 8 or not e2e.crc_ok(f.arbitration_id, bytes(f.data)))
    # every bad CRC fails; garbage fails unless its random CRC byte happens to match (1/256)
    assert summary.corrupted["bad_crc"] <= bad <= summary.corrupted["bad_crc"] + summary.corrupted["garbage"]


def test_output_errors_are_named(tmp_path: Path, sigmoid) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(SimulationError, match="does not exist"):
        write_log(sigmoid, tmp_path / "missing" / "x.log")
    with pytest.raises(LogFormatError, match="x.nope"):
        write_log(sigmoid, tmp_path / "x.nope")
    with pytest.raises(SimulationError, match="directory"):
        write_log(sigmoid, tmp_path)
