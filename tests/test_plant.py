"""The plant's integrator and the float fast path, against independent computations."""

from __future__ import annotations

import numpy as np
import pytest

from lab.controllers import CONTROLLERS
from lab.model import ModelError, controller_model
from lab.plant import Plant
from lab.robots import load_robot
from lab.sim import Simulation
from lab.trajectories import Quintic, SetPoint

DT = 1e-3


def _free_swing(name: str, q0, seconds: float, fast: bool = True):
    robot = load_robot(name)
    plant = Plant(robot.model, 9.81, friction=False, fast=fast)
    q = float(q0[0]) if plant.scalar else np.asarray(q0, dtype=float)
    v = 0.0 if plant.scalar else np.zeros(robot.nv)
    tau = 0.0 if plant.scalar else np.zeros(robot.nv)
    energies, kinetic = [], []
    for _ in range(int(seconds / DT)):
        q, v = plant.step(q, v, tau, DT)
        energies.append(plant.energy(q, v))
        kinetic.append(plant.dyn.kinetic_energy(q, v))
    return (
        np.array(energies),
        plant.energy(
            np.asarray(q0, float) if not plant.scalar else float(q0[0]), 0.0 if plant.scalar else np.zeros(robot.nv)
        ),
        max(kinetic),
    )


@pytest.mark.parametrize(
    "name, q0, fast",
    [
        ("single_joint", [0.3], True),
        ("single_joint", [0.3], False),
        ("planar_2r", [0.2, 0.9], True),
        ("double_pendulum", [1.0, -0.5], True),
        ("ur5", [0.0, -0.5, 0.8, -1.0, 0.5, 0.0], True),
    ],
)
def test_unforced_frictionless_arm_keeps_its_energy(name, q0, fast):
    # The arm swings freely for 10 s at the default servo period; kinetic and potential
    # energy trade places but their sum must stay within 0.1 % of the energy that moves.
    energies, e0, ke_max = _free_swing(name, q0, 10.0, fast)
    assert ke_max > 0.1  # it really swung
    drift = np.max(np.abs(energies - e0))
    assert drift < 1e-3 * ke_max


def test_friction_only_removes_energy():
    robot = load_robot("planar_2r")
    plant = Plant(robot.model, 9.81)
    q, v = np.array([0.2, 0.9]), np.zeros(2)
    e = [plant.energy(q, v)]
    for _ in range(3000):
        q, v = plant.step(q, v, np.zeros(2), DT)
        e.append(plant.energy(q, v))
    assert np.max(np.diff(e)) < 1e-9  # dE/dt = -b qdot^2 <= 0
    assert e[-1] < e[0] - 0.1


def test_rk4_is_fourth_order():
    # Halving the step shrinks the error against a fine reference about 16 times.
    robot = load_robot("planar_2r")
    plant = Plant(robot.model, 9.81, friction=False)

    def final(dt):
        q, v = np.array([0.2, 0.9]), np.zeros(2)
        for _ in range(round(0.4 / dt)):
            q, v = plant.step(q, v, np.zeros(2), dt)
        return q

    ref = final(1e-4)
    ratio = np.linalg.norm(final(0.02) - ref) / np.linalg.norm(final(0.01) - ref)
    assert 12 < ratio < 20


def _run(name, ctrl, fast, model_error=None, torque_limit=None):
    model_error = model_error or ModelError()
    robot = load_robot(name)
    plant = Plant(robot.model, 9.81, torque_limit, fast=fast)
    kwargs = {"kp": 20.0, "ki": 4.0, "kd": 3.0}
    if CONTROLLERS[ctrl].uses_model:
        kwargs["model"] = controller_model(robot.model, 9.81, model_error, fast=fast)
    controller = CONTROLLERS[ctrl](robot.nv, plant.scalar, DT, **kwargs)
    ref = Quintic(np.zeros(robot.nv), np.full(robot.nv, 1.2), 1.5, robot.nv, plant.scalar)
    sim = Simulation(plant, controller, ref, DT, q0=np.zeros(robot.nv))
    return sim.run(2.0)


@pytest.mark.parametrize("ctrl", ["pd", "pid", "feedforward", "computed_torque"])
def test_float_fast_path_equals_pinocchio(ctrl):
    err = ModelError(mass=0.3, com=-0.2, friction=0.5)
    fast = _run("single_joint", ctrl, True, err, torque_limit=3.0)
    slow = _run("single_joint", ctrl, False, err, torque_limit=3.0)
    np.testing.assert_allclose(fast.q, slow.q, atol=1e-9)
    np.testing.assert_allclose(fast.tau, slow.tau, atol=1e-8)


def test_saturation_clips_per_joint():
    robot = load_robot("planar_2r")
    plant = Plant(robot.model, 9.81, torque_limit=[2.0, 1.0])
    tau, sat = plant.saturate(np.array([3.0, -0.5]))
    np.testing.assert_array_equal(tau, [2.0, -0.5])
    np.testing.assert_array_equal(sat, [True, False])


def test_model_error_scales_what_the_controller_believes():
    robot = load_robot("single_joint")
    wrong = controller_model(robot.model, 9.81, ModelError(mass=0.2, com=-0.5, friction=1.0))
    # gravity torque m~ g r~ = 1.2 * 0.5 * m g r; friction 2 b
    assert wrong.gravity_torque(0.0) == pytest.approx(1.2 * 0.5 * 0.981, rel=1e-9)
    assert wrong.b == pytest.approx(0.2)
    no_g = controller_model(robot.model, 9.81, ModelError(gravity=False))
    assert no_g.gravity_torque(0.3) == 0.0
    # M~ about the axis: 1.2 * (I_c + m (0.5 r)^2)
    assert wrong.M == pytest.approx(1.2 * (0.49 + 1.0 * 0.05**2), rel=1e-9)


def test_setpoint_reference_is_constant():
    ref = SetPoint([1.0, 2.0], 2, False)
    r = ref(3.0)
    np.testing.assert_array_equal(r.q, [1.0, 2.0])
    np.testing.assert_array_equal(r.qdot, [0.0, 0.0])


def test_quintic_derivatives_match_finite_differences():
    ref = Quintic(0.0, 2.0, 1.5, 1, True)
    h = 1e-6
    for t in np.linspace(0.05, 1.45, 9):
        assert ref(t).qdot == pytest.approx((ref(t + h).q - ref(t - h).q) / (2 * h), abs=1e-6)
        assert ref(t).qddot == pytest.approx((ref(t + h).qdot - ref(t - h).qdot) / (2 * h), abs=1e-5)
    assert ref(1.5).q == 2.0 and ref(0.0).qdot == 0.0
