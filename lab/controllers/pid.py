"""Decentralized PID (Eq. 11.24 per joint, Figure 11.15): tau = Kp e + Ki int(e) + Kd edot."""

from __future__ import annotations

from lab.controllers.base import IntegralController, Reference, Sensed


class PID(IntegralController):
    name = "pid"

    def compute(self, t: float, sensed: Sensed, ref: Reference):
        e, edot, e_int = self.errors(sensed, ref)
        tau = self.kp * e + self.ki * e_int + self.kd * edot
        self.e_int.note_command(tau)
        return tau
