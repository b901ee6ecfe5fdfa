"""The controller's model (M~, h~): the plant's dynamics with a ModelError applied.

Model error touches only what the controller believes; the plant stays true. Errors are
relative: `mass = 0.2` means the model's link masses and rotational inertias are 20 %
too large, `com = -0.1` that its centre-of-mass distances are 10 % too short (r~/r = 0.9),
`friction = 1.0` that it believes b~ = 2 b; `gravity = false` leaves gravity out of h~.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from lab.dynamics import PinocchioDynamics, SingleJointDynamics, single_joint_from
from lab.exceptions import ConfigError


@dataclass(frozen=True)
class ModelError:
    mass: float = 0.0  # relative error of masses and inertias, > -1
    com: float = 0.0  # relative error of centre-of-mass distances, > -1
    friction: float = 0.0  # relative error of viscous friction, >= -1
    gravity: bool = True  # does the model include gravity?

    def __post_init__(self) -> None:
        for name in ("mass", "com"):
            value = getattr(self, name)
            if not np.isfinite(value) or value <= -1.0 or value > 10.0:
                raise ConfigError(f"model_error.{name}: must be in (-1, 10], got {value}")
        if not np.isfinite(self.friction) or self.friction < -1.0 or self.friction > 10.0:
            raise ConfigError(f"model_error.friction: must be in [-1, 10], got {self.friction}")


def perturbed_model(model: pin.Model, error: ModelError) -> pin.Model:
    """A copy of `model` whose inertias carry `error` (masses scaled, CoM levers scaled)."""
    tilde = pin.Model(model)
    k_m, k_c = 1.0 + error.mass, 1.0 + error.com
    for i in range(1, tilde.njoints):
        Y = tilde.inertias[i]
        # rotational inertia about the CoM scales with the mass; the lever with com
        tilde.inertias[i] = pin.Inertia(Y.mass * k_m, Y.lever * k_c, Y.inertia * k_m)
    return tilde


def build_dynamics(
    model: pin.Model, b: np.ndarray, gravity: float, fast: bool = True
) -> PinocchioDynamics | SingleJointDynamics:
    """Dynamics for a model; the float fast path for one joint when `fast`."""
    dyn = PinocchioDynamics(model, b, gravity)
    if fast:
        single = single_joint_from(dyn)
        if single is not None:
            return single
    return dyn


def controller_model(
    model: pin.Model, gravity: float, error: ModelError, fast: bool = True
) -> PinocchioDynamics | SingleJointDynamics:
    """(M~, h~) as the controller sees them: `model` (the true robot) with `error`."""
    b_tilde = np.asarray(model.damping, dtype=float) * (1.0 + error.friction)
    g_tilde = gravity if error.gravity else 0.0
    return build_dynamics(perturbed_model(model, error), b_tilde, g_tilde, fast)
