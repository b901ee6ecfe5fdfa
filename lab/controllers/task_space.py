"""Task-space motion control on SE(3) (section 11.4.3, the second option):

    tau = J_b^T [ Lambda~ ( d/dt([Ad_{X_sb^-1 X_sd}] V_d) + Kp X_e + Ki int(X_e) + Kd V_e ) + eta~ ]

    [X_e] = log(X_sb^-1 X_sd)          the twist in {b} that takes X_sb to X_sd in unit time
    V_e   = [Ad_{X_sb^-1 X_sd}] V_d - V_b
    Lambda = (J_b M^-1 J_b^T)^-1        the task-space mass matrix (section 8.6)
    eta    = Lambda (J_b M^-1 h - Jdot_b thetadot)

eta follows from Vdot_b = J_b thetaddot + Jdot_b thetadot and M thetaddot + h = J_b^T F:
Vdot_b = J_b M^-1 J_b^T F - J_b M^-1 h + Jdot_b thetadot, so F = Lambda Vdot_b + eta.
The feedforward acceleration is computed exactly: with X_bd = X_sb^-1 X_sd and
W = [Ad_X_bd] V_d, d/dt W = [Ad_X_bd] Vdot_d - [ad_V_b] W (it is [Ad_X_bd] Vdot_d when the
arm is on the reference, the chapter's approximation).

How it is computed. With a = the bracket above (the commanded Vdot_b), the torque is

    tau = J_b^T Lambda~ (a - Jdot_b thetadot + k_n V_b) + h~ - M~ k_n thetadot

(h~ - M~ k_n thetadot is one inverse-dynamics call, rnea~(theta, thetadot, -k_n thetadot)).
For a square, non-singular J_b (the UR5) this IS the chapter's law: J_b^T Lambda J_b M^-1 = I,
so J_b^T eta = h - J_b^T Lambda Jdot_b thetadot, and the k_n terms cancel. Where J_b^T
Lambda J_b M^-1 != I -- an arm with more than six joints, or the damped directions near a
singularity -- the difference is N^T (h~ - M~ k_n thetadot) with N^T = I - J^T Lambda J M^-1:
gravity is still held in those directions and self-motion is damped at the rate
`null_damping` k_n [1/s] (without it a Panda's elbow falls under gravity while the hand
holds its pose). tests/test_task_space.py checks the form against the literal law.

Gains are in acceleration units, as in computed torque (Kp [1/s^2], Kd [1/s], Ki [1/s^3]):
with the exact model the error obeys Xe'' + Kd Xe' + Kp Xe + Ki int(Xe) = 0 near the
reference. Each gain is one number or six in the BOOK's twist order
(omega_x, omega_y, omega_z, v_x, v_y, v_z): rotation first, then translation (pinocchio's
Motion is the other way round; lab.se3 converts).

Lambda~ is inverted through the eigen-decomposition of A = J_b M~^-1 J_b^T with a damped
inverse w / (w^2 + l^2), l = `damping` * w_max: 1/w to 1e-4 for eigenvalues w > 0.01 w_max,
finite at singularities and for arms with fewer than six joints. Because h~ is carried by
the inverse-dynamics term, damping changes the transient in the weak directions only, never
the equilibrium (X_e = 0 at rest). Measured on the UR5 (kp 100, kd 20): damping 1e-6 tracks
as well but lets an out-of-reach target whip the elbow back and forth through the
singularity (qdot ~ 240 rad/s, tau ~ 1e5 N m, never settling); 1e-4 settles there; 1e-3
settles gently but doubles the tracking error along a circle. `notice` says when
sigma_min(J_b) is small or the target is out of reach; tau is never NaN.

The controller uses the model's M~ and h~ (lab.model.controller_model), so model error
applies as for the joint-space controllers. It follows its own SE(3) reference
(`se3_ref(t) -> (X_sd, V_d, Vdot_d)`); the joint-space `ref` of compute() is not used.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from scipy.linalg import lapack  # dsyev/dgesdd directly: a third of numpy.linalg's call overhead

from lab.controllers.base import MAX_GAIN, Controller, ErrorIntegral, Reference, Sensed
from lab.exceptions import ConfigError, InvalidGain
from lab.se3 import FixedTarget, SE3Trajectory, frame_id, reach_notice, sample_poses, to_book, to_pin

DAMPING = 1e-4  # relative damping of A = J M^-1 J^T: l = DAMPING * w_max (see the docstring)
NULL_DAMPING = 10.0  # [1/s] damping of self-motion (redundant arms, damped directions)
SINGULARITY_SIGMA = 0.02  # sigma_min(J_b) below this: "near a singularity" notice
CHECK_EVERY = 10  # servo cycles between two singular-value checks of J_b (an SVD costs ~4 us)
GAIN_ORDER = "(omega_x, omega_y, omega_z, v_x, v_y, v_z)"


def feedforward(X_bd: pin.SE3, V_d: pin.Motion, Vdot_d: pin.Motion, V_b: np.ndarray) -> tuple[pin.Motion, np.ndarray]:
    """(W, d/dt W) with W = [Ad_X_bd] V_d, the desired twist seen from {b}, pinocchio order.

    X_bd = X_sb^-1 X_sd moves as Xdot_bd = -[V_b] X_bd + X_bd [V_d], so
    d/dt([Ad_X_bd] V_d) = [Ad_X_bd] Vdot_d - [ad_V_b] [Ad_X_bd] V_d.
    """
    W = X_bd.act(V_d)
    return W, X_bd.act(Vdot_d).vector - pin.Motion(V_b).cross(W).vector


def damped_inverse(A: np.ndarray, damping: float = DAMPING) -> np.ndarray:
    """A^-1 of a symmetric positive semi-definite A, damped: U diag(w/(w^2+l^2)) U^T with
    A = U diag(w) U^T (LAPACK dsyev) and l = damping * w_max. Zeros for a non-finite A."""
    w, U, info = lapack.dsyev(A)
    if info != 0 or not np.isfinite(w[-1]):
        return np.zeros_like(A)
    w = np.maximum(w, 0.0)
    lam = damping * w[-1]
    return (U * (w / (w * w + (lam * lam + 1e-300)))) @ U.T


def task_gain(name: str, value) -> np.ndarray:
    """A task-space gain as a 6-vector in the book's order, checked for sign and size."""
    arr = np.atleast_1d(np.asarray(value, dtype=float))
    if arr.size not in (1, 6):
        raise InvalidGain(f"controller.{name}: give one value or 6 in the order {GAIN_ORDER}, got {arr.size}")
    if not np.all(np.isfinite(arr)) or np.any(arr < 0) or np.any(arr > MAX_GAIN):
        raise InvalidGain(f"controller.{name}: must be in [0, {MAX_GAIN:g}], got {value}")
    return np.broadcast_to(arr, (6,)).copy()


