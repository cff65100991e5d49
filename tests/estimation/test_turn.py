"""Turn compensation on the simulator's vehicle scenarios (issue 14's acceptance 1-3).

Truth is the simulated lean against gravity (tiltcan.sim, checked against an independent
3-D integration in tests/sim/test_vehicle.py); the estimators only see the sensor values.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from tiltcan.estimation import EstimatorBank
from tiltcan.estimation.settings import PendulumSettings, TurnSettings
from tiltcan.estimation.turn import TurnCompensation
from tiltcan.sim import simulate
from turn_compare import TiltcanPeer, errors, events, product_errors, run

TURN_WINDOW = (6.0, 16.0)  # the steady turn of scenario "turn": 10 s between the curvature edges


@pytest.fixture(scope="module")
def turn():
    return simulate("turn", seed=0)


def test_steady_turn_compensated_within_half_a_degree(turn, tmp_path):
    """The TiltAngle `tiltcan process` writes (default primary, auto), not a helper's estimate."""
    rms, _ = product_errors(turn, tmp_path, window=TURN_WINDOW)
    assert rms <= 0.5, rms
    off, _ = product_errors(turn, tmp_path, window=TURN_WINDOW, extra=("estimation.turn.enabled=false",))
    assert off > 10.0  # uncompensated: the apparent vertical, most of the 18.8 deg lean


@pytest.mark.parametrize("scenario", ["s-bend", "roundabout"])
def test_s_bend_and_roundabout_beat_half_the_best_compensated_peer(scenario, tmp_path):
    res = simulate(scenario, seed=0)
    e, _ = errors(res)
    ours = product_errors(res, tmp_path)[0]
    best_peer = min(v[0] for k, v in e.items() if k.endswith(" comp") and not k.startswith("tiltcan"))
    assert ours <= 1.0 and ours <= 0.5 * best_peer, (ours, e)


@pytest.mark.parametrize("seed", [1, 2])
def test_no_false_plausibility_alarms_on_honest_inputs(seed):
    for scenario in ("turn", "s-bend", "roundabout", "turn-braking"):
        _, peers = errors(simulate(scenario, seed=seed), ahrs_filters=False)
        counts = peers["tiltcan comp"].bank.turn.counts
        assert sum(counts.values()) == 0, (scenario, counts)


def test_slipping_wheel_is_detected_and_its_undetected_effect_is_bounded():
    """A speed 30 % high: detected by the |f| check (compensation off, counted); with the
    check off the lean is over-estimated by 6-7 deg in the 18.8 deg turn."""
    res = simulate("turn-slip", seed=0)

    class Watched(TiltcanPeer):
        def value(self) -> float:
            self.active.append(self.bank.turn.active)
            return super().value()

    found = Watched(res, True)
    found.active = []
    blind = TiltcanPeer(res, True)
    blind.bank.reload(dataclasses.replace(blind.bank.settings, turn=TurnSettings(enabled=True, max_force_mismatch=0.0)))
    t, v = run(res, {"found": found, "blind": blind})
    assert found.bank.turn.counts["force_mismatch"] >= 1
    steady = (t > 11.0) & (t < 15.0)
    assert not np.asarray(found.active)[steady].any()  # off while speed and |f| disagree (NO_INPUTS)
    assert np.asarray(found.active)[t > 19.0].all()  # back on the straight, where they agree
    err = v["blind"][steady] - res.truth_at(t[steady])
    # the estimate is the fixed point theta = atan(1.3 v r_body / (g cos theta)): the wrong
    # lean also un-projects the yaw gyro (r_body = r cos(lean)) by the wrong cosine
    lean = math.atan(100 / 30 / 9.80665)
    r_body = (10 / 30) * math.cos(lean)
    theta = lean
    for _ in range(100):
        theta = math.atan(1.3 * 10 * r_body / (9.80665 * math.cos(theta)))
    fixed = math.degrees(theta - lean)
    assert fixed == pytest.approx(5.96, abs=0.02)
    # the Kalman filter's bias state, pushed by the transient, adds up to a degree more
    assert fixed - 0.3 < np.mean(err) < fixed + 1.2


def test_saturated_yaw_gyro_turns_compensation_off_and_is_counted(turn):
    bank = TiltcanPeer(turn, True).bank
    active_during = []
    for t, kind, a, b in events(turn):
        if kind == 4 and 9.0 <= t < 9.5:
            a = 250.0  # spinning / stuck at full scale
        (bank.on_pendulum, bank.on_gyro, bank.on_accel, bank.on_speed, bank.on_yaw)[kind](
            *((t, a) if kind != 2 else (t, a, b)))
        if kind == 0 and 9.2 < t < 10.4:
            active_during.append(bank.turn.active)
    assert bank.turn.counts["yaw_saturated"] >= 40
    assert not any(active_during)  # off through the saturation and hold_s (1 s) after it
    assert bank.turn.active


