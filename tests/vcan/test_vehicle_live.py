"""Issue 20 on real SocketCAN: ``tiltcan run`` with the VW MQB map in a whole car's traffic.

The car (every message of opendbc's vw_mqb.dbc, packed by opendbc's CANPacker, ~2,500
frames/s, 11- and 29-bit) and tiltcan's sensors (three at 500 Hz, at the map's IDs
0x140-0x142) replayed together by canplayer: TiltEstimate keeps its period (p99 at most
15 ms, judged against the guest's floor as in tests/vcan/test_live_load.py), the daemon's
kernel filters keep every foreign frame off its socket (its own count of frames received
and ignored), and its system calls per input frame under ``strace -c``.
"""

from __future__ import annotations

import re

import can
import numpy as np
import pytest

from . import frames as fr
from .floor import FLOOR_ID
from .load_verdicts import EST, LoadRun, on_time
from .scripts import COMMON

pytestmark = [pytest.mark.vcan, pytest.mark.timeout(1200)]
pytest.importorskip("opendbc.can", reason="needs the vehicle extra (opendbc)")

SECONDS = 8.0
CAR_FPS = 2500.0

SCRIPT = r"""
D={data}
DAEMON_PRIO="chrt -f 10"
rec() {{ $REC_PRIO candump $REC_BUF -L "$CAN,200:780,{floor:X}:7FF" >> "$RECDIR/rec.log" 2>> "$JOB/candump.err" & REC=$!; wait_socket $REC; }}
start_daemon --config "$D/vw_mqb.toml"
rec
for run in 1 2; do
  chrt -f 20 cangen "$CAN" -I {floor:X} -L 8 -g 10 -n {floor_n} & FL=$!   # tests/vcan/floor.py
  mark play$run
  canplayer -I "$D/car.log" "$CAN=vcan0"
  mark played$run
  wait $FL || true
  frames_of 200 20 5
done
strace -c -f -p $DAEMON -o "$JOB/strace.txt" 2> "$JOB/strace.err" & ST=$!
sleep 1
mark strace
canplayer -I "$D/car.log" "$CAN=vcan0"
mark strace_end
kill -INT $ST; wait $ST || true
frames_of 200 20 5
rec_stop
sigterm_daemon
"""


def _car_log(path, seed: int = 11) -> tuple[int, int]:
    """(input frames, foreign frames) of the replay written to ``path``."""
    from tiltcan.sim import simulate
    from tiltcan.sim.logwriter import iter_frames
    from tiltcan.wire import Codec
    from tests.vehicle.cartraffic import SPEED_YAW, VW_IDS, car_traffic

    result = simulate("sigmoid", SECONDS, None, seed, None)
    codec = Codec(ids=VW_IDS)
    seen: dict[int, int] = {}
    sensors = []
    for m in iter_frames(result, ids=VW_IDS, skip=SPEED_YAW + ("PotAngle",)):
        n = seen.get(m.arbitration_id, 0)
        seen[m.arbitration_id] = n + 1
        if m.arbitration_id in (0x141, 0x142) and n % 2:  # GyroRate, AccelXY 1 kHz -> 500 Hz
            continue
        d = codec.decode(m)
        values = {k: v for k, v in d.values.items() if not k.endswith(("Crc", "Counter"))}
        sensors.append(codec.encode(d.name, values, m.timestamp))  # re-counted, re-protected
    probe = car_traffic(SECONDS, seed)
    traffic = car_traffic(SECONDS, seed, scale=CAR_FPS / probe.rate)
    car = [can.Message(timestamp=float(t), arbitration_id=int(i), is_extended_id=bool(e), data=d)
           for t, i, e, d in zip(traffic.t, traffic.fid, traffic.ext, traffic.data)]
    merged = sorted(sensors + car, key=lambda m: m.timestamp)
    with can.CanutilsLogWriter(str(path), channel="vcan0") as w:
        for m in merged:
            w.on_message_received(m)
    inputs = len(sensors) + sum(1 for m in car if not m.is_extended_id and m.arbitration_id in (0xFD, 0x101))
    return inputs, len(merged) - inputs


