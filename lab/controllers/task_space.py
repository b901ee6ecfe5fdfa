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

Gains are in acceleration units, as in computed torque (Kp [1/s^2], Kd [1/s], Ki [1/s^3]):
with the exact model the error obeys Xe'' + Kd Xe' + Kp Xe + Ki int(Xe) = 0 near the
reference. Each gain is one number or six in the BOOK's twist order
(omega_x, omega_y, omega_z, v_x, v_y, v_z): rotation first, then translation (pinocchio's
Motion is the other way round; lab.se3 converts).

Lambda~ is inverted through the eigen-decomposition of A = J_b M~^-1 J_b^T with a damped
inverse w / (w^2 + lambda^2), lambda = `damping` * w_max: equal to A^-1 away from
singularities, finite at them (and for arms with fewer than six joints). `notice` says when
sigma_min(J_b) is small or the target is out of reach; tau is never NaN.

The controller uses the model's M~ and h~ (lab.model.controller_model), so model error
applies as for the joint-space controllers. It follows its own SE(3) reference
(`se3_ref(t) -> (X_sd, V_d, Vdot_d)`); the joint-space `ref` of compute() is not used.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from scipy.linalg import lapack  # dsyev/dgesdd direct: a third of numpy.linalg's call overhead

from lab.controllers.base import MAX_GAIN, Controller, ErrorIntegral, Reference, Sensed
from lab.exceptions import ConfigError, InvalidGain
from lab.se3 import FixedTarget, SE3Trajectory, frame_id, reach_notice, sample_poses, to_book, to_pin

DAMPING = 1e-5  # relative damping of A = J M^-1 J^T: lambda = DAMPING * w_max
SINGULARITY_SIGMA = 0.02  # sigma_min(J_b) below this: "near a singularity" notice
CHECK_EVERY = 10  # servo cycles between two singular-value checks of J_b (an SVD costs ~4 us)
GAIN_ORDER = "(omega_x, omega_y, omega_z, v_x, v_y, v_z)"


def task_gain(name: str, value) -> np.ndarray:
    """A task-space gain as a 6-vector in the book's order, checked for sign and size."""
    arr = np.atleast_1d(np.asarray(value, dtype=float))
    if arr.size not in (1, 6):
        raise InvalidGain(f"controller.{name}: give one value or 6 in the order {GAIN_ORDER}, got {arr.size}")
    if not np.all(np.isfinite(arr)) or np.any(arr < 0) or np.any(arr > MAX_GAIN):
        raise InvalidGain(f"controller.{name}: must be in [0, {MAX_GAIN:g}], got {value}")
    return np.broadcast_to(arr, (6,)).copy()


class TaskSpace(Controller):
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
        **gains,
    ) -> None:
        if scalar or not hasattr(model, "model"):
            raise ConfigError("controller.type: task_space needs a multi-joint robot (a pinocchio model, not the one-joint fast path)")
        if not (np.isfinite(damping) and 0.0 < damping < 1.0):
            raise ConfigError(f"controller.damping: must be in (0, 1), got {damping}")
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
        self.Lambda = np.zeros((6, 6))  # last Lambda~ (6, 6), pinocchio order (v, omega)
        self._drift = np.zeros(6)  # last J M~^-1 h~ - Jdot thetadot, pinocchio order
        self._X_e = np.zeros(6)  # last X_e, pinocchio order
        self._V_e = np.zeros(6)

    # --- what the GUI and the runner read --------------------------------------------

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
        """The last eta~ = Lambda~ (J_b M~^-1 h~ - Jdot_b thetadot) (6,), pinocchio order (f, m)."""
        return self.Lambda @ self._drift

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

    def damped_inverse(self, A: np.ndarray) -> np.ndarray:
        """A^-1 for the symmetric positive semi-definite A, damped: U diag(w/(w^2+l^2)) U^T,
        l = damping * w_max (A = U diag(w) U^T by LAPACK's dsyev)."""
        w, U, info = lapack.dsyev(A)
        if info != 0:  # only for a non-finite A: no torque from it
            return np.zeros_like(A)
        w = np.maximum(w, 0.0)
        lam = self.damping * w[-1]
        return (U * (w / (w * w + (lam * lam + 1e-300)))) @ U.T

    def compute(self, t: float, sensed: Sensed, ref: Reference):
        m, d, fid = self._m, self._d, self.fid
        q, v = sensed.q, sensed.qdot
        # one pass: forward kinematics, J and Jdot of every joint
        pin.computeJointJacobiansTimeVariation(m, d, q, v)
        X_sb = pin.updateFramePlacement(m, d, fid)
        if self.se3_ref is None:  # no reference given: hold the pose the arm starts in
            self.se3_ref = FixedTarget(X_sb)
        J = pin.getFrameJacobian(m, d, fid, pin.LOCAL)  # J_b (6, nv), rows (v, omega)
        Jdot = pin.getFrameJacobianTimeVariation(m, d, fid, pin.LOCAL)
        Minv = pin.computeMinverse(m, d, q)  # M~^-1 (nv, nv)
        h = pin.nonLinearEffects(m, d, q, v)  # h~ (nv,): Coriolis + gravity ...
        if self._friction:
            h = h + self._b * v  # ... + viscous friction b~ thetadot

        X_sd, V_d, Vdot_d = self.se3_ref(t)
        X_bd = X_sb.actInv(X_sd)  # X_sb^-1 X_sd
        X_e = pin.log6(X_bd).vector  # (6,) pinocchio order
        V_b = J @ v
        W = X_bd.act(pin.Motion(V_d[3:], V_d[:3]))  # [Ad_X_bd] V_d, in {b}
        V_e = W.vector - V_b
        ff = X_bd.act(pin.Motion(Vdot_d[3:], Vdot_d[:3])).vector - pin.Motion(V_b).cross(W).vector

        if self._conditional:
            e_int = self.e_int.update(X_e, self.dt, bool(np.any(sensed.saturated)))
        else:
            e_int = self.e_int.update(X_e, self.dt, False)
        Vdot_cmd = ff + self._kp * X_e + self._ki * e_int + self._kd * V_e

        JMinv = J @ Minv
        Lambda = self.damped_inverse(JMinv @ J.T)
        drift = JMinv @ h - Jdot @ v  # eta~ = Lambda~ drift
        F = Lambda @ (Vdot_cmd + drift)  # F_b = Lambda~ Vdot_cmd + eta~, in {b}, (f, m)
        tau = J.T @ F
        self.e_int.note_command(F)

        self._k += 1
        if self._k % CHECK_EVERY == 1:
            self._sigma_min = float(lapack.dgesdd(J, compute_uv=0)[1][-1])
        self.Lambda, self._drift, self._X_e, self._V_e = Lambda, drift, X_e, V_e
        return tau
