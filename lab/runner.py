"""Build a lesson into a simulation, run it headless, measure it and check its expectations.

This is the public core behind `lab run`, `lab check` and the browser sessions:
`build(lesson)` makes the plant, the controller's model, the controller, the reference
and the Simulation; `run(lesson)` runs the base (and every variant) and measures them;
`check(lesson)` evaluates the lesson's [[expect]] entries.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from lab import analysis, se3
from lab.controllers import CONTROLLERS, Controller
from lab.exceptions import LabError, LessonError
from lab.ik import IKReference
from lab.lessons import Lesson
from lab.metrics import measure
from lab.model import ModelError, controller_model
from lab.names import THEORY, THEORY_DISPLAY_ONLY
from lab.plant import Plant
from lab.robots import Robot, load_robot
from lab.sim import RunLog, Simulation
from lab.trajectories import Quintic, SetPoint, Sinusoid


@dataclass
class Built:
    """Everything one run of a lesson needs."""

    lesson: Lesson
    robot: Robot
    plant: Plant
    model: Any  # the controller's (M~, h~); None for controllers without a model
    controller: Controller
    reference: Any  # joint-space reference (an IKReference for the IK route)
    sim: Simulation
    se3_ref: Any = None  # the SE(3) reference of a task-space lesson


def _vector(value, nv: int, what: str):
    arr = np.atleast_1d(np.asarray(value, dtype=float))
    if arr.size not in (1, nv):
        raise LessonError(f"{what}: give one value or {nv} (one per joint), got {arr.size}")
    return np.broadcast_to(arr, (nv,)).copy()


def make_reference(lesson: Lesson, q0: np.ndarray, nv: int, scalar: bool):
    ref = lesson.reference
    if ref.type == "setpoint":
        return SetPoint(_vector(ref.q, nv, "reference.q"), nv, scalar)
    if ref.type == "quintic":
        start = q0 if ref.q0 is None else _vector(ref.q0, nv, "reference.q0")
        return Quintic(start, _vector(ref.q, nv, "reference.q"), ref.T, nv, scalar, ref.t0)
    return Sinusoid(
        _vector(ref.center, nv, "reference.center"),
        _vector(ref.amplitude, nv, "reference.amplitude"),
        _vector(ref.frequency, nv, "reference.frequency"),
        nv,
        scalar,
        _vector(ref.phase, nv, "reference.phase"),
    )


def make_se3_reference(lesson: Lesson, robot: Robot, q0: np.ndarray):
    """The lesson's SE(3) reference, starting from the hand's pose at q0 (None in joint space)."""
    r = lesson.reference
    if not r.task_space:
        return None
    fid = robot.model.getFrameId(robot.ee_frame)
    X0 = se3.frame_pose(robot.model, robot.model.createData(), q0, fid)
    return se3.build_reference(
        r.type,
        X0,
        position=r.position,
        rpy=r.rpy,
        T=r.T,
        t0=r.t0,
        radius=r.radius,
        normal=r.normal,
        frequency=float(np.max(r.frequency)),
        ramp=r.ramp,
        center=r.circle_center,
    )


def make_controller(lesson: Lesson, robot: Robot, scalar: bool, se3_ref=None):
    """(controller, its model) for the lesson's controller settings."""
    spec = lesson.controller
    cls = CONTROLLERS[spec.type]
    kwargs: dict[str, Any] = {
        "kp": spec.kp,
        "ki": spec.ki,
        "kd": spec.kd,
        "anti_windup": spec.anti_windup,
        "e_int_max": spec.e_int_max,
    }
    if spec.type == "task_space":
        if se3_ref is None:
            raise LessonError("reference.type: task_space needs an SE(3) reference (se3_fixed, se3_screw, se3_circle)")
        kwargs.update(frame=robot.ee_frame, se3_ref=se3_ref)
        for name in ("damping", "null_damping"):
            if getattr(spec, name) is not None:
                kwargs[name] = getattr(spec, name)
    elif spec.anti_windup == "clamp" and spec.e_int_max is None and lesson.torque_limit is not None:
        # default clamp: the integral alone may ask for at most the torque limit
        ki = np.maximum(np.broadcast_to(np.asarray(spec.ki, dtype=float), (robot.nv,)), 1e-9)
        lim = np.broadcast_to(np.asarray(lesson.torque_limit, dtype=float), (robot.nv,))
        kwargs["e_int_max"] = lim / ki
    model = None
    if cls.uses_model:
        me = lesson.model_error
        model = controller_model(
            robot.model, lesson.gravity, ModelError(me.mass, me.com, me.friction, me.gravity), fast=scalar
        )
        kwargs["model"] = model
    return cls(robot.nv, scalar, lesson.dt, **kwargs), model


