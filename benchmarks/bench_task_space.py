"""Task-space control on the UR5: compute time per servo cycle of each option, real-time
factor, and the pose errors of the suggested `task-space` lesson preset.

The two options of section 11.4.3, on the same SE(3) references:
  - task_space: the task-space controller (Lambda~, eta~ on SE(3)); its compute() per cycle;
  - ik + computed_torque: the SE(3) reference turned into theta(t) by IK (lab/ik.py), then
    computed torque; the IK reference call plus computed torque's compute() per cycle.
Servo 1 kHz, RK4 with one substep, UR5 with gravity. Run: python benchmarks/bench_task_space.py
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from lab import se3
from lab.controllers.computed_torque import ComputedTorque
from lab.controllers.task_space import TaskSpace
from lab.ik import IKReference
from lab.model import ModelError, controller_model
from lab.plant import Plant
from lab.robots import Robot, load_robot
from lab.sim import Simulation
from lab.trajectories import SetPoint

DT = 1e-3
REPEATS = 3

# --- the suggested preset (UR5, home start, a 2 s screw motion then a 2 s hold) ------------
PRESET = {
    "q0": [0.0, -1.2, 1.4, -1.8, -1.57, 0.0],  # the UR5's home
    "kp": 100.0,  # [1/s^2] omega_n = 10 rad/s on each of the six task coordinates
    "kd": 20.0,  # [1/s] zeta = 1
    "ki": 0.0,
    "target_position": [0.45, 0.30, 0.45],  # X_end [m] in {s}
    "target_rpy": [np.pi, 0.0, -1.2],  # tool pointing down, turned 0.37 rad about the vertical
    "T": 2.0,  # [s] the screw motion
    "duration": 4.0,  # [s]
    "torque_limit": [150.0, 150.0, 150.0, 28.0, 28.0, 28.0],  # [N m] the UR5's rated torques
    # a horizontal circle through the start position: its centre 0.1 m from it along -x
    "circle": {"center_offset": [-0.1, 0.0, 0.0], "radius": 0.1, "frequency": 0.25, "ramp": 0.5},
}


@dataclass
class Timed:
    """Wraps a callable and sums its wall time."""

    fn: Callable
    total: float = 0.0
    calls: int = 0

    def __call__(self, *args):
        start = time.perf_counter()
        out = self.fn(*args)
        self.total += time.perf_counter() - start
        self.calls += 1
        return out

    @property
    def per_call_us(self) -> float:
        return 1e6 * self.total / max(self.calls, 1)


def references(robot: Robot, q0: np.ndarray) -> dict[str, Callable[[], object]]:
    fid = robot.model.getFrameId(robot.ee_frame)
    X0 = se3.frame_pose(robot.model, robot.model.createData(), q0, fid)
    target = se3.pose(PRESET["target_position"], PRESET["target_rpy"])
    c = PRESET["circle"]
    return {
        "fixed target": lambda: se3.FixedTarget(target),
        "screw motion": lambda: se3.ScrewMotion(X0, target, PRESET["T"]),
        "circle": lambda: se3.Circle(
            X0.translation + np.asarray(c["center_offset"]),
            c["radius"],
            rotation=X0.rotation,
            frequency=c["frequency"],
            ramp=c["ramp"],
        ),
    }


def build(robot: Robot, option: str, se3_ref, q0, model_error: ModelError, ki: float = 0.0, torque_limit=None):
    dyn = controller_model(robot.model, 9.81, model_error, fast=False)
    gains = {"kp": PRESET["kp"], "kd": PRESET["kd"], "ki": ki}
    if option == "task_space":
        controller = TaskSpace(robot.nv, False, DT, dyn, frame=robot.ee_frame, se3_ref=se3_ref, **gains)
        reference = SetPoint(q0, robot.nv, False)  # unused by the controller; logged as q_des
    else:
        controller = ComputedTorque(robot.nv, False, DT, dyn, **gains)
        reference = IKReference(robot.model, robot.ee_frame, se3_ref, q0)
    plant = Plant(robot.model, 9.81, torque_limit=torque_limit)
    return controller, reference, plant


def timing(robot: Robot, option: str, make_ref, q0: np.ndarray, seconds: float):
    """(controller us/cycle, reference us/cycle, real-time factor), best of REPEATS."""
    best = None
    for _ in range(REPEATS):
        controller, reference, plant = build(robot, option, make_ref(), q0, ModelError())
        timed_c, timed_r = Timed(controller.compute), Timed(reference)
        controller.compute = timed_c  # instance attribute shadows the method
        sim = Simulation(plant, controller, timed_r, DT, "finite_difference", q0, capacity=int(seconds / DT) + 2)
        start = time.perf_counter()
        sim.run(seconds)
        wall = time.perf_counter() - start
        assert not sim.status.diverged, sim.status.reason
        row = (timed_c.per_call_us, timed_r.per_call_us, seconds / wall)
        best = row if best is None or row[2] > best[2] else best
    return best


def accuracy(robot: Robot, option: str, se3_ref, q0, model_error: ModelError, ki: float = 0.0):
    controller, reference, plant = build(robot, option, se3_ref, q0, model_error, ki, PRESET["torque_limit"])
    sim = Simulation(
        plant, controller, reference, DT, "finite_difference", q0, capacity=int(PRESET["duration"] / DT) + 2
    )
    sim.run(PRESET["duration"])
    err = se3.pose_errors(sim.log, se3_ref, robot.model, robot.ee_frame)
    sat = float(np.mean(np.any(np.abs(sim.log.tau) >= np.asarray(PRESET["torque_limit"]) - 1e-9, axis=1)))
    return err, sim.status.diverged, float(np.abs(sim.log.tau).max()), sat


def main() -> None:
    robot = load_robot("ur5")
    q0 = np.array(PRESET["q0"])
    refs = references(robot, q0)
    plant = Plant(robot.model, 9.81)
    v = np.full(6, 0.3)
    n = 5000
    start = time.perf_counter()
    for _ in range(n):
        plant.step(q0, v, v, DT)
    plant_us = 1e6 * (time.perf_counter() - start) / n

    print(f"UR5, servo 1 kHz, RK4 (1 substep), gravity on, exact model; best of {REPEATS}")
    print(f"  plant.step (4 ABA calls): {plant_us:.1f} us per cycle")
    print(f"  {'reference':14s} {'option':28s} {'controller':>11s} {'reference':>10s} {'sum':>8s} {'real time':>10s}")
    for ref_name, make_ref in refs.items():
        for option, label in (("task_space", "task_space"), ("ik", "IK route + computed_torque")):
            c_us, r_us, rtf = timing(robot, option, make_ref, q0, 3.0)
            print(f"  {ref_name:14s} {label:28s} {c_us:8.1f} us {r_us:7.1f} us {c_us + r_us:5.1f} us {rtf:8.1f}x")

    print(
        "\nSuggested `task-space` preset: kp 100, kd 20, screw motion over 2 s to",
        PRESET["target_position"],
        "rpy",
        [round(x, 3) for x in PRESET["target_rpy"]],
        "then hold; 4 s; UR5 torque limits",
    )
    print(
        f"  {'case':44s} {'pos final':>10s} {'pos rms':>9s} {'pos max*':>9s} {'rot final':>10s} {'rot rms':>9s}"
        f" {'|tau|max':>9s} {'sat':>5s}"
    )
    cases = [
        ("screw", "exact", ModelError(), 0.0),
        ("screw", "mass +30 %", ModelError(mass=0.3), 0.0),
        ("screw", "mass +30 %, ki = 100", ModelError(mass=0.3), 100.0),
        ("circle", "exact", ModelError(), 0.0),
        ("circle", "mass +30 %", ModelError(mass=0.3), 0.0),
    ]
    for ref_name, label, me, ki in cases:
        for option in ("task_space", "ik"):
            se3_ref = refs["screw motion" if ref_name == "screw" else "circle"]()
            err, diverged, tau_max, sat = accuracy(robot, option, se3_ref, q0, me, ki)
            name = f"{ref_name}, {label}, {'task_space' if option == 'task_space' else 'IK + CT'}"
            flag = " DIVERGED" if diverged else ""
            print(
                f"  {name:44s} {err.position_final * 1e3:7.3f} mm {err.position_rms * 1e3:6.3f} mm"
                f" {err.position_max * 1e3:6.3f} mm {err.rotation_final:10.2e} {err.rotation_rms:9.2e}"
                f" {tau_max:9.1f} {sat:5.2f}{flag}"
            )
    print("  * pos max over the whole run; the circle keeps turning to the end, so its 'final' is a tracking error")


if __name__ == "__main__":
    main()
