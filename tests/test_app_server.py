"""The browser lab's server side, without a browser.

Sessions are driven directly (lab.app.session.Session) and through a real viser server
with websocket "probe" tabs (lab.app.probe.ProbeClient), which viser treats as
browser tabs: the server builds a session and a GUI for each.
"""

from __future__ import annotations

import gc
import math
import socket
import subprocess
import sys
import time
import weakref
from pathlib import Path

import numpy as np
import pytest

from lab.app.session import COMPLETE, DIVERGED, PAUSED, RUNNING, Session
from lab.lessons import MAX_PRESET_BYTES, lesson_from_text, load_lesson
from lab.runner import build, csv_text, run_one
from tests.conftest import wait_until as _wait_until

ROOT = Path(__file__).resolve().parent.parent


def wait_until(predicate, timeout: float = 10.0, period: float = 0.02) -> bool:
    return _wait_until(predicate, timeout, period)


@pytest.fixture
def session_factory():
    made: list[Session] = []

    def make(lesson_id: str = "pd-horizontal", settings: dict | None = None, **kw) -> Session:
        lesson = load_lesson(lesson_id)
        if settings:
            lesson = lesson.apply(settings)
        s = Session(lesson, **kw).start()
        made.append(s)
        return s

    yield make
    for s in made:
        s.close()


@pytest.fixture
def lab_server():
    from lab.app.server import LabServer

    servers = []

    def make(**kw):
        kw.setdefault("port", 0)
        kw.setdefault("lite", True)
        srv = LabServer(**kw)
        servers.append(srv)
        return srv

    yield make
    for srv in servers:
        srv.stop()


# --- sessions -------------------------------------------------------------------------


def test_session_runs_in_real_time(session_factory):
    s = session_factory()
    assert wait_until(lambda: s.frame().t > 0.5)
    t_wall = time.perf_counter()
    t_sim = s.frame().t
    time.sleep(1.0)
    rate = (s.frame().t - t_sim) / (time.perf_counter() - t_wall)
    # paced by the wall clock: never ahead of it; the lower bound only has to survive a busy machine
    assert 0.5 < rate < 1.15, rate
    assert s.state == RUNNING and s.alive


def test_speed_pause_step_reset(session_factory):
    s = session_factory()
    s.set_speed(0.25)
    assert s.speed == 0.25
    t0, w0 = s.frame().t, time.perf_counter()
    time.sleep(0.8)
    rate = (s.frame().t - t0) / (time.perf_counter() - w0)
    assert 0.12 < rate < 0.35, rate  # a quarter of real time, with room for a busy machine
    s.pause()
    k = s.built.sim.k
    time.sleep(0.2)
    assert s.state == PAUSED and s.built.sim.k == k
    s.step_once()
    assert s.built.sim.k == k + 1
    s.reset()
    assert s.state == RUNNING
    assert wait_until(lambda: s.frame().log.n > 0)
    assert s.frame().t < 0.5
    s.set_speed(5.0)
    assert s.speed == 1.0  # clamped to 0.1 .. 1


def test_run_lasts_the_lesson_duration_then_completes(session_factory):
    s = session_factory("pd-horizontal", {"duration": 0.5})
    assert wait_until(lambda: s.state == COMPLETE, timeout=5)
    f = s.frame()
    assert f.log.n == 501 and math.isclose(f.t, 0.5)
    # the completed run gives the same numbers as `lab run`
    assert wait_until(lambda: s.analysis.final_metrics is not None)
    headless = run_one(s.lesson).metrics
    assert s.analysis.final_metrics["rms_error"] == pytest.approx(headless["rms_error"], rel=1e-12)
    s.play()  # play after the end restarts
    assert s.state == RUNNING and wait_until(lambda: 0 < s.frame().t < 0.4)


def test_gain_change_reaches_the_running_simulation(session_factory):
    s = session_factory("pd-horizontal")
    assert wait_until(lambda: s.frame().t > 0.2)
    s.set_gains(kp=40.0)
    assert wait_until(lambda: len(s.gain_latencies) == 1)
    assert s.built.controller.kp == 40.0 and s.lesson.controller.kp == 40.0
    assert s.gain_latencies[0] < 0.05  # target: < 50 ms from the GUI event to the first step
    assert wait_until(lambda: s.frame().t > 0.6)
    assert s.state == RUNNING  # no reset: the run went on
    # the torque logged now is Kp e + Kd edot with the new Kp (finite-difference velocity)
    with s.lock:
        log, dt, kd = s.built.sim.log, s.lesson.dt, s.built.controller.kd
        k = log.n - 1
        e = log.e[k, 0]
        edot = -(log.q[k, 0] - log.q[k - 1, 0]) / dt
        tau = log.tau[k, 0]
    assert tau == pytest.approx(40.0 * e + kd * edot, rel=1e-9, abs=1e-12)
    assert abs(tau - (10.0 * e + kd * edot)) > 1e-6


