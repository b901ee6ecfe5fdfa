"""Measured metrics on runs whose answers are known independently."""

from __future__ import annotations

import math

import numpy as np
import pytest

import lab
from lab.analysis import pd_error_dynamics, predicted_overshoot
from lab.metrics import step_metrics
from lab.sim import RunLog, Status


def test_step_metrics_of_an_analytic_error_response():
    zeta, wn, e0 = 0.4, 3.0, 0.8
    wd = wn * math.sqrt(1 - zeta**2)
    t = np.arange(0, 8, 1e-4)
    x = np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta * wn / wd * np.sin(wd * t))
    overshoot, settling = step_metrics(t, (e0 * x)[:, None])
    assert overshoot == pytest.approx(predicted_overshoot(zeta), abs=1e-4)
    # settled when the envelope-bounded response stays within 2 %: between the estimate
    # from the envelope and a bit below it
    assert 0.7 * 4 / (zeta * wn) < settling < 4 / (zeta * wn) * 1.05


def test_simulated_overshoot_matches_the_second_order_formula():
    lesson = lab.load_lesson("pd-horizontal")
    for kd in (1.0, 2.136, 3.0):
        m = lab.run(lesson, settings={"controller.kd": kd, "velocity": "true", "duration": 12.0}).metrics
        zeta, _ = pd_error_dynamics(0.5, 0.1, 10.0, kd)
        assert m["overshoot"] == pytest.approx(predicted_overshoot(zeta), abs=3e-3)


def test_effort_and_rms_of_a_constant_log():
    log = RunLog(2)
    for k in range(1001):
        log.append(k * 1e-3, np.zeros(2), np.array([0.3, 0.4]), np.zeros(2), np.array([2.0, -1.0]))
    from lab.dynamics import PinocchioDynamics
    from lab.robots import load_robot

    robot = load_robot("planar_2r")
    dyn = PinocchioDynamics(robot.model, robot.model.damping, 0.0)
    from lab.metrics import measure

    m = measure(log, Status(), setpoint=False, kp=[1.0, 2.0], dynamics=dyn, dt=1e-3)
    assert m["effort"] == pytest.approx(5.0 * 1001 * 1e-3)  # (4 + 1) N^2 m^2 per second
    assert m["rms_error"] == pytest.approx(0.5) and m["max_error"] == pytest.approx(0.5)
    assert m["lyapunov_initial"] == pytest.approx(0.5 * (0.09 * 1.0 + 0.16 * 2.0))
    assert m["lyapunov_max_increase"] == 0.0


def test_lyapunov_uses_the_mass_matrix():
    from lab.dynamics import PinocchioDynamics
    from lab.metrics import lyapunov
    from lab.robots import load_robot

    robot = load_robot("planar_2r")
    dyn = PinocchioDynamics(robot.model, robot.model.damping, 0.0)
    log = RunLog(2)
    q, v = np.array([0.1, 0.7]), np.array([1.0, -2.0])
    log.append(0.0, q, q, v, np.zeros(2))
    V = lyapunov(log, [3.0, 3.0], dyn)
    assert V[0] == pytest.approx(0.5 * v @ dyn.mass_matrix(q) @ v, rel=1e-12)  # e = 0: all kinetic
