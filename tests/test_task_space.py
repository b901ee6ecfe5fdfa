"""Task-space control on SE(3) and the IK route, each against an independent computation.

Independent here means: matrix exponentials and logarithms by scipy on 4x4 matrices,
adjoints built by hand from R and [p], Jacobians and their rates by finite differences of
the forward kinematics, M from CRBA and h from RNEA (the controller uses M^-1 from
computeMinverse and one RNEA call), and full simulations with the true plant.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from scipy.linalg import expm, logm

from lab import se3
from lab.controllers.base import Sensed
from lab.controllers.computed_torque import ComputedTorque
from lab.controllers.task_space import TaskSpace, feedforward
from lab.exceptions import ConfigError, InvalidGain
from lab.ik import IKReference, damped_pinv, solve_ik
from lab.model import ModelError, controller_model
from lab.plant import Plant
from lab.robots import load_robot
from lab.sim import Simulation
from lab.trajectories import SetPoint

DT = 1e-3
GAINS = {"kp": 100.0, "kd": 20.0}  # [1/s^2], [1/s]: critically damped, settles in ~0.6 s
RNG = np.random.default_rng(11)


# --- independent SE(3) maths (book order: omega first) -----------------------------------


def hat3(w):
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def twist_matrix(V):
    """[V] in se(3), V = (omega, v)."""
    out = np.zeros((4, 4))
    out[:3, :3] = hat3(V[:3])
    out[:3, 3] = V[3:]
    return out


def vee(Vm):
    return np.array([Vm[2, 1], Vm[0, 2], Vm[1, 0], Vm[0, 3], Vm[1, 3], Vm[2, 3]])


def adjoint_by_hand(T):
    R, p = T[:3, :3], T[:3, 3]
    Ad = np.zeros((6, 6))
    Ad[:3, :3] = R
    Ad[3:, :3] = hat3(p) @ R
    Ad[3:, 3:] = R
    return Ad


def log_by_scipy(T):
    return vee(np.real(logm(T)))


def random_pose(rng, angle_max=2.5):
    w = rng.normal(size=3)
    w *= rng.uniform(0.1, angle_max) / np.linalg.norm(w)
    return se3.exp6(np.concatenate([w, rng.normal(size=3)]))


# --- fixtures ---------------------------------------------------------------------------


@pytest.fixture(scope="module")
def ur5():
    return load_robot("ur5")


def fid_of(robot):
    return robot.model.getFrameId(robot.ee_frame)


def fk(robot, q):
    return se3.frame_pose(robot.model, robot.model.createData(), np.asarray(q, float), fid_of(robot))


def book_rows(J):
    """A Jacobian with pinocchio's rows (v, omega) -> the book's rows (omega, v)."""
    return np.vstack([J[3:], J[:3]])


def jacobian_fd(robot, q, h=1e-6):
    """J_b (6, nv) in pinocchio's row order (v, omega), column i = log(T(q)^-1 T(q + h e_i)) / h, central."""
    T0 = fk(robot, q).homogeneous
    cols = []
    for i in range(robot.nv):
        dq = np.zeros(robot.nv)
        dq[i] = h
        plus = log_by_scipy(np.linalg.solve(T0, fk(robot, q + dq).homogeneous))
        minus = log_by_scipy(np.linalg.solve(T0, fk(robot, q - dq).homogeneous))
        cols.append(se3.to_pin((plus - minus) / (2 * h)))
    return np.array(cols).T


def mass_and_h(dyn, q, v):
    m, d = dyn.model, dyn.model.createData()
    M = pin.crba(m, d, q)
    M = np.triu(M) + np.triu(M, 1).T
    h = pin.rnea(m, d, q, v, np.zeros(dyn.nv)) + dyn.b * v
    return M, h


def simulate(robot, controller, reference, q0, seconds):
    plant = Plant(robot.model, 9.81)
    sim = Simulation(plant, controller, reference, DT, "finite_difference", q0, capacity=int(seconds / DT) + 2)
    sim.run(seconds)
    return sim


def task_space(robot, se3_ref, model_error=None, **kw):
    dyn = controller_model(robot.model, 9.81, model_error or ModelError(), fast=False)
    return TaskSpace(robot.nv, False, DT, dyn, frame=robot.ee_frame, se3_ref=se3_ref, **(GAINS | kw))


