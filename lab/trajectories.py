"""Joint-space references: each gives (q_d, qdot_d, qddot_d) at time t.

- SetPoint: a constant q_d (qdot_d = qddot_d = 0), the set-point task of 11.4.1.
- Quintic: q_d = q0 + s(tau) (qf - q0), s = 10 tau^3 - 15 tau^4 + 6 tau^5, tau = (t - t0)/T:
  a point-to-point move with zero velocity and acceleration at both ends (Chapter 9).
- Sinusoid: q_d = center + amplitude sin(2 pi f t + phase).
Values are floats for a one-joint robot and arrays (nv,) otherwise.
"""

from __future__ import annotations

import math

import numpy as np

from lab.controllers.base import Reference, joint_value


class SetPoint:
    moving = False

    def __init__(self, q, nv: int, scalar: bool) -> None:
        self.q = joint_value(q, nv, scalar)
        zero = 0.0 if scalar else np.zeros(nv)
        self._ref = Reference(self.q, zero, zero)

    def __call__(self, t: float) -> Reference:
        return self._ref


class Quintic:
    moving = True

    def __init__(self, q0, qf, T: float, nv: int, scalar: bool, t0: float = 0.0) -> None:
        if not T > 0:
            raise ValueError("reference.T: the move time must be positive [s]")
        self.q0, self.qf = joint_value(q0, nv, scalar), joint_value(qf, nv, scalar)
        self.dq = self.qf - self.q0
        self.T, self.t0 = float(T), float(t0)
        self.q = self.qf  # where the move ends
        zero = 0.0 if scalar else np.zeros(nv)
        self._zero = zero

    def __call__(self, t: float) -> Reference:
        tau = (t - self.t0) / self.T
        if tau <= 0.0:
            return Reference(self.q0, self._zero, self._zero)
        if tau >= 1.0:
            return Reference(self.qf, self._zero, self._zero)
        t2 = tau * tau
        s = t2 * tau * (10.0 - 15.0 * tau + 6.0 * t2)
        sd = 30.0 * t2 * (1.0 - 2.0 * tau + t2) / self.T
        sdd = 60.0 * tau * (1.0 - 3.0 * tau + 2.0 * t2) / (self.T * self.T)
        return Reference(self.q0 + s * self.dq, sd * self.dq, sdd * self.dq)


class Sinusoid:
    moving = True

    def __init__(self, center, amplitude, frequency, nv: int, scalar: bool, phase=0.0) -> None:
        self.c = joint_value(center, nv, scalar)
        self.a = joint_value(amplitude, nv, scalar)
        self.w = 2.0 * math.pi * np.asarray(frequency, dtype=float)
        self.w = joint_value(self.w, nv, scalar)
        self.phase = joint_value(phase, nv, scalar)
        self.scalar = scalar
        self.q = self.c

    def __call__(self, t: float) -> Reference:
        arg = self.w * t + self.phase
        s, c = (math.sin(arg), math.cos(arg)) if self.scalar else (np.sin(arg), np.cos(arg))
        return Reference(self.c + self.a * s, self.a * self.w * c, -self.a * self.w * self.w * s)
