"""``tiltcan calibrate``: fit the estimators' parameters against PotAngle, or set the mounting zero."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from tiltcan.cli.common import add_settings_options, settings_from_args


def add_subparser(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    parser = subparsers.add_parser(
        "calibrate",
        help="fit the parameters against a potentiometer log, or set the mounting zero",
        description=(
            "Fit the estimators' parameters (paper eq. 23-28) to logs that contain PotAngle "
            "(any python-can format) and write a params file for --params. With --zero LOG: "
            "write estimation.mount_offset from a log recorded at rest at a known angle."
        ),
    )
    parser.add_argument("inputs", type=Path, nargs="*", metavar="IN", help="calibration logs with PotAngle")
    parser.add_argument("-o", "--output", type=Path, required=True, metavar="PARAMS.toml", help="params file to write")
    parser.add_argument("--method", choices=("newton", "scipy"), default="newton",
                        help="newton: the paper's finite-difference Newton, safeguarded (default); "
                             "scipy: scipy.optimize cross-check")
    parser.add_argument("--fit", metavar="LIST", default="pendulum,differentiator,alg3",
                        help="comma-separated groups to fit: pendulum, differentiator, alg3, kalman, accel "
                             "(default: pendulum,differentiator,alg3; kalman, opt-in, fits the Kalman "
                             "noise and keeps it only if it helps on held-out 0.5 s blocks of the log; accel, opt-in, fits the "
                             "accelerometer's offsets from still holds at several angles, for adaptive)")
    parser.add_argument("--zero", type=Path, metavar="LOG", help="set the mounting zero from a rest log instead")
    parser.add_argument("--hinge", type=Path, metavar="LOG",
                        help="identify the pendulum hinge's yaw misalignment (estimation.mounting.hinge_yaw) from a "
                             "vehicle log with three or more straight-line stops and VehicleSpeed, instead")
    parser.add_argument("--angle", type=float, default=0.0, metavar="DEG",
                        help="the known angle of the --zero log, deg (default: 0, level)")
    parser.add_argument("-q", "--quiet", action="store_true", help="no progress bar and no summary on stderr")
    add_settings_options(parser)
    parser.set_defaults(func=_do_calibrate)


def _do_calibrate(args: argparse.Namespace) -> int:
    from tiltcan.calibration.data import CalibrationError

    if not args.output.parent.is_dir():  # before the fit, not after it
        raise CalibrationError(f"params file {args.output}: folder {args.output.parent} does not exist")
    if args.zero is not None and args.hinge is not None:
        raise CalibrationError("give either --zero LOG or --hinge LOG, not both")
    if args.zero is not None or args.hinge is not None:
        if args.inputs:
            raise CalibrationError(f"give either calibration logs or --{'zero' if args.zero else 'hinge'} LOG, not both")
        return _zero(args) if args.zero is not None else _hinge(args)
    if not args.inputs:
        raise CalibrationError("no input log: give one or more logs with PotAngle (or --zero LOG)")
    for p in args.inputs:
        if p.resolve() == args.output.resolve():
            raise CalibrationError(f"params file {args.output}: is an input log; choose another file")
    return _fit(args)


def _fit(args: argparse.Namespace) -> int:
    from tiltcan.calibration.data import read_segment
    from tiltcan.calibration.fit import calibrate
    from tiltcan.calibration.report import params_document
    from tiltcan.calibration.paramsfile import write_params
    from tiltcan.cli.progress import bar

    settings = settings_from_args(args)
    groups = [g.strip() for g in args.fit.split(",") if g.strip()]
    with bar("calibrating: reading logs", total=len(args.inputs) + len(groups), quiet=args.quiet) as advance:
        segs = []
        codec = _codec(settings)
        for p in args.inputs:
            segs.append(read_segment(p, codec))
            advance(1)

        def on_stage(name: str) -> None:
            advance(completed=len(segs) + groups.index(name), description=f"calibrating: fitting {name}")

        cal = calibrate(segs, settings.estimation, args.method, groups, on_stage=on_stage)
    doc, header = params_document(cal, segs, groups)
    write_params(args.output, doc, header)
    if not args.quiet:
        for seg in segs:
            print(f"  {ignored_line(seg)}", file=sys.stderr)
        _summary(cal, args.output)
    if doc["meta"]["verdict"].startswith("weakly"):
        print(f"tiltcan calibrate: warning: {doc['meta']['verdict']}", file=sys.stderr)
    return 0


def _codec(settings: Any) -> Any:
    """tiltcan's codec at the IDs in use ([ids] may move the sensor frames off the vehicle's)."""
    from tiltcan.vehicle.wiring import wiring
    from tiltcan.wire import Codec

    return Codec(ids=wiring(settings).moved)


def ignored_line(seg: Any) -> str:
    """What a log held besides the inputs a fit uses: a car's traffic, extended, FD, error, remote frames."""
    used = sum(len(x) for x in (seg.pendulum_t, seg.gyro_t, seg.accel_t, seg.pot_t))
    ignored = seg.frames - used - seg.rejected
    return (f"{seg.name}: {seg.frames} frames, {used} input samples used, {seg.rejected} rejected, "
            f"{ignored} ignored (other IDs, vehicle speed/yaw, extended, error frames)")


