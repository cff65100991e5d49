"""``tiltcan evaluate OUT [OUT ...]``: one score table per output log plus a fleet summary.

Each output log is paired with its reference by file name (outputs keep their input's
name): ``--truth DIR`` (default: the log's own folder) holds ``NAME.truth.npz`` (what ``tiltcan simulate`` writes beside
``NAME``), ``--inputs DIR`` holds the input log ``NAME`` with its PotAngle. A single
file is used for every log. Tables go to ``--report DIR`` as CSV, and as Parquet too
when pyarrow is installed (the ``parquet`` extra).
"""

from __future__ import annotations

import csv
import math
import statistics
from dataclasses import dataclass, field
from pathlib import Path

from typing import TYPE_CHECKING

from tiltcan.errors import TiltcanError

if TYPE_CHECKING:
    from tiltcan.config import Settings

COLUMNS = ("log", "signal", "rms_deg", "max_abs_deg", "mean_deg", "samples", "coverage")
FLEET_COLUMNS = ("signal", "logs", "mean_rms_deg", "median_rms_deg", "worst_rms_deg", "worst_log",
                 "max_abs_deg", "mean_coverage")


@dataclass
class LogScores:
    log: str
    rows: list[dict[str, object]] = field(default_factory=list)
    e2e_failures: int = 0
    error: str = ""


def reference_for(output: Path, truth: Path | None, inputs: Path | None) -> tuple[str, Path]:
    """("truth" | "inputs", the reference file) for one output log."""
    if inputs is not None:
        return "inputs", (inputs / output.name) if inputs.is_dir() else inputs
    if truth is None:  # the simulator's sidecar beside the log
        return "truth", output.parent / f"{output.name}.truth.npz"
    return "truth", (truth / f"{output.name}.truth.npz") if truth.is_dir() else truth


def score_log(output: Path, truth: Path | None, inputs: Path | None, settle_s: float,
              settings: "Settings | None" = None) -> LogScores:
    """One log's scores; an input log is run through the pipeline (``settings``) first, as
    ``tiltcan evaluate LOG`` does (:func:`tiltcan.evaluation.sources.load`)."""
    from tiltcan.evaluation import sources
    from tiltcan.config import Settings
    from tiltcan.evaluation import score

    result = LogScores(output.name)
    try:
        kind, ref_path = reference_for(output, truth, inputs)
        ev = sources.load(output, settings if settings is not None else Settings(),
                             ref_path if kind == "truth" else None, ref_path if kind == "inputs" else None)
        scores = score(ev.series, ev.reference, settle_s=settle_s)
    except TiltcanError as exc:
        result.error = str(exc)
        return result
    bad = ev.e2e_failures
    result.e2e_failures = bad
    result.rows = [{"log": output.name, "signal": s.signal, "rms_deg": s.rms, "max_abs_deg": s.max_abs,
                    "mean_deg": s.mean, "samples": s.samples, "coverage": s.coverage} for s in scores]
    return result


def fleet_summary(logs: list[LogScores]) -> list[dict[str, object]]:
    """Per signal over the logs that scored: mean, median and worst RMS, max |error|, coverage."""
    by_signal: dict[str, list[dict[str, object]]] = {}
    for log in logs:
        for row in log.rows:
            if not math.isnan(float(row["rms_deg"])):  # type: ignore[arg-type]
                by_signal.setdefault(str(row["signal"]), []).append(row)
    out = []
    for signal, rows in by_signal.items():
        rms = [float(r["rms_deg"]) for r in rows]  # type: ignore[arg-type]
        worst = max(rows, key=lambda r: float(r["rms_deg"]))  # type: ignore[arg-type]
        out.append({
            "signal": signal, "logs": len(rows), "mean_rms_deg": statistics.fmean(rms),
            "median_rms_deg": statistics.median(rms), "worst_rms_deg": max(rms), "worst_log": worst["log"],
            "max_abs_deg": max(float(r["max_abs_deg"]) for r in rows),  # type: ignore[arg-type]
            "mean_coverage": statistics.fmean(float(r["coverage"]) for r in rows),  # type: ignore[arg-type]
        })
    return out


def write_table(rows: list[dict[str, object]], columns: tuple[str, ...], path: Path) -> list[Path]:
    """``path``.csv always; ``path``.parquet too when pyarrow is installed."""
    written = [path.with_suffix(".csv")]
    with open(written[0], "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=columns)
        w.writeheader()
        w.writerows(rows)
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return written
    table = pa.table({c: [r[c] for r in rows] for c in columns}) if rows else pa.table({c: [] for c in columns})
    pq.write_table(table, path.with_suffix(".parquet"))
    written.append(path.with_suffix(".parquet"))
    return written


def run(outputs: list[Path], truth: Path | None, inputs: Path | None, settle_s: float, report: Path,
        as_json: bool, settings: "Settings | None" = None) -> int:
    """Score every output log, print the tables, write the report; exit 1 if any log failed."""
    import json
    import sys

    from rich.console import Console
    from rich.table import Table

    from tiltcan.errors import ConfigError

    tables: dict[str, str] = {"fleet": "the fleet summary"}
    for o in outputs:  # one table per log, named by its stem: two must not write the same file
        stem = Path(o.name).stem
        if stem in tables:
            raise ConfigError(f"{tables[stem]} and log {o} would both write {report / stem}.csv; "
                              "rename the log or evaluate the logs with different --report folders")
        tables[stem] = f"log {o}"
    report.mkdir(parents=True, exist_ok=True)
    logs = [score_log(o, truth, inputs, settle_s, settings) for o in outputs]
    fleet = fleet_summary(logs)
    for log in logs:
        if log.rows:
            write_table(log.rows, COLUMNS, report / Path(log.log).stem)
    files = write_table(fleet, FLEET_COLUMNS, report / "fleet")
    if as_json:
        json.dump({"logs": [log.__dict__ for log in logs], "fleet": fleet}, sys.stdout, indent=2)
        print()
        return 1 if any(log.error or log.e2e_failures for log in logs) else 0
    console = Console()
    for log in logs:
        if log.error:
            console.print(f"[red]{log.log}: {log.error}[/red]")
            continue
        table = Table(title=f"{log.log}" + (f" ({log.e2e_failures} frames failed E2E)" if log.e2e_failures else ""),
                      title_justify="left")
        for col in ("signal", "RMS, deg", "max |err|, deg", "mean, deg", "coverage"):
            table.add_column(col, justify="left" if col == "signal" else "right")
        for r in log.rows:
            table.add_row(str(r["signal"]), f"{r['rms_deg']:.3f}", f"{r['max_abs_deg']:.3f}",
                          f"{r['mean_deg']:+.3f}", f"{100 * float(r['coverage']):.0f} %")  # type: ignore[arg-type]
        console.print(table)
    summary = Table(title=f"fleet: {sum(1 for g in logs if not g.error)}/{len(logs)} logs scored", title_justify="left")
    for col in ("signal", "logs", "mean RMS", "median RMS", "worst RMS", "worst log", "max |err|"):
        summary.add_column(col, justify="left" if col in ("signal", "worst log") else "right")
    for r in fleet:
        summary.add_row(str(r["signal"]), str(r["logs"]), f"{r['mean_rms_deg']:.3f}", f"{r['median_rms_deg']:.3f}",
                        f"{r['worst_rms_deg']:.3f}", str(r["worst_log"]), f"{r['max_abs_deg']:.3f}")
    console.print(summary)
    console.print(f"tables in {report}: {', '.join(p.name for p in files)} and one per log")
    return 1 if any(log.error or log.e2e_failures for log in logs) else 0
