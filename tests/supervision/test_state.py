"""The state file: round trip, corrupt files ignored with one warning, atomic writes."""

from __future__ import annotations

import json
import logging
import os

import pytest

from tiltcan.supervision import state as st
from tiltcan.supervision.state import SavedState, check_writable, load_state, save_state

PARAMS = {"k": 0.02, "l": 0.006, "m": 0.014, "n": 0.001, "damping": 0.03, "inertia": 0.006, "lever": 0.02}


def test_round_trip(tmp_path):
    path = tmp_path / "s.json"
    state = SavedState(dict(PARAMS), {**PARAMS, "k": 0.5}, updates=7, cost=1.25)
    save_state(path, state)
    assert load_state(path) == state
    assert json.loads(path.read_text())["version"] == st.VERSION
    assert [p.name for p in tmp_path.iterdir()] == ["s.json"]  # no temporary file left


def test_absent_file_is_silent(tmp_path, caplog):
    assert load_state(tmp_path / "none.json") is None
    assert caplog.records == []


@pytest.mark.parametrize("text", [
    "garbage", "", "[1, 2]", '{"version": 99, "params": {}, "base": {}}',
    json.dumps({"version": 1, "params": {**PARAMS, "k": "x"}, "base": PARAMS}),
    json.dumps({"version": 1, "params": {k: v for k, v in PARAMS.items() if k != "n"}, "base": PARAMS}),
    json.dumps({"version": 1, "params": PARAMS, "base": PARAMS, "updates": -1}),
])
def test_a_corrupt_file_is_ignored_with_one_warning_and_kept(tmp_path, caplog, text):
    path = tmp_path / "s.json"
    path.write_text(text)
    with caplog.at_level(logging.WARNING):
        assert load_state(path) is None
    assert len(caplog.records) == 1 and str(path) in caplog.records[0].getMessage()
    assert "\n" not in caplog.records[0].getMessage()
    assert not path.exists()  # the next save writes a new file ...
    assert (tmp_path / "s.json.corrupt").read_text() == text  # ... and nothing is lost


def test_binary_garbage(tmp_path, caplog):
    path = tmp_path / "s.json"
    path.write_bytes(bytes(range(256)))
    assert load_state(path) is None and len(caplog.records) == 1


def test_a_failed_write_leaves_the_old_file(tmp_path, monkeypatch):
    path = tmp_path / "s.json"
    old = SavedState(dict(PARAMS), dict(PARAMS), 1)
    save_state(path, old)

    def fail(fd):
        raise OSError(5, "I/O error")

    monkeypatch.setattr(os, "fsync", fail)
    with pytest.raises(OSError):
        save_state(path, SavedState({**PARAMS, "k": 0.1}, dict(PARAMS), 2))
    monkeypatch.undo()
    assert load_state(path) == old
    assert [p.name for p in tmp_path.iterdir()] == ["s.json"]


def test_the_directory_must_exist(tmp_path):
    from tiltcan.errors import TiltcanError

    with pytest.raises(TiltcanError, match="does not exist"):
        check_writable(tmp_path / "no" / "s.json")
    with pytest.raises(TiltcanError, match="is a directory"):
        check_writable(tmp_path)