def ik_route(robot, se3_ref, q0, model_error=None):
    dyn = controller_model(robot.model, 9.81, model_error or ModelError(), fast=False)
    return ComputedTorque(robot.nv, False, DT, dyn, **GAINS), IKReference(robot.model, robot.ee_frame, se3_ref, q0)


# --- SE(3) helpers --------------------------------------------------------------------


def test_exp_and_log_agree_with_matrix_exponential_and_logarithm():
    for _ in range(20):
        S = np.concatenate([RNG.normal(size=3) * 0.8, RNG.normal(size=3)])
        X = se3.exp6(S)
        assert np.allclose(X.homogeneous, expm(twist_matrix(S)), atol=1e-12)
        assert np.allclose(se3.log6(X), S, atol=1e-10)  # |omega| < pi: log is exp's inverse
        assert np.allclose(se3.log6(X), log_by_scipy(X.homogeneous), atol=1e-9)
        Y = random_pose(RNG)
        assert np.allclose(se3.exp6(se3.log6(Y)).homogeneous, Y.homogeneous, atol=1e-10)


def test_book_order_puts_rotation_first():
    X = pin.SE3(pin.rpy.rpyToMatrix(0.0, 0.0, 0.3), np.array([1.0, 2.0, 3.0]))
    S = se3.log6(pin.SE3(X.rotation, np.zeros(3)))
    assert np.allclose(S, [0, 0, 0.3, 0, 0, 0])
    assert np.allclose(se3.log6(pin.SE3(np.eye(3), X.translation)), [0, 0, 0, 1, 2, 3])
    V = np.arange(6.0)
    assert np.allclose(se3.to_book(se3.to_pin(V)), V)
    assert np.allclose(se3.twist(V).angular, V[:3]) and np.allclose(se3.twist(V).linear, V[3:])


def test_adjoint_equals_hand_built_matrix_and_conjugation():
    for _ in range(20):
        X = random_pose(RNG)
        V = RNG.normal(size=6)
        Ad = adjoint_by_hand(X.homogeneous)
        assert np.allclose(se3.adjoint(X), Ad, atol=1e-12)
        assert np.allclose(se3.to_book(X.act(se3.twist(V)).vector), Ad @ V, atol=1e-12)
        # [Ad_X V] = X [V] X^-1
        T = X.homogeneous
        assert np.allclose(twist_matrix(Ad @ V), T @ twist_matrix(V) @ np.linalg.inv(T), atol=1e-10)
        # Ad_{X^-1} = Ad_X^-1 and Ad_{XY} = Ad_X Ad_Y
        Y = random_pose(RNG)
        assert np.allclose(se3.adjoint(X.inverse()), np.linalg.inv(Ad), atol=1e-10)
        assert np.allclose(se3.adjoint(X * Y), Ad @ adjoint_by_hand(Y.homogeneous), atol=1e-10)


def test_rotation_error_and_pose_errors_by_hand(ur5):
    q = ur5.q_home
    X0 = fk(ur5, q)
    R_turn = pin.rpy.rpyToMatrix(0.0, 0.0, 0.2)
    target = pin.SE3(X0.rotation @ R_turn, X0.translation + np.array([0.03, -0.04, 0.0]))

    class Log:  # a run that never moved
        t = np.arange(5) * DT
        q = np.tile(ur5.q_home, (5, 1))

    err = se3.pose_errors(Log, se3.FixedTarget(target), ur5.model, ur5.ee_frame)
    assert err.position_final == pytest.approx(0.05, abs=1e-12)
    assert err.position_rms == pytest.approx(0.05, abs=1e-12)
    assert err.rotation_final == pytest.approx(0.2, abs=1e-12)
    assert err.as_metrics()["rotation_error_max"] == pytest.approx(0.2, abs=1e-12)


# --- SE(3) references -------------------------------------------------------------------


def _check_twists(ref, times, h=1e-5, tol=1e-6):
    for t in times:
        X = ref(t).X.homogeneous
        V_fd = (
            log_by_scipy(np.linalg.solve(X, ref(t + h).X.homogeneous))
            - log_by_scipy(np.linalg.solve(X, ref(t - h).X.homogeneous))
        ) / (2 * h)
        assert np.allclose(ref(t).V, V_fd, atol=tol), t  # [V_d] = X^-1 Xdot, in {d}
        Vdot_fd = (ref(t + h).V - ref(t - h).V) / (2 * h)
        assert np.allclose(ref(t).Vdot, Vdot_fd, atol=1e-4), t