def _summary(cal: Any, out: Path) -> None:
    print(f"calibrate ({cal.method}, {cal.iterations} iterations, {cal.evaluations} evaluations) -> {out}",
          file=sys.stderr)
    for s in cal.stages:
        print(f"  {s.group:<18} eq. 23 RMS {s.before:.4f} -> {s.after:.4f} deg", file=sys.stderr)
    names = " ".join(f"{k} {cal.rms_before[k]:.3f}->{cal.rms_after[k]:.3f}" for k in cal.rms_after)
    print(f"  RMS per estimator, deg: {names}", file=sys.stderr)


def _hinge(args: argparse.Namespace) -> int:
    from tiltcan.calibration.data import read_segment
    from tiltcan.calibration.hinge import fit_hinge
    from tiltcan.calibration.paramsfile import write_params
    from tiltcan.calibration.report import hinge_document

    settings = settings_from_args(args)
    seg = read_segment(args.hinge)
    fit = fit_hinge(seg, settings.estimation.pendulum)
    doc, header = hinge_document(fit, seg)
    write_params(args.output, doc, header)
    if not args.quiet:
        print(f"hinge: yaw {fit.hinge_yaw_deg:+.3f} deg (1 sigma {fit.sigma_deg:.3f}) from {fit.braking_s:.1f} s of "
              f"braking (peak {fit.max_decel_ms2:.1f} m/s^2); pendulum residual {fit.rms_before_deg:.3f} -> "
              f"{fit.rms_after_deg:.3f} deg -> estimation.mounting.hinge_yaw -> {args.output}", file=sys.stderr)
    return 0


def _zero(args: argparse.Namespace) -> int:
    import math

    from tiltcan.calibration.data import CalibrationError, read_segment
    from tiltcan.calibration.report import zero_document
    from tiltcan.calibration.paramsfile import write_params
    from tiltcan.calibration.zero import mounting_zero

    if not math.isfinite(args.angle) or abs(args.angle) > 90.0:
        raise CalibrationError(f"--angle {args.angle}: must be a finite angle within +-90 deg")
    settings = settings_from_args(args)
    seg = read_segment(args.zero, _codec(settings))
    z = mounting_zero(seg, settings.estimation, args.angle)
    if abs(z.offset) > 90.0:
        raise CalibrationError(f"{seg.name}: mounting offset {z.offset:.2f} deg is beyond +-90 deg")
    doc, header = zero_document(z, seg, args.output)
    write_params(args.output, doc, header)
    if not args.quiet:
        print(f"mounting zero: {settings.estimation.primary} reads {z.measured:.3f} deg at rest, known "
              f"{z.angle:g} deg -> estimation.mount_offset = {z.offset:.4f} deg -> {args.output}", file=sys.stderr)
    return 0
