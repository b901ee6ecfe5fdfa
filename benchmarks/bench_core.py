"""Headless speed: real-time factor of the servo loop and the wall time of `lab check`.

Real-time factor = simulated seconds per wall-clock second at a 1 kHz servo with RK4
(one substep), the settings every lesson uses. Run: python benchmarks/bench_core.py
"""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import lab

ROOT = Path(__file__).resolve().parent.parent
SIM_SECONDS = 5.0

CASES = [
    # (label, lesson, overrides)
    ("single_joint PID", "pid-routh", {}),
    ("single_joint PID (pinocchio path, no float fast path)", "pid-routh", {"_slow": True}),
    (
        "planar_2r computed torque",
        "multi-joint",
        {
            "robot": "planar_2r",
            "torque_limit": None,
            "controller.type": "computed_torque",
            "controller.kp": 100.0,
            "controller.kd": 20.0,
            "controller.ki": 0.0,
            "reference.q": [0.5, 0.5],
            "initial.q": [0.0, 0.0],
        },
    ),
    ("UR5 decentralized PID", "multi-joint", {}),
    (
        "UR5 computed torque",
        "multi-joint",
        {"controller.type": "computed_torque", "controller.kp": 400.0, "controller.kd": 40.0, "controller.ki": 1000.0},
    ),
    (
        "Panda computed torque",
        "multi-joint",
        {
            "robot": "panda",
            "torque_limit": None,
            "controller.type": "computed_torque",
            "controller.kp": 400.0,
            "controller.kd": 40.0,
            "controller.ki": 0.0,
            "reference.q": [0.3, -0.5, 0.2, -2.0, 0.1, 1.8, 0.5],
            "initial.q": [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785],
        },
    ),
]


def real_time_factor(lesson_id: str, overrides: dict, repeats: int = 3) -> float:
    overrides = dict(overrides)
    slow = overrides.pop("_slow", False)
    lesson = lab.load_lesson(lesson_id).apply({**overrides, "duration": SIM_SECONDS})
    best = 0.0
    for _ in range(repeats):
        built = lab.build(lesson, fast=not slow)
        start = time.perf_counter()
        built.sim.run(SIM_SECONDS)
        wall = time.perf_counter() - start
        assert not built.sim.status.diverged
        best = max(best, SIM_SECONDS / wall)
    return best


def main() -> None:
    print(f"servo 1 kHz, RK4, {SIM_SECONDS:g} s simulated, best of 3")
    for label, lesson_id, overrides in CASES:
        print(f"  {label:55s} {real_time_factor(lesson_id, overrides):7.1f}x real time")
    start = time.perf_counter()
    r = subprocess.run(
        [sys.executable, "-m", "lab.cli", "check"], check=False, cwd=ROOT, capture_output=True, text=True
    )
    wall = time.perf_counter() - start
    print(f"  lab check, every lesson: {wall:.1f} s wall, {r.stdout.strip().splitlines()[-1]}")


if __name__ == "__main__":
    main()
