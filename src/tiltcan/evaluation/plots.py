"""Figures of an evaluation, in the style of the paper's Figs. 7-14 (matplotlib, the ``plot`` extra).

* ``estimator-<signal>.png``: the estimate against the reference (truth or PotAngle)
  above, its error against time below; the scored span only (after the settling time);
* ``errors.png``: RMS and max |error| per estimator, as bars with their values;
* ``error-vs-frequency.png`` (sweeps, e.g. the chirp): the RMS error over each cycle of
  the reference against that cycle's frequency (1 / the time between two upward
  crossings of its mean), so it needs no knowledge of how the sweep was made.

Each figure is written as PNG (and SVG with ``svg=True``). Matplotlib runs headless (Agg).

Two steps, so that a long log's series are gone before matplotlib is imported:
:func:`prepare` reduces an evaluation to what its figures draw (:class:`FigureSet`: each
line of up to MAX_POINTS points, or its min/max band), :func:`write` draws that.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Sequence, Union

import numpy as np

from tiltcan.errors import TiltcanError
from tiltcan.evaluation.scoring import Score, Series

if TYPE_CHECKING:
    from types import ModuleType

    from matplotlib.figure import Figure

    from tiltcan.evaluation.sources import Evaluated

FONT = {"font.size": 12, "axes.titlesize": 14, "axes.labelsize": 13, "legend.fontsize": 11,
        "xtick.labelsize": 11, "ytick.labelsize": 11}
COLOURS = {"TiltAngle": "#d62728", "TiltAccel": "#7f7f7f", "TiltPendulum": "#1f77b4", "TiltAlg1": "#ff7f0e",
           "TiltAlg2": "#2ca02c", "TiltAlg3": "#9467bd", "TiltKalman": "#8c564b"}
STYLES = {"TiltAngle": "--", "TiltAlg3": ":"}  # they often coincide with TiltKalman, TiltAlg2
DPI = 120
MIN_SWEEP_CYCLES = 8     # a reference with fewer cycles is not a sweep
MIN_SWEEP_RATIO = 2.0    # ... nor one whose cycle frequencies span less than this ratio
MAX_POINTS = 20_000      # points drawn per line: a longer one is drawn as its min/max band
BUCKETS = 2_000          # runs of that band (the figures are 1,320 pixels wide)


def _pyplot():
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError as exc:
        raise TiltcanError("figures need matplotlib: pip install 'tiltcan[plot]'") from exc
    plt.rcParams.update(FONT)
    return plt


def _save(fig, path: Path, svg: bool) -> list[Path]:
    paths = [path.with_suffix(".png")]
    fig.savefig(paths[0], dpi=DPI)
    if svg:
        paths.append(path.with_suffix(".svg"))
        fig.savefig(paths[1])
    return paths


def envelope(t: np.ndarray, v: np.ndarray, buckets: int = BUCKETS) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The line (t, v) in ``buckets`` runs of consecutive points: each run's mid time, lowest
    and highest value (nan where it has none). Drawn as a band, a long line costs what a short
    one does (a 20,000-point zigzag of vibration noise took ~80 MB to rasterise); the numbers
    are computed on every point, not on this. No copy of the line is made."""
    n = t.size
    k = -(-n // buckets)
    first = np.arange(0, n, k)
    last = np.minimum(first + k - 1, n - 1)
    with np.errstate(invalid="ignore"):
        lo, hi = np.fmin.reduceat(v, first), np.fmax.reduceat(v, first)  # nan only where all are
    return 0.5 * (t[first] + t[last]), lo, hi


@dataclass(frozen=True)
class Band:
    """A line too long to draw point by point, as its :func:`envelope`."""

    t: np.ndarray
    lo: np.ndarray
    hi: np.ndarray


Line = Union[tuple[np.ndarray, np.ndarray], Band]  # (t, v) of up to MAX_POINTS points, or a band


def reduced(t: np.ndarray, v: np.ndarray) -> Line:
    """What :func:`draw` draws of (t, v): a copy of up to MAX_POINTS points, else its min/max band."""
    if t.size <= MAX_POINTS:
        return t.copy(), v.copy()
    return Band(*envelope(t, v))


def draw(ax, line: Line, t0: float = 0.0, **style: object) -> None:  # type: ignore[no-untyped-def]
    """``ax.plot`` of a line (times less ``t0``), or ``fill_between`` of its band."""
    if isinstance(line, Band):
        ax.fill_between(line.t - t0, line.lo, line.hi, color=style.get("color"), label=style.get("label"),
                        linewidth=0.6, edgecolor=style.get("color"))
        return
    t, v = line
    ax.plot(t - t0, v, **style)


def _span(s: Series, reference: Series, settle_s: float) -> np.ndarray:
    return (s.t >= reference.t[0] + settle_s) & (s.t <= reference.t[-1])


def _spanned(s: Series, reference: Series, settle_s: float) -> tuple[np.ndarray, np.ndarray]:
    """(t, value) of the scored span: views of ``s`` when its times are in order (as a log's
    outputs are), copies otherwise."""
    if s.t.size and bool(np.all(s.t[1:] >= s.t[:-1])):
        a = int(np.searchsorted(s.t, reference.t[0] + settle_s, side="left"))
        b = int(np.searchsorted(s.t, reference.t[-1], side="right"))
        return s.t[a:b], s.value[a:b]
    keep = _span(s, reference, settle_s)
    return s.t[keep], s.value[keep]


@dataclass(frozen=True)
class EstimatorPlot:
    """What ``estimator-<name>.png`` draws."""

    name: str
    reference: Line
    estimate: Line
    error: Line
    error_lim: float | None  # the error axis' half-height (None: matplotlib's)
    stats: str


def estimator_plot(name: str, s: Series, reference: Series, score: Score | None, settle_s: float) -> EstimatorPlot:
    """Angle vs reference and error vs time of one signal, reduced for drawing."""
    t, v = _spanned(s, reference, settle_s)
    ref_from = int(np.searchsorted(reference.t, reference.t[0] + settle_s, side="left"))
    err = np.interp(t, reference.t, reference.value)
    np.subtract(v, err, out=err)
    finite = err[np.isfinite(err)]
    lim = max(0.5, float(np.percentile(np.abs(finite), 99.5)) * 1.3) if finite.size else None
    stats = f"RMS {score.rms:.3f} deg, max {score.max_abs:.3f} deg" if score and score.samples else "no values"
    return EstimatorPlot(name, reduced(reference.t[ref_from:], reference.value[ref_from:]), reduced(t, v),
                         reduced(t, err), lim, stats)


def estimator_figure(plt: "ModuleType", e: EstimatorPlot, t0: float, ref_label: str, title: str) -> "Figure":
    """Angle vs reference (top) and error vs time (bottom) of one signal."""
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(11, 7), sharex=True, height_ratios=(3, 2))
    colour = COLOURS.get(e.name, "#1f77b4")
    draw(top, e.reference, t0, color="black", lw=2.2, label=ref_label)
    draw(top, e.estimate, t0, color=colour, lw=1.1, label=e.name)
    top.set_ylabel("tilt angle, deg")
    top.legend(loc="best")
    top.grid(True, alpha=0.3)
    top.set_title(f"{e.name}: {title} ({e.stats})")
    draw(bottom, e.error, t0, color=colour, lw=1.0)
    bottom.axhline(0.0, color="black", lw=0.8)
    bottom.set_ylabel("error, deg")
    bottom.set_xlabel("time, s")
    bottom.grid(True, alpha=0.3)
    if e.error_lim is not None:
        bottom.set_ylim(-e.error_lim, e.error_lim)
    fig.tight_layout()
    return fig


