"""Progress bars: drawn on a terminal, never in a pipe or the journal, off with --quiet (acceptance 4)."""

from __future__ import annotations

import io
import sys

import pytest

from tests.cli.ttyrun import piped, stderr_on_pty, tiltcan
from tiltcan.cli import progress

BAR_CHAR = "\u2501"  # rich's bar is drawn with box-drawing heavy lines
ESC = "\x1b["

HELPER = """
import sys
from tiltcan.cli.progress import bar, track
quiet = sys.argv[1] == "quiet"
with bar("calibrating the rig", total=10, quiet=quiet) as advance:
    for _ in range(10):
        advance(1)
print(sum(track(range(1000), "summing frames", quiet=quiet)))
"""


def test_helper_draws_on_a_terminal_and_passes_items_through():
    rc, out, err = stderr_on_pty([sys.executable, "-c", HELPER, "loud"])
    assert rc == 0, err
    assert out.strip() == "499500"  # track yields every item once, in order
    assert "calibrating the rig" in err and "summing frames" in err
    assert BAR_CHAR in err and ESC in err


def test_helper_is_silent_in_a_pipe_and_with_quiet():
    r = piped([sys.executable, "-c", HELPER, "loud"])
    assert r.returncode == 0 and r.stdout.strip() == "499500"
    assert r.stderr == ""
    rc, out, err = stderr_on_pty([sys.executable, "-c", HELPER, "quiet"])
    assert rc == 0 and out.strip() == "499500"
    assert err == ""


def test_enabled_follows_the_stream_not_the_process():
    class Tty(io.StringIO):
        def isatty(self) -> bool:
            return True

    assert progress.enabled(stream=Tty()) is True
    assert progress.enabled(quiet=True, stream=Tty()) is False
    assert progress.enabled(stream=io.StringIO()) is False
    closed = io.StringIO()
    closed.close()
    assert progress.enabled(stream=closed) is False


@pytest.fixture(scope="module")
def sim_log(tmp_path_factory):
    out = tmp_path_factory.mktemp("progress") / "sim.log"
    r = piped(tiltcan("simulate", "--scenario", "sigmoid", "--seconds", "12", "-o", str(out)))
    assert r.returncode == 0, r.stderr
    assert ESC not in r.stderr and BAR_CHAR not in r.stderr  # piped: the summary line only
    return out


def test_simulate_process_evaluate_show_bars_on_a_terminal(sim_log, tmp_path):
    rc, _, err = stderr_on_pty(tiltcan("simulate", "--seconds", "12", "-o", str(tmp_path / "s.log")))
    assert rc == 0 and "simulating" in err and BAR_CHAR in err
    out = tmp_path / "out.log"
    rc, _, err = stderr_on_pty(tiltcan("process", str(sim_log), "-o", str(out)))
    assert rc == 0 and "processing sim.log" in err
    rc, _, err = stderr_on_pty(tiltcan("evaluate", str(out), "--truth", f"{sim_log}.truth.npz"))
    assert rc == 0 and "decoding out.log" in err


def test_simulate_process_evaluate_draw_nothing_in_pipes_or_quiet(sim_log, tmp_path):
    out = tmp_path / "out.log"
    r = piped(tiltcan("process", str(sim_log), "-o", str(out)))
    assert r.returncode == 0 and ESC not in r.stderr and "processing" not in r.stderr
    r = piped(tiltcan("evaluate", str(out), "--truth", f"{sim_log}.truth.npz"))
    assert r.returncode == 0 and ESC not in r.stderr and BAR_CHAR not in r.stderr
    rc, _, err = stderr_on_pty(tiltcan("process", "--quiet", str(sim_log), "-o", str(out)))
    assert rc == 0 and err == ""
    rc, _, err = stderr_on_pty(tiltcan("evaluate", "--quiet", str(out), "--truth", f"{sim_log}.truth.npz"))
    assert rc == 0 and err == ""
