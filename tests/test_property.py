"""Random gains, model errors, limits and servo rates: the simulator never raises and
never lets a NaN out; a run that blows up is marked diverged with its time."""

from __future__ import annotations

import json
import math

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import lab
from lab.runner import run_one, to_json

GAIN = st.one_of(st.floats(0, 50), st.floats(0, 1e6), st.sampled_from([0.0, 1e6]))


def _finite_or_none(value) -> bool:
    if isinstance(value, dict):
        return all(_finite_or_none(v) for v in value.values())
    if isinstance(value, list):
        return all(_finite_or_none(v) for v in value)
    if isinstance(value, float):
        return math.isfinite(value)
    return True


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    robot=st.sampled_from(["single_joint", "planar_2r"]),
    ctrl=st.sampled_from(["pd", "pid", "feedforward", "computed_torque"]),
    kp=GAIN,
    ki=GAIN,
    kd=GAIN,
    mass=st.floats(-0.99, 10),
    com=st.floats(-0.99, 10),
    friction=st.floats(-1, 10),
    limit=st.one_of(st.none(), st.floats(0.01, 1e4)),
    dt=st.sampled_from([1e-4, 1e-3, 5e-3, 0.02, 0.1]),
    velocity=st.sampled_from(["finite_difference", "true"]),
    anti_windup=st.sampled_from(["none", "clamp", "conditional"]),
)
def test_random_settings_never_escape(robot, ctrl, kp, ki, kd, mass, com, friction, limit, dt, velocity, anti_windup):
    lesson = lab.load_lesson("pd-gravity").apply(
        {
            "robot": robot,
            "duration": 0.3,
            "dt": dt,
            "velocity": velocity,
            "torque_limit": limit,
            "controller.type": ctrl,
            "controller.kp": kp,
            "controller.ki": ki,
            "controller.kd": kd,
            "controller.anti_windup": anti_windup,
            "controller.e_int_max": 1.0,
            "model_error.mass": mass,
            "model_error.com": com,
            "model_error.friction": friction,
            "reference.q": 0.5,
            "initial.q": 0.0,
        }
    )
    result = run_one(lesson)
    out = to_json(lesson, {"base": result})
    json.dumps(out, allow_nan=False)  # no NaN or inf reaches the output
    assert _finite_or_none(out) and _finite_or_none(result.metrics)
    if out["diverged"]:
        assert out["t_diverged"] is not None and 0 <= out["t_diverged"] <= 0.3 + dt
    else:
        assert out["t_diverged"] is None
        assert result.log.n == round(0.3 / dt) + 1


def test_a_huge_gain_at_a_slow_servo_diverges_cleanly():
    r = lab.run("pd-horizontal", settings={"controller.kp": 1e6, "controller.kd": 1e6, "dt": 0.05})
    assert r.metrics["diverged"] and r.metrics["t_diverged"] < 1.0
    assert r.metrics["steady_state_error"] is None
    assert all(math.isfinite(x) for x in r.log.q.ravel())  # the log keeps the last sane state
