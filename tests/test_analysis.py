"""Linear theory (lab.analysis) against independent computations: polynomial roots,
python-control step responses, scipy root finding and the simulated arm itself."""

from __future__ import annotations

import math

import control
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import brentq

from lab import analysis

M, B = 0.5, 0.1  # the chapter's single joint


@pytest.mark.parametrize("kp, kd", [(10.0, 2.136), (10.0, 4.372), (40.0, 1.0), (2.0, 5.0)])
def test_zeta_and_omega_n_are_the_pole_geometry(kp, kd):
    zeta, wn = analysis.pd_error_dynamics(M, B, kp, kd)
    poles = np.roots([M, B + kd, kp])
    assert np.abs(poles).prod() == pytest.approx(wn**2, rel=1e-9)  # |p1 p2| = omega_n^2
    assert -poles.real.sum() == pytest.approx(2 * zeta * wn, rel=1e-9)  # sum = -2 zeta omega_n


@pytest.mark.parametrize("zeta", [0.1, 0.3, 0.5, 0.7, 0.9])
def test_overshoot_formula_matches_python_control_step(zeta):
    wn = 3.0
    sys = control.tf([wn**2], [1.0, 2 * zeta * wn, wn**2])
    t = np.linspace(0, 40 / (zeta * wn), 200001)
    info = control.step_info(sys, t)
    assert analysis.predicted_overshoot(zeta) == pytest.approx(info["Overshoot"] / 100, abs=1e-4)


def test_settling_time_estimate_and_exact_linear_value():
    # 4 / (zeta omega_n) comes from the e^{-zeta omega_n t} envelope reaching 2 %
    zeta, wn = analysis.pd_error_dynamics(M, B, 10.0, 2.136)
    est = analysis.predicted_settling_time(zeta, wn)
    assert math.exp(-zeta * wn * est) == pytest.approx(math.exp(-4), rel=1e-12)
    lin = analysis.linear_step_metrics(M, B, 10.0, 2.136)
    # the exact 2 % time of the step response lies within a quarter of the estimate
    assert abs(lin["settling_time"] - est) < 0.25 * est
    assert lin["overshoot"] == pytest.approx(analysis.predicted_overshoot(zeta), abs=1e-4)


@pytest.mark.parametrize("kp, theta_d", [(10.0, 0.0), (20.0, 0.7), (5.0, -1.0), (40.0, 2.5)])
def test_pd_gravity_offset_solves_the_balance(kp, theta_d):
    mgr = 0.981

    def tau_g(theta):
        return mgr * math.cos(theta)

    e = analysis.pd_gravity_offset(kp, tau_g, theta_d)
    e_ref = brentq(lambda x: kp * x - mgr * math.cos(theta_d - x), -1.0, 1.0, xtol=1e-14)
    assert e == pytest.approx(e_ref, abs=1e-10)


def test_routh_column_is_the_chapters_for_the_pid_cubic():
    kp, kd, ki = 10.0, 2.136, 5.0
    col = analysis.routh_first_column(analysis.pid_characteristic(M, B, kp, kd, ki) / M)
    expected = [1.0, (B + kd) / M, kp / M - ki / (B + kd), ki / M]
    np.testing.assert_allclose(col, expected, rtol=1e-12)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(-10, 10, allow_nan=False), min_size=3, max_size=6).filter(lambda c: abs(c[0]) > 0.1))
def test_routh_sign_changes_count_right_half_plane_roots(coeffs):
    roots = np.roots(coeffs)
    # skip polynomials with roots on (or numerically at) the imaginary axis
    if np.any(np.abs(roots.real) < 1e-3 * max(1.0, np.abs(roots).max())):
        return
    col = analysis.routh_first_column(coeffs)
    if np.any(np.abs(col[1:]) < 1e-9):
        return  # the epsilon trick is ill-conditioned there
    assert analysis.rhp_roots_by_routh(coeffs) == int(np.sum(roots.real > 0))


@pytest.mark.parametrize("kp, kd", [(10.0, 2.136), (10.0, 4.372), (30.0, 1.0)])
def test_ki_bound_separates_stable_from_unstable(kp, kd):
    bound = analysis.ki_bound(M, B, kp, kd)
    below = np.roots(analysis.pid_characteristic(M, B, kp, kd, 0.999 * bound))
    above = np.roots(analysis.pid_characteristic(M, B, kp, kd, 1.001 * bound))
    assert below.real.max() < 0 < above.real.max()


def test_root_locus_points_are_the_closed_loop_poles():
    kp, kd = 10.0, 2 * math.sqrt(10.0 * M) - B  # critically damped PD
    rl = analysis.root_locus_ki(M, B, kp, kd, ki=20.0)
    for g, roots in zip(rl.gains[::37], rl.roots[::37]):
        direct = np.roots(analysis.pid_characteristic(M, B, kp, kd, g))
        np.testing.assert_allclose(np.sort_complex(roots), np.sort_complex(direct), atol=1e-6)
    np.testing.assert_allclose(
        np.sort_complex(rl.poles), np.sort_complex(np.roots(analysis.pid_characteristic(M, B, kp, kd, 20.0)))
    )
    assert rl.ki_crossing == pytest.approx(analysis.ki_bound(M, B, kp, kd), rel=1e-3)


def test_root_locus_shape_of_figure_11_14():
    kp = 10.0
    kd = 2 * math.sqrt(kp * M) - B
    wn = math.sqrt(kp / M)
    tiny = analysis.root_locus_ki(M, B, kp, kd, ki=0.0, ki_max=1e-3, n=20)
    start = np.sort(tiny.roots[1].real)
    # a tiny Ki: a pole near the origin and the double pole near -omega_n
    assert start[-1] > -0.05 and abs(start[0] + wn) < 0.2 and abs(start[1] + wn) < 0.2
    # the real pole moves left the whole way
    rl = analysis.root_locus_ki(M, B, kp, kd, ki=1.0)
    real_pole = [r[np.argmin(np.abs(r.imag) + 1e3 * (r.real > -wn))].real for r in rl.roots[1:]]
    assert np.all(np.diff(real_pole) <= 1e-9)


def test_pid_bound_matches_the_simulated_arm():
    # the Routh bound against the nonlinear simulation going unstable (g = 0, so linear)
    import lab

    lesson = lab.load_lesson("pid-routh").apply({"gravity": 0.0, "duration": 20.0})
    bound = analysis.ki_bound(M, B, 10.0, 2.136)
    stable = lab.run(lesson, settings={"controller.ki": 0.85 * bound}).metrics
    unstable = lab.run(lesson, settings={"controller.ki": 1.3 * bound}).metrics
    assert not stable["diverged"] and abs(stable["steady_state_error"][0]) < 0.05
    assert unstable["diverged"]
