"""Robot models against hand-derived dynamics (Eq. 11.21 and the 2R arm's equations)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lab.dynamics import PinocchioDynamics
from lab.exceptions import RobotLoadError
from lab.robots import load_robot, robot_names

G = 9.81


def test_single_joint_matches_the_chapter_model():
    # M theta'' + m g r cos(theta) + b theta' = tau, M = 0.5, m = 1, r = 0.1, b = 0.1
    robot = load_robot("single_joint")
    dyn = PinocchioDynamics(robot.model, robot.model.damping, G)
    rng = np.random.default_rng(0)
    for q, v in rng.uniform(-4, 4, size=(50, 2)):
        M = dyn.mass_matrix(np.array([q]))
        h = dyn.h(np.array([q]), np.array([v]))
        assert M[0, 0] == pytest.approx(0.5, abs=1e-9)
        assert h[0] == pytest.approx(1.0 * G * 0.1 * math.cos(q) + 0.1 * v, abs=1e-9)


def _planar_2r_by_hand(q, v, g):
    m1, L1, r1, I1 = 1.0, 0.5, 0.25, 0.02
    m2, r2, I2 = 0.7, 0.2, 0.01
    c2 = math.cos(q[1])
    M11 = I1 + I2 + m1 * r1**2 + m2 * (L1**2 + r2**2 + 2 * L1 * r2 * c2)
    M12 = I2 + m2 * (r2**2 + L1 * r2 * c2)
    M22 = I2 + m2 * r2**2
    M = np.array([[M11, M12], [M12, M22]])
    hh = m2 * L1 * r2 * math.sin(q[1])
    coriolis = np.array([-hh * (2 * v[0] * v[1] + v[1] ** 2), hh * v[0] ** 2])
    grav = np.array(
        [
            (m1 * r1 + m2 * L1) * g * math.cos(q[0]) + m2 * r2 * g * math.cos(q[0] + q[1]),
            m2 * r2 * g * math.cos(q[0] + q[1]),
        ]
    )
    return M, coriolis + grav + 0.05 * np.asarray(v)


def test_planar_2r_matches_the_hand_derivation():
    robot = load_robot("planar_2r")
    dyn = PinocchioDynamics(robot.model, robot.model.damping, G)
    rng = np.random.default_rng(1)
    for _ in range(50):
        q, v = rng.uniform(-3, 3, 2), rng.uniform(-3, 3, 2)
        M_hand, h_hand = _planar_2r_by_hand(q, v, G)
        np.testing.assert_allclose(dyn.mass_matrix(q), M_hand, atol=1e-9)
        np.testing.assert_allclose(dyn.h(q, v), h_hand, atol=1e-9)


@pytest.mark.parametrize("name, nv", [("ur5", 6), ("panda", 7), ("double_pendulum", 2)])
def test_example_robot_data_arms_load(name, nv):
    robot = load_robot(name)
    assert robot.nv == nv
    assert robot.urdf_path.is_file()
    assert robot.model.existFrame(robot.ee_frame)
    assert robot.q_home.shape == (nv,)


def test_panda_fingers_are_locked():
    robot = load_robot("panda")
    assert set(robot.locked) == {"panda_finger_joint1", "panda_finger_joint2"}
    assert all(not n.startswith("panda_finger") for n in robot.joint_names)


def test_meshes_resolve_to_files():
    robot = load_robot("ur5")
    text = robot.urdf_path.read_text()
    start = text.index("package://")
    mesh = text[start : text.index('"', start)]
    from pathlib import Path

    assert Path(robot.resolve_mesh(mesh)).is_file()


def test_unknown_robot_names_the_choices():
    with pytest.raises(RobotLoadError) as err:
        load_robot("r2d2")
    for name in robot_names():
        assert name in str(err.value)


def test_urdf_that_does_not_load_is_a_clear_error(tmp_path):
    bad = tmp_path / "broken.urdf"
    bad.write_text("<robot name='x'><link name='a'/><joint name='j' type='revolute'><parent link='a'/></robot>")
    with pytest.raises(RobotLoadError, match="broken.urdf does not load"):
        load_robot(str(bad))
    with pytest.raises(RobotLoadError, match="does not exist"):
        load_robot(str(tmp_path / "missing.urdf"))


def test_instructor_urdf_by_path():
    from lab.paths import robots_dir

    robot = load_robot(str(robots_dir() / "planar_2r.urdf"))
    assert robot.nv == 2 and robot.name == "planar_2r"
