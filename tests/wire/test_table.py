"""The DBC's generated table (tiltcan/wire/tiltcan_dbc.json) against cantools itself."""

from __future__ import annotations

import hashlib
import json
import random
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tiltcan.errors import DatabaseError
from tiltcan.wire import Codec
from tiltcan.wire.table import GENERATED, load_table, render, sha256_of

ROOT = Path(__file__).resolve().parents[2]
DBC = ROOT / "dbc" / "tiltcan.dbc"


def test_shipped_table_is_cantools_rendering_of_the_dbc():
    """Regenerate after editing the DBC: `make wire-table`."""
    assert GENERATED.read_text() == render(DBC)


def test_shipped_dbc_reads_the_generated_table_and_an_edited_one_goes_through_cantools(tmp_path):
    assert load_table(DBC).source == "generated"
    edited = tmp_path / "tiltcan.dbc"
    text = DBC.read_text()
    assert 'BA_ "GenMsgCycleTime" BO_ 512 10;' in text
    edited.write_text(text.replace('BA_ "GenMsgCycleTime" BO_ 512 10;', 'BA_ "GenMsgCycleTime" BO_ 512 20;'))
    table = load_table(edited)
    assert table.source == "cantools"
    assert table.message("TiltEstimate").cycle_time == 20
    assert load_table(DBC).message("TiltEstimate").cycle_time == 10


def test_a_stale_or_foreign_generated_file_is_not_used(tmp_path, monkeypatch):
    from tiltcan.wire import table as table_module

    stale = tmp_path / "t.json"
    doc = json.loads(GENERATED.read_text())
    doc["dbc_sha256"] = "0" * 64
    stale.write_text(json.dumps(doc))
    monkeypatch.setattr(table_module, "GENERATED", stale)
    monkeypatch.setattr(table_module, "_LOADED", {})
    assert load_table(DBC).source == "cantools"
    stale.write_text("not json")
    monkeypatch.setattr(table_module, "_LOADED", {})
    assert load_table(DBC).source == "cantools"


def test_dbc_digest_is_hashlibs_sha256(tmp_path):
    """sha256_of avoids importing hashlib (start-up); the digest must be hashlib's own."""
    other = tmp_path / "x.dbc"
    other.write_bytes(bytes(range(256)) * 300)
    for path in (DBC, other):
        assert sha256_of(path) == hashlib.sha256(path.read_bytes()).hexdigest()


def test_missing_or_invalid_dbc_is_one_clear_error(tmp_path):
    with pytest.raises(DatabaseError, match="no such file"):
        load_table(tmp_path / "none.dbc")
    bad = tmp_path / "bad.dbc"
    bad.write_text("BO_ nonsense")
    with pytest.raises(DatabaseError, match="bad.dbc"):
        load_table(bad)


def test_table_agrees_with_the_codec_and_cantools_conversions():
    codec = Codec(DBC)
    table = load_table(DBC)
    assert [m.name for m in table.messages] == [m.name for m in codec.db.messages]
    rng = random.Random(3)
    for spec in table.messages:
        m = codec.message(spec.name)
        assert (spec.frame_id, spec.length, spec.cycle_time) == (m.frame_id, m.length, m.cycle_time)
        assert spec.e2e_names() == codec._e2e[m.name]
        limits = {lim.name: lim for lim in codec._limits[m.name]}
        for s, cs in zip(spec.signals, m.signals):
            lim = limits[s.name]
            assert (s.name, s.start, s.length, s.is_signed) == (cs.name, cs.start, cs.length, cs.is_signed)
            assert (s.minimum, s.maximum, s.sna) == (lim.minimum, lim.maximum, lim.sna)
            lo = -(1 << (s.length - 1)) if s.is_signed else 0
            raws = np.array([lo, lo + (1 << s.length) - 1] + [rng.randrange(lo, lo + (1 << s.length))
                                                              for _ in range(50)], dtype=np.int64)
            ours = s.scaled(raws)
            theirs = [cs.conversion.raw_to_scaled(int(r), decode_choices=False) for r in raws]
            assert np.asarray(ours).tolist() == theirs, s.name


@pytest.mark.parametrize("suffix", [".log", ".blf"])
def test_batch_engine_runs_without_cantools_or_python_can(tmp_path, suffix):
    """The start-up the batch path saves: neither package is imported by a process run."""
    from tiltcan.logs import FrameWriter
    from tiltcan.sim import simulate
    from tiltcan.sim.logwriter import iter_frames

    src = tmp_path / f"in{suffix}"
    with FrameWriter(src) as w:
        for f in iter_frames(simulate("bench", seconds=0.5, seed=1)):
            w.write(f)
    code = ("import sys; from tiltcan.cli import main; "
            f"rc = main(['process', {str(src)!r}, '-o', {str(tmp_path / ('out' + suffix))!r}, '-q']); "
            "print(rc, sorted(m for m in ('can', 'cantools', 'scipy', 'filterpy', 'rich') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=tmp_path)
    assert out.stdout.split("\n")[0] == "0 []", out.stdout + out.stderr
    assert (tmp_path / f"out{suffix}").stat().st_size > 1000
