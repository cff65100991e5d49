"""How the monitor shows a :class:`~tiltcan.monitor.stats.Snapshot`: a rich view, or one plain line.

No state and no I/O here: every function maps a snapshot (plus what the loop knows of
the bus, and in the demo the simulated truth) to a renderable or a string.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from rich.console import RenderableType
from rich.text import Text

from tiltcan.monitor.stats import MessageRow, SignalRow, Snapshot

BLOCKS = "\u2581\u2582\u2583\u2584\u2585\u2586\u2587\u2588"
STATUS_STYLE = {"OK": "bold green", "DEGRADED": "bold yellow", "INVALID": "bold red", "INIT": "bold cyan"}
CYCLE_WARN = 0.05   # measured cycle off its GenMsgCycleTime by more than this: yellow
CYCLE_BAD = 0.20    # ... by more than this: red


@dataclass(frozen=True)
class BusLine:
    """What the loop knows about the bus itself."""

    name: str                 # interface:channel
    up: bool = True
    fault: str = ""           # the last fault while down
    down_s: float | None = None
    recording: str = ""       # --record FILE


@dataclass(frozen=True)
class Truth:
    """The demo's simulated truth at TiltAngle's latest timestamp."""

    angle: float
    error: float


def sparkline(values: tuple[float, ...] | list[float], width: int = 48) -> tuple[str, float, float]:
    """Block characters for the last ``width`` buckets (mean per bucket; SNA as a space), min, max."""
    finite = [v for v in values if not math.isnan(v)]
    if not finite:
        return " " * min(width, len(values)), math.nan, math.nan
    lo, hi = min(finite), max(finite)
    n = len(values)
    buckets = min(width, n)
    out = []
    for b in range(buckets):
        chunk = [v for v in values[b * n // buckets:(b + 1) * n // buckets] if not math.isnan(v)]
        if not chunk:
            out.append(" ")
            continue
        x = sum(chunk) / len(chunk)
        level = 0 if hi == lo else round((x - lo) / (hi - lo) * (len(BLOCKS) - 1))
        out.append(BLOCKS[level])
    return "".join(out), lo, hi


def tiltcan_state(snap: Snapshot) -> tuple[str, str]:
    """(text, style) saying whether tiltcan is on this bus."""
    if snap.tiltcan_present:
        return "tiltcan is running (its frames are on the bus)", "green"
    if snap.tiltcan_age_s is None:
        return "tiltcan is not running on this bus: none of its frames seen", "bold yellow"
    return f"tiltcan is not running on this bus: no frame of it for {snap.tiltcan_age_s:.1f} s", "bold red"


def _bus_state(bus: BusLine) -> tuple[str, str]:
    if bus.up:
        return f"bus {bus.name} up", "green"
    down = f" for {bus.down_s:.1f} s" if bus.down_s is not None else ""
    return f"bus {bus.name} DOWN{down} ({bus.fault or 'reopening'}); retrying", "bold red"


def _cycle_style(row: MessageRow) -> str:
    d = row.deviation
    if d is None:
        return ""
    return "red" if abs(d) > CYCLE_BAD else "yellow" if abs(d) > CYCLE_WARN else "green"


def _pct(fraction: float | None) -> str:
    if fraction is None:
        return ""
    text = f"{100 * fraction:+.1f}%"
    return "+0.0%" if text == "-0.0%" else text


def _ms(x: float | None, digits: int = 2) -> str:
    return "-" if x is None else f"{x:.{digits}f}"


# Columns of the messages block: (title, width); pre-formatted lines render ~20x faster
# than rich Tables (133 -> ~6 ms a frame here), which matters on a gateway's CPU.
MESSAGE_COLUMNS = (("ID", 4), ("message", 16), ("frames", 7), ("cycle ms", 9), ("DBC ms", 6), ("dev", 7),
                   ("max gap ms", 10), ("rate Hz", 8), ("CRC err", 7), ("lost", 6), ("repeat", 6), ("age s", 6))


def _cells(values: list[tuple[str, str]]) -> Text:
    """One row: (text, style) per column, right-aligned to the column widths (the name left)."""
    line = Text()
    for i, ((text, style), (_, width)) in enumerate(zip(values, MESSAGE_COLUMNS)):
        cell = text.ljust(width) if i == 1 else text.rjust(width)
        line.append(cell[:width] if i == 1 else cell, style=style)
        line.append(" ")
    return line


def message_lines(snap: Snapshot) -> list[Text]:
    lines = [Text("messages: measured cycle vs GenMsgCycleTime, E2E", style="bold underline"),
             _cells([(title, "bold") for title, _ in MESSAGE_COLUMNS])]
    for m in snap.messages:
        if m.frames == 0:
            lines.append(_cells([(f"{m.frame_id:03X}", "dim"), (m.name, "dim"), ("0", "dim"), ("not seen", "dim"),
                                 (_ms(m.expected_ms, 0), "dim")] + [("", "")] * 7))
            continue
        dev = m.deviation
        cyc = _cycle_style(m)
        late = m.age_s is not None and m.expected_ms and m.age_s * 1000 > 10 * m.expected_ms
        rep = m.repeated + m.invalid_counter
        lines.append(_cells([
            (f"{m.frame_id:03X}", ""), (m.name, ""), (str(m.frames), ""), (_ms(m.period_ms), cyc),
            (_ms(m.expected_ms, 0), ""), (_pct(dev), cyc),
            (_ms(m.max_gap_ms, 1), ""), (_ms(m.rate_hz, 1), ""),
            (str(m.crc_errors), "bold red" if m.crc_errors else ""), (str(m.lost), "bold red" if m.lost else ""),
            (str(rep), "bold red" if rep else ""), (_ms(m.age_s, 1), "red" if late else ""),
        ]))
    return lines


def _value_text(row: SignalRow) -> Text:
    style = ""
    if row.kind == "flag" and row.value:
        style = "bold red"
    elif row.kind == "enum":
        style = STATUS_STYLE.get(row.text, "")
    elif row.text == "SNA":
        style = "yellow"
    return Text(f"{row.text} {row.unit}".rstrip(), style=style)


def signal_lines(title: str, rows: tuple[SignalRow, ...]) -> list[Text]:
    """One group's signals; counters get their rate of change, highlighted when it is not zero."""
    name_w = max(len(r.name) for r in rows)
    value_w = max(len(_value_text(r).plain) for r in rows)
    counters = any(r.kind == "counter" for r in rows)
    lines = [Text(title, style="bold underline")]
    for r in rows:
        line = Text(r.name.ljust(name_w + 1))
        value = _value_text(r)
        line.append(value.plain.rjust(value_w), style=value.style)
        if counters and r.kind == "counter":
            rate = "" if r.rate_per_s is None else f"{r.rate_per_s:+.1f}/s"
            line.append(f" {rate:>10}", style="bold red" if r.rate_per_s else "dim")
        lines.append(line)
    return lines