def test_per_joint_gains_and_bad_gains(session_factory):
    s = session_factory("pd-lyapunov")
    s.set_gains(kp=[5.0, 3.0])
    assert wait_until(lambda: list(s.built.controller.kp) == [5.0, 3.0])
    from lab.exceptions import LabError

    with pytest.raises(LabError):
        s.set_gains(kp=[1.0, 2.0, 3.0])  # three values for two joints
    with pytest.raises(LabError):
        s.set_gains(kp=-1.0)
    assert list(s.built.controller.kp) == [5.0, 3.0] and s.lesson.controller.kp == [5.0, 3.0]


def test_two_sessions_are_independent(session_factory):
    a, b = session_factory(), session_factory()
    a.set_gains(kp=40.0, kd=1.0)
    assert wait_until(lambda: a.built.controller.kp == 40.0 and a.built.controller.kd == 1.0)
    assert b.built.controller.kp == 10.0 and b.lesson.controller.kp == 10.0
    b.change({"model_error.mass": 0.5, "gravity": 3.0})
    assert a.lesson.gravity == 0.0 and a.lesson.model_error.mass == 0.0
    assert a.built is not b.built and a.built.sim is not b.built.sim
    assert a.lock is not b.lock
    a.pause()
    assert b.state == RUNNING


def test_other_settings_rebuild_and_restart(session_factory):
    s = session_factory("pd-gravity")
    assert wait_until(lambda: s.frame().t > 0.3)
    run = s.run_id
    s.change({"controller.type": "pid", "controller.ki": 3.0})
    assert s.run_id > run and s.built.controller.name == "pid"
    assert s.frame().t < 0.3
    from lab.exceptions import LabError

    before = s.lesson
    with pytest.raises(LabError, match="dt"):
        s.change({"dt": 5.0})
    assert s.lesson is before  # unchanged after a bad value


def test_diverging_run_is_stopped_with_a_clear_notice(session_factory):
    s = session_factory("pid-routh", {"controller.ki": 400.0})
    assert wait_until(lambda: s.state == DIVERGED, timeout=20)
    f = s.frame()
    assert "diverged at t =" in f.notice
    assert "Routh bound 44.7" in f.notice and "Ki = 400" in f.notice
    assert np.all(np.isfinite(f.q)) and np.all(np.abs(f.q) < 1e3)  # the last sane pose
    assert s.alive
    s.set_gains(ki=5.0)
    s.reset()
    assert s.state == RUNNING and s.frame().notice is None
    assert wait_until(lambda: s.frame().t > 0.3)


def test_analysis_theory_root_locus_and_variants(session_factory):
    s = session_factory("pid-root-locus")
    assert wait_until(lambda: s.analysis.variants_done, timeout=30)
    a = s.analysis
    assert a.theory["ki_bound"] == pytest.approx((0.1 + 4.372) * 10.0 / 0.5)
    assert a.root_locus is not None and a.root_locus.roots.shape[1] == 3
    assert set(a.variants) == set(s.lesson.variants)
    # a gain change re-runs the analysis (debounced) with the new gains
    s.set_gains(ki=30.0)
    assert wait_until(lambda: s.analysis.gains is not None and s.analysis.gains[2] == 30.0, timeout=10)
    poles = np.sort_complex(np.asarray(s.analysis.root_locus.poles))
    expect = np.sort_complex(np.roots([0.5, 0.1 + 4.372, 10.0, 30.0]))
    assert np.allclose(poles, expect)


def test_live_metrics_and_csv(session_factory):
    s = session_factory("pd-horizontal", {"duration": 2.5})
    assert wait_until(lambda: s.state == COMPLETE, timeout=6)
    m = s.live_metrics()
    assert m["overshoot"] == pytest.approx(0.163, abs=0.01) and m["rms_error"] > 0
    text = s.csv()
    assert text == csv_text(s.built.sim.log)
    assert text.splitlines()[0] == "t,q[0],q_des[0],qdot[0],tau[0]"


