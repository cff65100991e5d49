"""`tiltcan monitor` as a command: a terminal gets the live view, a pipe plain lines, errors one line."""

from __future__ import annotations

import re

from tests.cli.ttyrun import piped, stderr_on_pty, tiltcan

ANSI = re.compile(r"\x1b\[[0-9;?]*[a-zA-Z]")


def test_on_a_terminal_the_live_view_says_tiltcan_is_absent():
    rc, _, screen = stderr_on_pty(tiltcan("monitor", "--interface", "virtual", "--channel", "mon-tty",
                                          "--duration", "1"), stdout_too=True)
    text = ANSI.sub("", screen)
    assert rc == 0, text
    assert "tiltcan is not running on this bus" in text
    assert "TiltEstimate" in text and "not seen" in text and "GenMsgCycleTime" in text
    assert "\x1b[" in screen  # drawn, not printed


def test_piped_one_plain_line_per_second():
    r = piped(tiltcan("monitor", "--interface", "virtual", "--channel", "mon-pipe", "--duration", "2.2"))
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    t = [float(line.split()[0][2:-1]) for line in lines]  # "t=1.0s"
    assert t[0] == 0.0 and 3 <= len(t) <= 4, lines  # 0, 1, 2 (and the final state, if 2 came late)
    # the spacing (one line a second) is tested on an injected clock in test_loop.py; here, in
    # real time on a possibly busy host, only that the lines move forward
    assert all(b > a for a, b in zip(t, t[1:])), t
    assert all(line.startswith("t=") and "tiltcan=absent" in line for line in lines)
    assert "\x1b[" not in r.stdout


def test_errors_are_one_line():
    r = piped(tiltcan("monitor", "--interface", "virtual", "--channel", "x", "--record", "seen.asc"))
    assert r.returncode == 2 and "--record seen.asc: must end in .log" in r.stderr
    # /proc takes no new files, not even from root: refused at once, before the bus is opened
    r = piped(tiltcan("monitor", "--interface", "virtual", "--channel", "x", "--duration", "1",
                      "--record", "/proc/tiltcan-seen.log"))
    assert r.returncode == 2 and "--record /proc/tiltcan-seen.log: cannot write" in r.stderr, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr
    r = piped(tiltcan("monitor", "--interface", "nosuchinterface", "--channel", "x", "--duration", "1"))
    assert r.returncode == 1 and "cannot open CAN bus" in r.stderr and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