def test_screw_motion_twists_match_finite_differences_and_ends():
    Xa, Xb = random_pose(RNG, 2.0), random_pose(RNG, 2.0)
    ref = se3.ScrewMotion(Xa, Xb, T=2.0, t0=0.5)
    _check_twists(ref, [0.6, 1.0, 1.5, 2.2])
    assert np.allclose(ref(0.0).X.homogeneous, Xa.homogeneous)
    assert np.allclose(ref(2.5).X.homogeneous, Xb.homogeneous, atol=1e-12)
    assert np.allclose(ref(2.5).V, 0) and np.allclose(ref(0.2).Vdot, 0)
    # a straight line in SE(3): the whole move is one constant twist S, scaled by s(t)
    mid = se3.log6(Xa.actInv(ref(1.5).X))
    assert np.allclose(mid, 0.5 * ref.S, atol=1e-10)


def test_circle_stays_on_its_circle_with_fixed_orientation():
    R = pin.rpy.rpyToMatrix(0.3, -0.2, 1.0)
    c, n = np.array([0.4, 0.1, 0.3]), np.array([0.0, 1.0, 1.0])
    ref = se3.Circle(c, 0.12, rotation=R, normal=n, frequency=0.5, ramp=0.4)
    _check_twists(ref, [0.1, 0.3, 0.4, 0.9, 1.7])
    for t in np.linspace(0, 3, 13):
        X = ref(t).X
        assert np.linalg.norm(X.translation - c) == pytest.approx(0.12)
        assert (X.translation - c) @ n == pytest.approx(0.0, abs=1e-12)
        assert np.allclose(X.rotation, R)
        assert np.allclose(ref(t).V[:3], 0)
    assert np.allclose(ref(0.0).V, 0)  # the ramp starts from rest
    speed = np.linalg.norm(ref(2.0).V)
    assert speed == pytest.approx(2 * np.pi * 0.5 * 0.12)


def test_references_from_lesson_fields():
    X0 = random_pose(RNG)
    screw = se3.build_reference("se3_screw", X0, position=[0.4, 0.2, 0.3], rpy=[np.pi, 0.0, 0.5], T=1.0)
    assert np.allclose(screw(0.0).X.homogeneous, X0.homogeneous)
    assert np.allclose(screw(1.0).X.homogeneous, se3.pose([0.4, 0.2, 0.3], [np.pi, 0.0, 0.5]).homogeneous)
    fixed = se3.build_reference("se3_fixed", X0, position=[0.4, 0.2, 0.3])
    assert np.allclose(fixed(3.0).X.rotation, X0.rotation) and fixed.moving is False
    circle = se3.build_reference("se3_circle", X0, radius=0.05, normal=[1.0, 0.0, 0.0])
    assert np.allclose(circle(0.0).X.homogeneous, X0.homogeneous)  # through the start, its orientation
    with pytest.raises(ConfigError, match="reference.position"):
        se3.build_reference("se3_screw", X0)


# --- kinematics and the task-space mass matrix ----------------------------------------------


def test_body_jacobian_rate_matches_finite_difference_along_a_trajectory(ur5):
    m, d, fid = ur5.model, ur5.model.createData(), fid_of(ur5)
    q0, v0, a0 = ur5.q_home, np.array([0.3, -0.5, 0.7, 0.2, -0.4, 0.9]), np.array([0.5, -1.0, 0.4, 0.8, -0.6, 1.1])

    def J(q):
        return pin.computeFrameJacobian(m, d, q, fid, pin.LOCAL)

    for t in (0.0, 0.4, 0.9):
        q, qdot = q0 + v0 * t + 0.5 * a0 * t * t, v0 + a0 * t
        h = 1e-6
        qp = q0 + v0 * (t + h) + 0.5 * a0 * (t + h) ** 2
        qm = q0 + v0 * (t - h) + 0.5 * a0 * (t - h) ** 2
        Jdot_fd = (J(qp) - J(qm)) / (2 * h)
        pin.computeJointJacobiansTimeVariation(m, d, q, qdot)
        Jdot = pin.getFrameJacobianTimeVariation(m, d, fid, pin.LOCAL)
        assert np.allclose(Jdot, Jdot_fd, atol=1e-7)
        assert np.allclose(J(q), jacobian_fd(ur5, q), atol=1e-6)  # J_b itself, by the log


