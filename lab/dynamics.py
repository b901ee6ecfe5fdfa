"""Rigid-body dynamics  tau = M(q) qddot + h(q, qdot),  h = Coriolis + gravity + b qdot.

Two implementations behind one interface, used for the true plant and for the
controller's model alike:

- `PinocchioDynamics`: pinocchio's RNEA / CRBA / ABA on numpy arrays, any arm.
- `SingleJointDynamics`: the one-joint case on Python floats. A revolute joint about a
  fixed axis has a constant M and a gravity torque A cos q + B sin q (Eq. 11.21 with
  A = m g r); the coefficients are read off pinocchio, and the fast path is used only
  when pinocchio agrees with it at a set of test angles. It runs the servo loop about
  ten times faster than numpy arrays of length one.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin


class PinocchioDynamics:
    """Dynamics of a pinocchio model with viscous friction `b` [N m s/rad] per joint."""

    scalar = False

    def __init__(self, model: pin.Model, b: np.ndarray, gravity: float) -> None:
        self.model = pin.Model(model)  # own copy: gravity and inertias are ours to change
        self.model.gravity = pin.Motion(np.array([0.0, 0.0, -gravity]), np.zeros(3))
        self.data = self.model.createData()
        self.b = np.asarray(b, dtype=float).reshape(self.model.nv)  # (nv,)
        self.nv = self.model.nv

    def forward(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """qddot from ABA with the friction torque subtracted from tau."""
        return pin.aba(self.model, self.data, q, v, tau - self.b * v)

    def inverse(self, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
        """tau = M(q) a + h(q, v) by RNEA (one call, no M or h formed)."""
        return pin.rnea(self.model, self.data, q, v, a) + self.b * v

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        M = pin.crba(self.model, self.data, q)
        return np.triu(M) + np.triu(M, 1).T  # crba fills the upper triangle

    def h(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        return pin.nonLinearEffects(self.model, self.data, q, v) + self.b * v

    def gravity_torque(self, q: np.ndarray) -> np.ndarray:
        return pin.computeGeneralizedGravity(self.model, self.data, q)

    def kinetic_energy(self, q: np.ndarray, v: np.ndarray) -> float:
        return float(pin.computeKineticEnergy(self.model, self.data, q, v))

    def potential_energy(self, q: np.ndarray) -> float:
        return float(pin.computePotentialEnergy(self.model, self.data, q))


class SingleJointDynamics:
    """M qddot + A cos q + B sin q + b qdot = tau, all on floats."""

    scalar = True
    nv = 1

    def __init__(self, M: float, A: float, B: float, b: float) -> None:
        self.M, self.A, self.B, self.b = float(M), float(A), float(B), float(b)
        self.inv_M = 1.0 / self.M

    def forward(self, q: float, v: float, tau: float) -> float:
        return (tau - self.A * math.cos(q) - self.B * math.sin(q) - self.b * v) * self.inv_M

    def inverse(self, q: float, v: float, a: float) -> float:
        return self.M * a + self.A * math.cos(q) + self.B * math.sin(q) + self.b * v

    def mass_matrix(self, q: float) -> float:
        return self.M

    def h(self, q: float, v: float) -> float:
        return self.A * math.cos(q) + self.B * math.sin(q) + self.b * v

    def gravity_torque(self, q: float) -> float:
        return self.A * math.cos(q) + self.B * math.sin(q)

    def kinetic_energy(self, q: float, v: float) -> float:
        return 0.5 * self.M * v * v

    def potential_energy(self, q: float) -> float:
        # dU/dq = A cos q + B sin q, zero at q = 0
        return self.A * math.sin(q) - self.B * (math.cos(q) - 1.0)


_PROBE_ANGLES = (-2.0, -0.7, 0.3, 1.1, 2.9)


def single_joint_from(dyn: PinocchioDynamics) -> SingleJointDynamics | None:
    """The float fast path equal to `dyn`, or None when the model is not of that form."""
    if dyn.nv != 1:
        return None
    zero = np.zeros(1)
    M = float(dyn.mass_matrix(zero)[0, 0])
    A = float(dyn.gravity_torque(np.array([0.0]))[0])
    B = float(dyn.gravity_torque(np.array([math.pi / 2]))[0])
    fast = SingleJointDynamics(M, A, B, float(dyn.b[0]))
    for q in _PROBE_ANGLES:
        qa, va, aa = np.array([q]), np.array([0.8]), np.array([-1.3])
        if abs(float(dyn.inverse(qa, va, aa)[0]) - fast.inverse(q, 0.8, -1.3)) > 1e-9:
            return None  # e.g. a prismatic joint or a moving axis: keep pinocchio
    return fast
