"""The CLI contract of DESIGN.md: list, run (--set, --variant, --json, --csv), check, exit codes."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from tests.conftest import ROOT

REQUIRED = [
    "lesson",
    "diverged",
    "t_diverged",
    "steady_state_error",
    "overshoot",
    "settling_time",
    "rms_error",
    "max_error",
    "effort",
    "lyapunov_max_increase",
    "zeta",
    "omega_n",
    "ki_bound",
]


def test_list_shows_every_lesson(cli):
    r = cli("list")
    assert r.code == 0
    lines = r.out.strip().splitlines()
    assert len(lines) >= 9 and lines[0].startswith("pd-horizontal")


def test_run_json_has_the_contract_keys(cli):
    r = cli("run", "pd-horizontal", "--json")
    assert r.code == 0
    out = json.loads(r.out)
    for key in REQUIRED:
        assert key in out
    assert out["lesson"] == "pd-horizontal" and out["diverged"] is False
    assert isinstance(out["steady_state_error"], list) and len(out["steady_state_error"]) == 1
    assert out["ki_bound"] is None  # PD: no integral gain, no bound
    assert set(out["variants"]) == {"critical"}
    for key in REQUIRED:
        assert key in out["variants"]["critical"]


def test_set_reaches_the_preset(cli):
    out = json.loads(cli("run", "pd-horizontal", "--json", "--set", "controller.kp=40", "--set", "duration=1").out)
    assert out["omega_n"] == pytest.approx(math.sqrt(40 / 0.5))
    out = json.loads(cli("run", "pid-routh", "--json", "--variant", "near_bound", "--set", "controller.kd=4").out)
    assert out["variant"] == "near_bound" and "variants" not in out
    assert out["ki_bound"] == pytest.approx((0.1 + 4) * 10 / 0.5)


def test_set_robot_and_model_error(cli):
    r = cli(
        "run",
        "feedforward-feedback",
        "--json",
        "--variant",
        "feedforward",
        "--set",
        "model_error.mass=0",
        "--set",
        "model_error.com=0",
        "--set",
        "model_error.friction=0",
    )
    exact = json.loads(r.out)
    wrong = json.loads(cli("run", "feedforward-feedback", "--json", "--variant", "feedforward").out)
    assert exact["rms_error"] < 0.01 < wrong["rms_error"]  # an exact model: feedforward alone tracks


def test_csv_has_the_header_and_true_velocity(cli, tmp_path):
    path = tmp_path / "run.csv"
    r = cli("run", "pid-tracking", "--csv", str(path), "--set", "duration=0.5")
    assert r.code == 0
    lines = path.read_text().splitlines()
    assert lines[0] == "t,q[0],q_des[0],qdot[0],tau[0]"
    data = np.loadtxt(path, delimiter=",", skiprows=1)
    t, q, qdot = data[:, 0], data[:, 1], data[:, 3]
    assert qdot[0] == pytest.approx(1.5708)  # the initial velocity; the finite difference starts at 0
    central = (q[2:] - q[:-2]) / (t[2:] - t[:-2])
    np.testing.assert_allclose(qdot[2:-1], central[1:], atol=2e-3)  # after the first kick


def test_csv_of_a_variant(cli, tmp_path):
    path = tmp_path / "v.csv"
    assert cli("run", "multi-joint", "--variant", "centralized", "--csv", str(path), "--set", "duration=0.2").code == 0
    header = path.read_text().splitlines()[0].split(",")
    assert header[:2] == ["t", "q[0]"] and header[-1] == "tau[5]" and len(header) == 25


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["run", "pd-nothing"], "unknown lesson 'pd-nothing'; allowed: pd-horizontal"),
        (["run", "pd-horizontal", "--set", "controller.kq=3"], "unknown field 'controller.kq'"),
        (["run", "pd-horizontal", "--set", "controller.type=magic"], "controller.type: Input should be"),
        (["run", "pd-horizontal", "--set", "robot=r2d2"], "unknown robot 'r2d2'; allowed: single_joint"),
        (["run", "pd-horizontal", "--set", "controller.kp=[1,2]"], "controller.kp: give one value or 1"),
        (["run", "pd-horizontal", "--set", "kp"], "--set: expected KEY=VALUE"),
        (["run", "pd-horizontal", "--variant", "x"], "unknown variant 'x'"),
        (["run", "missing.toml"], "lesson file missing.toml does not exist"),
        (["check", "nope"], "unknown lesson 'nope'"),
        (["list", "--lessons-dir", "/nonexistent"], "is not a folder"),
        (["run"], "the following arguments are required: lesson"),
    ],
)
def test_bad_input_exits_2_with_one_line(cli, argv, needle):
    r = cli(*argv)
    assert r.code == 2
    assert needle in r.err
    assert len(r.err.strip().splitlines()) == 1 and "Traceback" not in r.err


def test_check_exit_codes(cli, tmp_path, lessons_dir):
    assert cli("check", "pd-gravity").code == 0
    text = (lessons_dir / "02_pd_gravity.toml").read_text()
    bad = tmp_path / "wrong.toml"
    bad.write_text(
        text.replace('rel_tol = 0.001\nwhy = "the arm stops', 'rel_tol = 0.001\nvariant = "up"\nwhy = "the arm stops')
        + '\n[[expect]]\nmetric = "steady_state_error"\nbelow = 1e-6\n'
    )
    r = cli("check", str(bad))
    assert r.code == 1
    assert "FAIL pd-gravity [base] steady_state_error: expected < 1e-06, measured 0.09763" in r.out


def test_lessons_dir_serves_a_course(cli, tmp_path, lessons_dir):
    (tmp_path / "a.toml").write_text(
        (lessons_dir / "01_pd_horizontal.toml").read_text().replace('id = "pd-horizontal"', 'id = "my-pd"')
    )
    r = cli("list", "--lessons-dir", str(tmp_path))
    assert r.out.split()[0] == "my-pd"
    assert cli("run", "my-pd", "--lessons-dir", str(tmp_path), "--set", "duration=0.5").code == 0


def test_console_script_runs_as_a_process():
    # the real entry point, in a fresh interpreter (catches import-time errors)
    r = subprocess.run(
        [sys.executable, "-m", "lab.cli", "run", "pd-gravity", "--json", "--set", "duration=1"],
        check=False,
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=120,
    )
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["lesson"] == "pd-gravity"


def test_task_space_json_adds_pose_errors(cli):
    out = json.loads(cli("run", "task-space", "--json", "--variant", "ik", "--set", "duration=2.5").out)
    for key in ("position_error_final", "position_error_rms", "rotation_error_final", "rotation_error_rms"):
        assert isinstance(out[key], float)
    assert out["position_error_final"] < 1e-3


def test_task_space_controller_needs_an_se3_reference(cli):
    r = cli("run", "multi-joint", "--set", "controller.type=task_space")
    assert r.code == 2 and "the task_space controller needs an SE(3) reference" in r.err
