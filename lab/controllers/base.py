"""The controller interface: compute(t, sensed, ref) -> tau, and the error integral.

Values are Python floats for a one-joint robot and numpy arrays (nv,) otherwise; the
arithmetic below is written so that it works for both.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any, ClassVar, NamedTuple

import numpy as np

from lab.exceptions import InvalidGain

MAX_GAIN = 1e6  # anything larger is a typo, not a controller


class Sensed(NamedTuple):
    """What the controller knows at a servo cycle."""

    q: Any  # joint angles [rad]
    qdot: Any  # sensed joint velocities [rad/s] (finite difference or true)
    saturated: Any  # did the last command hit the torque limit (per joint)


class Reference(NamedTuple):
    """The desired motion at time t: q_d, qdot_d, qddot_d."""

    q: Any
    qdot: Any
    qddot: Any


ANTI_WINDUP = ("none", "clamp", "conditional")


def joint_value(value, nv: int, scalar: bool):
    """One value or one per joint -> a float (one-joint robot) or an array (nv,)."""
    arr = np.broadcast_to(np.asarray(value, dtype=float), (nv,)).copy()
    return float(arr[0]) if scalar else arr


def as_gain(name: str, value, nv: int, scalar: bool):
    """A gain as a float (one joint) or an array (nv,), checked for sign and size."""
    arr = np.atleast_1d(np.asarray(value, dtype=float))
    if arr.size not in (1, nv):
        raise InvalidGain(f"controller.{name}: give one value or {nv} (one per joint), got {arr.size}")
    if not np.all(np.isfinite(arr)) or np.any(arr < 0) or np.any(arr > MAX_GAIN):
        raise InvalidGain(f"controller.{name}: must be in [0, {MAX_GAIN:g}], got {value}")
    return joint_value(arr, nv, scalar)


class ErrorIntegral:
    """e_int += e dt (Figure 11.15), with optional anti-windup.

    - "clamp": |e_int| is held below `e_int_max` per joint.
    - "conditional": no integration on a joint whose last command was saturated in the
      direction the error would push it further (conditional integration).
    """

    def __init__(self, nv: int, scalar: bool, anti_windup: str = "none", e_int_max=None) -> None:
        if anti_windup not in ANTI_WINDUP:
            raise InvalidGain(f"controller.anti_windup: allowed {', '.join(ANTI_WINDUP)}; got {anti_windup!r}")
        if anti_windup == "clamp" and e_int_max is None:
            raise InvalidGain("controller.e_int_max: required with anti_windup = 'clamp' [rad s]")
        self.scalar = scalar
        self.nv = nv
        self.anti_windup = anti_windup
        self.e_int_max = None if e_int_max is None else as_gain("e_int_max", e_int_max, nv, scalar)
        self.reset()

    def reset(self) -> None:
        self.value = 0.0 if self.scalar else np.zeros(self.nv)
        self._last_push = 0.0 if self.scalar else np.zeros(self.nv)

    def update(self, e, dt: float, saturated):
        if self.anti_windup == "none":
            self.value = self.value + e * dt
        elif self.anti_windup == "clamp":
            self.value = np.clip(self.value + e * dt, -self.e_int_max, self.e_int_max)
            if self.scalar:
                self.value = float(self.value)
        else:  # conditional: freeze where saturated and e keeps pushing the same way
            frozen = np.logical_and(saturated, np.asarray(e) * self._last_push > 0)
            step = np.where(frozen, 0.0, e * dt)
            self.value = self.value + (float(step) if self.scalar else step)
        return self.value

    def note_command(self, tau) -> None:
        """Remember the direction of the last command (for conditional integration)."""
        if self.anti_windup == "conditional":
            self._last_push = tau


class Controller(ABC):
    """One control law. Subclasses set `name` and implement `compute`."""

    name: ClassVar[str]
    uses_model: ClassVar[bool] = False
    gain_names: ClassVar[tuple[str, ...]] = ("kp", "ki", "kd")

    def __init__(self, nv: int, scalar: bool, dt: float, **gains) -> None:
        self.nv, self.scalar, self.dt = nv, scalar, dt
        self.kp = self.ki = self.kd = 0.0 if scalar else np.zeros(nv)
        self.set_gains(**gains)

    def set_gains(self, **gains) -> None:
        """Change gains on the running controller (the state, e.g. e_int, is kept)."""
        for name, value in gains.items():
            if name not in self.gain_names:
                raise InvalidGain(f"controller.{name}: not a gain of {self.name}; allowed {', '.join(self.gain_names)}")
            setattr(self, name, as_gain(name, value, self.nv, self.scalar))

    def reset(self) -> None:
        """Forget the controller's state (error integral)."""

    @abstractmethod
    def compute(self, t: float, sensed: Sensed, ref: Reference):
        """The torque command tau (before the actuator's limit) at time t."""


class IntegralController(Controller):
    """A controller with an error integral: the PID part shared by pid and computed_torque."""

    def __init__(self, nv, scalar, dt, anti_windup="none", e_int_max=None, **gains) -> None:
        super().__init__(nv, scalar, dt, **gains)
        self.e_int = ErrorIntegral(nv, scalar, anti_windup, e_int_max)

    def reset(self) -> None:
        self.e_int.reset()

    def errors(self, sensed: Sensed, ref: Reference):
        """(e, edot, e_int) of Figure 11.15, the integral updated by e dt."""
        e = ref.q - sensed.q
        return e, ref.qdot - sensed.qdot, self.e_int.update(e, self.dt, sensed.saturated)
