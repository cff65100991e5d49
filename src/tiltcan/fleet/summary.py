"""The closing summary of a many-log run: one rich table, or JSON for scripts."""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from rich.table import Table

    from tiltcan.fleet.jobs import LogResult


def summary_table(results: "list[LogResult]", wall_s: float) -> "Table":
    from rich.table import Table

    ok = sum(r.ok for r in results)
    frames = sum(r.frames_in for r in results)
    span = sum(r.span_s for r in results)
    title = (f"{ok}/{len(results)} logs processed in {wall_s:.2f} s: {frames} frames, {span:.1f} s of log "
             f"({span / wall_s if wall_s > 0 else 0:.0f}x real time)")
    table = Table(title=title, title_justify="left")
    for col in ("log", "result", "frames in", "out", "log s", "took s", "x RT", "E2E err", "invalid", "lost"):
        table.add_column(col, justify="left" if col in ("log", "result") else "right")
    for r in results:
        c = r.counters
        if r.ok:
            rt = f"{r.span_s / r.seconds:.0f}" if r.seconds > 0 else "-"
            table.add_row(_name(r.input), "[green]ok[/green]", str(r.frames_in), str(r.frames_out), f"{r.span_s:.1f}",
                          f"{r.seconds:.2f}", rt, str(c.get("e2e_errors", 0)), str(c.get("invalid_frames", 0)),
                          str(c.get("frames_lost", 0)))
        else:
            table.add_row(_name(r.input), "[red]failed[/red]", *["-"] * 8)
    return table


def _name(path: str) -> str:
    return path.rstrip("/").rsplit("/", 1)[-1]


def summary_json(results: "list[LogResult]", wall_s: float) -> dict[str, object]:
    return {
        "logs": len(results),
        "ok": sum(r.ok for r in results),
        "failed": sum(not r.ok for r in results),
        "wall_s": wall_s,
        "results": [r.as_dict() for r in results],
    }
