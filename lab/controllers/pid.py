"""Decentralized PID (Eq. 11.24 per joint, Figure 11.15): tau = Kp e + Ki int(e) + Kd edot."""

from __future__ import annotations

from lab.controllers.base import Controller, ErrorIntegral, Reference, Sensed


class PID(Controller):
    name = "pid"

    def __init__(self, nv, scalar, dt, anti_windup="none", e_int_max=None, **gains) -> None:
        super().__init__(nv, scalar, dt, **gains)
        self.e_int = ErrorIntegral(nv, scalar, anti_windup, e_int_max)

    def reset(self) -> None:
        self.e_int.reset()

    def compute(self, t: float, sensed: Sensed, ref: Reference):
        e = ref.q - sensed.q
        edot = ref.qdot - sensed.qdot
        e_int = self.e_int.update(e, self.dt, sensed.saturated)
        tau = self.kp * e + self.ki * e_int + self.kd * edot
        self.e_int.note_command(tau)
        return tau