def test_disabled_compensation_is_exactly_todays_estimator(turn):
    """estimation.turn.enabled = false: speed and yaw frames change nothing, bit for bit."""
    plain, fed = TiltcanPeer(turn, False), TiltcanPeer(turn, False)
    ev = events(turn)
    out_plain, out_fed = [], []
    for t, kind, a, b in ev:
        fed.on(t, kind, a, b)
        if kind < 3:
            plain.on(t, kind, a, b)
        if kind == 0:
            out_plain.append(plain.bank.estimates())
            out_fed.append(fed.bank.estimates())
    assert fed.bank.turn is None and out_plain == out_fed


def test_missing_speed_turns_compensation_off_within_stale_s():
    comp = TurnCompensation(TurnSettings(enabled=True), PendulumSettings())
    beta = math.degrees(math.atan(10 * math.radians(19.1) / 9.80665))
    for k in range(100):
        t = k * 0.01
        if k % 2 == 0 and t < 0.5:
            comp.on_speed(t, 10.0)
        comp.on_yaw(t, 19.1 * math.cos(math.radians(18.8)))
        comp.advance(t + 0.001, 18.8 - beta)  # the pendulum reads the lean against the apparent vertical
        if t < 0.5:
            assert comp.active
            if k >= 10:  # its lean estimate (phi + beta) has converged from phi alone
                assert comp.beta == pytest.approx(beta, abs=1e-6)
        elif t > 0.5 + 0.1:
            assert not comp.active and comp.beta == 0.0


def test_speed_lag_is_extrapolated_with_the_speed_slope():
    """Braking at 4 m/s^2 with a 50 ms lag: the speed used is 0.2 m/s below the last sample."""
    s = TurnSettings(enabled=True, speed_lag_s=0.05, max_force_mismatch=0.0)
    comp = TurnCompensation(s, PendulumSettings())
    for k in range(20):
        comp.on_speed(k * 0.02, 10.0 - 4.0 * k * 0.02)
    comp.on_yaw(0.38, 10.0)
    comp.advance(0.38, 0.0)
    v_used = math.tan(math.radians(comp.beta)) * 9.80665 / math.radians(10.0)
    assert v_used == pytest.approx(10.0 - 4.0 * (0.38 + 0.05), abs=1e-6)


def test_yaw_bias_is_learned_at_standstill():
    comp = TurnCompensation(TurnSettings(enabled=True), PendulumSettings())
    rng = np.random.default_rng(3)
    for k in range(300):
        t = k * 0.01
        if k % 2 == 0:
            comp.on_speed(t, 0.0)
        comp.on_yaw(t, 0.37 + rng.normal(0.0, 0.05))
    assert comp.yaw_bias == pytest.approx(0.37, abs=0.01)
    comp.on_speed(3.0, 10.0)
    comp.on_yaw(3.0, 0.37)
    comp.advance(3.0, 0.0)
    assert comp.active and abs(comp.beta) < 0.01


def test_bank_without_the_setting_has_no_compensator():
    bank = EstimatorBank(dataclasses.replace(TiltcanPeer.__init__.__globals__["rig_settings"](simulate("sigmoid", seconds=1.0))))
    assert bank.turn is None
    bank.on_speed(0.1, 10.0)
    bank.on_yaw(0.1, 5.0)  # ignored, no error


def test_wheel_spinning_up_faster_than_a_vehicle_accelerates_is_counted_but_bunched_frames_are_not():
    comp = TurnCompensation(TurnSettings(enabled=True, max_force_mismatch=0.0), PendulumSettings())
    for k in range(50):  # 10 m/s at 50 Hz, two frames arriving 1 ms apart now and then
        t = k * 0.02 + (0.019 if k % 7 == 0 else 0.0)
        comp.on_speed(t, 10.0 + (1 / 36 if k % 7 == 0 else 0.0))
    assert comp.counts["speed_rate"] == 0
    for k in range(10):  # the rear wheel spins up 3 m/s in 0.1 s (30 m/s^2)
        comp.on_speed(1.0 + k * 0.02, 10.0 + min(3.0, 30.0 * k * 0.02))
    assert comp.counts["speed_rate"] >= 1
    comp.on_yaw(1.2, 5.0)
    comp.advance(1.2, 0.0)
    assert not comp.active  # held off for hold_s
