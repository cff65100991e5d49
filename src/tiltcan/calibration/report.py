"""The params file's content: fitted tables plus ``[meta]`` provenance."""

from __future__ import annotations

import datetime as _dt
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from tiltcan import __version__
from tiltcan.calibration.data import Segment
from tiltcan.calibration.fit import MOTION_HINT, WEAK_EXCITATION, Calibration
from tiltcan.calibration.hinge import HingeFit
from tiltcan.calibration.zero import Zero



def _now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).replace(microsecond=0).isoformat()


def verdict(cal: Calibration) -> str:
    parts = []
    for s in cal.stages:
        if s.group == "accel":
            parts.append(f"accel: least squares over {s.evaluations} still windows")
            continue
        if s.result is None:
            parts.append(f"{s.group}: grid best of {s.evaluations - 1}")
            continue
        state = "converged" if s.result.converged else f"not converged ({s.result.reason})"
        parts.append(f"{s.group}: {state}, Hessian condition {s.result.condition:.3g}")
    ok = all(s.result is None or s.result.converged for s in cal.stages)
    if cal.excitation < WEAK_EXCITATION:  # nan (pendulum not fitted) compares False
        head = (f"weakly identified (resonance excitation {cal.excitation:.1%} < {WEAK_EXCITATION:.0%} "
                f"at f_n {cal.natural_hz:.2f} Hz; {MOTION_HINT})")
    else:
        head = "identified" if ok else "usable, check the log"
    return head + ": " + "; ".join(parts)


def params_document(cal: Calibration, segs: Sequence[Segment], groups: Sequence[str]) -> tuple[dict[str, Any], str]:
    s = cal.settings
    stages = [
        {
            "group": st.group,
            "keys": [k for k in st.keys],
            "rms_before_deg": st.before,
            "rms_after_deg": st.after,
            "iterations": st.result.iterations if st.result else 0,
            "evaluations": st.evaluations,
            "converged": bool(st.result.converged) if st.result else True,
            "reason": (st.result.reason if st.result else "least squares" if st.group == "accel" else "grid search") + (
                "; RMS on the held-out odd 0.5 s blocks, " + ("kept" if st.after < st.before else "not kept")
                if st.group == "kalman" else ""),
            "hessian_condition": float(st.result.condition) if st.result else 0.0,
        }
        for st in cal.stages
    ]
    first = cal.stages[0] if cal.stages else None
    meta: dict[str, Any] = {
        "source": "tiltcan calibrate",
        "tiltcan_version": __version__,
        "date": _now(),
        "method": cal.method,
        "iterations": cal.iterations,
        "evaluations": cal.evaluations,
        "fitted": list(groups),
        "cost": "eq. 23: RMS(theta_est - PotAngle), deg, after the first second of each log",
        # of the model the primary runs: the first stage's, or adaptive's nonlinear one
        "cost_model": cal.primary_cost[0] if cal.primary_cost else (first.group if first else ""),
        "cost_before_deg": cal.primary_cost[1] if cal.primary_cost else (first.before if first else 0.0),
        "cost_after_deg": cal.primary_cost[2] if cal.primary_cost else (first.after if first else 0.0),
        "verdict": verdict(cal),
        "natural_frequency_hz": cal.natural_hz,
        "resonance_excitation": cal.excitation,
        "rms_before_deg": dict(cal.rms_before),
        "rms_after_deg": dict(cal.rms_after),
        "stages": stages,
        "inputs": [{"name": g.name, "sha256": g.sha256, "seconds": round(g.seconds, 3)} for g in segs],
    }
    est: dict[str, Any] = {}
    if "pendulum" in groups:
        est["pendulum"] = {"damping": s.pendulum.damping, "inertia": s.pendulum.inertia, "lever": s.pendulum.lever}
    if "differentiator" in groups:
        est["differentiator"] = {"window": s.differentiator.window, "prefilter_hz": s.differentiator.prefilter_hz}
    if "kalman" in groups and s.kalman != cal.initial.kalman:  # kept: the held-out part improved
        est["kalman"] = {"measurement_noise": s.kalman.measurement_noise, "gyro_noise": s.kalman.gyro_noise}
    if "alg3" in groups:
        est["alg3"] = {"k": s.alg3.k, "l": s.alg3.l, "m": s.alg3.m, "n": s.alg3.n}
    if "accel" in groups and cal.accel is not None:
        est["accel"] = {"offset_x": s.accel.offset_x, "offset_y": s.accel.offset_y,
                        "offset_x_sigma": s.accel.offset_x_sigma, "offset_y_sigma": s.accel.offset_y_sigma,
                        "calibrated": True}
        meta["accel_gravity_ms2"] = cal.accel.gravity
        meta["accel_span_deg"] = cal.accel.span_deg
    if s.mount_offset:
        est["mount_offset"] = s.mount_offset
    header = ("tiltcan parameter file written by `tiltcan calibrate` (read it with --params).\n"
              "[meta] is provenance; the [estimation.*] tables are the fitted parameters.")
    return {"meta": meta, "estimation": est}, header



def zero_document(z: Zero, seg: Segment, out: Path) -> tuple[dict[str, Any], str]:
    meta: dict[str, Any] = {
        "source": "tiltcan calibrate --zero",
        "tiltcan_version": __version__,
        "date": _now(),
        "zero_angle_deg": z.angle,
        "zero_measured_deg": z.measured,
        "zero_rest_seconds": round(z.seconds, 3),
        "zero_rest_check": (f"0.5 s means: gyro deviation {z.gyro_dev_dps:.3f} deg/s, pendulum rate "
                            f"{z.pendulum_rate_dps:.3f} deg/s, pendulum span {z.pendulum_span_deg:.3f} deg"),
        "inputs": [{"name": seg.name, "sha256": seg.sha256, "seconds": round(seg.seconds, 3)}],
    }
    header = ("tiltcan parameter file written by `tiltcan calibrate --zero` (read it with --params).\n"
              "estimation.mount_offset is subtracted from every output angle.")
    return {"meta": meta, "estimation": {"mount_offset": z.offset}}, header


def hinge_document(fit: HingeFit, seg: Segment) -> tuple[dict[str, Any], str]:
    """The params file of ``tiltcan calibrate --hinge``: ``[estimation.mounting] hinge_yaw``."""
    meta: dict[str, Any] = {
        "source": "tiltcan calibrate --hinge",
        "tiltcan_version": __version__,
        "date": _now(),
        "hinge_yaw_sigma_deg": round(fit.sigma_deg, 4),
        "hinge_braking_seconds": round(fit.braking_s, 2),
        "hinge_max_decel_ms2": round(fit.max_decel_ms2, 2),
        "hinge_residual_deg": [round(fit.rms_before_deg, 4), round(fit.rms_after_deg, 4)],
        "inputs": [{"name": seg.name, "sha256": seg.sha256, "seconds": round(seg.seconds, 3)}],
    }
    header = ("tiltcan parameter file written by `tiltcan calibrate --hinge` (read it with --params).\n"
              "estimation.mounting.hinge_yaw: the pendulum hinge's yaw off the roll axis; braking's swing of the\n"
              "pendulum is removed with it (with the vehicle inputs, estimation.turn.enabled).")
    return {"meta": meta, "estimation": {"mounting": {"hinge_yaw": round(fit.hinge_yaw_deg, 4)}}}, header