def test_lambda_is_the_inverse_of_J_Minv_JT_for_the_ur5(ur5):
    # damping 1e-9: the definition; the default damping is checked against its own bound
    for k in range(4):
        q = ur5.q_home + RNG.uniform(-0.5, 0.5, 6)
        v = RNG.normal(size=6) * 0.3
        dyn = controller_model(ur5.model, 9.81, ModelError(), fast=False)
        M, _ = mass_and_h(dyn, q, v)
        Jfd = jacobian_fd(ur5, q)
        A = Jfd @ np.linalg.solve(M, Jfd.T)
        Lambda_def = np.linalg.inv(A)
        exact = TaskSpace(
            6, False, DT, dyn, frame=ur5.ee_frame, se3_ref=se3.FixedTarget(fk(ur5, q)), damping=1e-9, **GAINS
        )
        exact.compute(0.0, Sensed(q, v, np.zeros(6, bool)), None)
        scale = np.linalg.norm(Lambda_def, 2)
        assert np.linalg.norm(exact.Lambda - Lambda_def, 2) < 1e-6 * scale
        damped = TaskSpace(6, False, DT, dyn, frame=ur5.ee_frame, se3_ref=se3.FixedTarget(fk(ur5, q)), **GAINS)
        damped.compute(0.0, Sensed(q, v, np.zeros(6, bool)), None)
        w = np.linalg.eigvalsh(A)
        bound = (damped.damping * w[-1] / w[0]) ** 2  # relative change w/(w^2+l^2) vs 1/w
        assert np.linalg.norm(damped.Lambda - Lambda_def, 2) <= 1.01 * bound * scale + 1e-9 * scale


def test_model_error_enters_through_the_models_mass_matrix(ur5):
    q, v = ur5.q_home, np.zeros(6)
    X = se3.FixedTarget(fk(ur5, q))
    exact, heavy = task_space(ur5, X), task_space(ur5, X, ModelError(mass=0.3))
    for c in (exact, heavy):
        c.compute(0.0, Sensed(q, v, np.zeros(6, bool)), None)
    # masses and rotational inertias x 1.3 with the same centres of mass: M~ = 1.3 M
    assert np.allclose(heavy.Lambda, 1.3 * exact.Lambda, rtol=1e-3)


def body_jacobian_book(robot, q):
    """J_b with the book's rows (J_b itself is checked against the log in the test above)."""
    m = robot.model
    return book_rows(pin.computeFrameJacobian(m, m.createData(), q, fid_of(robot), pin.LOCAL))


def adjoint_twist(robot, ref, q, v, t, s):
    """[Ad_{X_sb(s)^-1 X_sd(s)}] V_d(s) while the arm moves along q(s) = q + v (s - t)."""
    Tb = fk(robot, q + v * (s - t)).homogeneous
    return adjoint_by_hand(np.linalg.solve(Tb, ref(s).X.homogeneous)) @ ref(s).V