def errors_figure(plt: "ModuleType", scores: Sequence[Score], title: str) -> "Figure":
    """RMS and max |error| per estimator, grouped bars labelled with their values."""
    shown = [s for s in scores if s.samples]
    x = np.arange(len(shown))
    fig, ax = plt.subplots(figsize=(11, 6))
    w = 0.38
    rms = ax.bar(x - w / 2, [s.rms for s in shown], w, label="RMS error", color="#1f77b4")
    mx = ax.bar(x + w / 2, [s.max_abs for s in shown], w, label="max |error|", color="#ff7f0e")
    for bars in (rms, mx):
        ax.bar_label(bars, fmt="%.2f", padding=2, fontsize=10)
    ax.set_xticks(x, [s.signal for s in shown], rotation=15)
    ax.set_ylabel("error, deg")
    ax.set_yscale("log")
    ax.set_ylim(min([s.rms for s in shown] + [1.0]) / 3, max([s.max_abs for s in shown] + [1.0]) * 3)
    ax.set_title(f"error per estimator: {title}")
    ax.legend(loc="upper right")
    ax.grid(True, axis="y", alpha=0.3, which="both")
    fig.tight_layout()
    return fig


def cycles(reference: Series, start: float) -> tuple[np.ndarray, np.ndarray]:
    """Upward crossings of the reference's mean after ``start``: (crossing times, frequency of each cycle)."""
    keep = reference.t >= start
    t, v = reference.t[keep], reference.value[keep]
    if t.size < 3:
        return np.zeros(0), np.zeros(0)
    x = v - np.mean(v)
    up = np.nonzero((x[:-1] < 0) & (x[1:] >= 0))[0]
    # linear interpolation between the two samples around each crossing
    tc = t[up] - x[up] * (t[up + 1] - t[up]) / (x[up + 1] - x[up])
    if tc.size < 2:
        return tc, np.zeros(0)
    return tc, 1.0 / np.diff(tc)


