"""The batch twins agree with the streaming EstimatorBank to 1e-9 deg on the same events.

The reference is the streaming bank itself, fed event by event (``stream``) and read
after every event; nothing here is computed by the batch code and compared with itself.
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from functools import lru_cache

import numpy as np
import pytest

from tiltcan.estimation import EstimationSettings, EstimatorBank
from tiltcan.estimation.batch import (
    ACCEL, GYRO, OTHER, PENDULUM, VALUES, BatchBank, BatchInputs, run_batch, with_params,
)
from tiltcan.estimation.settings import MEASUREMENTS
from tiltcan.sim import simulate

TOL = 1e-9  # deg (deg/s for rate and gyro_bias)
BASE = EstimationSettings()


def kalman(**kw: object) -> EstimationSettings:
    return dataclasses.replace(BASE, kalman=dataclasses.replace(BASE.kalman, **kw))


def stream(settings: EstimationSettings, inputs: BatchInputs, ticks: np.ndarray | None = None):
    """Feed the streaming bank in feed order; every value after every event (and at ticks,
    read as the log loop does: every due time <= an event's time before feeding it)."""
    bank = EstimatorBank(settings)
    n = inputs.n_events
    out = {name: np.empty(n) for name in VALUES}
    t_ev = inputs.event_t()
    tick_vals: dict[str, list[float]] = {name: [] for name in VALUES}
    tick_asin: list[bool] = []
    due = iter(ticks.tolist()) if ticks is not None else iter(())
    nxt = next(due, math.inf)
    for e, (k, i) in enumerate(zip(inputs.kind.tolist(), inputs.index.tolist())):
        t = float(t_ev[e])
        while nxt <= t:
            est = bank.estimates()
            for name in VALUES:
                tick_vals[name].append(getattr(est, name))
            tick_asin.append(bank.take_asin_saturated())
            nxt = next(due, math.inf)
        if k == PENDULUM:
            bank.on_pendulum(t, float(inputs.pendulum_deg[i]))
        elif k == GYRO:
            bank.on_gyro(t, float(inputs.gyro_dps[i]))
        elif k == ACCEL:
            bank.on_accel(t, float(inputs.accel_x[i]), float(inputs.accel_y[i]))
        est = bank.estimates()
        for name in VALUES:
            out[name][e] = getattr(est, name)
    return out, {name: np.asarray(v) for name, v in tick_vals.items()}, np.asarray(tick_asin, dtype=bool)


def assert_same(ref: dict[str, np.ndarray], got: dict[str, np.ndarray] | object, tol: float = TOL) -> None:
    for name in VALUES:
        a, b = ref[name], got[name]
        assert a.shape == b.shape, name
        na, nb = np.isnan(a), np.isnan(b)
        assert np.array_equal(na, nb), f"{name}: nan at different events (first {np.flatnonzero(na != nb)[:3]})"
        if (~na).any():
            err = np.max(np.abs(a[~na] - b[~na]))
            assert err <= tol, f"{name}: max |batch - stream| = {err:.3g}"


@lru_cache(maxsize=None)
def sim_inputs(scenario: str, seconds: float, seed: int, vibration: str | None = None) -> BatchInputs:
    r = simulate(scenario, seconds=seconds, seed=seed, vibration=vibration)
    return BatchInputs.from_arrays((r.pendulum_t, r.pendulum_deg), (r.gyro_t, r.gyro_dps),
                                   (r.accel_t, r.accel_x, r.accel_y))


@pytest.mark.parametrize("scenario,seconds,seed,vibration", [
    ("sigmoid-idle", 5.0, 1, None),
    ("steps-ride", 6.0, 2, None),
    ("rider-lean", 6.0, 3, None),
    ("chirp", 6.0, 4, "idle"),
    ("bench", 3.0, 5, None),
])
def test_batch_matches_stream_on_simulated_scenarios(scenario, seconds, seed, vibration):
    inputs = sim_inputs(scenario, seconds, seed, vibration)
    ref, _, _ = stream(BASE, inputs)
    assert_same(ref, run_batch(BASE, inputs))


@pytest.mark.parametrize("settings", [
    *(kalman(measurement=m) for m in MEASUREMENTS),
    kalman(engine="filterpy"),
    kalman(update_hz=0.0),
    dataclasses.replace(BASE, output_filter=dataclasses.replace(BASE.output_filter, enabled=True)),
    with_params(BASE, prefilter_hz=0.0, window=5),
    with_params(BASE, prefilter_order=4, window=40, damping=0.03, inertia=0.007, lever=0.002),
    with_params(BASE, k=0.03, l=0.008, m=-0.004, n=0.01),
    with_params(BASE, inertia=0.0, damping=0.0),  # probes a Newton step may make, out of bounds:
    with_params(BASE, inertia=-0.01),  # the model's step is skipped (d <= 0), as in the stream
], ids=[*MEASUREMENTS, "filterpy", "update-every", "fir", "no-prefilter", "order4", "alg3", "zero-inertia",
        "negative-inertia"])
def test_batch_matches_stream_for_settings(settings):
    inputs = sim_inputs("sigmoid-ride", 4.0, 7)
    ref, _, _ = stream(settings, inputs)
    assert_same(ref, run_batch(settings, inputs))


def test_faults_scenario_with_gaps_matches():
    """The IMU silent 10-12 s: gyro and accel gaps restart the channels and inflate the Kalman."""
    inputs = sim_inputs("faults", 13.0, 8)
    ref, _, _ = stream(BASE, inputs)
    gyro_t = inputs.gyro_t
    assert np.max(np.diff(gyro_t)) > 1.0  # the gap is really there
    assert_same(ref, run_batch(BASE, inputs))


def _damaged(seed: int) -> BatchInputs:
    """Sim events with nan/inf values, nan timestamps, repeats, times that go back, a gap, OTHER frames."""
    base = sim_inputs("sigmoid-idle", 4.0, seed)
    rng = np.random.default_rng(seed)
    kind = base.kind.copy()
    t = base.event_t()
    a = np.empty(t.size)
    b = np.full(t.size, np.nan)
    for code, arr in ((PENDULUM, base.pendulum_deg), (GYRO, base.gyro_dps), (ACCEL, base.accel_x)):
        sel = kind == code
        a[sel] = arr[base.index[sel]]
    sel = kind == ACCEL
    b[sel] = base.accel_y[base.index[sel]]
    n = t.size
    bad = rng.choice(n, 40, replace=False)
    a[bad[:15]] = np.nan
    a[bad[15:20]] = np.inf
    b[bad[20:25]] = -np.inf
    t[bad[25:30]] = np.nan
    back = rng.choice(np.arange(100, n), 40, replace=False)
    t[back[:20]] -= 0.05  # went back
    t[back[20:]] = t[back[20:] - 3]  # repeats an earlier stamp
    gap = (t > 2.0) & (t < 2.3) & (kind == GYRO)  # a 0.3 s gyro gap
    kind = kind.copy()
    kind[gap] = OTHER
    kind[rng.choice(n, 30, replace=False)] = OTHER
    return BatchInputs.from_events(kind, t, a, b)


@pytest.mark.parametrize("seed", [11, 12])
@pytest.mark.parametrize("measurement", ["model", "accel", "alg3"])
def test_bad_samples_are_rejected_as_the_stream_does(seed, measurement):
    inputs = _damaged(seed)
    settings = kalman(measurement=measurement)
    ref, _, _ = stream(settings, inputs)
    assert_same(ref, run_batch(settings, inputs))


@pytest.mark.parametrize("missing", [PENDULUM, GYRO, ACCEL])
def test_an_input_missing_entirely(missing):
    base = sim_inputs("sigmoid-idle", 3.0, 13)
    keep = base.kind != missing
    t = base.event_t()[keep]
    kind = base.kind[keep]
    a = np.zeros(t.size)
    b = np.zeros(t.size)
    for code, arr in ((PENDULUM, base.pendulum_deg), (GYRO, base.gyro_dps), (ACCEL, base.accel_x)):
        sel = base.kind == code
        a_full = np.zeros(base.n_events)
        a_full[sel] = arr[base.index[sel]]
        a[kind == code] = a_full[keep][kind == code]
    b_full = np.zeros(base.n_events)
    b_full[base.kind == ACCEL] = base.accel_y[base.index[base.kind == ACCEL]]
    b[:] = b_full[keep]
    inputs = BatchInputs.from_events(kind, t, a, b)
    for settings in (BASE, kalman(measurement="accel"), kalman(measurement="pendulum")):
        ref, _, _ = stream(settings, inputs)
        assert_same(ref, run_batch(settings, inputs))


def test_no_events_at_all():
    inputs = BatchInputs.from_arrays()
    res = run_batch(BASE, inputs)
    assert all(res[name].size == 0 for name in VALUES)
    assert np.isnan(res.at_ticks(np.array([0.0, 1.0]))["kalman"]).all()
    assert not res.asin_at_ticks(np.array([0.0, 1.0])).any()


def test_reads_at_ticks_and_the_asin_flag_match_the_log_loop():
    """Ticks every 10 ms (some exactly on an event's stamp); parameters large enough to clip asin."""
    inputs = _damaged(14)
    t = inputs.event_t()
    ticks = np.concatenate([np.arange(0.0, 4.0, 0.01), t[np.isfinite(t)][::997]])
    ticks.sort()
    settings = with_params(BASE, damping=2.0, inertia=0.5, k=3.0)
    ref, ref_ticks, ref_asin = stream(settings, inputs, ticks)
    res = run_batch(settings, inputs)
    fired = ticks[: ref_ticks["kalman"].size]
    assert ref_asin.any() and not ref_asin.all()
    assert_same(ref_ticks, res.at_ticks(fired))
    assert np.array_equal(res.asin_at_ticks(fired), ref_asin)


def test_a_reused_bank_gives_what_a_fresh_one_gives():
    inputs = sim_inputs("sigmoid-idle", 3.0, 15)
    bank = BatchBank(inputs)
    first = with_params(BASE, window=10, damping=0.05)
    second = with_params(BASE, window=20, prefilter_hz=9.0, inertia=0.004, measurement_noise=0.2)
    bank.run(first)
    reused = bank.run(second)
    ref, _, _ = stream(second, inputs)
    assert_same(ref, reused)
    many = bank.run_many([first, second])
    assert_same(ref, many[1])


@pytest.mark.parametrize("param,value", [
    ("damping", 0.0201), ("inertia", 0.00601), ("lever", 1e-5), ("k", 0.0201), ("n", 1e-5),
    ("prefilter_hz", 6.01), ("window", 17), ("gyro_noise", 0.051), ("measurement_noise", 0.501),
])
def test_the_comparison_can_fail(param, value):
    """Perturbing one parameter moves some output far beyond the tolerance: the agreement
    above is not the tolerance swallowing differences."""
    inputs = sim_inputs("sigmoid-ride", 4.0, 7)
    ref, _, _ = stream(BASE, inputs)
    with pytest.raises(AssertionError):
        assert_same(ref, run_batch(with_params(BASE, **{param: value}), inputs), tol=1e3 * TOL)


def test_feed_order_matters_and_is_respected():
    """The same samples merged in another order (accel before gyro at each millisecond) give
    the stream's other answer; the batch follows the order it is given."""
    base = sim_inputs("bench", 2.0, 16)
    t = base.event_t()
    prio = np.choose(base.kind.astype(int), [0, 2, 1])  # pendulum, accel, gyro
    order = np.lexsort((prio, np.round(t, 3)))
    a = np.where(base.kind == PENDULUM, base.pendulum_deg[np.minimum(base.index, base.pendulum_t.size - 1)], 0.0)
    a = np.where(base.kind == GYRO, base.gyro_dps[np.minimum(base.index, base.gyro_t.size - 1)], a)
    a = np.where(base.kind == ACCEL, base.accel_x[np.minimum(base.index, base.accel_t.size - 1)], a)
    b = np.where(base.kind == ACCEL, base.accel_y[np.minimum(base.index, base.accel_t.size - 1)], np.nan)
    other = BatchInputs.from_events(base.kind[order], t[order], a[order], b[order])
    settings = kalman(measurement="accel", update_hz=0.0)
    ref, _, _ = stream(settings, other)
    assert_same(ref, run_batch(settings, other))
    ref_base, _, _ = stream(settings, base)
    assert not np.allclose(ref_base["kalman"][-1], ref["kalman"][-1], atol=1e-9, rtol=0)


def test_with_params_rejects_unknown_names():
    with pytest.raises(KeyError, match="dampin"):
        with_params(BASE, dampin=1.0)
    s = with_params(BASE, damping=0.5, k=0.1, measurement_noise=0.3)
    assert (s.pendulum.damping, s.alg3.k, s.kalman.measurement_noise) == (0.5, 0.1, 0.3)
    assert s.pendulum.inertia == BASE.pendulum.inertia


def test_run_many_matches_the_stream_for_each_set():
    """Several model/Kalman parameter sets in one call (a Newton iteration's probes)."""
    inputs = sim_inputs("sigmoid-idle", 3.0, 17)
    sets = [with_params(BASE, damping=0.02 + 0.01 * i, inertia=0.006 - 0.001 * i, lever=0.001 * i,
                        gyro_noise=0.05 + 0.02 * i) for i in range(4)]
    sets.append(kalman(measurement="alg2"))  # a different plan: its own group
    results = BatchBank(inputs).run_many(sets)
    for s, res in zip(sets, results):
        ref, _, _ = stream(s, inputs)
        assert_same(ref, res)


def test_names_limit_the_work_not_the_numbers():
    inputs = sim_inputs("sigmoid-idle", 3.0, 18)
    settings = with_params(BASE, n=0.01)
    full = run_batch(settings, inputs)
    for names in (("alg3",), ("kalman", "pendulum"), ("alg1",)):
        part = BatchBank(inputs).run(settings, names=names)
        assert part.names == tuple(n for n in VALUES if n in names)
        for n in names:
            assert np.array_equal(part[n], full[n], equal_nan=True)
    with pytest.raises(KeyError, match="kalmn"):
        run_batch(settings, inputs, names=("kalmn",))


def test_cached_kalman_runs_are_reused_only_when_they_apply():
    """Algorithm 3's K changes nothing in the filter unless the filter measures Algorithm 3."""
    inputs = sim_inputs("sigmoid-idle", 3.0, 19)
    bank = BatchBank(inputs)
    for measurement in ("model", "alg3"):
        base = kalman(measurement=measurement)
        bank.run(with_params(base, n=0.02))
        changed = with_params(base, k=0.05, n=0.02)
        ref, _, _ = stream(changed, inputs)
        assert_same(ref, bank.run(changed))


@pytest.mark.parametrize("window", [3, 16, 41])
def test_the_quadratic_replays_the_streams_running_sums_exactly(window):
    """Without a prefilter the differentiator sees the raw samples, and the batch form
    performs the stream's additions in the stream's order: equal to the last bit, across
    restarts after gaps too."""
    from tiltcan.estimation.channels import PendulumChannel

    base = sim_inputs("sigmoid-ride", 4.0, 20)
    keep = ~((base.pendulum_t > 1.0) & (base.pendulum_t < 1.2)) & ~((base.pendulum_t > 2.5) & (base.pendulum_t < 2.56))
    t, phi = base.pendulum_t[keep], base.pendulum_deg[keep]
    settings = with_params(BASE, prefilter_hz=0.0, window=window)
    ch = PendulumChannel(settings.differentiator, settings.gap_s)
    ref = []
    for ti, yi in zip(t.tolist(), phi.tolist()):
        ch.push(ti, yi)
        ref.append((ch.phi_d, ch.phi_dd))
    ref_d, ref_dd = np.array(ref).T
    assert ch.restarts == 2
    front = BatchBank(BatchInputs.from_arrays((t, phi), (base.gyro_t, base.gyro_dps))).front(settings)
    assert np.array_equal(front.phi_d, ref_d, equal_nan=True)
    assert np.array_equal(front.phi_dd, ref_dd, equal_nan=True)


@pytest.mark.skipif(not hasattr(BASE, "mount_offset"), reason="estimation.mount_offset arrives with calibrate")
def test_the_mounting_zero_is_subtracted_as_the_stream_does():
    inputs = sim_inputs("sigmoid-idle", 3.0, 21)
    for fir in (False, True):
        settings = dataclasses.replace(BASE, mount_offset=2.5,
                                       output_filter=dataclasses.replace(BASE.output_filter, enabled=fir))
        ref, _, _ = stream(settings, inputs)
        assert_same(ref, run_batch(settings, inputs))


@pytest.mark.parametrize("measurement", ["model", "alg2", "alg1"])
def test_a_prefilter_change_reruns_what_depends_on_it(measurement):
    """The plan and the recursion are reused across differentiator changes only where they
    do not depend on them (the model's measurements do not; Algorithms 1-2's do)."""
    inputs = sim_inputs("sigmoid-idle", 3.0, 22)
    bank = BatchBank(inputs)
    base = kalman(measurement=measurement)
    bank.run(base)
    for changed in (with_params(base, prefilter_hz=9.0), with_params(base, window=8)):
        ref, _, _ = stream(changed, inputs)
        assert_same(ref, bank.run(changed))


def test_a_diverging_model_diverges_in_both_forms():
    """A tiny negative inertia makes the model unstable: both forms agree while the values
    are physical, and both leave that range (to 1e289, then overflow) at the same events.
    Past overflow the nan pattern may differ (inf * 0 in the batch's block maps)."""
    inputs = sim_inputs("sigmoid-ride", 4.0, 7)
    settings = with_params(BASE, inertia=-1.0e-5)
    ref, _, _ = stream(settings, inputs)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # quietly, as the stream's floats
        got = run_batch(settings, inputs)
    for name in ("model", "kalman"):
        a, b = ref[name], got[name]
        with np.errstate(invalid="ignore"):
            wild_a = ~(np.abs(a) < 1e3)
            wild_b = ~(np.abs(b) < 1e3)
        assert wild_a[-1] and np.array_equal(wild_a, wild_b), name
        ok = ~wild_a
        assert np.max(np.abs(a[ok] - b[ok])) <= TOL, name
