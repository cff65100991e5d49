"""Start-up of a ``tiltcan`` process: the collector paused while it imports, on while the command runs."""

from __future__ import annotations

import gc
import subprocess
import sys
from pathlib import Path

import pytest

import tiltcan.cli
from tiltcan.cli import console_main, main
from tiltcan.errors import LogFormatError

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(autouse=True)
def _collector_restored():
    yield
    gc.unfreeze()  # console_main freezes at exit; give the test process its collector back
    gc.enable()
    tiltcan.cli._startup_paused = False


def _run_console(monkeypatch: pytest.MonkeyPatch, argv: list[str]) -> int:
    monkeypatch.setattr(sys, "argv", ["tiltcan", *argv])
    with pytest.raises(SystemExit) as exc:
        console_main()
    return int(exc.value.code or 0)


def test_the_collector_is_on_while_a_command_runs_and_after(monkeypatch, capsys):
    import tiltcan.cli.config as config_cmd

    seen: list[bool] = []
    real = config_cmd._do_config
    monkeypatch.setattr(config_cmd, "_do_config", lambda args: seen.append(gc.isenabled()) or real(args))
    assert _run_console(monkeypatch, ["config", "--defaults"]) == 0
    assert seen == [True]
    assert gc.isenabled()
    assert "[estimation]" in capsys.readouterr().out


def test_process_resumes_the_collector_once_the_engine_is_imported(monkeypatch, tmp_path):
    import tiltcan.offline.engine as engine

    seen: list[bool] = []

    def fake_batch(src, dst, settings, progress=None, chunk_frames=None):  # type: ignore[no-untyped-def]
        seen.append(gc.isenabled())
        raise LogFormatError("stop here")

    monkeypatch.setattr(engine, "process_log_batch", fake_batch)
    log = tmp_path / "in.log"
    log.write_text("(0.000000) can0 100#0000000000000000\n")
    assert _run_console(monkeypatch, ["process", str(log), "-o", str(tmp_path / "out.log"), "-q"]) == 1
    assert seen == [True]
    assert gc.isenabled()


def test_in_process_callers_keep_their_collector_as_it_is(tmp_path, capsys):
    gc.disable()
    try:
        assert main(["config", "--defaults"]) == 0
        assert not gc.isenabled()
    finally:
        gc.enable()
    assert main(["config", "--defaults"]) == 0
    assert gc.isenabled()
    capsys.readouterr()


def test_a_whole_process_run_collects_nothing_during_start_up(tmp_path):
    """A real ``python -m tiltcan process``: no collector pass before the engine runs."""
    from tiltcan.sim import simulate
    from tiltcan.sim.logwriter import iter_frames
    from tiltcan.logs import FrameWriter

    src = tmp_path / "in.log"
    with FrameWriter(src) as w:
        for f in iter_frames(simulate("bench", seconds=0.2, seed=1)):
            w.write(f)
    code = (
        "import gc, sys\n"
        "import tiltcan.cli as cli\n"
        "passes, at_end = [], []\n"
        "gc.callbacks.append(lambda phase, info: phase == 'start' and passes.append(1))\n"
        "real = cli.end_startup\n"
        "def end_startup():\n"
        "    at_end.append(len(passes))\n"
        "    real()\n"
        "cli.end_startup = end_startup\n"
        "sys.argv = ['tiltcan', 'process', sys.argv[1], '-o', sys.argv[2], '-q']\n"
        "passes.clear()\n"
        "try:\n"
        "    cli.console_main()\n"
        "except SystemExit as exc:\n"
        "    print('start-up passes:', at_end[0], 'engine imported then:', 'tiltcan.offline.engine' in sys.modules,\n"
        "          'exit', exc.code)\n"
    )
    out = subprocess.run([sys.executable, "-c", code, str(src), str(tmp_path / "out.log")],
                         capture_output=True, text=True, cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "start-up passes: 0 engine imported then: True exit 0", out.stdout + out.stderr
    assert (tmp_path / "out.log").stat().st_size > 1000


def test_process_start_up_leaves_out_what_the_batch_path_does_not_use(tmp_path):
    """tomllib (no config file given), hashlib/OpenSSL (the DBC's digest), the E2E package
    (counters and CRCs are judged with numpy): none is imported by a batch ``process`` run."""
    from tiltcan.logs import FrameWriter
    from tiltcan.sim import simulate
    from tiltcan.sim.logwriter import iter_frames

    src = tmp_path / "in.log"
    with FrameWriter(src) as w:
        for f in iter_frames(simulate("bench", seconds=0.2, seed=1)):
            w.write(f)
    code = ("import sys; from tiltcan.cli import main; "
            f"rc = main(['process', {str(src)!r}, '-o', {str(tmp_path / 'out.log')!r}, '-q']); "
            "print(rc, sorted(m for m in ('tomllib', 'hashlib', '_hashlib', 'e2e', 'tiltcan.wire.e2e') "
            "if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=tmp_path)
    assert out.stdout.split("\n")[0] == "0 []", out.stdout + out.stderr