def build(lesson: Lesson, fast: bool = True) -> Built:
    """Plant, model, controller, reference and Simulation for a lesson (LabError if bad)."""
    robot = load_robot(lesson.robot)
    nv = robot.nv
    plant = Plant(robot.model, lesson.gravity, lesson.torque_limit, lesson.substeps, fast=fast)
    q0 = robot.q_home if lesson.initial.q is None else _vector(lesson.initial.q, nv, "initial.q")
    qdot0 = _vector(lesson.initial.qdot, nv, "initial.qdot")
    se3_ref = make_se3_reference(lesson, robot, q0)
    if se3_ref is not None and plant.scalar:
        raise LessonError(f"reference.type: an SE(3) reference needs an arm with 6 or more joints, not {robot.name}")
    controller, model = make_controller(lesson, robot, plant.scalar, se3_ref=se3_ref)
    if se3_ref is None:
        reference = make_reference(lesson, q0, nv, plant.scalar)
    elif lesson.controller.type == "task_space":
        reference = SetPoint(q0, nv, plant.scalar)  # unused by the controller; q_des logs q0
    else:  # the chapter's first option: SE(3) -> joint space by inverse kinematics
        reference = IKReference(robot.model, robot.ee_frame, se3_ref, q0)
    capacity = int(lesson.duration / lesson.dt) + 2
    sim = Simulation(plant, controller, reference, lesson.dt, lesson.velocity, q0, qdot0, capacity)
    return Built(lesson, robot, plant, model, controller, reference, sim, se3_ref)


# --- theory ------------------------------------------------------------------------


def theory(built: Built) -> dict[str, Any]:
    """Linear-theory numbers for the lesson's current settings; None where they do not apply."""
    out: dict[str, Any] = dict.fromkeys(THEORY + THEORY_DISPLAY_ONLY)
    dyn, c, lesson = built.plant.dyn, built.controller, built.lesson
    if not dyn.scalar or lesson.controller.type not in ("pd", "pid", "computed_torque"):
        return out
    if lesson.controller.type == "computed_torque":
        M, b = 1.0, 0.0  # the desired error dynamics e'' + Kd e' + Kp e (+ Ki int e) = 0
    else:
        M, b = dyn.M, dyn.b
    kp, kd, ki = float(c.kp), float(c.kd), float(getattr(c, "ki", 0.0))
    so = analysis.pd_error_dynamics(M, b, kp, kd)
    if kp > 0:  # without a spring there is no natural frequency or damping ratio
        out["zeta"], out["omega_n"] = so.zeta, so.omega_n
        out["predicted_overshoot"] = analysis.predicted_overshoot(so.zeta)
        out["predicted_settling_time"] = analysis.predicted_settling_time(so.zeta, so.omega_n)
        lin = analysis.linear_step_metrics(M, b, kp, kd)
        out["linear_overshoot"], out["linear_settling_time"] = lin["overshoot"], lin["settling_time"]
    if lesson.controller.type == "pd" and lesson.reference.type == "setpoint":
        qd = float(built.reference.q)
        out["predicted_steady_state_error"] = (
            analysis.pd_gravity_offset(kp, dyn.gravity_torque, qd) if lesson.gravity > 0 else 0.0
        )
    if lesson.controller.type in ("pid", "computed_torque") and kp > 0:
        coeffs = analysis.pid_characteristic(M, b, kp, kd, ki)
        out["ki_bound"] = analysis.ki_bound(M, b, kp, kd)
        out["routh_first_column"] = [float(x) for x in analysis.routh_first_column(coeffs)]
        out["rhp_poles"] = analysis.rhp_roots_by_routh(coeffs)
        rl = analysis.root_locus_ki(M, b, kp, kd, ki)
        out["ki_crossing"] = rl.ki_crossing
        out["closed_loop_poles"] = [[float(p.real), float(p.imag)] for p in rl.poles]
    return out


# --- runs --------------------------------------------------------------------------


