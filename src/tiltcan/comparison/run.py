"""Run tiltcan's estimators, the classic peers, VQF and Fusion over the scenario library; print tables.

    .venv/bin/python -m tiltcan.comparison.run [--seeds report|tune|N,M] [--classes static,chirp]
        [--jobs 2] [--vibrations none,idle,ride,harsh] [--rigs A,B,C,D,E] [--calibrated]

Settings: the estimation defaults with each rig's true normalised pendulum parameters
(what a perfect pendulum calibration would give) and the accelerometer's offsets as
``tiltcan calibrate --fit accel`` fits them from a separate log of the same rig (the
``calibration-holds`` scenario, seed ``CAL_SEED``, written and read back as a candump log);
with ``--calibrated`` the pendulum's parameters too come from ``tiltcan calibrate`` (a 10 s
``calibration`` log of the rig, idle vibration). Every estimator is
read on a 10 ms grid; RMS error after ``scored_from`` (1 s start-up; a static hold
after 4 s of settling). Peers' errors are cached under ``.cache/peers/`` (gitignored),
keyed by the case and the source of the peers module (peers.py: classic; sota.py: VQF and Fusion), so
a changed peer is re-run.
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import math
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from tiltcan.estimation import EstimationSettings, EstimatorBank
from tiltcan.estimation.settings import AccelSettings, Alg3Settings, PendulumSettings
from tiltcan.comparison import peers as peers_mod
from tiltcan.comparison import sota as sota_mod
from tiltcan.sim.library import (CLASSES, REPORT_SEEDS, TUNE_SEEDS, WIDE_RIGS, Case, LibraryRig, cases,
                                 scored_from)

ROOT = Path(__file__).resolve().parents[3]
CACHE = ROOT / ".cache" / "peers"
EVERY = 0.01
OURS = ("pendulum", "model", "kalman", "adaptive")


CAL_SEED = 1000  # the calibration logs' seed: none of the library's


def _calibrated_on(lrig: LibraryRig, scenario: str, seed: int, groups: tuple[str, ...] | None = None,
                   **simulation: object) -> EstimationSettings:
    """``tiltcan calibrate`` (``groups``; None: its defaults) on a log of ``scenario`` on this
    rig with the potentiometer: simulated, written as candump, read back, fitted."""
    import tempfile

    from tiltcan.calibration.data import read_segment
    from tiltcan.calibration.fit import DEFAULT_GROUPS, calibrate
    from tiltcan.sim.logwriter import write_log
    from tiltcan.sim.scenarios import get_scenario
    from tiltcan.sim.simulator import simulate

    spec = get_scenario(scenario)
    sensors = dataclasses.replace(spec.sensors, pendulum=dataclasses.replace(spec.sensors.pendulum,
                                                                             bits=lrig.encoder_bits))
    result = simulate(spec, seed=seed, rig=lrig.rig, sensors=sensors, **simulation)  # type: ignore[arg-type]
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"cal-{lrig.name}.log"
        write_log(result, path, truth=False)
        return calibrate([read_segment(path)], EstimationSettings(), groups=groups or DEFAULT_GROUPS).settings


def accel_calibration(lrig: LibraryRig) -> AccelSettings:
    """The accelerometer calibration a user would make on this rig: ``tiltcan calibrate --fit
    accel`` on the ``calibration-holds`` log."""
    return _calibrated_on(lrig, "calibration-holds", CAL_SEED + WIDE_RIGS.index(lrig), ("accel",)).accel


def accel_calibrations(rigs) -> dict[str, AccelSettings]:
    return {r.name: accel_calibration(r) for r in rigs}


def pendulum_calibration(lrig: LibraryRig, vibration: str = "idle") -> EstimationSettings:
    """``tiltcan calibrate`` with its default groups (pendulum, differentiator, alg3) on a 10 s
    log of the ``calibration`` motion on this rig, engine idling, as issue 9's acceptance
    calibrates: what a user's params file would hold."""
    return _calibrated_on(lrig, "calibration", CAL_SEED + 10 + WIDE_RIGS.index(lrig), seconds=10.0,
                          vibration=vibration)


def rig_settings(result, base: EstimationSettings | None = None) -> EstimationSettings:
    """The defaults with the rig's true normalised parameters (what calibration will give),
    ``adaptive`` as the primary (``kalman`` runs in every configuration)."""
    base = base or EstimationSettings()
    p = result.rig.normalised()
    lever = result.rig.l12 / result.rig.gravity
    return dataclasses.replace(
        base,
        primary="adaptive",  # the bank runs the adaptive estimator only as the primary
        pendulum=PendulumSettings(damping=p["damping"], inertia=p["inertia"], lever=lever),
        alg3=Alg3Settings(k=p["damping"], l=p["inertia"], m=lever - p["inertia"], n=0.0),
    )


