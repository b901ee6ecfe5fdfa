"""Lesson presets: schema, clear errors, overrides and variants, and every lesson's checks."""

from __future__ import annotations

import pytest

import lab
from lab.exceptions import InvalidGain, LabError, LessonError
from lab.lessons import MAX_PRESET_BYTES, lesson_from_text, list_lessons, load_lesson

CHAPTER_ORDER = [
    "pd-horizontal",
    "pd-gravity",
    "pid-routh",
    "pid-root-locus",
    "anti-windup",
    "pid-tracking",
    "feedforward-feedback",
    "multi-joint",
    "pd-lyapunov",
    "task-space",
]


def test_lessons_are_in_the_chapters_order():
    ids = [lesson.id for lesson in list_lessons()]
    assert ids[: len(CHAPTER_ORDER)] == CHAPTER_ORDER


@pytest.mark.parametrize("lesson", list_lessons(), ids=lambda x: x.id)
def test_every_lesson_has_text_and_checks(lesson):
    assert len(lesson.text.objective) > 80 and lesson.text.try_this and lesson.text.watch_for
    assert lesson.text.key_equation
    assert len(lesson.expect) >= 3


@pytest.mark.slow
@pytest.mark.parametrize("lesson_id", CHAPTER_ORDER)
def test_lesson_expectations_pass(lesson_id):
    results = lab.check(lesson_id)
    failed = [r for r in results if not r.passed]
    assert not failed, failed


def test_expectations_can_fail():
    # the checks are not rubber stamps: wrong physics (gains) makes them fail
    lesson = load_lesson("pd-horizontal").apply({"controller.kd": 0.5})
    results = lab.check(lesson)
    assert not all(r.passed for r in results if r.variant == "base" and r.metric == "zeta")
    broken = load_lesson("pd-gravity").apply({"controller.type": "pid", "controller.ki": 5.0})
    assert any(not r.passed for r in lab.check(broken))  # PID removes the offset


def test_set_changes_base_and_variants_that_do_not_set_it():
    lesson = load_lesson("pd-horizontal").apply({"controller.kp": 20.0, "controller.kd": 1.0})
    crit = lesson.variant("critical")
    assert crit.controller.kp == 20.0  # inherited from --set
    assert crit.controller.kd == 4.372  # the variant sets kd itself


def test_variant_unknown_names_the_choices():
    with pytest.raises(LessonError, match="allowed: critical"):
        load_lesson("pd-horizontal").variant("nope")


def test_round_trip_through_toml():
    lesson = load_lesson("anti-windup").apply({"controller.kp": 33.0, "torque_limit": 2.5})
    again = lesson_from_text(lesson.to_toml(), "saved.toml")
    assert again == lesson


@pytest.mark.parametrize(
    "settings, message",
    [
        (
            {"controller.type": "bang_bang"},
            "controller.type: Input should be 'pd', 'pid', 'feedforward', 'computed_torque' or 'task_space'",
        ),
        ({"controller.kpp": 3.0}, "unknown field 'controller.kpp'; allowed: type, kp, ki, kd, anti_windup, e_int_max"),
        ({"velocity": "psychic"}, "velocity: Input should be 'finite_difference' or 'true'"),
        ({"dt": 0.0}, "dt: Input should be greater than or equal to 0.00001"),
        ({"gravity": "lots"}, "gravity: Input should be a valid number"),
        ({"model_error.mass": -1.0}, "model_error.mass: Input should be greater than -1"),
        ({"warp": 9}, "unknown field 'warp'; allowed: id, title, text"),
    ],
)
def test_bad_values_name_the_field_and_what_is_allowed(settings, message):
    with pytest.raises(LessonError) as err:
        load_lesson("pd-horizontal").apply(settings)
    assert message in str(err.value)
    assert "\n" not in str(err.value)


def test_wrong_number_of_gains_is_caught_at_build():
    lesson = load_lesson("multi-joint").apply({"controller.kp": [1.0, 2.0]})
    with pytest.raises(InvalidGain, match="controller.kp: give one value or 6"):
        lab.build(lesson)


def test_absurd_gain_is_refused():
    with pytest.raises(LessonError, match=r"controller.kd: a gain must be in \[0, 1e\+06\] \(got -3.0\)"):
        load_lesson("pd-horizontal").apply({"controller.kd": -3.0})
    built = lab.build(load_lesson("pd-horizontal"))  # the GUI changes gains on a live controller
    with pytest.raises(InvalidGain, match=r"controller.kp: must be in \[0, 1e\+06\]"):
        built.controller.set_gains(kp=1e9)
    assert built.controller.kp == 10.0  # unchanged


def test_presets_are_size_limited_and_must_be_toml():
    with pytest.raises(LessonError, match="at most 64 KiB"):
        lesson_from_text("#" * (MAX_PRESET_BYTES + 1), "big.toml")
    with pytest.raises(LessonError, match="not valid TOML"):
        lesson_from_text("id = [", "bad.toml")
    with pytest.raises(LessonError, match="not a text file"):
        lesson_from_text(b"\xff\xfe\x00", "bin.toml")


def test_unknown_lesson_lists_the_lessons():
    with pytest.raises(LessonError) as err:
        load_lesson("pd-telepathy")
    assert "pd-horizontal" in str(err.value) and "multi-joint" in str(err.value)


def test_expect_must_name_declared_variants_and_known_metrics():
    text = load_lesson("pd-horizontal").to_toml()
    with pytest.raises(LessonError, match="variant 'ghost' is not declared"):
        lesson_from_text(text + '\n[[expect]]\nmetric = "overshoot"\nvariant = "ghost"\nbelow = 1.0\n')
    with pytest.raises(LessonError, match="unknown metric 'happiness'"):
        lesson_from_text(text + '\n[[expect]]\nmetric = "happiness"\nbelow = 1.0\n')


def test_all_errors_are_lab_errors():
    assert issubclass(LessonError, LabError) and issubclass(InvalidGain, LabError)


def test_a_bad_variant_is_caught_when_the_preset_loads():
    text = load_lesson("pd-horizontal").to_toml()
    with pytest.raises(LessonError, match="variants.fast: unknown field 'controller.kpp'"):
        lesson_from_text(text + '\n[variants.fast]\n"controller.kpp" = 3.0\n', "course.toml")


@pytest.mark.parametrize("lesson_id", ["pid-routh", "task-space"])
def test_checkable_metric_names_are_the_ones_a_run_reports(lesson_id):
    from lab.lessons import METRIC_NAMES
    from lab.names import THEORY_DISPLAY_ONLY
    from lab.runner import run_one

    lesson = load_lesson(lesson_id).apply({"duration": 0.2})
    reported = (
        set(run_one(lesson).metrics)
        - set(THEORY_DISPLAY_ONLY)
        - {"lesson", "variant", "diverge_reason", "diverge_hint"}
    )
    # the pose errors and the reach/singularity notice come only with an SE(3) reference
    se3_only = {n for n in METRIC_NAMES if n.startswith(("position_error", "rotation_error"))} | {"notice"}
    expected = set(METRIC_NAMES) - (set() if lesson.controller.type == "task_space" else se3_only)
    assert reported == expected
