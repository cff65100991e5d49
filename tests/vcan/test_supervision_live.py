"""Live supervision and SIGHUP parameter reload in `tiltcan run` on real SocketCAN.

One daemon run (as the unit starts it: SCHED_FIFO 10), 40 % off parameters, the same
simulated ride replayed four times, supervision on, off, on, off (SIGHUP with a changed
config between replays; each "on" starts again from the 40 % off set, so its fits are
accepted and applied during the replay). A bare `cangen -g 10` at SCHED_FIFO 20 (above the
daemon: nothing in the guest delays it) runs beside every replay: the guest's own timing
floor in the same phase, i.e. what the host does to the whole guest. Then SIGHUP with a changed params file,
then with an invalid one. Asserted from candump's recording: with supervision running,
DiagLoopOverrun and TiltEstimate's period p99 do not move beyond the guest's own noise in
the same run (the floor's spread across the replays; no late tick at all when the host is
quiet); updates are published in TiltParams; the params file takes effect."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from . import frames as fr
from .scripts import COMMON

pytestmark = [pytest.mark.vcan, pytest.mark.timeout(900)]

TILTCAN = Path(sys.executable).parent / "tiltcan"
EST, DIAG_A, PARAMS_A, PARAMS_C, FLOOR = 0x200, 0x220, 0x230, 0x232, 0x7B0
SNA24 = 16777.2  # SupervisionCost's raw 0xFFFFFF (SNA) as cantools decodes it, deg/s
OFF = {"k": 1.4, "l": 0.6, "m": 1.4, "n": 1.0, "damping": 1.4, "inertia": 0.6, "lever": 1.4}
NEW_K = 0.0275
SUPERVISION = "[supervision]\nenabled = {on}\nwindow_s = 8.0\ninterval_s = 4.0\napply_after_s = 2.0\n"
PHASES = ("on", "off", "on", "off")  # replay i (1-based) runs with supervision PHASES[i - 1]
SKIP_S = 2.0  # the first seconds of each replay are not scored (canplayer's start, the reload)
LATE_S = 0.005  # daemon.overrun_ms: a period longer than 10 + 5 ms is a late tick


def _params_toml(p: dict[str, float]) -> str:
    return ("[estimation.pendulum]\n" + "".join(f"{n} = {p[n]!r}\n" for n in ("damping", "inertia", "lever"))
            + "[estimation.alg3]\n" + "".join(f"{n} = {p[n]!r}\n" for n in ("k", "l", "m", "n")))


@pytest.fixture(scope="module")
def run(can_env, shared):
    from tiltcan.sim import Rig

    sim = shared / "ride.log"
    subprocess.run([str(TILTCAN), "simulate", "--scenario", "rider-lean", "--seconds", "25", "--seed", "3",
                    "--quiet", "-o", str(sim)], check=True)
    log = shared / "ride-thin.log"
    fps = fr.thin_log(sim, log, {0x100: 4, 0x101: 8, 0x102: 16})  # ~410 frames/s, as test_daemon_live
    assert fps <= 450, fps
    rig = Rig()
    n = rig.normalised()
    lever = rig.l12 / rig.gravity
    truth = {"damping": n["damping"], "inertia": n["inertia"], "lever": lever,
             "k": n["damping"], "l": n["inertia"], "m": lever - n["inertia"], "n": 0.0}
    off = {k: v * OFF[k] for k, v in truth.items()}
    (shared / "off.toml").write_text(_params_toml(off))
    (shared / "new.toml").write_text(_params_toml({**off, "k": NEW_K}))
    (shared / "bad.toml").write_text(_params_toml(off).replace(f"k = {off['k']!r}", "k = 'fast'"))
    (shared / "sup-off.toml").write_text(SUPERVISION.format(on="false"))
    (shared / "sup-on.toml").write_text(SUPERVISION.format(on="true"))
    phases = "".join(f"""
        cp {shared}/sup-{on}.toml "$RECDIR/config.toml"; kill -HUP $DAEMON
        frames_of 200 50 20
        chrt -f 20 cangen "$CAN" -g 10 -I 7B0 -L 8 -D i -n 2300 & FL=$!
        mark play{i}
        canplayer -I "$RECDIR/ride.log" "$CAN=vcan0"
        mark played{i}
        wait $FL || true
    """ for i, on in enumerate(PHASES, 1))
    # params, config and state in the guest's tmpfs: a hostfs write stalls the UML kernel
    job = can_env.run(COMMON + f"""
        DAEMON_PRIO="chrt -f 10"
        cp {shared}/off.toml "$RECDIR/params.toml"; cp {shared}/sup-on.toml "$RECDIR/config.toml"
        # the replayed log in the guest's tmpfs: a first read through hostfs would stall the whole
        # guest (the UML kernel waits for the host) during the first replay only
        cp {log} "$RECDIR/ride.log"
        start_daemon --config "$RECDIR/config.toml" --params "$RECDIR/params.toml" --state "$RECDIR/state.json"
        rec
        {phases}
        frames_of 200 20 20
        cp {shared}/new.toml "$RECDIR/params.toml"; mark hup; kill -HUP $DAEMON
        frames_of 230 20 20
        mark hup_end
        cp {shared}/bad.toml "$RECDIR/params.toml"; mark badhup; kill -HUP $DAEMON
        frames_of 230 20 20
        mark badhup_end
        rec_stop
        sigterm_daemon
        cp "$RECDIR/state.json" "$JOB/state.json" || true
    """, timeout=800, name="supervision")
    job.check()
    return job, off


def _events(job) -> dict[str, float]:
    return {name: float(t) for name, t in (line.split() for line in (job.dir / "events.txt").read_text().splitlines())}


def _signal(db, rec, can_id, name, t0=-math.inf, t1=math.inf):
    msg = db.get_message_by_frame_id(can_id)
    return [(f.t, msg.decode(f.data, decode_choices=False)[name]) for f in rec if f.can_id == can_id and t0 <= f.t <= t1]


def _times(rec, can_id, t0, t1) -> np.ndarray:
    return np.array([f.t for f in rec if f.can_id == can_id and t0 <= f.t <= t1])


def _late_periods(ts: np.ndarray) -> list[tuple[float, float]]:
    """(start, end) of every period longer than 10 ms + LATE_S."""
    gaps = np.diff(ts)
    return [(float(ts[i]), float(ts[i + 1])) for i in np.flatnonzero(gaps > 0.010 + LATE_S)]


def _phase(job, rec, db, i: int) -> dict:
    """Replay i's figures: the daemon's (DiagLoopOverrun, TiltEstimate periods) and the floor's."""
    ev = _events(job)
    t0, t1 = ev[f"play{i}"] + SKIP_S, ev[f"played{i}"]
    est, floor = _times(rec, EST, t0, t1), _times(rec, FLOOR, t0, t1)
    assert len(est) > 1000 and len(floor) > 1000, (i, len(est), len(floor))
    overruns = [v for _, v in _signal(db, rec, DIAG_A, "DiagLoopOverrun", t0, t1)]
    floor_late = _late_periods(floor)
    late = _late_periods(est)
    # a late output period overlapping one of the floor's: the whole guest was held up (the host)
    shared = [p for p in late if any(a < p[1] + 0.005 and p[0] - 0.005 < b for a, b in floor_late)]
    return {"on": PHASES[i - 1] == "on", "overruns": int(overruns[-1] - overruns[0]),
            "p99": float(np.percentile(np.diff(est), 99)), "floor_p99": float(np.percentile(np.diff(floor), 99)),
            "late": len(late), "late_alone": len(late) - len(shared), "floor_late": len(floor_late)}