def test_closed_session_stops_its_thread_and_is_freed():
    s = Session(load_lesson("pd-horizontal")).start()
    assert wait_until(lambda s=s: s.frame().t > 0.1)
    thread = s._thread
    ref = weakref.ref(s)
    s.close()
    assert not thread.is_alive()
    s.set_gains(kp=3.0)  # ignored, no error
    del s
    gc.collect()
    assert ref() is None


# --- the server, with probe tabs ----------------------------------------------------------


def test_server_gives_each_tab_its_own_session(lab_server):
    from lab.app.probe import ProbeClient

    srv = lab_server()
    with ProbeClient(srv.url) as c1, ProbeClient(srv.url) as c2:
        t1, t2 = srv.wait_for_tabs(2)
        assert t1.session is not t2.session
        assert t1.session.lesson.id == "pd-horizontal"  # lesson 1 by default
        assert wait_until(lambda: t1.session.frame().t > 0.2 and t2.session.frame().t > 0.2)
        # a slider event from tab 1, as the browser sends it
        tab1 = srv.tabs[min(srv.tabs)]
        tab2 = srv.tabs[max(srv.tabs)]
        c1.set_value(tab1.gain_slider("kp")._impl.uuid, 33.0)
        assert wait_until(lambda: tab1.session.built.controller.kp == 33.0)
        assert wait_until(lambda: len(tab1.session.gain_latencies) == 1)
        assert tab2.session.built.controller.kp == 10.0
        assert tab2.gain_slider("kp").value == 10.0
        assert c1.received_bytes > 10_000 and c2.received_bytes > 10_000  # scene + GUI + plots


def test_closing_a_tab_stops_its_thread_and_frees_memory(lab_server):
    from lab.app.probe import ProbeClient

    srv = lab_server()
    c = ProbeClient(srv.url)
    (tab,) = srv.wait_for_tabs(1)
    assert wait_until(lambda tab=tab: tab.session.frame().t > 0.1)
    thread = tab.session._thread
    refs = [weakref.ref(tab), weakref.ref(tab.session), weakref.ref(tab.session.built)]
    del tab
    c.close()
    assert wait_until(lambda: not srv.tabs, timeout=10)
    thread.join(5)
    assert not thread.is_alive()

    def freed() -> bool:  # an analysis job may hold the session for a moment after the tab closed
        gc.collect()
        return [r() for r in refs] == [None, None, None]

    assert wait_until(freed, timeout=10)
    with ProbeClient(srv.url):  # and the server still serves
        assert srv.wait_for_tabs(1)


def test_lesson_switch_in_a_tab(lab_server):
    from lab.app.probe import ProbeClient

    srv = lab_server()
    with ProbeClient(srv.url):
        (tab,) = srv.wait_for_tabs(1)
        ur5 = next(l for l in srv.lessons if l.robot == "ur5")
        tab.switch_lesson(ur5)
        assert tab.session.lesson.id == ur5.id and tab.robot_view.robot.name == "ur5"
        assert len(tab.controls.gains.joints["kp"]) == 6
        assert [h.value for h in tab.controls.gains.joints["kp"]] == list(ur5.controller.kp)
        assert wait_until(lambda: tab.session.frame().t > 0.2, timeout=10)
        tab.switch_lesson(srv.lessons[0])
        assert tab.robot_view.robot.name == "single_joint" and not tab.controls.gains.joints


def test_drawn_robot_follows_the_simulation(lab_server):
    """The joint frames the tab sends equal yourdfpy's forward kinematics at the sim's q."""
    from lab.app.probe import ProbeClient
    from lab.app.robot_view import load_urdf

    srv = lab_server()
    with ProbeClient(srv.url):
        (tab,) = srv.wait_for_tabs(1)
        lesson = next(l for l in srv.lessons if l.robot == "ur5")
        tab.switch_lesson(lesson)
        assert wait_until(lambda: tab.session.frame().t > 0.3, timeout=10)
        tab.session.pause()
        time.sleep(0.2)
        with tab.lock:
            q = tab.session.frame().q
            tab.robot_view.show(q, q, run_id=-1, moving=False)
            urdf = load_urdf(tab.robot_view.robot, lite=True)
            check = urdf.__class__(robot=urdf.robot, build_scene_graph=True, load_meshes=False)
            check.update_cfg(q)
            for jp in tab.robot_view._pose._all:
                joint = next(j for j in urdf.robot.joints if jp.frame.name.endswith("/" + j.child))
                T = check.get_transform(joint.child, joint.parent)
                import viser.transforms as vtf

                R = vtf.SO3(np.asarray(jp.frame.wxyz)).as_matrix()
                assert np.allclose(R, T[:3, :3], atol=1e-9)
                assert np.allclose(jp.frame.position, T[:3, 3], atol=1e-9)