def replay(bank: EstimatorBank, result, names: tuple[str, ...]) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Feed the samples in receive-time order; read ``names`` every EVERY s."""
    kinds = np.concatenate([np.zeros(result.pendulum_t.size), np.ones(result.gyro_t.size),
                            np.full(result.accel_t.size, 2.0)])
    ts = np.concatenate([result.pendulum_t, result.gyro_t, result.accel_t])
    a = np.concatenate([result.pendulum_deg, result.gyro_dps, result.accel_x])
    b = np.concatenate([np.zeros(result.pendulum_t.size), np.zeros(result.gyro_t.size), result.accel_y])
    order = np.lexsort((kinds, ts))
    out_t: list[float] = []
    out: dict[str, list[float]] = {n: [] for n in names}
    due = float(ts[order[0]]) + EVERY
    on = (bank.on_pendulum, bank.on_gyro)
    for t, k, x, y in zip(ts[order].tolist(), kinds[order].tolist(), a[order].tolist(), b[order].tolist()):
        while due <= t:
            est = bank.estimates()
            out_t.append(due)
            for n in names:
                out[n].append(est.value(n))
            due += EVERY
        if k == 2.0:
            bank.on_accel(t, x, y)
        else:
            on[int(k)](t, x)
    return np.asarray(out_t), {n: np.asarray(v) for n, v in out.items()}


def _rms(e: np.ndarray) -> float:
    return float(np.sqrt(np.nanmean(e * e)))


PEER_MODULES = (peers_mod, sota_mod)  # the classic peers; VQF and Fusion (each cached on its own source)


def all_peers() -> tuple[str, ...]:
    return tuple(n for m in PEER_MODULES for n in m.PEERS)


def _peer_key(case: Case, module=peers_mod) -> Path:
    src = Path(module.__file__).read_bytes()
    h = hashlib.sha1(src + case.name.encode() + repr(case).encode()).hexdigest()[:16]
    return CACHE / f"{h}.json"


def evaluate_case(case: Case, settings_base: EstimationSettings | None = None,
                  accel: AccelSettings | None = None, fitted: EstimationSettings | None = None) -> dict[str, float]:
    """RMS error (deg) of tiltcan's estimators and every peer on one case (``accel``: the rig's
    accelerometer calibration; None = the base's; ``fitted``: the rig's pendulum calibration
    (:func:`pendulum_calibration`) instead of its true parameters)."""
    result = case.simulate()
    settings = rig_settings(result, settings_base)
    if fitted is not None:
        settings = dataclasses.replace(settings, pendulum=fitted.pendulum, alg3=fitted.alg3,
                                       differentiator=fitted.differentiator)
    if accel is not None:
        settings = dataclasses.replace(settings, accel=accel)
    # the encoder's resolution (a data-sheet value a user configures): what still averaging
    # cannot remove from the pendulum when nothing dithers it
    lsb = 360.0 / 2**case.rig.encoder_bits
    settings = dataclasses.replace(settings, still=dataclasses.replace(settings.still, pendulum_floor=lsb / math.sqrt(12.0)))
    bank = EstimatorBank(settings)
    t, est = replay(bank, result, OURS)
    truth = result.truth_at(t)
    sel = t > scored_from(case)
    out = {n: _rms(v[sel] - truth[sel]) for n, v in est.items()}
    for module in PEER_MODULES:
        key = _peer_key(case, module)
        if key.exists():
            out.update(json.loads(key.read_text()))
            continue
        pe = module.run_peers(result, t)
        rms = {n: _rms(v[sel] - truth[sel]) for n, v in pe.items()}
        key.parent.mkdir(parents=True, exist_ok=True)
        key.write_text(json.dumps(rms))
        out.update(rms)
    return out


def _job(args: tuple[Case, EstimationSettings | None, AccelSettings | None, EstimationSettings | None]
         ) -> tuple[str, dict[str, float]]:
    return args[0].name, evaluate_case(*args)


def run(case_list: list[Case], jobs: int = 2, base: EstimationSettings | None = None,
        accel: dict[str, AccelSettings] | None = None,
        fitted: dict[str, EstimationSettings] | None = None) -> dict[str, dict[str, float]]:
    """``accel``: each rig's accelerometer calibration (:func:`accel_calibrations`); ``fitted``:
    each rig's pendulum calibration (:func:`pendulum_calibration`; absent: true parameters)."""
    accel, fitted = accel or {}, fitted or {}
    work = [(c, base, accel.get(c.rig.name), fitted.get(c.rig.name)) for c in case_list]
    if jobs <= 1:
        return dict(map(_job, work))
    with ProcessPoolExecutor(max_workers=min(jobs, 2)) as pool:
        return dict(pool.map(_job, work, chunksize=2))


def best_peer(row: dict[str, float]) -> tuple[str, float]:
    name = min(all_peers(), key=lambda n: row[n])
    return name, row[name]