def test_control_law_equals_the_chapters_formula(ur5):
    """tau = J^T [Lambda (d/dt(Ad V_d) + Kp X_e + Kd V_e) + eta], every term computed apart."""
    dyn = controller_model(ur5.model, 9.81, ModelError(), fast=False)
    X_start = fk(ur5, ur5.q_home)
    ref = se3.ScrewMotion(X_start, X_start * se3.exp6([0.3, -0.2, 0.4, 0.1, 0.05, -0.1]), T=2.0)
    kp = np.array([80.0, 90.0, 100.0, 110.0, 120.0, 130.0])  # book order: rotation, then translation
    kd = np.array([15.0, 16.0, 17.0, 18.0, 19.0, 20.0])
    for t in (0.5, 1.0, 1.4):
        q = ur5.q_home + RNG.uniform(-0.1, 0.1, 6)
        v = RNG.normal(size=6) * 0.4
        ctl = TaskSpace(6, False, DT, dyn, frame=ur5.ee_frame, se3_ref=ref, damping=1e-10, kp=kp, kd=kd)
        tau = ctl.compute(t, Sensed(q, v, np.zeros(6, bool)), None)

        # every term by hand, in the book's order
        T_sb = fk(ur5, q).homogeneous
        X_sd, V_d, _ = ref(t)
        T_bd = np.linalg.solve(T_sb, X_sd.homogeneous)
        X_e = log_by_scipy(T_bd)
        Jb = body_jacobian_book(ur5, q)
        V_b = Jb @ v
        V_e = adjoint_by_hand(T_bd) @ V_d - V_b
        h = 1e-6
        ff = (adjoint_twist(ur5, ref, q, v, t, t + h) - adjoint_twist(ur5, ref, q, v, t, t - h)) / (2 * h)
        a = ff + kp * X_e + kd * V_e
        M, hh = mass_and_h(dyn, q, v)
        Jdot = (body_jacobian_book(ur5, q + v * h) - body_jacobian_book(ur5, q - v * h)) / (2 * h)
        Lam = np.linalg.inv(Jb @ np.linalg.solve(M, Jb.T))
        eta = Lam @ (Jb @ np.linalg.solve(M, hh) - Jdot @ v)
        tau_book = Jb.T @ (Lam @ a + eta)
        # (measured: agreement to ~1e-12 of the largest entry)
        assert np.abs(tau - tau_book).max() < 1e-8 * np.abs(tau_book).max()
        assert np.allclose(ctl.X_e, X_e, atol=1e-10) and np.allclose(ctl.V_e, V_e, atol=1e-8)
        assert np.abs(se3.to_book(ctl.eta) - eta).max() < 1e-8 * np.abs(eta).max()
        # and with the exact model the arm really accelerates as commanded: Vdot_b = a
        qddot = pin.aba(ur5.model, ur5.model.createData(), q, v, tau)
        Vdot_b = Jb @ qddot + Jdot @ v
        assert np.abs(Vdot_b - a).max() < 1e-6 * np.abs(a).max()


def test_feedforward_is_the_derivative_of_the_adjoint_twist():
    Xbd0, Vd0, Vdd = random_pose(RNG), RNG.normal(size=6), RNG.normal(size=6)
    V_b = RNG.normal(size=6)  # the arm's body twist (book order)
    h = 1e-6

    def Xbd(s):  # Xdot_bd = -[V_b] X_bd + X_bd [V_d]: integrate both sides' flows for s
        return se3.exp6(-V_b * s) * Xbd0 * se3.exp6(Vd0 * s + 0.5 * Vdd * s * s)

    def W(s):
        return se3.adjoint(Xbd(s)) @ (Vd0 + Vdd * s)

    _, ff = feedforward(Xbd0, se3.twist(Vd0), se3.twist(Vdd), se3.to_pin(V_b))
    assert np.allclose(se3.to_book(ff), (W(h) - W(-h)) / (2 * h), atol=1e-6)


# --- closed loop: convergence to a reachable fixed target -------------------------------------

STARTS = [
    [0.0, -1.2, 1.4, -1.8, -1.57, 0.0],  # home
    [0.3, -1.0, 1.1, -1.4, -1.3, 0.5],
    [-0.4, -1.5, 1.8, -2.1, -1.9, -0.4],
]
Q_TARGET = np.array([0.25, -1.05, 1.2, -1.7, -1.4, 0.3])


@pytest.mark.parametrize("q0", STARTS)
def test_task_space_converges_to_a_reachable_target_with_the_exact_model(ur5, q0):
    target = se3.FixedTarget(fk(ur5, Q_TARGET))
    ctl = task_space(ur5, target)
    sim = simulate(ur5, ctl, SetPoint(q0, 6, False), np.array(q0), 2.5)
    assert not sim.status.diverged
    err = se3.pose_errors(sim.log, target, ur5.model, ur5.ee_frame)
    assert err.position_final < 1e-3 and err.rotation_final < 0.01
    assert err.position_final < 1e-6  # in fact to numerical precision
    assert ctl.notice is None


@pytest.mark.parametrize("q0", STARTS)
def test_ik_route_reaches_the_same_poses(ur5, q0):
    target = se3.FixedTarget(fk(ur5, Q_TARGET))
    ctl, ref = ik_route(ur5, target, q0)
    assert ref.moving is False and ref.q.shape == (6,)
    sim = simulate(ur5, ctl, ref, np.array(q0), 2.5)
    assert not sim.status.diverged
    err = se3.pose_errors(sim.log, target, ur5.model, ur5.ee_frame)
    assert err.position_final < 1e-3 and err.rotation_final < 0.01
    assert ref.notice is None


