"""SIGHUP re-reads ``--params``: new parameters take effect without a restart (seen in
the TiltParams frames on the bus), an invalid file keeps the old ones with one error line.

The daemon runs in a thread on python-can's virtual bus and reloads through
``tiltcan run``'s own argument handling (``cli.run._load``, the function SIGHUP calls)."""

from __future__ import annotations

import logging
import threading
import time

from tiltcan.cli import build_parser
from tiltcan.cli.run import _load
from tiltcan.live.daemon import Daemon
from tiltcan.wire import Codec

from .livebus import Recorder, channel_name

PARAMS = """[estimation.pendulum]
damping = {damping}
inertia = 0.006
[estimation.alg3]
k = {k}
l = 0.006
m = -0.006
n = 0.0
"""


def _latest(recorder: Recorder, codec: Codec, since: int) -> float | None:
    for msg in reversed(recorder.frames[since:]):
        if msg.arbitration_id == codec.message("TiltParamsA").frame_id:
            return codec.decode(msg).values["ParamK"]
    return None


def _wait_param_k(recorder, codec, value, timeout=5.0) -> None:
    """Wait for a TiltParamsA frame sent after now carrying ParamK == value."""
    start = len(recorder.frames)
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        got = _latest(recorder, codec, start)
        if got is not None and abs(got - value) < 1e-6:
            return
        time.sleep(0.02)  # polling for an event, not timing anything
    raise AssertionError(f"no TiltParamsA with ParamK {value} within {timeout} s (last {_latest(recorder, codec, 0)})")


def test_sighup_applies_a_changed_params_file_and_keeps_the_old_on_error(tmp_path, caplog):
    params = tmp_path / "params.toml"
    params.write_text(PARAMS.format(damping=0.02, k=0.02))
    channel = channel_name()
    args = build_parser().parse_args(["run", "--interface", "virtual", "--channel", channel,
                                      "--params", str(params), "--log-level", "info"])
    codec = Codec()
    daemon = Daemon(_load(args), reload=lambda: _load(args))
    thread = threading.Thread(target=daemon.run, name="tiltcan-run", daemon=True)
    with Recorder(channel) as recorder, caplog.at_level(logging.INFO):
        thread.start()
        try:
            assert daemon.ready.wait(10.0)
            _wait_param_k(recorder, codec, 0.02)

            params.write_text(PARAMS.format(damping=0.031, k=0.0345))
            daemon.request_reload()  # what the SIGHUP handler does
            _wait_param_k(recorder, codec, 0.0345)
            assert daemon.pipeline.bank.settings.pendulum.damping == 0.031

            caplog.clear()
            params.write_text(PARAMS.format(damping=0.05, k="'fast'"))
            daemon.request_reload()
            deadline = time.monotonic() + 5.0
            while daemon.counters.reload_failures < 1 and time.monotonic() < deadline:
                time.sleep(0.02)
            errors = [r for r in caplog.records if r.levelno >= logging.ERROR]
            assert len(errors) == 1, [r.getMessage() for r in errors]
            assert str(params) in errors[0].getMessage() and "estimation.alg3.k" in errors[0].getMessage()
            _wait_param_k(recorder, codec, 0.0345)  # still the last good file's
            assert daemon.pipeline.bank.settings.pendulum.damping == 0.031
        finally:
            daemon.request_stop()
            thread.join(5.0)
    assert not thread.is_alive()
