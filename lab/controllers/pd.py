"""Decentralized PD (Eq. 11.24 with Ki = 0): tau = Kp e + Kd edot."""

from __future__ import annotations

from lab.controllers.base import Controller, Reference, Sensed


class PD(Controller):
    name = "pd"
    gain_names = ("kp", "kd")

    def __init__(self, nv, scalar, dt, anti_windup="none", e_int_max=None, ki=0.0, **gains) -> None:
        # anti-windup and ki are accepted (and ignored) so a lesson can switch pd <-> pid
        super().__init__(nv, scalar, dt, **gains)

    def set_gains(self, **gains) -> None:
        gains.pop("ki", None)
        super().set_gains(**gains)

    def compute(self, t: float, sensed: Sensed, ref: Reference):
        return self.kp * (ref.q - sensed.q) + self.kd * (ref.qdot - sensed.qdot)