STALE_S = 1.0  # values older than this are shown as stale


def _estimate_age(snap: Snapshot) -> float | None:
    row = next((m for m in snap.messages if m.name == "TiltEstimate"), None)
    return None if row is None else row.age_s


def estimate_lines(snap: Snapshot, truth: Truth | None = None, width: int = 48) -> list[Text]:
    rows = {r.name: r for r in snap.signals.get("TiltEstimate", ())}
    age = _estimate_age(snap)
    head = Text()
    if age is not None and age > STALE_S:
        head.append(f"STALE (last frame {age:.1f} s ago): ", style="bold red")
    for name in ("TiltAngle", "TiltRate", "TiltStatus"):
        r = rows.get(name)
        if r is not None:
            head.append(f"{name} ", style="bold")
            head.append_text(_value_text(r))
            head.append("   ")
    lines = [Text("TiltEstimate", style="bold underline"), head]
    if truth is not None:
        lines.append(Text(f"simulated truth {truth.angle:+.3f} deg   error {truth.error:+.3f} deg", style="cyan"))
    for name in ("TiltAngle", "TiltRate"):
        t, v = snap.history.get(name, ((), ()))
        if not v:
            continue
        spark, lo, hi = sparkline(v, width)
        span = t[-1] - t[0] if len(t) > 1 else 0.0
        line = Text(f"{name:<10}")
        line.append(spark.ljust(width), style="magenta")
        line.append(f"  last {span:.0f} s, {lo:+.2f} .. {hi:+.2f}" if not math.isnan(lo) else "  SNA")
        lines.append(line)
    return lines


