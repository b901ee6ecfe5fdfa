"""Torque Lab: an interactive lab for motion control with torque inputs (Modern Robotics 11.4).

The small public API for lesson scripts and notebooks:

    import lab
    lesson = lab.load_lesson("pd-gravity")
    result = lab.run(lesson, controller={"kp": 40.0})   # or settings={"controller.kp": 40}
    result.metrics["steady_state_error"], result.log.t, result.log.e
    all(r.passed for r in lab.check(lesson))
"""

from __future__ import annotations

from typing import Any

from lab.exceptions import LabError, LessonError, RobotLoadError
from lab.lessons import Lesson, list_lessons, load_lesson
from lab.runner import CheckResult, RunResult, build, run_all, run_one
from lab.runner import check as _check

__all__ = [
    "CheckResult",
    "LabError",
    "Lesson",
    "LessonError",
    "RobotLoadError",
    "RunResult",
    "build",
    "check",
    "list_lessons",
    "load_lesson",
    "run",
    "run_all",
]


def _lesson(lesson: Lesson | str) -> Lesson:
    return lesson if isinstance(lesson, Lesson) else load_lesson(lesson)


def run(
    lesson: Lesson | str, variant: str = "base", settings: dict[str, Any] | None = None, **overrides: Any
) -> RunResult:
    """Run a lesson (id, path or Lesson) headless: `.log` holds the arrays, `.metrics` the numbers.

    `settings` takes dotted keys as `lab run --set` does; keyword overrides take nested
    values (`controller={"kp": 20}`, `gravity=0`). Both change the base and every variant.
    """
    base = _lesson(lesson)
    if settings or overrides:
        base = base.apply(settings, **overrides)
    return run_one(base, variant)


def check(lesson: Lesson | str) -> list[CheckResult]:
    """Evaluate a lesson's [[expect]] checks; each result says expected, measured, passed."""
    return _check(_lesson(lesson))