class RunResult(NamedTuple):
    lesson: Lesson
    variant: str  # "base" or the variant's name
    log: RunLog
    metrics: dict[str, Any]


def _min_inertia(built: Built) -> float:
    dyn = built.plant.dyn
    if dyn.scalar:
        return float(dyn.M)
    return float(np.min(np.diag(dyn.mass_matrix(np.asarray(built.robot.q_home, dtype=float)))))


def likely_cause(built: Built, th: dict[str, Any], reason: str | None = None) -> str:
    """A one-line guess, in the chapter's terms, at why a run diverged (CLI and browser alike)."""
    lesson, c = built.lesson, built.controller
    ki = float(np.max(np.atleast_1d(getattr(c, "ki", 0.0))))
    bound = th.get("ki_bound")
    if lesson.controller.type in ("pid", "computed_torque") and bound is not None and ki > bound:
        return (
            f"Ki = {ki:.4g} is above the Routh bound {bound:.4g} = (b + Kd) Kp / M: "
            f"two closed-loop poles are in the right half-plane"
        )
    if th.get("rhp_poles"):
        return f"{th['rhp_poles']} closed-loop poles are in the right half-plane (Routh)"
    kp = np.atleast_1d(np.asarray(c.kp, dtype=float))
    if th.get("closed_loop_poles"):
        fastest = max(math.hypot(re, im) for re, im in th["closed_loop_poles"])
    elif lesson.controller.type == "task_space":
        fastest = 0.0  # task gains: no joint-space pole to compare with dt
    else:
        fastest = float(
            np.sqrt(np.max(kp) / (1.0 if lesson.controller.type == "computed_torque" else _min_inertia(built)))
        )
    if fastest * lesson.dt > 0.5:
        return (
            f"the servo period dt = {lesson.dt * 1e3:g} ms is too long for these gains "
            f"(fastest pole |s| ~ {fastest:.3g} 1/s, |s| dt = {fastest * lesson.dt:.2g}; keep it well below 1)"
        )
    kd = np.atleast_1d(np.asarray(c.kd, dtype=float))
    if (
        lesson.controller.type in ("pd", "pid")
        and lesson.velocity == "finite_difference"
        and np.any(kd * lesson.dt > 0.5 * _min_inertia(built))
    ):
        return (
            f"Kd is too large for the servo period dt = {lesson.dt * 1e3:g} ms "
            f"(the finite-difference velocity makes the loop unstable)"
        )
    return (
        reason or "the state left the sane range"
    ) + "; check the gains against the servo period, the torque limit and the model error"


def metrics_of(built: Built) -> dict[str, Any]:
    """Measured metrics of the built simulation's log, with its theory numbers."""
    sim, lesson = built.sim, built.lesson
    task_space = lesson.controller.type == "task_space"
    out = measure(
        sim.log,
        sim.status,
        setpoint=lesson.reference.type == "setpoint",
        kp=0.0 if task_space else built.controller.kp,
        dynamics=built.plant.dyn,
        dt=lesson.dt,
    )
    if task_space:  # joint errors against a dummy q_des mean nothing: the pose errors below do
        out.update(
            dict.fromkeys(
                ["steady_state_error", "overshoot", "settling_time", "rms_error", "max_error", "final_rms_error"]
            )
        )
    if built.se3_ref is not None:
        errors = se3.pose_errors(sim.log, built.se3_ref, built.robot.model, built.robot.ee_frame)
        if errors is not None:
            out.update(errors.as_metrics())
        out["notice"] = getattr(built.controller, "notice", None) or getattr(built.reference, "notice", None)
    th = theory(built)
    out.update(th)
    if sim.status.diverged:
        out["diverge_hint"] = likely_cause(built, th, sim.status.reason)
    return out


def run_one(lesson: Lesson, variant: str = "base") -> RunResult:
    """Run one lesson (or one of its variants) for its duration and measure it."""
    target = lesson.variant(variant)
    built = build(target)
    built.sim.run(target.duration)
    metrics = _clean({"lesson": lesson.id, "variant": variant} | metrics_of(built))
    return RunResult(target, variant, built.sim.log, metrics)


def run_all(lesson: Lesson) -> dict[str, RunResult]:
    """The base run and every variant, by name ("base" first)."""
    return {name: run_one(lesson, name) for name in ["base", *lesson.variants]}