@pytest.fixture(scope="module")
def phases(run):
    job, _ = run
    db = fr.database()
    rec = fr.read_log(job.dir / "rec.log")
    out = [_phase(job, rec, db, i) for i in range(1, len(PHASES) + 1)]
    for i, p in enumerate(out, 1):
        print(f"replay {i} supervision {'on ' if p['on'] else 'off'}: DiagLoopOverrun +{p['overruns']}, "
              f"TiltEstimate p99 {p['p99'] * 1e3:.2f} ms, late periods {p['late']} ({p['late_alone']} not "
              f"shared with the floor); floor p99 {p['floor_p99'] * 1e3:.2f} ms, late periods {p['floor_late']}")
    return out


def _spread(phases: list[dict], key: str, on: bool | None = None) -> float:
    values = [p[key] for p in phases if on is None or p["on"] == on]
    return float(max(values) - min(values))


def test_loop_overrun_supervision_adds_none(phases):
    """DiagLoopOverrun with supervision running is no more than without it beyond chance, on
    the best "on" replay: the host only ever adds late ticks, so a cost of supervision's own
    shows in every "on" replay, and the least late of them bounds it. Each replay's count is
    taken less the late periods of the guest's floor in the same replay (a stall long enough
    to make the floor late makes any tick late); the least of the "on" replays is bounded by
    the most of the "off" ones plus three times chance's spread (late ticks come one at a
    time, at random: a count with mean m spreads by sqrt(m)). With a quiet host and a
    baseline of 0 (the floor and every "off" replay without a late tick), it must be 0.

    Measured: in CI on 2026-12-16 (busy host) 21 and 6 with (floor 6 and 4) against 0 and 1
    without (floor 0 and 1), i.e. 15 and 2 against 0 and 0; the worker process this replaced
    gave 2 -> 28 late ticks on a quiet host, which this bound fails.

    Why not 0 in general: the guest's baseline is not 0 with other sessions busy on the
    host. The host holds the whole one-CPU guest up (the floor, a `cangen -g 10` at SCHED_FIFO
    20 that nothing in the guest can delay, saw 1-15 late periods per 23 s replay), and the
    daemon, whose ticks make ~20 system calls each (every one a ptrace round trip in UML),
    and supervision's slices after them, is exposed for longer per tick than the floor's one
    send: 3-45 late ticks per replay without supervision (docs/benchmarks.md)."""
    excess = [(p["on"], max(0, p["overruns"] - p["floor_late"])) for p in phases]
    on = min(x for is_on, x in excess if is_on)
    off = max(x for is_on, x in excess if not is_on)
    chance = 3 * math.sqrt(max(1, max(p["overruns"] for p in phases if not p["on"])))
    print(f"DiagLoopOverrun per replay less the floor's late periods: {excess}; best with supervision "
          f"{on}, worst without {off}, chance {chance:.1f}")
    assert on <= off + chance, (on, off, chance, phases)
    if all(p["floor_late"] == 0 for p in phases) and all(p["overruns"] == 0 for p in phases if not p["on"]):
        assert min(p["overruns"] for p in phases if p["on"]) == 0, phases