def is_sweep(reference: Series, settle_s: float) -> bool:
    _, f = cycles(reference, reference.t[0] + settle_s)
    return f.size >= MIN_SWEEP_CYCLES and f.max() / f.min() >= MIN_SWEEP_RATIO


def sweep_errors(s: Series, reference: Series, crossings: np.ndarray) -> np.ndarray:
    """RMS error of ``s`` over each cycle between consecutive ``crossings`` (nan where no values)."""
    out = np.full(max(0, crossings.size - 1), math.nan)
    ok = np.isfinite(s.value) & (s.t >= crossings[0]) & (s.t < crossings[-1]) if crossings.size else None
    if not out.size or not ok.any():  # type: ignore[union-attr]
        return out
    t = s.t[ok]
    err2 = (s.value[ok] - np.interp(t, reference.t, reference.value)) ** 2
    cycle = np.searchsorted(crossings, t, side="right") - 1  # t in [crossings[i], crossings[i + 1])
    n = np.bincount(cycle, minlength=out.size)[:out.size]
    total = np.bincount(cycle, weights=err2, minlength=out.size)[:out.size]
    with np.errstate(invalid="ignore", divide="ignore"):
        out = np.where(n > 0, np.sqrt(total / np.maximum(n, 1)), math.nan)
    return out


def sweep_figure(plt: "ModuleType", frequency: np.ndarray, errors: dict[str, np.ndarray], title: str) -> "Figure":
    fig, ax = plt.subplots(figsize=(11, 6))
    for name, e in errors.items():
        ax.plot(frequency, e, marker="o", ms=4, lw=1.4, color=COLOURS.get(name), ls=STYLES.get(name, "-"), label=name)
    ax.set_xlabel("frequency of the reference's cycle, Hz")
    ax.set_ylabel("RMS error over the cycle, deg")
    ax.set_yscale("log")
    ax.set_title(f"error against frequency: {title}")
    ax.grid(True, alpha=0.3, which="both")
    ax.legend(loc="best", ncols=2)
    fig.tight_layout()
    return fig


@dataclass(frozen=True)
class FigureSet:
    """Every figure of one evaluation, reduced to what is drawn (no series of the log's length)."""

    title: str
    ref_label: str
    t0: float  # the reference's first time: the figures' time axis starts there
    scores: Sequence[Score]
    estimators: list[EstimatorPlot] = field(default_factory=list)
    sweep: tuple[np.ndarray, dict[str, np.ndarray]] | None = None  # cycle frequencies, RMS error per cycle


def prepare(ev: "Evaluated", scores: Sequence[Score], *, settle_s: float = 1.0, title: str = "") -> FigureSet:
    """The figures of one evaluation as data; matplotlib is not needed yet."""
    by_name = {s.signal: s for s in scores}
    names = [s.signal for s in scores if s.samples]
    ref = ev.reference
    sweep = None
    if names and is_sweep(ref, settle_s):
        tc, f = cycles(ref, ref.t[0] + settle_s)
        sweep = (f, {name: sweep_errors(ev.series[name], ref, tc) for name in names})
    return FigureSet(title, "PotAngle" if "PotAngle" in ev.reference_name else "true tilt", float(ref.t[0]),
                     list(scores), [estimator_plot(n, ev.series[n], ref, by_name.get(n), settle_s) for n in names],
                     sweep)


def write(fs: FigureSet, out_dir: Path, *, svg: bool = False) -> list[Path]:
    """Draw a :class:`FigureSet` into ``out_dir`` (created); returns the files written."""
    plt = _pyplot()
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise TiltcanError(f"--plot {out_dir}: cannot create the folder: {exc.strerror or exc}") from exc
    written: list[Path] = []
    for e in fs.estimators:
        fig = estimator_figure(plt, e, fs.t0, fs.ref_label, fs.title)
        written += _save(fig, out_dir / f"estimator-{e.name}", svg)
        plt.close(fig)
    if fs.estimators:
        fig = errors_figure(plt, fs.scores, fs.title)
        written += _save(fig, out_dir / "errors", svg)
        plt.close(fig)
    if fs.sweep is not None:
        fig = sweep_figure(plt, fs.sweep[0], fs.sweep[1], fs.title)
        written += _save(fig, out_dir / "error-vs-frequency", svg)
        plt.close(fig)
    return written


def evaluation_figures(ev: "Evaluated", scores: Sequence[Score], out_dir: Path, *, svg: bool = False,
                       settle_s: float = 1.0, title: str = "") -> list[Path]:
    """Every figure of one evaluation into ``out_dir`` (created); returns the files written."""
    return write(prepare(ev, scores, settle_s=settle_s, title=title), out_dir, svg=svg)
