"""Computed torque (Eq. 11.37, Figure 11.20), the centralized controller:

    tau = M~(q) (qddot_d + Kp e + Ki int(e) + Kd edot) + h~(q, qdot)

computed as one inverse-dynamics call on the model, rnea~(q, qdot, qddot_cmd). The gains
are in acceleration units (Kp [1/s^2], Kd [1/s]): the desired error dynamics are
e'' + Kd e' + Kp e + Ki int(e) = 0 whatever the robot's inertia.
"""

from __future__ import annotations

from lab.controllers.base import IntegralController, Reference, Sensed


class ComputedTorque(IntegralController):
    name = "computed_torque"
    uses_model = True

    def __init__(self, nv, scalar, dt, model, anti_windup="none", e_int_max=None, **gains) -> None:
        super().__init__(nv, scalar, dt, anti_windup, e_int_max, **gains)
        self.model = model

    def compute(self, t: float, sensed: Sensed, ref: Reference):
        e, edot, e_int = self.errors(sensed, ref)
        qddot_cmd = ref.qddot + self.kp * e + self.ki * e_int + self.kd * edot
        tau = self.model.inverse(sensed.q, sensed.qdot, qddot_cmd)
        self.e_int.note_command(tau)
        return tau