def tables(case_list: list[Case], res: dict[str, dict[str, float]], markdown: bool = False) -> str:
    cols = ("pendulum", "kalman", "adaptive", "best peer", "ratio")
    lines: list[str] = []
    for cls in CLASSES:
        mine = [c for c in case_list if c.cls == cls]
        if not mine:
            continue
        lines.append(f"\n**{cls}** (mean / worst RMS deg over rigs x seeds; ratio = adaptive / best peer, per case)\n")
        lines.append("| variant | vibration | " + " | ".join(cols) + " |")
        lines.append("|---|---|" + "---|" * len(cols))
        groups: dict[tuple[str, str], list[Case]] = {}
        for c in mine:
            groups.setdefault((c.variant, c.vibration), []).append(c)
        for (variant, vib), cs in groups.items():
            cells = []
            for col in cols:
                if col == "best peer":
                    v = [best_peer(res[c.name])[1] for c in cs]
                elif col == "ratio":
                    v = [res[c.name]["adaptive"] / best_peer(res[c.name])[1] for c in cs]
                else:
                    v = [res[c.name][col] for c in cs]
                cells.append(f"{np.mean(v):.4f} / {np.max(v):.4f}")
            names = sorted({best_peer(res[c.name])[0] for c in cs})
            cells[3] += " (" + ", ".join(names) + ")"
            lines.append(f"| {variant} | {vib} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def lateral_table(case_list: list[Case], res: dict[str, dict[str, float]], lateral: float) -> str:
    names = ("pendulum", "kalman", "adaptive", *all_peers())
    apparent = math.degrees(math.atan2(lateral, 9.80665))
    lines = [f"lateral {lateral:g} m/s^2 (apparent vertical off by {apparent:.2f} deg): mean RMS deg per class",
             "| class | " + " | ".join(names) + " |", "|---|" + "---|" * len(names)]
    for cls in CLASSES:
        cs = [c for c in case_list if c.cls == cls]
        if cs:
            lines.append(f"| {cls} | " + " | ".join(f"{np.mean([res[c.name][n] for c in cs]):.2f}" for n in names) + " |")
    return "\n".join(lines)


def _seeds(text: str) -> tuple[int, ...]:
    return {"report": REPORT_SEEDS, "tune": TUNE_SEEDS}.get(text) or tuple(int(s) for s in text.split(","))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="report")
    ap.add_argument("--classes", default=",".join(CLASSES))
    ap.add_argument("--vibrations", help="none,idle,ride,harsh (default: each class's own)")
    ap.add_argument("--rigs", help="A,B,C,D,E (default: each class's own: A-C, the widened classes A-E)")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--json", type=Path, help="also write every case's numbers here")
    ap.add_argument("--lateral", type=float, default=0.0,
                    help="constant lateral acceleration of the base, m/s^2 (a steady turn, uncompensated): "
                         "prints every estimator's and peer's mean RMS per class")
    ap.add_argument("--uncalibrated-accel", action="store_true",
                    help="no accelerometer calibration (adaptive's still fusion then averages its own estimate only)")
    ap.add_argument("--calibrated", action="store_true",
                    help="each rig's pendulum, differentiator and Algorithm 3 parameters from `tiltcan calibrate` "
                         "on a 10 s calibration log (idle vibration) instead of the rig's true ones")
    args = ap.parse_args(argv)
    try:
        seeds = _seeds(args.seeds)
    except ValueError:
        print(f"comparison.run: bad --seeds {args.seeds!r} (report, tune or N,M,...)", file=sys.stderr)
        return 2
    bad = [c for c in args.classes.split(",") if c not in CLASSES]
    if bad:
        print(f"comparison.run: unknown class {bad[0]!r} (known: {', '.join(CLASSES)})", file=sys.stderr)
        return 2
    rigs = WIDE_RIGS if args.rigs is None else [r for r in WIDE_RIGS if r.name in args.rigs.split(",")]
    vibrations = None if args.vibrations is None else args.vibrations.split(",")
    case_list = list(cases(seeds, args.classes.split(","), vibrations, rigs, args.lateral))
    rigs = [r for r in rigs if any(c.rig.name == r.name for c in case_list)]
    accel = {} if args.uncalibrated_accel else accel_calibrations(rigs)
    for name, a in accel.items():
        print(f"rig {name}: tiltcan calibrate --fit accel -> offset_x {a.offset_x:+.4f}, offset_y {a.offset_y:+.4f} m/s^2",
              file=sys.stderr)
    fitted = {r.name: pendulum_calibration(r) for r in rigs} if args.calibrated else {}
    for name, f in fitted.items():
        p = f.pendulum
        print(f"rig {name}: tiltcan calibrate -> damping {p.damping:.5f}, inertia {p.inertia:.6f}, "
              f"lever {p.lever:.6f}; differentiator window {f.differentiator.window}", file=sys.stderr)
    res = run(case_list, args.jobs, accel=accel, fitted=fitted)
    if args.lateral:
        print(lateral_table(case_list, res, args.lateral))
        return 0
    print(tables(case_list, res))
    worse = [(n, r["adaptive"], *best_peer(r)) for n, r in res.items() if r["adaptive"] > best_peer(r)[1]]
    print(f"\n{len(res)} cases; adaptive worse than the best peer on {len(worse)}")
    for n, a, p, v in sorted(worse, key=lambda w: w[1] / w[3], reverse=True)[:15]:
        print(f"  {n}: adaptive {a:.4f} vs {p} {v:.4f}")
    if args.json:
        args.json.write_text(json.dumps(res, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
