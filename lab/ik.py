"""The first option of section 11.4.3: turn the SE(3) trajectory into a joint-space one.

    (IK)  theta(t)      = T^-1(X_sd(t))                     iterative inverse kinematics
          thetadot(t)   = J_b^+(theta) V_b(t)
          thetaddot(t)  = J_b^+(theta) (Vdot_b(t) - Jdot_b(theta, thetadot) thetadot)

and track theta(t) with a joint-space controller (computed torque). `IKReference` has the
interface of the references in lab/trajectories.py: `ref(t) -> Reference(q, qdot, qddot)`,
attributes `moving` and `q` (where the motion ends).

theta(t) is found by Newton's method on the pose error log(X_sd^-1 T(theta)) with damped
least squares steps (Chapter 6): warm-started from the previous servo cycle's solution
extrapolated by thetadot dt + thetaddot dt^2 / 2, so that one iteration or none is needed
per cycle and the solution stays on one branch of the IK. J_b^+ is a damped pseudo-inverse
J_b^T U diag(w / (w^2 + l^2)) U^T with J_b J_b^T = U diag(w) U^T and l = DAMPING w_max:
J_b^-1 away from singularities, finite at them. `notice` says when the target is out of
reach, the IK did not converge or the arm is near a singularity; nothing returns NaN.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import pinocchio as pin
from scipy.linalg import lapack

from lab.controllers.base import Reference
from lab.exceptions import ConfigError
from lab.se3 import FixedTarget, SE3Trajectory, frame_id, reach_notice, sample_poses

TOL = 1e-9  # |log(X_sd^-1 T(theta))| at which IK has converged [rad, m mixed]
MAX_ITER = 100  # Newton iterations for a cold start
MAX_ITER_STEP = 10  # Newton iterations per servo cycle (warm start; 0-1 are typical)
MAX_STEP = 0.5  # [rad] largest Newton step (norm): far from the solution, walk, don't jump
STALL = 1e-9  # [rad] a Newton step this short: no better solution nearby
LM_DAMPING = 1e-3  # Levenberg-Marquardt damping of the Newton step, times |error|^2
DAMPING = 1e-6  # relative damping of J_b^+: l = DAMPING * w_max of J_b J_b^T
SINGULARITY_SIGMA = 0.02  # sigma_min(J_b) below this: "near a singularity" notice
N_SAMPLES = 24  # poses along a moving reference solved at construction (reach, branch, q_end)


class IKSolution(NamedTuple):
    q: np.ndarray  # (nv,) joint angles [rad]
    error: float  # |log(X_sd^-1 T(q))| at q
    iterations: int
    converged: bool


def solve_ik(
    model: pin.Model,
    data: pin.Data,
    fid: int,
    X_sd: pin.SE3,
    q_guess: np.ndarray,
    *,
    tol: float = TOL,
    max_iter: int = MAX_ITER,
) -> IKSolution:
    """theta with T(theta) = X_sd by damped Newton on e = log(X_sd^-1 T(theta)), from q_guess.

    de/dtheta = Jlog6(X_ds) J_b (pinocchio's Jlog6 is the right Jacobian of log), and the
    step is dtheta = -J^T (J J^T + mu I)^-1 e with mu = LM_DAMPING |e|^2 + 1e-12, clipped to
    MAX_STEP. On return `data` holds the kinematics and joint Jacobians at q.
    """
    q = np.array(q_guess, dtype=float)
    err_norm = math.inf
    for it in range(max_iter + 1):
        pin.computeJointJacobians(model, data, q)  # forward kinematics and J of every joint
        X_ds = X_sd.actInv(pin.updateFramePlacement(model, data, fid))  # X_sd^-1 T(q)
        e = pin.log6(X_ds).vector  # (6,) pinocchio order (v, omega)
        err_norm = float(math.sqrt(e @ e))
        if err_norm < tol or it == max_iter or not math.isfinite(err_norm):
            break
        Je = pin.Jlog6(X_ds) @ pin.getFrameJacobian(model, data, fid, pin.LOCAL)
        A = Je @ Je.T
        A[np.diag_indices(6)] += LM_DAMPING * err_norm * err_norm + 1e-12
        _, y, info = lapack.dposv(A, e)
        if info != 0:
            break
        dq = -(Je.T @ y)
        n = float(math.sqrt(dq @ dq))
        if n < STALL:  # a least-squares minimum short of the target (out of reach)
            break
        if n > MAX_STEP:
            dq *= MAX_STEP / n
        q += dq
    return IKSolution(q, err_norm, it, err_norm < tol)


def damped_pinv(J: np.ndarray, damping: float = DAMPING) -> tuple[np.ndarray, float]:
    """(J^+ (nv, 6), sigma_min(J)): J^T U diag(w/(w^2+l^2)) U^T, J J^T = U diag(w) U^T."""
    w, U, info = lapack.dsyev(J @ J.T)
    if info != 0:
        return np.zeros(J.T.shape), 0.0
    w = np.maximum(w, 0.0)
    lam = damping * w[-1]
    return J.T @ ((U * (w / (w * w + (lam * lam + 1e-300)))) @ U.T), float(math.sqrt(w[0]))


class IKReference:
    """A joint-space reference theta(t) from an SE(3) reference by inverse kinematics.

    model: the robot's pinocchio model (kinematics only; this object owns its Data);
    frame: the end-effector frame (id or name); se3_ref: the SE(3) reference;
    q_init: where the first IK solve starts (the arm's initial configuration) [rad].
    """

    def __init__(self, model: pin.Model, frame: int | str, se3_ref: SE3Trajectory, q_init) -> None:
        self.model = model
        self.data = model.createData()
        self.fid = frame_id(model, frame)
        self.nv = model.nv
        q_init = np.asarray(q_init, dtype=float).reshape(model.nq)
        if not np.all(np.isfinite(q_init)):
            raise ConfigError("initial.q: must be finite [rad]")
        self._set_reference(se3_ref, q_init)

    # --- settings -------------------------------------------------------------------

    def _set_reference(self, se3_ref: SE3Trajectory, q_start: np.ndarray) -> None:
        self.se3_ref = se3_ref
        self.moving = bool(se3_ref.moving)
        self._reach_notice = reach_notice(self.model, self.fid, sample_poses(se3_ref))
        # follow the reference at coarse steps: one IK branch, the end configuration `q`
        sol = solve_ik(self.model, self.data, self.fid, se3_ref(0.0).X, q_start)
        self._first = sol
        if self.moving:
            for i in range(1, N_SAMPLES):
                sol = solve_ik(
                    self.model, self.data, self.fid, se3_ref(se3_ref.duration * i / (N_SAMPLES - 1)).X, sol.q
                )
        self.q = sol.q.copy()  # where the motion ends [rad]
        self._ik_notice = (
            None
            if sol.converged and self._first.converged
            else (
                f"IK did not converge: pose error |log(X_sd^-1 T(theta))| = {max(sol.error, self._first.error):.3g}"
                " remains (target out of reach?)"
            )
        )
        self.reset()

    def set_target(self, X_sd: pin.SE3) -> None:
        """Hold a fixed target pose from now on, solved from the last solution (the gizmo)."""
        self._set_reference(FixedTarget(X_sd), self._q)
        self._t_prev = None  # next call solves from self._q without extrapolating

    def reset(self) -> None:
        """Start again from the first solution (call with Simulation.reset)."""
        self._q = self._first.q.copy()
        self._qdot = np.zeros(self.nv)
        self._qddot = np.zeros(self.nv)
        self._t_prev: float | None = None
        self._last: Reference | None = None
        self._sigma_min = math.inf
        self._error = self._first.error
        self._converged = self._first.converged

    # --- what the runner and the GUI read -----------------------------------------------

    @property
    def notice(self) -> str | None:
        notes = [n for n in (self._reach_notice, self._ik_notice) if n]
        if not self._converged and self._ik_notice is None:
            notes.append(f"IK did not converge at the last cycle: pose error {self._error:.3g}")
        if self._sigma_min < SINGULARITY_SIGMA:
            notes.append(f"near a singularity: sigma_min(J_b) = {self._sigma_min:.3g}; J_b^+ is damped there")
        return "; ".join(notes) or None

    @property
    def ik_error(self) -> float:
        """|log(X_sd^-1 T(theta))| of the last solution."""
        return self._error

    # --- the reference ----------------------------------------------------------------

    def __call__(self, t: float) -> Reference:
        if self._last is not None and (t == self._t_prev or (not self.moving and self._converged)):
            return self._last  # the same cycle again, or a fixed target already solved
        if self._t_prev is not None and t < self._t_prev:
            self.reset()  # time went back (the simulation was reset): start from the first solution
        m, d, fid = self.model, self.data, self.fid
        X_sd, V_d, Vdot_d = self.se3_ref(t)
        if self._t_prev is None:  # first cycle: from the solution found at construction
            guess, iters = self._q, MAX_ITER
        else:  # warm start: last solution extrapolated over the servo period
            h = t - self._t_prev
            guess = self._q + h * self._qdot + (0.5 * h * h) * self._qddot
            # out of reach, Newton only creeps along the arm's limit: one step a cycle
            iters = MAX_ITER_STEP if self._converged else 1
        sol = solve_ik(m, d, fid, X_sd, guess, max_iter=iters)
        q = sol.q
        J = pin.getFrameJacobian(m, d, fid, pin.LOCAL)  # J_b at q (the solve left it in data)
        Jpinv, self._sigma_min = damped_pinv(J)
        # V_b: the desired twist seen from {b} ([Ad_X_bd] V_d; X_bd = I when IK is exact)
        X_bd = pin.updateFramePlacement(m, d, fid).actInv(X_sd)
        V_b = X_bd.act(pin.Motion(V_d[3:], V_d[:3])).vector
        Vdot_b = X_bd.act(pin.Motion(Vdot_d[3:], Vdot_d[:3])).vector
        qdot = Jpinv @ V_b
        pin.computeJointJacobiansTimeVariation(m, d, q, qdot)
        Jdot = pin.getFrameJacobianTimeVariation(m, d, fid, pin.LOCAL)
        qddot = Jpinv @ (Vdot_b - Jdot @ qdot)
        self._q, self._qdot, self._qddot = q, qdot, qddot
        self._t_prev, self._error, self._converged = t, sol.error, sol.converged
        self._last = Reference(q, qdot, qddot)
        return self._last
