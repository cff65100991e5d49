"""The project's own systemd/tiltcan@.service under real systemd (UML guest), installed as the
deploy docs say: venv at /opt/tiltcan, config at /etc/tiltcan, `systemctl start tiltcan@vcan0`.

Guest-only deviation, and the only one: a drop-in sets PrivateUsers=no, because user
namespaces cannot be set up inside the UML guest (status 217/USER). The shipped unit is scored
by `systemd-analyze security` unchanged.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from ..vcan import frames as fr
from ..vcan.scripts import COMMON, UNIT_AND_VCAN

# the module's guest boots in the first test: allow for it
pytestmark = [pytest.mark.systemd, pytest.mark.vcan, pytest.mark.timeout(900)]

UNIT = "tiltcan@vcan0.service"


@pytest.fixture(scope="module")
def service(systemd_guest):
    job = systemd_guest.run(COMMON + f"""
        show() {{ systemctl show {UNIT} -p ActiveState -p SubState -p Result -p MainPID \\
                   -p NRestarts -p ExecMainStatus -p ExecMainCode > "$JOB/$1.txt"; }}
        prop() {{ systemctl show {UNIT} -p "$1" --value; }}

        # install as a user would (docs/deploy.md); the venv is already at /opt/tiltcan
        install -D -m 644 "$REPO/config/tiltcan.toml" /etc/tiltcan/tiltcan.toml
