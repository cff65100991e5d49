"""``tiltcan evaluate OUT [OUT ...]``: per-log tables matched by name, fleet summary, CSV/Parquet."""

from __future__ import annotations

import csv
import json

import pytest

from tiltcan.cli import main
from tiltcan.sim import simulate
from tiltcan.sim.logwriter import write_log


@pytest.fixture(scope="module")
def fleet(tmp_path_factory):
    d = tmp_path_factory.mktemp("ev")
    ins = d / "in"
    ins.mkdir()
    for i, scenario in enumerate(("sigmoid-ride", "steps")):
        write_log(simulate(scenario, seconds=3.0, seed=40 + i), ins / f"r{i}.log")
    out = d / "out"
    assert main(["process", str(ins / "r0.log"), str(ins / "r1.log"), "-o", str(out), "-q"]) == 0
    return ins, out


def test_tables_match_single_log_evaluation_and_fleet_aggregates(fleet, tmp_path, capsys):
    ins, out = fleet
    report = tmp_path / "rep"
    assert main(["evaluate", str(out / "r0.log"), str(out / "r1.log"), "--truth", str(ins),
                 "--report", str(report)]) == 0
    capsys.readouterr()
    per_log = {}
    for name in ("r0", "r1"):
        assert main(["evaluate", str(out / f"{name}.log"), "--truth", str(ins / f"{name}.log.truth.npz"), "--json"]) == 0
        single = {s["signal"]: s["rms"] for s in json.loads(capsys.readouterr().out)["scores"]}
        with open(report / f"{name}.csv") as fh:
            rows = {r["signal"]: float(r["rms_deg"]) for r in csv.DictReader(fh)}
        assert rows == pytest.approx(single, rel=1e-12)
        per_log[name] = rows
    with open(report / "fleet.csv") as fh:
        fleet_rows = {r["signal"]: r for r in csv.DictReader(fh)}
    tilt = fleet_rows["TiltAngle"]
    assert float(tilt["mean_rms_deg"]) == pytest.approx((per_log["r0"]["TiltAngle"] + per_log["r1"]["TiltAngle"]) / 2)
    assert float(tilt["worst_rms_deg"]) == pytest.approx(max(p["TiltAngle"] for p in per_log.values()))
    assert tilt["logs"] == "2"


def test_parquet_when_pyarrow_is_installed(fleet, tmp_path):
    pq = pytest.importorskip("pyarrow.parquet")
    ins, out = fleet
    report = tmp_path / "rep"
    main(["evaluate", str(out / "r0.log"), str(out / "r1.log"), "--truth", str(ins), "--report", str(report)])
    table = pq.read_table(report / "fleet.parquet").to_pydict()
    with open(report / "fleet.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert table["signal"] == [r["signal"] for r in rows]
    assert table["mean_rms_deg"] == pytest.approx([float(r["mean_rms_deg"]) for r in rows])


def test_a_log_without_its_reference_is_reported_and_fails(fleet, tmp_path, capsys):
    ins, out = fleet
    stray = tmp_path / "stray.log"
    stray.write_bytes((out / "r0.log").read_bytes())
    rc = main(["evaluate", str(out / "r0.log"), str(stray), "--truth", str(ins), "--report", str(tmp_path / "rep")])
    assert rc == 1
    assert "stray.log" in capsys.readouterr().out


def test_several_input_logs_are_processed_first_as_one_log_is(fleet, tmp_path, capsys):
    """Input logs (their truth sidecars beside them) score as their processed outputs do."""
    ins, out = fleet
    for name in ("r0", "r1"):
        write_log(simulate("sigmoid-ride" if name == "r0" else "steps", seconds=3.0, seed=40 + int(name[1])),
                  tmp_path / f"{name}.log")
    assert main(["evaluate", str(out / "r0.log"), str(out / "r1.log"), "--truth", str(tmp_path),
                 "--report", str(tmp_path / "a"), "--json"]) == 0
    expected = json.loads(capsys.readouterr().out)
    assert main(["evaluate", str(tmp_path / "r0.log"), str(tmp_path / "r1.log"), "--report", str(tmp_path / "b"),
                 "--json"]) == 0
    got = json.loads(capsys.readouterr().out)
    for e, g in zip(expected["logs"], got["logs"]):
        assert g["rows"] and [r["signal"] for r in g["rows"]] == [r["signal"] for r in e["rows"]]
        for re_, rg in zip(e["rows"], g["rows"]):
            assert rg["rms_deg"] == pytest.approx(re_["rms_deg"], rel=1e-9, abs=1e-12), rg["signal"]


def test_plot_with_several_logs_is_one_clear_line(fleet, tmp_path, capsys):
    ins, out = fleet
    rc = main(["evaluate", str(out / "r0.log"), str(out / "r1.log"), "--truth", str(ins), "--plot", str(tmp_path / "f")])
    err = capsys.readouterr().err
    assert rc == 2 and "--plot" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "f").exists()


def test_svg_without_plot_is_one_clear_line(fleet, capsys):
    ins, out = fleet
    rc = main(["evaluate", str(out / "r0.log"), "--truth", str(ins / "r0.log.truth.npz"), "--svg"])
    err = capsys.readouterr().err
    assert rc == 2 and "--svg" in err and "--plot" in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("second", ["other/r0.log", "r0.blf", "fleet.log"])
def test_two_logs_writing_the_same_table_are_refused(fleet, tmp_path, capsys, second):
    ins, out = fleet
    twin = tmp_path / second
    twin.parent.mkdir(exist_ok=True)
    twin.write_bytes(b"")
    rc = main(["evaluate", str(out / "r0.log"), str(twin), "--truth", str(ins), "--report", str(tmp_path / "rep")])
    err = capsys.readouterr().err
    assert rc == 2 and "would both write" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "rep").exists()