def test_both_options_track_the_same_screw_motion_and_degrade_with_model_error(ur5):
    X0 = fk(ur5, ur5.q_home)
    results = {}
    for label, me in (("exact", ModelError()), ("mass+30%", ModelError(mass=0.3))):
        for route in ("task_space", "ik"):
            ref = se3.ScrewMotion(X0, X0 * se3.exp6([0.3, -0.2, 0.4, 0.1, 0.08, -0.12]), T=1.5)
            if route == "task_space":
                sim = simulate(ur5, task_space(ur5, ref, me), SetPoint(ur5.q_home, 6, False), ur5.q_home, 2.5)
            else:
                ctl, jref = ik_route(ur5, ref, ur5.q_home, me)
                sim = simulate(ur5, ctl, jref, ur5.q_home, 2.5)
            assert not sim.status.diverged
            results[label, route] = se3.pose_errors(sim.log, ref, ur5.model, ur5.ee_frame)
    for route in ("task_space", "ik"):
        exact, heavy = results["exact", route], results["mass+30%", route]
        assert exact.position_max < 1e-3 and exact.rotation_max < 0.01  # on the trajectory
        assert exact.position_final < 1e-6
        assert heavy.position_final > 5e-3 and heavy.position_rms > 10 * exact.position_rms


def test_gains_are_in_the_books_order_rotation_first(ur5):
    # no rotational stiffness or damping: with the exact model the commanded rotational
    # acceleration is zero, so the orientation error stays what it was
    q0 = np.array(STARTS[1])
    target = se3.FixedTarget(fk(ur5, Q_TARGET))
    ctl = task_space(ur5, target, kp=[0, 0, 0, 100, 100, 100], kd=[0, 0, 0, 20, 20, 20])
    sim = simulate(ur5, ctl, SetPoint(q0, 6, False), q0, 2.0)
    err = se3.pose_errors(sim.log, target, ur5.model, ur5.ee_frame)
    rot0 = se3.rotation_error(fk(ur5, q0).rotation, target.X_end.rotation)
    assert rot0 > 0.1
    assert err.position_final < 1e-3
    assert err.rotation_final == pytest.approx(rot0, abs=0.02)


def test_bad_gains_name_the_order(ur5):
    with pytest.raises(InvalidGain, match=r"6 in the order \(omega_x"):
        task_space(ur5, None, kp=[1.0, 2.0, 3.0, 4.0])
    with pytest.raises(InvalidGain, match="must be in"):
        task_space(ur5, None, kd=-1.0)


def test_set_target_moves_a_running_controller(ur5):
    target = se3.FixedTarget(fk(ur5, ur5.q_home))
    ctl = task_space(ur5, target)
    sim = simulate(ur5, ctl, SetPoint(ur5.q_home, 6, False), ur5.q_home, 0.5)
    new = fk(ur5, Q_TARGET)
    ctl.set_target(new)
    sim.run(2.5)
    X = fk(ur5, sim.log.q[-1])
    assert np.linalg.norm(X.translation - new.translation) < 1e-3
    assert se3.rotation_error(X.rotation, new.rotation) < 0.01


def test_a_redundant_arm_holds_its_pose_and_its_elbow():
    panda = load_robot("panda")
    target = se3.FixedTarget(fk(panda, panda.q_home) * se3.exp6([0.2, -0.1, 0.2, 0.05, 0.05, -0.05]))
    ctl = task_space(panda, target)
    sim = simulate(panda, ctl, SetPoint(panda.q_home, 7, False), panda.q_home, 2.5)
    err = se3.pose_errors(sim.log, target, panda.model, panda.ee_frame)
    assert err.position_final < 1e-3 and err.rotation_final < 0.01
    assert np.abs(sim.log.qdot[-1]).max() < 1e-2  # self-motion damped: the elbow does not fall
    assert np.abs(sim.log.q[-1] - panda.q_home).max() < 1.0


# --- inverse kinematics ---------------------------------------------------------------


def test_ik_solves_poses_from_nearby_guesses(ur5):
    m, d, fid = ur5.model, ur5.model.createData(), fid_of(ur5)
    for _ in range(10):
        q_true = ur5.q_home + RNG.uniform(-0.8, 0.8, 6)
        X = fk(ur5, q_true)
        sol = solve_ik(m, d, fid, X, q_true + RNG.uniform(-0.3, 0.3, 6))
        assert sol.converged and sol.error < 1e-9
        Xs = fk(ur5, sol.q)
        assert np.allclose(Xs.homogeneous, X.homogeneous, atol=1e-8)