def _upload(tab, name: str, content: bytes) -> None:
    from viser._gui_handles import UploadedFile

    tab.upload._impl.value = UploadedFile(name, content)
    for cb in tab.upload._impl.update_cb:
        cb(None)


@pytest.mark.parametrize(
    "name, content, message",
    [
        ("huge.toml", b"#" * (MAX_PRESET_BYTES + 1), "at most 64 KiB"),
        ("binary.toml", b"\xff\xfe\x00bad", "not a text file"),
        ("broken.toml", b"id = [unclosed", "not valid TOML"),
        ("field.toml", None, "unknown field"),
        ("robot.toml", None, "must name one of the lab's robots"),
        ("script.toml", None, "controller.kp"),
    ],
)
def test_bad_preset_upload_is_rejected_and_the_server_keeps_serving(lab_server, name, content, message):
    from lab.app.probe import ProbeClient

    base = (ROOT / "lessons" / "01_pd_horizontal.toml").read_text()
    if content is None:
        content = {
            "field.toml": base.replace('robot = "single_joint"', 'robot = "single_joint"\nrobots = 3'),
            "robot.toml": base.replace('robot = "single_joint"', 'robot = "/etc/hostname.urdf"'),
            "script.toml": base.replace("kp = 10.0", "kp = \"__import__('os').system('touch /tmp/pwned')\""),
        }[name].encode()
    srv = lab_server()
    with ProbeClient(srv.url):
        (tab,) = srv.wait_for_tabs(1)
        before = tab.session.lesson
        _upload(tab, name, content)
        assert "Upload rejected" in tab.preset_message.content
        assert message in tab.preset_message.content
        assert tab.session.lesson is before and tab.session.alive
        assert wait_until(lambda: tab.session.frame().t > 0.1)
    assert not Path("/tmp/pwned").exists()
    with ProbeClient(srv.url):  # the server still serves new tabs
        assert srv.wait_for_tabs(1)


def test_good_preset_upload_and_save_round_trip(lab_server, tmp_path, cli):
    from lab.app.probe import ProbeClient

    srv = lab_server()
    text = (ROOT / "lessons" / "03_pid_routh.toml").read_bytes()
    with ProbeClient(srv.url):
        (tab,) = srv.wait_for_tabs(1)
        _upload(tab, "mine.toml", text)
        assert tab.session.lesson.id == "pid-routh"
        assert tab.lesson_picker.value.endswith("(uploaded)")
        tab.session.set_gains(kp=12.5, ki=7.0)
        assert wait_until(lambda: tab.session.lesson.controller.kp == 12.5)
        tab.session.change({"model_error.mass": 0.2})
        saved = tab.session.lesson.to_toml()
    again = lesson_from_text(saved, "saved.toml")
    assert again.controller.kp == 12.5 and again.controller.ki == 7.0 and again.model_error.mass == 0.2
    path = tmp_path / "saved.toml"
    path.write_text(saved)
    result = cli("run", str(path), "--json")
    assert result.code == 0, result.err


@pytest.fixture
def cli():
    import io
    from contextlib import redirect_stderr, redirect_stdout

    from lab.cli import main

    class Result:
        def __init__(self, code, out, err):
            self.code, self.out, self.err = code, out, err

    def call(*argv):
        out, err = io.StringIO(), io.StringIO()
        with redirect_stdout(out), redirect_stderr(err):
            code = main(list(argv))
        return Result(code, out.getvalue(), err.getvalue())

    return call


def test_server_defaults_and_busy_port(lab_server):
    busy = socket.socket()
    busy.bind(("127.0.0.1", 0))
    busy.listen()
    port = busy.getsockname()[1]
    try:
        srv = lab_server(port=port)
        assert srv.host == "127.0.0.1"
        assert srv.port != port and srv.url == f"http://127.0.0.1:{srv.port}"
    finally:
        busy.close()