@pytest.fixture(scope="module")
def car_run(can_env, shared):
    inputs, foreign = _car_log(shared / "car.log")
    span = SECONDS
    assert 1400 <= (inputs - 2 * 150 * span / 1.5) / span or inputs / span > 1500, inputs
    (shared / "vw_mqb.toml").write_text((fr.REPO / "config" / "vehicles" / "vw_mqb.toml").read_text())
    script = SCRIPT.format(data=shared, floor=FLOOR_ID, floor_n=int(SECONDS * 100) - 20)
    job = can_env.run(COMMON + script, timeout=900, name="vehicle")
    job.check()
    return LoadRun.read(job), inputs, foreign


def test_estimate_on_time_in_a_cars_traffic(car_run):
    run, inputs, foreign = car_run
    print(f"replay: {inputs / SECONDS:.0f} input frames/s, {foreign / SECONDS:.0f} foreign frames/s")
    report, good = [], []
    for r in (1, 2):
        ts = run.times(EST, run.ev[f"play{r}"] + 0.2, run.ev[f"played{r}"])
        floor = run.floor(f"play{r}", f"played{r}")
        keep = floor.periods_mask(ts, after=0.03)
        gaps = np.diff(ts)
        report.append(f"replay {r}: TiltEstimate median {np.median(gaps) * 1e3:.3f} ms, p99 "
                      f"{np.percentile(gaps, 99) * 1e3:.2f} ms over {len(gaps)} periods, judged {keep.sum()}, "
                      f"p99 judged {np.percentile(gaps[keep], 99) * 1e3 if keep.any() else float('nan'):.2f} ms; "
                      f"{floor.describe()}")
        if on_time(gaps, keep, floor):
            good.append(r)
    print("\n".join(report))
    assert good, report


def test_no_foreign_frame_reaches_the_daemon(car_run):
    run, inputs, foreign = car_run
    err = run.job.text("run.err")
    m = re.search(r"stopped: (\d+) input frames received, (\d+) frames ignored", err)
    assert m, err[-2000:]
    received, ignored = int(m.group(1)), int(m.group(2))
    print(f"daemon: {received} input frames received, {ignored} ignored; the bus carried "
          f"{3 * foreign} foreign frames over the three replays")
    assert ignored == 0
    assert received <= 3 * inputs + 200  # (+ the floor never: its ID is not an input)


def _calls(text: str, name: str) -> int | None:
    """The calls column of ``strace -c``'s row ``name`` (% time, seconds, usecs/call, calls, [errors,] name)."""
    m = re.search(rf"^\s*[\d.]+\s+[\d.]+\s+\d+\s+(\d+)\s+(?:\d+\s+)?{name}\s*$", text, re.M)
    return int(m.group(1)) if m else None


def test_strace_rows_parsed() -> None:
    text = """% time     seconds  usecs/call     calls    errors syscall
------ ----------- ----------- --------- --------- ----------------
100.00    0.020014           6      2928           sendto
  0.00    0.000000           0      3006           clock_gettime
  0.00    0.000000           0      1632      1056 recvmmsg
------ ----------- ----------- --------- --------- ----------------
100.00    0.020014           2      8179      1056 total
"""
    assert (_calls(text, "total"), _calls(text, "clock_gettime"), _calls(text, "sendto")) == (8179, 3006, 2928)


def test_system_calls_per_received_input_frame(car_run):
    run, inputs, foreign = car_run
    text = run.job.text("strace.txt")
    calls = _calls(text, "total")
    assert calls is not None, text
    per_frame = calls / inputs
    # clock_gettime is a system call only in the UML guest: on a gateway's kernel (x86-64,
    # arm64) it is answered by the vDSO and never enters the kernel
    vdso = _calls(text, "clock_gettime") or 0
    kernel = (calls - vdso) / inputs
    print(f"strace -c: {calls} system calls for {inputs} input frames ({foreign} foreign on the bus) = "
          f"{per_frame:.3f} per input frame; without clock_gettime (vDSO outside UML) {kernel:.3f}\n{text}")
    assert kernel <= 0.5, text
