"""Acceptance 2 of issue 20: a whole car's traffic around tiltcan changes nothing.

``process``, ``calibrate`` and ``evaluate`` on a log carrying every message of opendbc's
vw_mqb.dbc (~2,900 frames/s, packed by opendbc's CANPacker) give what they give on the same
log without it: the same output bytes (so the same TiltEstimate values), the same fitted
parameters, the same scores. A hypothesis fuzz over logs mixing every kind of frame never
gives a traceback."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import can
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from tiltcan.cli import main
from tests.vehicle.cartraffic import VW_MAP, vw_log


@pytest.fixture(scope="module")
def turn_logs(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    from tiltcan.sim import simulate

    d = tmp_path_factory.mktemp("traffic")
    result = simulate("turn", 10.0, None, 21, None)
    car, alone = d / "car.log", d / "alone.log"
    traffic = vw_log(result, car, car=True, seed=21)
    assert traffic is not None and traffic.rate > 2000 and len(traffic.per_message) == 113
    vw_log(result, alone, car=False, seed=21)
    return car, alone


@pytest.mark.parametrize("extra", [[], ["--engine", "stream"], ["--set", "estimation.turn.enabled=true"],
                                   ["--set", "estimation.primary=kalman", "--set", "estimation.turn.enabled=true"]])
def test_process_same_bytes_with_and_without_the_car(turn_logs: tuple[Path, Path], tmp_path: Path, extra: list[str]) -> None:
    outs = []
    for log in turn_logs:
        out = tmp_path / f"{log.stem}.out.log"
        assert main(["process", str(log), "-o", str(out), "--config", str(VW_MAP), "-q", *extra]) == 0
        outs.append(out.read_bytes())
    with_car, alone = outs
    assert len(alone) > 100_000 and with_car.startswith(alone)
    # the car's frames run on past tiltcan's last input frame: process keeps the log's time, so
    # its outputs go on to the log's last frame; nothing else differs
    last_input = max(m.timestamp for m in can.LogReader(str(turn_logs[1])))
    extra_lines = with_car[len(alone):].decode().splitlines()
    assert all(float(line.split(")")[0][1:]) > last_input for line in extra_lines)


def test_batch_engine_equals_stream_with_the_map(turn_logs: tuple[Path, Path], tmp_path: Path) -> None:
    car = turn_logs[0]
    a, b = tmp_path / "batch.log", tmp_path / "stream.log"
    assert main(["process", str(car), "-o", str(a), "--config", str(VW_MAP), "-q"]) == 0
    assert main(["process", str(car), "-o", str(b), "--config", str(VW_MAP), "-q", "--engine", "stream"]) == 0
    assert a.read_bytes() == b.read_bytes()


def test_evaluate_same_scores_with_and_without_the_car(turn_logs: tuple[Path, Path],
                                                        capsys: pytest.CaptureFixture) -> None:
    scores = []
    for log in turn_logs:
        assert main(["evaluate", str(log), "--json", "-q", "--config", str(VW_MAP),
                     "--set", "estimation.turn.enabled=true"]) == 0
        doc = json.loads(capsys.readouterr().out)
        scores.append(json.dumps(doc.get("signals", doc), sort_keys=True))
    assert scores[0] == scores[1]


def test_calibrate_same_parameters_with_and_without_the_car(tmp_path: Path) -> None:
    from tiltcan.sim import simulate

    result = simulate("calibration", None, None, 5, None)
    fitted = []
    for car in (True, False):
        log = tmp_path / f"cal_{car}.log"
        vw_log(result, log, car=car, seed=5, truth=False)
        out = tmp_path / f"params_{car}.toml"
        assert main(["calibrate", str(log), "-o", str(out), "--config", str(VW_MAP), "-q"]) == 0
        doc = tomllib.loads(out.read_text())
        doc.pop("meta", None)  # provenance: the log's name and hash
        fitted.append(doc)
    assert fitted[0] == fitted[1] and fitted[0]["estimation"]["pendulum"]


# -- fuzz: every kind of frame, in any order ------------------------------------------------------

_IDS = st.sampled_from([0x140, 0x141, 0x142, 0x143, 0x101, 0xFD, 0x104, 0x105, 0x200, 0x7FF, 0x120, 0x0])
_frame = st.one_of(
    st.builds(lambda i, d: can.Message(arbitration_id=i, data=d), _IDS, st.binary(min_size=0, max_size=8)),  # truncated, garbage
    st.builds(lambda i, d: can.Message(arbitration_id=i, data=d, is_extended_id=True),
              st.integers(0, 0x1FFFFFFF), st.binary(min_size=0, max_size=8)),
    st.builds(lambda i, d: can.Message(arbitration_id=i, data=d, is_fd=True), _IDS,
              st.sampled_from([12, 16, 20, 24, 32, 48, 64]).map(bytes)),
    st.builds(lambda i: can.Message(arbitration_id=i, is_error_frame=True, data=bytes(8)), st.integers(0, 0x1FFFFFFF)),
    st.builds(lambda i, n: can.Message(arbitration_id=i, is_remote_frame=True, dlc=n), _IDS, st.integers(0, 8)),
)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(frames=st.lists(st.tuples(st.floats(0, 5, allow_nan=False), _frame), min_size=1, max_size=60),
       command=st.sampled_from(["process", "process-stream", "calibrate", "evaluate"]))
def test_fuzz_every_kind_of_frame_never_a_traceback(tmp_path: Path, frames: list, command: str) -> None:
    log = tmp_path / "fuzz.log"
    with can.Logger(str(log)) as logger:
        for t, msg in sorted(frames, key=lambda f: f[0]):
            msg.timestamp = t
            msg.channel = "vcan0"
            logger.on_message_received(msg)
    out = tmp_path / "out.toml" if command == "calibrate" else tmp_path / "out.log"
    argv = {"process": ["process", str(log), "-o", str(out), "-q"],
            "process-stream": ["process", str(log), "-o", str(out), "-q", "--engine", "stream"],
            "calibrate": ["calibrate", str(log), "-o", str(out), "-q"],
            "evaluate": ["evaluate", str(log), "--truth", str(tmp_path / "none.npz"), "-q"]}[command]
    for config in ([], ["--config", str(VW_MAP)]):
        assert main(argv + config) in (0, 1, 2)  # a TiltcanError is one line; anything else raises here