class TaskSpace(Controller):
    """tau from the pose error on SE(3); see the module docstring for the law.

    model: the controller's PinocchioDynamics (M~, h~: .model, .data, .b); frame: the
    end-effector frame (id or name; default the model's last frame); se3_ref: the SE(3)
    reference (default: hold the pose the arm starts in); damping: relative damping of
    Lambda~; null_damping: k_n [1/s].
    """

    name = "task_space"
    uses_model = True

    def __init__(
        self,
        nv,
        scalar,
        dt,
        model,
        anti_windup="none",
        e_int_max=None,
        *,
        frame: int | str | None = None,
        se3_ref: SE3Trajectory | None = None,
        damping: float = DAMPING,
        null_damping: float = NULL_DAMPING,
        **gains,
    ) -> None:
        if scalar or not hasattr(model, "model"):
            raise ConfigError(
                "controller.type: task_space needs a multi-joint robot (a pinocchio model, not the one-joint fast path)"
            )
        if not (np.isfinite(damping) and 0.0 < damping < 1.0):
            raise ConfigError(f"controller.damping: must be in (0, 1), got {damping}")
        if not (np.isfinite(null_damping) and 0.0 <= null_damping <= MAX_GAIN):
            raise ConfigError(f"controller.null_damping: must be in [0, {MAX_GAIN:g}] [1/s], got {null_damping}")
        super().__init__(nv, scalar, dt)
        self.kp, self.ki, self.kd = np.zeros(6), np.zeros(6), np.zeros(6)  # book order
        self._kp, self._ki, self._kd = np.zeros(6), np.zeros(6), np.zeros(6)  # pinocchio order
        self.set_gains(**gains)
        self.model = model
        self._m, self._d = model.model, model.data
        self._b = np.asarray(model.b, dtype=float)
        self._friction = bool(np.any(self._b))
        self.fid = frame_id(self._m, frame if frame is not None else self._m.nframes - 1)
        self.damping = float(damping)
        self.null_damping = float(null_damping)
        if e_int_max is not None:
            e_int_max = to_pin(task_gain("e_int_max", e_int_max))
        self.e_int = ErrorIntegral(6, False, anti_windup, e_int_max)
        self._conditional = anti_windup == "conditional"
        self.se3_ref = se3_ref
        self._reach_notice = None if se3_ref is None else reach_notice(self._m, self.fid, sample_poses(se3_ref))
        self.reset()

    # --- settings -------------------------------------------------------------------

    def set_gains(self, **gains) -> None:
        for name, value in gains.items():
            if name not in self.gain_names:
                raise InvalidGain(f"controller.{name}: not a gain of {self.name}; allowed {', '.join(self.gain_names)}")
            g = task_gain(name, value)
            setattr(self, name, g)
            setattr(self, "_" + name, to_pin(g))

    def set_target(self, X_sd: pin.SE3) -> None:
        """Hold a fixed target pose from now on (the browser's gizmo); e_int is kept."""
        if isinstance(self.se3_ref, FixedTarget):
            self.se3_ref.set_target(X_sd)
        else:
            self.se3_ref = FixedTarget(X_sd)
        self._reach_notice = reach_notice(self._m, self.fid, [self.se3_ref.X_end])

    def reset(self) -> None:
        self.e_int.reset()
        self._k = 0
        self._sigma_min = np.inf
        nv = self.nv
        self.Lambda = np.zeros((6, 6))  # last Lambda~ (6, 6), pinocchio order (v, omega)
        self._last = (np.zeros(nv), np.zeros(nv), np.zeros((6, nv)), np.zeros((6, nv)))  # q, v, J, Jdot
        self._X_e = np.zeros(6)  # last X_e, pinocchio order
        self._V_e = np.zeros(6)

    # --- what the GUI, the runner and the tests read ----------------------------------

    @property
    def X_e(self) -> np.ndarray:
        """The last configuration error X_e (6,), book order (omega, v) [rad, m]."""
        return to_book(self._X_e)

    @property
    def V_e(self) -> np.ndarray:
        """The last velocity error V_e (6,), book order [rad/s, m/s]."""
        return to_book(self._V_e)

    @property
    def eta(self) -> np.ndarray:
        """eta~ = Lambda~ (J_b M~^-1 h~ - Jdot_b thetadot) at the last cycle (6,), pinocchio order (f, m).

        Not needed by compute() (see the module docstring); evaluated here for display and tests.
        """
        q, v, J, Jdot = self._last
        m = self._m
        d = m.createData()
        h = pin.nonLinearEffects(m, d, q, v) + self._b * v
        return self.Lambda @ (J @ pin.computeMinverse(m, d, q) @ h - Jdot @ v)

    @property
    def sigma_min(self) -> float:
        """The smallest singular value of J_b at the last check (every CHECK_EVERY cycles)."""
        return self._sigma_min

    @property
    def notice(self) -> str | None:
        """One line for the student when the target is out of reach or the arm is near a singularity."""
        notes = []
        if self._reach_notice:
            notes.append(self._reach_notice)
        if self._sigma_min < SINGULARITY_SIGMA:
            notes.append(f"near a singularity: sigma_min(J_b) = {self._sigma_min:.3g}; Lambda is damped there")
        return "; ".join(notes) or None

    # --- the control law --------------------------------------------------------------

    def compute(self, t: float, sensed: Sensed, ref: Reference):
        m, d, fid, kn = self._m, self._d, self.fid, self.null_damping
        q, v = sensed.q, sensed.qdot
        # one pass: forward kinematics, J and Jdot of every joint
        pin.computeJointJacobiansTimeVariation(m, d, q, v)
        X_sb = pin.updateFramePlacement(m, d, fid)
        if self.se3_ref is None:  # no reference given: hold the pose the arm starts in
            self.se3_ref = FixedTarget(X_sb)
        J = pin.getFrameJacobian(m, d, fid, pin.LOCAL)  # J_b (6, nv), rows (v, omega)
        Jdot = pin.getFrameJacobianTimeVariation(m, d, fid, pin.LOCAL)
        Minv = pin.computeMinverse(m, d, q)  # M~^-1 (nv, nv)
        u = pin.rnea(m, d, q, v, -kn * v)  # h~ - M~ k_n thetadot (nv,)
        if self._friction:
            u = u + self._b * v  # h~ includes the model's viscous friction b~ thetadot

        X_sd, V_d, Vdot_d = self.se3_ref(t)
        X_bd = X_sb.actInv(X_sd)  # X_sb^-1 X_sd
        X_e = pin.log6(X_bd).vector  # (6,) pinocchio order
        V_b = J @ v
        W, ff = feedforward(X_bd, pin.Motion(V_d[3:], V_d[:3]), pin.Motion(Vdot_d[3:], Vdot_d[:3]), V_b)
        V_e = W.vector - V_b  # [Ad_X_bd] V_d - V_b

        if self._conditional:
            e_int = self.e_int.update(X_e, self.dt, bool(np.any(sensed.saturated)))
        else:
            e_int = self.e_int.update(X_e, self.dt, False)
        a = ff + self._kp * X_e + self._ki * e_int + self._kd * V_e  # the commanded Vdot_b

        Lambda = damped_inverse((J @ Minv) @ J.T, self.damping)
        F = Lambda @ (a - Jdot @ v + kn * V_b)  # the wrench in {b} beyond what u carries, (f, m)
        tau = J.T @ F + u
        self.e_int.note_command(F)

        self._k += 1
        if self._k % CHECK_EVERY == 1:
            self._sigma_min = float(lapack.dgesdd(J, compute_uv=0)[1][-1])
        self.Lambda, self._X_e, self._V_e = Lambda, X_e, V_e
        self._last = (q, v, J, Jdot)
        return tau