def side_by_side(blocks: list[list[Text]], gap: int = 3) -> list[Text]:
    """Blocks of lines next to each other, each padded to its widest line."""
    widths = [max((len(line.plain) for line in b), default=0) for b in blocks]
    out = []
    for i in range(max((len(b) for b in blocks), default=0)):
        line = Text()
        for b, w in zip(blocks, widths):
            cell = b[i].copy() if i < len(b) else Text()
            cell.pad_right(w - len(cell.plain))
            line.append_text(cell)
            line.append(" " * gap)
        out.append(line)
    return out


def render(snap: Snapshot, bus: BusLine, truth: Truth | None = None) -> RenderableType:
    head = Text(f"tiltcan monitor  {bus.name}  {snap.elapsed_s:5.1f} s  {snap.frames} frames"
                f"  ({snap.unknown_frames} ignored: not tiltcan's (other nodes, extended, remote), {snap.error_frames} error frames)", style="bold")
    if bus.recording:
        head.append(f"  recording -> {bus.recording}", style="cyan")
    state, style = tiltcan_state(snap)
    bus_text, bus_style = _bus_state(bus)
    status = Text(bus_text, style=bus_style)
    status.append("   ")
    status.append(state, style=style)
    groups = {g: signal_lines(g, rows) for g, rows in snap.signals.items() if g != "TiltEstimate"}
    left = groups.pop("TiltAlgorithms", []) + [Text()] + groups.pop("TiltParams", [])
    blocks = [left] + [groups.pop(g) for g in list(groups)]
    lines = [head, status, Text()] + estimate_lines(snap, truth) + [Text()] + message_lines(snap) + [Text()]
    lines += side_by_side(blocks)
    lines += [Text(p) for p in snap.profiles]  # J1939 / CANopen profile frames (issue 22)
    return Text("\n").join(lines)


def plain_line(snap: Snapshot, bus: BusLine, truth: Truth | None = None) -> str:
    """One line per second for pipes and the journal."""
    parts = [f"t={snap.elapsed_s:.1f}s", f"frames={snap.frames}"]
    if not bus.up:
        parts.append(f"bus=DOWN({bus.fault or 'reopening'})")
    parts.append("tiltcan=" + ("running" if snap.tiltcan_present else "absent"))
    rows = {r.name: r for g in ("TiltEstimate",) for r in snap.signals.get(g, ())}
    for m in snap.messages:
        if m.name == "TiltEstimate" and m.frames:
            dev = "" if m.deviation is None else f"({_pct(m.deviation)})"
            parts.append(f"TiltEstimate={_ms(m.period_ms)}ms{dev}")
    age = _estimate_age(snap)
    if age is not None and age > STALE_S:
        parts.append(f"TiltEstimate=stale({age:.1f}s)")
    else:
        for name in ("TiltStatus", "TiltAngle", "TiltRate"):
            if name in rows and rows[name].value is not None:
                parts.append(f"{name}={rows[name].text}")
    if truth is not None:
        parts.append(f"truth={truth.angle:+.3f} err={truth.error:+.3f}")
    parts.append(f"crc_err={sum(m.crc_errors for m in snap.messages)}")
    parts.append(f"lost={sum(m.lost for m in snap.messages)}")
    rising = [f"{r.name}+{r.rate_per_s:.1f}/s" for rows_ in snap.signals.values() for r in rows_
              if r.kind == "counter" and r.rate_per_s]
    if rising:
        parts.append("rising: " + ",".join(rising))
    inputs = [f"{m.name}={m.rate_hz:.0f}Hz" for m in snap.messages
              if m.group == "inputs" and m.frames and m.rate_hz and (m.age_s or 0) < 1.0]
    parts.append("inputs: " + (" ".join(inputs) if inputs else "none"))
    parts += [f"| {p}" for p in snap.profiles]
    return " ".join(parts)
