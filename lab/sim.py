"""The servo loop of Figure 11.15: sense -> control -> saturate and hold -> integrate.

Each servo cycle of period dt, at time t_k = k dt:
  1. sense q_k; velocity by the pseudocode's finite difference (q_k - q_{k-1}) / dt, or
     the plant's true velocity, as the lesson says;
  2. read the reference (q_d, qdot_d, qddot_d) at t_k;
  3. compute tau_k, clip it to the torque limit (if any), hold it over [t_k, t_k + dt];
  4. integrate the plant to t_{k+1}.
The log holds t_k, q_k, q_d(t_k), the true qdot_k and the applied tau_k.

A run that leaves the sane range (a NaN, |q| > Q_MAX or |qdot| > QDOT_MAX) stops and is
marked diverged with its time; nothing raises out of `step`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from lab.controllers.base import Controller, Sensed, joint_value
from lab.exceptions import ConfigError
from lab.plant import Plant

Q_MAX = 100.0  # [rad] sixteen turns past anything a lesson asks for: call it diverged
QDOT_MAX = 1e3  # [rad/s]
VELOCITY_MODES = ("finite_difference", "true")


class RunLog:
    """Time series of a run in growable preallocated arrays (rows = servo cycles)."""

    def __init__(self, nv: int, capacity: int = 1024) -> None:
        self.nv = nv
        self.n = 0
        self._t = np.empty(capacity)
        self._x = np.empty((capacity, 4, nv))  # q, q_des, qdot (true), tau

    def append(self, t: float, q, q_des, qdot, tau) -> None:
        if self.n == self._t.size:
            self._t = np.concatenate([self._t, np.empty_like(self._t)])
            self._x = np.concatenate([self._x, np.empty_like(self._x)])
        i = self.n
        self._t[i] = t
        row = self._x[i]
        row[0] = q
        row[1] = q_des
        row[2] = qdot
        row[3] = tau
        self.n = i + 1

    @property
    def t(self) -> np.ndarray:  # (n,) [s]
        return self._t[: self.n]

    @property
    def q(self) -> np.ndarray:  # (n, nv) [rad]
        return self._x[: self.n, 0]

    @property
    def q_des(self) -> np.ndarray:  # (n, nv) [rad]
        return self._x[: self.n, 1]

    @property
    def qdot(self) -> np.ndarray:  # (n, nv) true velocity [rad/s]
        return self._x[: self.n, 2]

    @property
    def tau(self) -> np.ndarray:  # (n, nv) applied torque [N m]
        return self._x[: self.n, 3]

    @property
    def e(self) -> np.ndarray:  # (n, nv) joint error q_d - q [rad]
        return self.q_des - self.q


@dataclass
class Status:
    diverged: bool = False
    t_diverged: float | None = None
    reason: str | None = None


class Simulation:
    """One run: a plant, a controller and a reference, stepped one servo cycle at a time."""

    def __init__(
        self,
        plant: Plant,
        controller: Controller,
        reference,
        dt: float = 1e-3,
        velocity: str = "finite_difference",
        q0=None,
        qdot0=None,
        capacity: int = 1024,
    ) -> None:
        if not (np.isfinite(dt) and 1e-5 <= dt <= 0.1):
            raise ConfigError(f"dt: the servo period must be in [1e-05, 0.1] s, got {dt}")
        if velocity not in VELOCITY_MODES:
            raise ConfigError(f"velocity: allowed {', '.join(VELOCITY_MODES)}; got {velocity!r}")
        self.plant, self.controller, self.reference = plant, controller, reference
        self.dt = float(dt)
        self.velocity = velocity
        self.nv = plant.nv
        self._q0 = joint_value(0.0 if q0 is None else q0, self.nv, plant.scalar)
        self._qdot0 = joint_value(0.0 if qdot0 is None else qdot0, self.nv, plant.scalar)
        self._capacity = capacity
        self.reset()

    def reset(self) -> None:
        """Back to the initial state, controller state cleared, log emptied."""
        self.k = 0
        self.t = 0.0
        self.q, self.v = self._q0, self._qdot0
        self.q_prev = self.q  # Figure 11.15: qprev = senseAngle before the loop
        self.saturated = False if self.plant.scalar else np.zeros(self.nv, dtype=bool)
        self.controller.reset()
        self.log = RunLog(self.nv, self._capacity)
        self.status = Status()

    def step(self) -> bool:
        """One servo cycle. Returns False (and does nothing) once the run has diverged."""
        if self.status.diverged:
            return False
        t, q, v = self.t, self.q, self.v
        try:
            ref = self.reference(t)
            if self.velocity == "finite_difference":
                qdot_s = (q - self.q_prev) / self.dt
                self.q_prev = q
            else:
                qdot_s = v
            tau = self.controller.compute(t, Sensed(q, qdot_s, self.saturated), ref)
            tau, self.saturated = self.plant.saturate(tau)
            self.log.append(t, q, ref.q, v, tau)
            q, v = self.plant.step(q, v, tau, self.dt)
        except (ArithmeticError, ValueError, RuntimeError) as exc:  # dynamics blew up
            return self._diverge(t, f"numerical failure: {exc}")
        self.k += 1
        self.t = self.k * self.dt
        self.q, self.v = q, v
        if self.plant.scalar:
            sane = abs(q) < Q_MAX and abs(v) < QDOT_MAX and math.isfinite(tau)
        else:
            sane = np.abs(q).max() < Q_MAX and np.abs(v).max() < QDOT_MAX and np.isfinite(tau).all()
        if not sane:
            return self._diverge(self.t, "the state left the sane range (|q| > 100 rad, |qdot| > 1000 rad/s or NaN)")
        return True

    def _diverge(self, t: float, reason: str) -> bool:
        self.status = Status(diverged=True, t_diverged=float(t), reason=reason)
        return False

    def run(self, duration: float) -> RunLog:
        """Step until `duration` [s] (inclusive of the sample at `duration`) or divergence."""
        n = round(duration / self.dt)
        while self.k <= n and self.step():
            pass
        return self.log
