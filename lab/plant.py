"""The true robot: pinocchio dynamics, viscous friction, gravity, torque limits, RK4.

The plant integrates M(q) qddot + h(q, qdot) = tau with the torque held constant over a
servo period (zero-order hold). Classical RK4 with `substeps` per period: an unforced,
frictionless arm keeps its energy to far better than 0.1 % over 10 s at dt = 1 ms
(checked in tests/test_plant.py).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from lab.exceptions import ConfigError
from lab.model import build_dynamics


class Plant:
    """The robot as it really is. `dyn` is its dynamics (floats for one joint)."""

    def __init__(
        self,
        model: pin.Model,
        gravity: float = 9.81,
        torque_limit: float | np.ndarray | None = None,
        substeps: int = 1,
        friction: bool = True,
        fast: bool = True,
    ) -> None:
        if not np.isfinite(gravity) or abs(gravity) > 100.0:
            raise ConfigError(f"gravity: must be a finite value in [-100, 100] m/s^2, got {gravity}")
        if not 1 <= substeps <= 100:
            raise ConfigError(f"substeps: must be an integer in [1, 100], got {substeps}")
        b = np.asarray(model.damping, dtype=float) if friction else np.zeros(model.nv)
        self.dyn = build_dynamics(model, b, gravity, fast)
        self.nv = model.nv
        self.scalar = self.dyn.scalar
        self.substeps = substeps
        self.torque_limit = self._limit(torque_limit)

    def _limit(self, limit):
        if limit is None:
            return None
        lim = np.broadcast_to(np.asarray(limit, dtype=float), (self.nv,)).copy()
        if not np.all(np.isfinite(lim)) or np.any(lim <= 0):
            raise ConfigError(f"torque_limit: must be positive and finite [N m], got {limit}")
        return float(lim[0]) if self.scalar else lim

    def saturate(self, tau):
        """(tau clipped to the torque limit, which joints were clipped)."""
        lim = self.torque_limit
        if lim is None:
            return tau, False
        if self.scalar:
            if tau > lim:
                return lim, True
            if tau < -lim:
                return -lim, True
            return tau, False
        sat = np.abs(tau) > lim
        return np.clip(tau, -lim, lim), sat

    def step(self, q, v, tau, dt: float):
        """Integrate one servo period with tau held; returns (q, v) at t + dt."""
        f = self.dyn.forward
        h = dt / self.substeps
        for _ in range(self.substeps):
            a1 = f(q, v, tau)
            v2 = v + 0.5 * h * a1
            a2 = f(q + 0.5 * h * v, v2, tau)
            v3 = v + 0.5 * h * a2
            a3 = f(q + 0.5 * h * v2, v3, tau)
            v4 = v + h * a3
            a4 = f(q + h * v3, v4, tau)
            q = q + (h / 6.0) * (v + 2.0 * v2 + 2.0 * v3 + v4)
            v = v + (h / 6.0) * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
        return q, v

    def energy(self, q, v) -> float:
        """Kinetic plus potential energy [J]."""
        return self.dyn.kinetic_energy(q, v) + self.dyn.potential_energy(q)