def to_json(lesson: Lesson, runs: dict[str, RunResult], only: str | None = None) -> dict[str, Any]:
    """The `lab run --json` object: base metrics at top level, variants under `variants`."""
    if only is not None:
        return dict(runs[only].metrics)  # run_one already made the metrics JSON-safe
    out = dict(runs["base"].metrics)
    if lesson.variants:
        out["variants"] = {n: dict(r.metrics) for n, r in runs.items() if n != "base"}
    return out


def _clean(value):
    """JSON-safe: NaN/inf -> None, numpy scalars -> Python numbers."""
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple, np.ndarray)):
        return [_clean(v) for v in value]
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(value) else None
    return value


def csv_text(log: RunLog) -> str:
    """The run as CSV: t, q[i]..., q_des[i]..., qdot[i]... (true velocity), tau[i]..."""
    nv = log.nv
    header = ["t"] + [f"{k}[{i}]" for k in ("q", "q_des", "qdot", "tau") for i in range(nv)]
    table = np.column_stack([log.t, log.q, log.q_des, log.qdot, log.tau])
    lines = [",".join(header)]
    lines += [",".join(f"{x:.9g}" for x in row) for row in table]
    return "\n".join(lines) + "\n"


# --- expectations ------------------------------------------------------------------


class CheckResult(NamedTuple):
    lesson: str
    variant: str
    metric: str
    expected: str
    measured: Any
    passed: bool


def _value(metrics: dict, name: str, joint: int | None):
    v = metrics.get(name)
    if isinstance(v, list):
        if not v:
            return None
        if joint is not None:
            return v[joint] if joint < len(v) else None
        return max(abs(x) for x in v if x is not None)
    return v


def _fmt(x) -> str:
    return f"{x:.4g}" if isinstance(x, float) else str(x)


def evaluate(lesson: Lesson, runs: dict[str, RunResult]) -> list[CheckResult]:
    results = []
    for ex in lesson.expect:
        name = ex.variant or "base"
        m = runs[name].metrics
        v = _value(m, ex.metric, ex.joint)
        ok, want = True, []
        numeric = isinstance(v, (int, float)) and not isinstance(v, bool) and v is not None and math.isfinite(v)
        if ex.equals is not None:
            if isinstance(ex.equals, bool):
                ok &= v is ex.equals or v == ex.equals
                want.append(f"= {ex.equals}")
            else:
                ok &= numeric and abs(v - ex.equals) <= ex.tol
                want.append(f"= {_fmt(ex.equals)} ± {_fmt(ex.tol)}")
        if ex.below is not None:
            ok &= numeric and v < ex.below
            want.append(f"< {_fmt(ex.below)}")
        if ex.above is not None:
            ok &= numeric and v > ex.above
            want.append(f"> {_fmt(ex.above)}")
        if ex.near is not None:
            target = ex.near if not isinstance(ex.near, str) else _value(m, ex.near, ex.joint)
            tol = None if target is None else ex.tol + ex.rel_tol * abs(target)
            ok &= numeric and target is not None and abs(v - target) <= tol
            label = ex.near if isinstance(ex.near, str) else "target"
            want.append(f"≈ {label} ({_fmt(target)}) ± {_fmt(tol)}")
        for other, sign in ((ex.below_variant, -1), (ex.above_variant, 1)):
            if other is None:
                continue
            ov = _value(runs[other].metrics, ex.metric, ex.joint)
            bound = None if ov is None else ex.factor * ov
            if sign < 0:
                ok &= numeric and bound is not None and v < bound
                want.append(f"< {_fmt(ex.factor)} × {other} ({_fmt(ov)})")
            else:
                ok &= numeric and bound is not None and v > bound
                want.append(f"> {_fmt(ex.factor)} × {other} ({_fmt(ov)})")
        results.append(
            CheckResult(
                lesson.id,
                name,
                ex.metric + (f"[{ex.joint}]" if ex.joint is not None else ""),
                " and ".join(want),
                v,
                bool(ok),
            )
        )
    return results


def check(lesson: Lesson) -> list[CheckResult]:
    """Run the lesson (base and variants) and evaluate its expectations."""
    return evaluate(lesson, run_all(lesson))


__all__ = [
    "Built",
    "CheckResult",
    "LabError",
    "RunResult",
    "build",
    "check",
    "csv_text",
    "evaluate",
    "metrics_of",
    "run_all",
    "run_one",
    "theory",
    "to_json",
]
