"""Feedforward only (Eq. 11.36): tau = M~(q_d) qddot_d + h~(q_d, qdot_d). No feedback."""

from __future__ import annotations

from lab.controllers.base import Controller, Reference, Sensed


class Feedforward(Controller):
    name = "feedforward"
    uses_model = True
    gain_names = ("kp", "ki", "kd")  # accepted so a lesson can switch controllers; unused

    def __init__(self, nv, scalar, dt, model, anti_windup="none", e_int_max=None, **gains) -> None:
        super().__init__(nv, scalar, dt, **gains)
        self.model = model

    def compute(self, t: float, sensed: Sensed, ref: Reference):
        return self.model.inverse(ref.q, ref.qdot, ref.qddot)
