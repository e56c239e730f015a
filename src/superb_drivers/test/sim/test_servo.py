"""The servo physics of the simulated drive (sim.servo, pure Python): interpolation, PID with
torque offset, limits, stop ramps."""

from __future__ import annotations

import math

import pytest
from superb_drivers.sim.servo import CspServo, ServoMode

P = {"kp": 1000.0, "kd": 0.0, "ki": 0.0, "tau_max": 100.0}
DT = 1e-4


def test_the_target_is_interpolated_linearly_over_the_cycle():
    s = CspServo()
    s.hold(0.0)
    s.begin_cycle(0.0, 1e-3, target=0.01, torque_offset=2.0)
    assert s.target_velocity == pytest.approx(10.0)
    for t, want in ((0.0, 0.0), (0.5e-3, 0.005), (1e-3, 0.01), (3e-3, 0.01)):
        tau = s.torque(t, DT, 0.0, ServoMode.TRACKING, P)
        assert s.error == pytest.approx(want)
        assert tau == pytest.approx(P["kp"] * want + 2.0)  # the offset adds as it is
    s.begin_cycle(1e-3, 1e-3)  # no new target: hold the last one
    assert s.target_prev == s.target == pytest.approx(0.01) and s.target_velocity == 0.0


def test_targets_are_clamped_to_the_position_limits():
    s = CspServo()
    s.begin_cycle(0.0, 1e-3, target=2.0, position_min=-1.0, position_max=1.0)
    assert s.target == 1.0 and s.limit_active
    s.begin_cycle(1e-3, 1e-3, target=0.5, position_min=-1.0, position_max=1.0)
    assert s.target == 0.5 and not s.limit_active


def test_torque_saturates_at_the_limit_and_off_gives_none():
    s = CspServo()
    s.hold(0.0)
    s.begin_cycle(0.0, 1e-3, target=1.0)
    assert s.torque(1e-3, DT, 0.0, ServoMode.TRACKING, P) == P["tau_max"]
    assert s.limit_active and s.torque_command == P["tau_max"]
    assert s.torque(1e-3, DT, 0.0, ServoMode.OFF, P) == 0.0
    assert s.torque_command == 0.0


def test_the_integral_is_bounded_by_the_torque_limit():
    gains = {**P, "kp": 0.0, "ki": 2000.0}  # bound tau_max / ki = 0.05 rad s
    s = CspServo()
    s.hold(0.0)
    s.begin_cycle(0.0, 1e-3, target=0.5)
    for k in range(2000):  # 0.2 s at an error of 0.5 rad: 0.1 rad s if unbounded
        tau = s.torque(1e-3 + k * DT, DT, 0.0, ServoMode.TRACKING, gains)
    assert s.integral == pytest.approx(gains["tau_max"] / gains["ki"])
    assert tau == pytest.approx(gains["tau_max"])


def test_disabled_the_target_follows_the_axis():
    s = CspServo()
    s.begin_cycle(0.0, 1e-3, target=0.3, torque_offset=5.0)
    s.follow(0.1)
    s.begin_cycle(1e-3, 1e-3)
    assert s.target == s.target_prev == 0.1 and s.torque_offset == 0.0


def test_a_stop_ramp_brings_an_inertia_to_rest_at_the_deceleration():
    """A unit inertia moving at 1 rad/s, ramp at 10 rad/s^2: at rest after about 0.1 s, having
    travelled about v0^2 / (2 decel) = 0.05 rad."""
    gains = {"kp": 4000.0, "kd": 120.0, "ki": 0.0, "tau_max": 1000.0}
    s = CspServo()
    q, v, t = 0.0, 1.0, 0.0
    for _ in range(100):  # coasting, no torque: the velocity estimate converges
        s.torque(t, DT, q, ServoMode.OFF, gains)
        q += v * DT
        t += DT
    assert s.velocity == pytest.approx(v, rel=1e-6)
    q0, t0 = q, t
    s.start_ramp(t, q, 10.0)
    stopped_at = None
    while t < 0.5 and stopped_at is None:
        tau = s.torque(t, DT, q, ServoMode.RAMPING, gains)
        v += tau * DT
        q += v * DT
        t += DT
        if s.ramp_at_rest:
            stopped_at = t
    assert stopped_at is not None
    assert stopped_at - t0 == pytest.approx(0.1, abs=0.01)
    # the PD loop lags a reference decelerating at a by about a / kp (2.5 mm here)
    assert q - q0 == pytest.approx(0.05, abs=2 * 10.0 / gains["kp"])
    assert abs(v) < 0.02


def test_the_velocity_estimate_follows_the_encoder():
    s = CspServo()
    for k in range(200):  # 20 ms at 2 rad/s
        s.torque(k * DT, DT, 2.0 * k * DT, ServoMode.OFF, P)
    assert s.velocity == pytest.approx(2.0, rel=1e-3)
    assert not math.isnan(s.velocity)