def test_damped_pseudo_inverse_is_the_inverse_away_from_singularities(ur5):
    J = pin.computeFrameJacobian(ur5.model, ur5.model.createData(), ur5.q_home, fid_of(ur5), pin.LOCAL)
    Jp, sigma = damped_pinv(J)
    assert np.allclose(Jp, np.linalg.inv(J), atol=1e-6)
    assert sigma == pytest.approx(np.linalg.svd(J, compute_uv=False)[-1], rel=1e-6)


def test_ik_reference_is_consistent_with_its_own_derivatives(ur5):
    X0 = fk(ur5, ur5.q_home)
    se3_ref = se3.ScrewMotion(X0, X0 * se3.exp6([0.3, -0.2, 0.4, 0.1, 0.08, -0.12]), T=1.5)
    ref = IKReference(ur5.model, ur5.ee_frame, se3_ref, ur5.q_home)
    samples = [ref(k * DT) for k in range(1600)]  # in order, as the servo loop calls it
    q = np.array([s.q for s in samples])
    qdot = np.array([s.qdot for s in samples])
    qddot = np.array([s.qddot for s in samples])
    inner = np.r_[2:1498, 1503:1598]  # away from the jerk steps at the ends of the quintic
    assert np.abs(np.gradient(q, DT, axis=0) - qdot)[inner].max() < 1e-5  # O(dt^2) of |qdot| ~ 0.5
    assert np.abs(np.gradient(qdot, DT, axis=0) - qddot)[inner].max() < 1e-4  # of |qddot| ~ 1
    for k in (0, 400, 800, 1500):
        assert np.allclose(fk(ur5, q[k]).homogeneous, se3_ref(k * DT).X.homogeneous, atol=1e-8)
    assert np.allclose(ref.q, q[-1], atol=1e-8)  # `q`: where the motion ends
    again = ref(0.0)  # time going back (Simulation.reset): the same start, not a jump
    assert np.allclose(again.q, q[0]) and np.allclose(ref(0.5).q, q[500], atol=1e-9)


# --- out of reach and singular: a notice, never NaN ----------------------------------------


@pytest.mark.parametrize("route", ["task_space", "ik"])
def test_unreachable_target_gives_a_notice_and_no_nan(ur5, route):
    X0 = fk(ur5, ur5.q_home)
    target = se3.FixedTarget(pin.SE3(X0.rotation, np.array([1.3, 0.3, 0.5])))  # 1.3 m from the base
    if route == "task_space":
        ctl = task_space(ur5, target)
        ref, notes = SetPoint(ur5.q_home, 6, False), ctl
    else:
        ctl, ref = ik_route(ur5, target, ur5.q_home)
        notes = ref
    sim = simulate(ur5, ctl, ref, ur5.q_home, 2.0)
    assert not sim.status.diverged
    assert np.all(np.isfinite(sim.log.tau)) and np.all(np.isfinite(sim.log.q))
    assert "out of reach" in notes.notice
    err = se3.pose_errors(sim.log, target, ur5.model, ur5.ee_frame)
    assert 0.2 < err.position_final < 0.6  # as close as the arm gets


def test_singular_configuration_gives_a_notice_and_finite_torque(ur5):
    q = np.array([0.0, -1.2, 1.4, -1.8, 0.0, 0.0])  # wrist singularity: q5 = 0
    ctl = task_space(ur5, se3.FixedTarget(fk(ur5, q) * se3.exp6([0.05, 0.05, 0.0, 0.01, 0.0, 0.01])))
    tau = ctl.compute(0.0, Sensed(q, np.zeros(6), np.zeros(6, bool)), None)
    assert np.all(np.isfinite(tau))
    assert "near a singularity" in ctl.notice
    sim = simulate(ur5, ctl, SetPoint(q, 6, False), q, 1.0)
    assert not sim.status.diverged and np.all(np.isfinite(sim.log.tau))
    ref = IKReference(ur5.model, ur5.ee_frame, se3.FixedTarget(fk(ur5, q)), q)
    r = ref(0.0)
    assert np.all(np.isfinite(r.q)) and "near a singularity" in ref.notice
