"""The J1939 and CANopen profiles under the shipped unit (real systemd, UML guest), switched on
in /etc/tiltcan/tiltcan.toml only: the unit, its hardening and its exposure unchanged.

A J1939 ECU on the kernel's J1939 stack asks for SSI2; a ``canopen`` master writes a preset,
stores it (0x1010, into the unit's StateDirectory) and finds it again after a restart.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from ..vcan import frames as fr
from ..vcan.scripts import COMMON, UNIT_AND_VCAN

pytestmark = [pytest.mark.systemd, pytest.mark.vcan, pytest.mark.timeout(900)]

UNIT = "tiltcan@vcan0.service"
PEERS = Path(__file__).resolve().parents[1] / "vcan"
# [profiles.j1939] and [profiles.canopen]: enabled = true, the rest as shipped
ENABLE = r"""awk '/^\[/{t=$0} (t=="[profiles.j1939]"||t=="[profiles.canopen]") && /^enabled = false/{sub("false","true")} {print}'"""


@pytest.fixture(scope="module")
def service(systemd_guest, tmp_path_factory):
    db = fr.database()
    sensors = tmp_path_factory.mktemp("profiles") / "sensors.log"
    fr.write_log(sensors, fr.nominal_sensors(db, 10.0, 7.5, rates={"PendulumAngle": 100.0, "GyroRate": 100.0,
                                                                    "AccelXY": 100.0}))
    data = systemd_guest.dir / "data"
    data.mkdir(exist_ok=True)
    (data / "sensors.log").write_bytes(sensors.read_bytes())
    job = systemd_guest.run(COMMON + f"""
        mkdir -p /etc/tiltcan
        {ENABLE} "$REPO/config/tiltcan.toml" > /etc/tiltcan/tiltcan.toml
""" + UNIT_AND_VCAN + f"""
        rec
        canplayer -l i -I {data / 'sensors.log'} "$CAN=vcan0" & PLAY=$!
        systemctl start {UNIT} || {{ journalctl -u {UNIT} --no-pager >&2; exit 1; }}
        timeout 30 candump -n 20 "$CAN,0CF029E2:1FFFFFFF" > /dev/null
        "$VBIN/python" {PEERS / 'j1939_ecu.py'} "$CAN" request "$JOB/request.json"
        "$VBIN/python" {PEERS / 'canopen_master.py'} "$CAN" 10 "$JOB/master1.json" phase1
        ls -l /var/lib/private/tiltcan/ > "$JOB/state_dir.txt" 2>&1 || true
        systemctl restart {UNIT}
        sleep 1
        "$VBIN/python" {PEERS / 'canopen_master.py'} "$CAN" 10 "$JOB/master2.json" phase2
        systemctl show {UNIT} -p ActiveState -p NRestarts > "$JOB/after.txt"
        kill $PLAY
        rec_stop
        systemctl stop {UNIT}
        journalctl -u {UNIT} --no-pager -o short-monotonic > "$JOB/journal.txt" 2>&1 || true
        systemd-analyze security --offline=true --no-pager /etc/systemd/system/tiltcan@.service \\
            > "$JOB/security.txt" 2>&1 || true
    """, timeout=600, name="profiles")
    return job.check()


def test_both_profiles_answer_under_systemd(service):
    req = json.loads(service.text("request.json"))
    assert req["ssi2"] is not None and req["ssi2"]["from"] == 0xE2, req
    assert req["nack"] is not None and req["nack"]["data"] == "01ffffff21eefe00", req
    m1, m2 = json.loads(service.text("master1.json")), json.loads(service.text("master2.json"))
    assert m1["device_type"] & 0xFFFF == 410 and m1["tpdo_stopped"] == 0 and len(m1["tpdo_operational"]) >= 50
    assert m1["slope_after_preset"] == 1000 and m2["slope"] in (999, 1000, 1001), (m1, m2)
    assert "vcan0.canopen.toml" in service.text("state_dir.txt")
    journal = service.text("journal.txt")
    assert "Traceback" not in journal and "address 0xE2 (226) claimed" in journal, journal[-3000:]
    assert "ActiveState=active" in service.text("after.txt")
    rec = fr.read_log(service.dir / "rec.log")
    assert any(f.can_id == 0x0CF029E2 for f in rec) and any(f.can_id == 0x200 for f in rec)


def test_exposure_unchanged_at_most_1_5(service):
    m = re.search(r"Overall exposure level for \S+: (\d+\.\d+)", service.text("security.txt"))
    assert m and float(m.group(1)) <= 1.5, service.text("security.txt")[-2000:]
    print("exposure:", m.group(0))