def test_estimate_period_p99_does_not_move_while_supervision_runs(phases):
    """TiltEstimate's period p99 in the best "on" replay is no more than in the worst "off"
    one beyond this run's noise: the larger of the spread of the floor's p99 across all
    replays and of the daemon's across the "off" replays, plus 0.5 ms. The host only ever
    adds lateness (as for the overruns above), so a cost of supervision's own shows in every
    "on" replay and the least of them bounds it. (Means both ways failed in CI when the host
    stalled the guest through a whole run: the floor's p99 48-56 ms instead of 10.3, the
    daemon's 51.9 ms with against 44.8 without, noise 6.5 ms.)"""
    p99_on = min(p["p99"] for p in phases if p["on"])
    p99_off = max(p["p99"] for p in phases if not p["on"])
    noise = max(_spread(phases, "floor_p99"), _spread(phases, "p99", on=False))
    print(f"TiltEstimate period p99: best with supervision {p99_on * 1e3:.2f} ms, worst without "
          f"{p99_off * 1e3:.2f} ms; noise {noise * 1e3:.2f} ms; per replay "
          f"{[(p['on'], round(p['p99'] * 1e3, 2), round(p['floor_p99'] * 1e3, 2)) for p in phases]}")
    assert p99_on <= p99_off + noise + 0.0005, (p99_on, p99_off, noise)

def test_updates_are_published_and_persisted(run):
    """Replay 2 (off): SupervisionCost SNA. Replay 3 (on again, from the params file's set):
    updates counted, the cost published, ParamK moved from the 40 % off start, and the
    state file holds the last published set (replay 4 is off: nothing rewrites it)."""
    job, off = run
    ev = _events(job)
    db = fr.database()
    rec = fr.read_log(job.dir / "rec.log")
    cost_off = _signal(db, rec, PARAMS_C, "SupervisionCost", ev["play2"], ev["played2"])
    assert cost_off and all(v >= SNA24 for _, v in cost_off), cost_off[:3]  # SNA while supervision is off
    updates = _signal(db, rec, PARAMS_C, "SupervisionUpdates", ev["play3"], ev["played3"])
    assert updates[-1][1] >= 1, updates[-5:]
    cost_on = [v for _, v in _signal(db, rec, PARAMS_C, "SupervisionCost", ev["played3"] - 1.0, ev["played3"])]
    assert cost_on and all(isinstance(v, float) and 0.0 < v < 50.0 for v in cost_on), cost_on[:3]
    k = _signal(db, rec, PARAMS_A, "ParamK", ev["played3"] - 1.0, ev["played3"])
    assert k and all(abs(v - off["k"]) > 1e-3 for _, v in k), k[:3]  # moved from the 40 % off start
    state = json.loads((job.dir / "state.json").read_text())
    assert state["updates"] >= 1 and state["params"]["k"] == pytest.approx(k[-1][1], abs=1e-6)


def test_sighup_applies_a_changed_params_file_and_keeps_it_on_a_bad_one(run):
    job, _ = run
    ev = _events(job)
    db = fr.database()
    rec = fr.read_log(job.dir / "rec.log")
    after = _signal(db, rec, PARAMS_A, "ParamK", ev["hup"] + 0.5, ev["hup_end"])
    kept = _signal(db, rec, PARAMS_A, "ParamK", ev["badhup"] + 0.5, ev["badhup_end"])
    assert after and all(abs(v - NEW_K) < 1e-6 for _, v in after), after[:3]
    assert kept and all(abs(v - NEW_K) < 1e-6 for _, v in kept), kept[:3]
    err = job.text("run.err")
    failed = [line for line in err.splitlines() if "reload failed" in line]
    assert len(failed) == 1 and "params.toml" in failed[0] and "estimation.alg3.k" in failed[0], failed