""" + UNIT_AND_VCAN + f"""
        systemctl show -p ActiveState sys-subsystem-net-devices-$CAN.device > "$JOB/device.txt"

        rec  # from before the start: the first output's kernel time against start's return
        mark start
        if ! systemctl start {UNIT}; then  # keep the evidence, then fail the job
          systemctl status {UNIT} --no-pager >&2 || true  # into the test's report: the job folder goes
          journalctl -u {UNIT} --no-pager -o short-monotonic >&2 || true
          exit 1
        fi
        mark started
        show after_start
        PID=$(prop MainPID)
        cp /proc/$PID/status "$JOB/proc_status.txt"
        cp /proc/$PID/stat "$JOB/proc_stat.txt"
        ps -o user= -p $PID > "$JOB/user.txt"
        mark flowing_from
        frames_of 200 500 20  # 5 s of TiltEstimate: a median the guest's jitter cannot move by 1 %
        rec_stop
        systemctl status {UNIT} --no-pager --lines=0 > "$JOB/systemctl_status.txt" 2>&1 || true

        # watchdog: a stalled main process is killed and restarted
        mark stop_signal
        kill -STOP $PID
        for _ in $(seq 600); do
          NEW=$(prop MainPID)
          [ "$NEW" != "$PID" ] && [ "$NEW" != 0 ] && [ "$(prop ActiveState)" = active ] && break
          sleep 0.05
        done
        mark restarted
        show after_watchdog
        frames_of 200 5 5 && mark flowing_after_restart

        systemctl stop {UNIT}
        mark stopped
        show after_stop
        journalctl -u {UNIT} --no-pager -o short-monotonic > "$JOB/journal.txt" 2>&1 || true
        systemd-analyze security --offline=true --no-pager /etc/systemd/system/tiltcan@.service \\
            > "$JOB/security.txt" 2>&1 || true
    """, timeout=400, name="service")
    return job.check()  # a failed scenario fails every test with its stderr, not a missing file


def _props(job, name) -> dict[str, str]:
    out = {}
    for line in job.text(f"{name}.txt").splitlines():
        k, _, v = line.partition("=")
        out[k] = v
    return out


def _events(job) -> dict[str, float]:
    return {ln.split()[0]: float(ln.split()[1]) for ln in job.text("events.txt").splitlines()}


def test_device_unit_exists(service):
    assert "ActiveState=active" in service.text("device.txt"), service.describe()


def test_start_returns_after_ready_with_outputs_flowing(service):
    p = _props(service, "after_start")
    assert p["ActiveState"] == "active" and p["SubState"] == "running", (p, service.describe())
    ev = _events(service)
    # READY=1 comes after the first tick: candump, listening since before `systemctl start`,
    # has a TiltEstimate stamped before start returned (kernel time, the clock `mark` reads;
    # no bound on how long the guest took, only on the order)
    est = [f.t for f in fr.read_log(service.dir / "rec.log") if f.can_id == 0x200]
    assert est and ev["start"] < est[0] < ev["started"], (ev["start"], est[:1], ev["started"])


def test_runs_as_a_dynamic_user_without_capabilities(service):
    status = service.text("proc_status.txt")
    uid = int(re.search(r"^Uid:\s+(\d+)", status, re.M).group(1))
    assert 61184 <= uid <= 65519, uid  # systemd's DynamicUser= range
    cap_eff = re.search(r"^CapEff:\s+([0-9a-f]+)", status, re.M).group(1)
    assert int(cap_eff, 16) == 0, cap_eff
    assert re.search(r"^NoNewPrivs:\s+1", status, re.M)
    assert service.text("user.txt").strip() not in ("", "root")


def test_runs_real_time_fifo_as_the_unit_says_under_the_hardening(service):
    """CPUSchedulingPolicy=fifo/CPUSchedulingPriority= are applied by systemd before it drops
    to the dynamic user, despite RestrictRealtime= (issue 11: the ticks keep time under a
    flood only so, docs/benchmarks.md)."""
    unit = (Path(__file__).resolve().parents[2] / "systemd" / "tiltcan@.service").read_text()
    assert re.search(r"^CPUSchedulingPolicy=fifo$", unit, re.M), "the unit asks for SCHED_FIFO"
    want = int(re.search(r"^CPUSchedulingPriority=(\d+)$", unit, re.M).group(1))
    stat = service.text("proc_stat.txt")
    fields = stat[stat.rindex(")") + 2:].split()  # proc(5) fields from 3 on, after comm
    rt_priority, policy = int(fields[40 - 3]), int(fields[41 - 3])
    assert (policy, rt_priority) == (1, want), (policy, rt_priority)  # 1 = SCHED_FIFO


def test_outputs_flow_with_e2e_at_cycle_time(service):
    ev = _events(service)
    rec = [f for f in fr.read_log(service.dir / "rec.log") if f.t >= ev["flowing_from"]]
    est = [f for f in rec if f.can_id == 0x200]
    assert len(est) >= 500
    assert all(fr.e2e_ok(f.can_id, f.data) for f in rec)
    assert abs(fr.median_period(rec, 0x200) - 0.010) <= 0.0001


def test_watchdog_restarts_a_stopped_main_process(service):
    before, after = _props(service, "after_start"), _props(service, "after_watchdog")
    assert after["MainPID"] != before["MainPID"], (before, after)
    assert after["ActiveState"] == "active", after
    assert int(after["NRestarts"]) == int(before["NRestarts"]) + 1, (before, after)
    assert "flowing_after_restart" in _events(service)
    assert "Watchdog timeout" in service.text("journal.txt")


def test_stop_is_a_success(service):
    p = _props(service, "after_stop")
    assert p["ActiveState"] == "inactive" and p["Result"] == "success", p


def test_security_score_at_most_2(service):
    text = service.text("security.txt")
    m = re.search(r"Overall exposure level for \S+: (\d+\.\d+)", text)
    assert m, text[-2000:]
    assert float(m.group(1)) <= 2.0, m.group(0)


STATUS_LINE = re.compile(r"(OK|DEGRADED|INVALID|INIT), in \d+/s, shed \d+ \(\d+ total\), "
                         r"cpu \d+\.\d%, p99 late \d+\.\d\d ms, tx \d+/s, bus up")


def test_systemctl_status_shows_the_live_status_line(service):
    """Issue 11: `systemctl status` shows the loop's figures (sd_notify STATUS=), and the
    journal has the same line once per daemon.status_interval_s (1 s by default)."""
    text = service.text("systemctl_status.txt")
    status = [ln for ln in text.splitlines() if ln.strip().startswith("Status:")]
    assert status and STATUS_LINE.search(status[0]), text
    journal = service.text("journal.txt")
    lines = [ln for ln in journal.splitlines() if "status: " in ln and STATUS_LINE.search(ln)]
    ev = _events(service)
    assert len(lines) >= int(ev["stop_signal"] - ev["started"]) - 1, journal[-3000:]