def test_lab_serve_prints_the_real_url_and_bad_lesson_exits_2(tmp_path):
    env_python = sys.executable
    bad = subprocess.run(
        [env_python, "-m", "lab.cli", "serve", "no-such-lesson"],
        check=False,
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert bad.returncode == 2
    assert bad.stderr.strip().count("\n") == 0 and "unknown lesson 'no-such-lesson'" in bad.stderr
    busy = socket.socket()
    busy.bind(("127.0.0.1", 0))
    busy.listen()
    port = busy.getsockname()[1]
    proc = subprocess.Popen(
        [env_python, "-m", "lab.cli", "serve", "pid-routh", "--port", str(port), "--lite"],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
    )
    try:
        line = ""
        end = time.monotonic() + 60
        while "Torque Lab:" not in line and time.monotonic() < end:
            line = proc.stdout.readline()
        assert "lesson 'pid-routh' at http://127.0.0.1:" in line
        real = int(line.split("http://127.0.0.1:")[1].split()[0])
        assert real != port and f"port {port} was busy" in line
    finally:
        proc.terminate()
        proc.wait(10)
        busy.close()


def test_lesson_text_is_escaped():
    from lab.app.gui import lesson_markdown

    lesson = load_lesson("pd-horizontal")
    data = lesson.data()
    data["text"]["objective"] = "<script>alert(1)</script> <img src=x onerror=alert(2)>"
    from lab.lessons import validate

    md = lesson_markdown(validate(data))
    assert "<script>" not in md and "<img" not in md and "&lt;script&gt;" in md


def test_dragging_the_target_moves_the_hand(session_factory):
    """Task space: the gizmo's pose reaches the controller (task_space, or the IK route) live."""
    import pinocchio as pin

    for controller in ("task_space", "computed_torque"):
        s = session_factory("task-space", {"controller.type": controller})
        assert s.task_space
        assert wait_until(lambda s=s: s.frame().t > 0.3, timeout=10)
        robot = s.built.robot
        X0 = s.se3_reference()(0.0).X
        target = X0.translation + np.array([0.0, 0.05, -0.05])
        wxyz = pin.Quaternion(X0.rotation).coeffs()  # (x, y, z, w)
        s.set_target(target, [wxyz[3], wxyz[0], wxyz[1], wxyz[2]])
        assert s.state == RUNNING and s.se3_target is not None
        assert wait_until(lambda s=s: s.frame().t > 3.0 or s.state != RUNNING, timeout=15)
        data = robot.model.createData()
        pin.framesForwardKinematics(robot.model, data, s.frame().q)
        hand = data.oMf[robot.model.getFrameId(robot.ee_frame)].translation
        assert np.linalg.norm(hand - target) < 0.01, controller
        saved = s.saved_lesson()  # "Save settings" keeps the dragged target as a fixed pose
        assert saved.reference.type == "se3_fixed"
        np.testing.assert_allclose(saved.reference.position, target, atol=1e-12)
        again = build(lesson_from_text(saved.to_toml(), "saved.toml")).se3_ref(0.0).X
        np.testing.assert_allclose(again.rotation, X0.rotation, atol=1e-9)
        s.reset()  # back to the lesson's own motion
        assert s.se3_target is None


def test_task_space_tab_has_a_target_gizmo(lab_server):
    from lab.app.probe import ProbeClient

    srv = lab_server()
    with ProbeClient(srv.url):
        (tab,) = srv.wait_for_tabs(1)
        assert tab.target_view is None
        tab.switch_lesson(next(l for l in srv.lessons if l.id == "task-space"))
        assert tab.target_view is not None and not tab.robot_view.ghost_wanted
        assert "per-joint" not in str(tab.controls.gains.joints).lower() and not tab.controls.gains.joints
        assert wait_until(lambda: tab.session.frame().t > 0.5, timeout=10)
        assert wait_until(lambda: "pose_error" in tab.plot_handles.uplots, timeout=10)
        tab.switch_lesson(srv.lessons[0])
        assert tab.target_view is None and tab.robot_view.ghost_wanted


def test_lessons_dir_serves_a_course_and_a_bad_folder_is_one_line(lab_server, tmp_path):
    from lab.app.probe import ProbeClient
    from lab.exceptions import LessonError

    text = (ROOT / "lessons" / "03_pid_routh.toml").read_text().replace('id = "pid-routh"', 'id = "my-course-1"')
    (tmp_path / "01_mine.toml").write_text(text)
    srv = lab_server(lessons_dir=tmp_path)
    assert [l.id for l in srv.lessons] == ["my-course-1"]
    with ProbeClient(srv.url):
        (tab,) = srv.wait_for_tabs(1)
        assert tab.session.lesson.id == "my-course-1"
        assert tab.lesson_picker.options == (tab.lesson_picker.value,)
    with pytest.raises(LessonError, match="not a folder"):
        lab_server(lessons_dir=tmp_path / "missing")
    with pytest.raises(LessonError, match="unknown lesson"):
        lab_server(lesson="no-such-lesson")
