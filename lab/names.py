"""The metric names a run reports, in one place.

`lab.metrics.measure` fills the measured ones, `lab.runner.theory` the linear-theory
ones, `lab.se3.PoseErrors` the task-space ones; a lesson's `[[expect]]` may check any
name in `CHECKABLE`. Kept free of heavy imports so that validating a preset stays cheap.
"""

from __future__ import annotations

MEASURED = (
    "steady_state_error",
    "overshoot",
    "settling_time",
    "rms_error",
    "max_error",
    "final_rms_error",
    "effort",
    "final_speed",
    "lyapunov_max_increase",
    "lyapunov_initial",
)
THEORY = (
    "zeta",
    "omega_n",
    "predicted_overshoot",
    "predicted_settling_time",
    "linear_overshoot",
    "linear_settling_time",
    "predicted_steady_state_error",
    "ki_bound",
    "ki_crossing",
    "routh_first_column",
    "rhp_poles",
)
THEORY_DISPLAY_ONLY = ("closed_loop_poles",)  # (re, im) pairs: for the plots, not for checks
POSE = tuple(f"{kind}_error_{stat}" for kind in ("position", "rotation") for stat in ("final", "rms", "max"))
CHECKABLE = ("diverged", "t_diverged", *MEASURED, *THEORY, *POSE, "notice")
