"""Controllers by the names lessons, the CLI and the GUI use."""

from __future__ import annotations

from lab.controllers.base import ANTI_WINDUP, Controller, Reference, Sensed
from lab.controllers.computed_torque import ComputedTorque
from lab.controllers.feedforward import Feedforward
from lab.controllers.pd import PD
from lab.controllers.pid import PID
from lab.controllers.task_space import TaskSpace

CONTROLLERS: dict[str, type[Controller]] = {cls.name: cls for cls in (PD, PID, Feedforward, ComputedTorque, TaskSpace)}

__all__ = ["ANTI_WINDUP", "CONTROLLERS", "Controller", "Reference", "Sensed"]
