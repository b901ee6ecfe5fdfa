"""The browser lab in a real browser: Debian's Chromium driven by Playwright (headless).

The server runs in this process (`LabServer(port=0, lite=True)`), so each test can look
at the tab's session while the browser drives the GUI. A screenshot of every lesson is
saved in test-artifacts/screenshots/.

Chromium: /usr/bin/chromium (or $LAB_CHROMIUM). Without it the tests skip, except in CI
(CI=true), where they fail.
"""

from __future__ import annotations

import os
import shutil
import time
from pathlib import Path

import numpy as np
import pytest

from tests.conftest import wait_until as _wait_until

pytestmark = pytest.mark.browser

ROOT = Path(__file__).resolve().parent.parent
ARTIFACTS = ROOT / "test-artifacts" / "screenshots"
CHROMIUM = os.environ.get("LAB_CHROMIUM", "/usr/bin/chromium")
VIEWPORT = {"width": 1600, "height": 1000}


def _need_chromium() -> None:
    problem = None
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        problem = "playwright is not installed (pip install playwright pytest-playwright)"
    if problem is None and not (Path(CHROMIUM).exists() or shutil.which(CHROMIUM)):
        problem = f"chromium not found at {CHROMIUM} (apt-get install chromium fonts-liberation)"
    if problem:
        if os.environ.get("CI") == "true":
            pytest.fail(f"browser tests must run in CI: {problem}")
        pytest.skip(problem)


def wait_until(predicate, timeout: float = 20.0, period: float = 0.02) -> bool:
    return _wait_until(predicate, timeout, period)


@pytest.fixture(scope="module")
def lab_server():
    _need_chromium()
    from lab.app.server import LabServer

    srv = LabServer(port=0, lite=True)
    yield srv
    srv.stop()


@pytest.fixture(scope="module")
def lab_browser(lab_server):
    from playwright.sync_api import sync_playwright

    with sync_playwright() as pw:
        browser = pw.chromium.launch(
            executable_path=CHROMIUM, headless=True, args=["--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage"]
        )
        yield browser
        browser.close()


class Tab:
    """One browser page and the server-side TabApp it got."""

    def __init__(self, page, app) -> None:
        self.page, self.app = page, app

    @property
    def session(self):
        return self.app.session

    def _for(self, label: str) -> str:
        return self.page.locator(f"xpath=//label[normalize-space(.)='{label}']").first.get_attribute("for")

    def slider_thumb(self, label: str):
        """Slider thumbs have no aria-label: <label for=ID> names the slider's root [id=ID]."""
        return self.page.locator(f"[id='{self._for(label)}'] [role=slider]")

    def number_input(self, label: str):
        """The number box beside a slider."""
        return self.page.locator(f"xpath=//*[@id='{self._for(label)}']/following-sibling::*//input")

    def set_number(self, label: str, value: float) -> None:
        box = self.number_input(label)
        box.fill(f"{value:g}")
        box.press("Enter")

    def pick(self, combobox: str, option: str) -> None:
        self.page.get_by_role("combobox", name=combobox, exact=True).click()
        self.page.get_by_role("option", name=option, exact=True).click()

    def uplot_data(self, name: str) -> list[list[float | None]]:
        """The data the browser's uPlot chart holds (NaN -> None)."""
        uuid = self.app.plot_handles.uplots[name]._impl.uuid
        return self.page.evaluate(
            """(uuid) => {
                const tp = window.__viserTestpoints && window.__viserTestpoints.uplots;
                if (!tp || !tp[uuid]) return null;
                return tp[uuid].chart.data.map(a => Array.from(a, v => Number.isFinite(v) ? v : null));
            }""",
            uuid,
        )

    def screenshot(self, name: str) -> Path:
        ARTIFACTS.mkdir(parents=True, exist_ok=True)
        path = ARTIFACTS / f"{name}.png"
        self.page.screenshot(path=str(path))
        return path


@pytest.fixture
def open_tab(lab_server, lab_browser):
    pages = []

    def open_() -> Tab:
        before = set(lab_server.tabs)
        page = lab_browser.new_page(viewport=VIEWPORT)
        pages.append(page)
        page.goto(lab_server.url)
        assert wait_until(lambda: set(lab_server.tabs) - before, timeout=60), "the page never connected"
        (cid,) = set(lab_server.tabs) - before
        app = lab_server.tabs[cid]
        page.get_by_role("combobox", name="Lesson", exact=True).wait_for(timeout=30_000)
        from playwright.sync_api import TimeoutError as playwright_timeout

        note = page.locator(".mantine-Notification-root", has_text="Software WebGL")
        try:  # viser warns about software WebGL: close it so it does not cover the view
            note.first.wait_for(timeout=3000)
            note.first.locator("button").first.click()
        except playwright_timeout:  # no warning shown (hardware WebGL)
            pass
        return Tab(page, app)

    yield open_
    for page in pages:
        page.close()


def _dilate(mask: np.ndarray, r: int) -> np.ndarray:
    out = mask.copy()
    for dy in range(-r, r + 1):
        for dx in range(-r, r + 1):
            out |= np.roll(np.roll(mask, dy, axis=0), dx, axis=1)
    return out


def _lesson_label(tab: Tab, lesson_id: str) -> str:
    return next(label for label, l in tab.app._lessons.items() if l.id == lesson_id)


# --- tests -----------------------------------------------------------------------------


def test_page_loads_and_the_3d_view_draws_the_robot(open_tab):
    tab = open_tab()
    assert wait_until(lambda: tab.session.frame().t > 0.5)
    tab.session.pause()
    view = tab.app.robot_view
    view._floor.visible = False  # only the robot (and its ghost) left in the scene
    time.sleep(0.5)
    client = tab.app.client

    def drawn() -> np.ndarray:  # PNG renders have a transparent background: alpha marks what is drawn
        return client.get_render(360, 480, transport_format="png", timeout=30)[..., 3] > 0

    shown_a, shown_b = drawn(), drawn()
    view.robot_visible = False
    time.sleep(0.5)
    hidden = drawn()
    view.robot_visible = True
    view._floor.visible = True
    tab.session.play()
    assert shown_a.mean() > 0.003, "nothing drawn where the robot should be"
    # viser adapts its pixel ratio to the frame rate, so edges move by a pixel or two
    inside = (shown_b & _dilate(shown_a, 3)).sum() / max(shown_b.sum(), 1)
    assert inside > 0.95 and abs(shown_b.mean() / shown_a.mean() - 1) < 0.3, "two renders of a still scene differ"
    assert hidden.mean() < 0.1 * shown_a.mean(), "hiding the robot did not change the render"
    tab.screenshot("00-page-loaded")


def test_kp_slider_changes_the_running_simulation_and_the_error_plot(open_tab):
    from lab.runner import run_one

    tab = open_tab()
    lesson = tab.session.lesson
    assert lesson.id == "pd-horizontal"
    # Slow the run to 0.1x while the key press travels through the browser, so the change
    # lands early in the step response, where the error is large, even on a slow machine.
    tab.session.set_speed(0.1)
    tab.session.reset()
    assert wait_until(lambda: tab.session.frame().t > 0.05)
    thumb = tab.slider_thumb("Kp")
    thumb.focus()
    thumb.press("End")  # Kp to the top of its range
    top = tab.app.gain_slider("kp").max
    assert wait_until(lambda: tab.session.built.controller.kp == top, timeout=10), (
        "the slider never reached the running controller"
    )
    t_change = tab.session.frame().t
    tab.session.set_speed(1.0)
    assert tab.session.state == "running" and t_change > 0.05  # no reset: the run went on
    assert t_change + 1.0 < lesson.duration, f"the slider took until t = {t_change:.2f} s to arrive"
    assert wait_until(lambda: tab.session.frame().t > t_change + 1.0, timeout=30)
    # the simulation changed: its error is not the one of the preset Kp any more
    before = run_one(lesson)  # Kp = 10 from t = 0
    f = tab.session.frame()
    window = slice(np.searchsorted(f.log.t, t_change + 0.2), np.searchsorted(f.log.t, t_change + 1.0))
    gap = np.abs(f.log.e[window, 0] - before.log.e[window, 0]).max()
    scale = np.abs(before.log.e[window, 0]).max()
    assert gap > max(1e-3, 0.1 * scale), (
        f"the error barely changed (by {gap:.2g} rad) after Kp moved at t = {t_change:.2f} s"
    )
    # and the browser's error plot shows the new run, not the old one
    assert wait_until(
        lambda: (
            (d := tab.uplot_data("error")) is not None
            and sum(v is not None for v in d[1]) > 0
            and max(x for x, v in zip(d[0], d[1]) if v is not None) > t_change + 0.8
        ),
        timeout=10,
    )
    x, e = tab.uplot_data("error")[:2]
    pts = [(t, v) for t, v in zip(x, e) if v is not None and t > t_change + 0.3]
    assert pts
    log = tab.session.frame().log
    for t, v in pts[:20]:
        i = round(t / lesson.dt)
        assert v == pytest.approx(log.e[i, 0], abs=1e-9)
    assert max(abs(v - before.log.e[round(t / lesson.dt), 0]) for t, v in pts) > 1e-3
    tab.screenshot("01-kp-moved")


def test_switching_lessons(open_tab):
    tab = open_tab()
    label = _lesson_label(tab, "pid-routh")
    tab.pick("Lesson", label)
    assert wait_until(lambda: tab.session.lesson.id == "pid-routh", timeout=10)
    assert tab.page.get_by_role("combobox", name="Lesson", exact=True).input_value() == label
    tab.page.get_by_text("Routh array").first.wait_for(timeout=15_000)
    assert tab.slider_thumb("Ki").get_attribute("aria-disabled") == "false"
    assert wait_until(lambda: tab.session.frame().t > 0.5)
    tab.screenshot("02-lesson-switched")


def test_three_tabs_keep_separate_gains(open_tab):
    tabs = [open_tab() for _ in range(3)]
    for tab, kp in zip(tabs, (12.0, 24.0, 36.0)):
        tab.set_number("Kp", kp)
    for tab, kp in zip(tabs, (12.0, 24.0, 36.0)):
        assert wait_until(lambda tab=tab, kp=kp: tab.session.built.controller.kp == kp, timeout=10)
    time.sleep(1.0)
    for tab, kp in zip(tabs, (12.0, 24.0, 36.0)):
        assert tab.session.built.controller.kp == kp
        assert tab.app.gain_slider("kp").value == kp
        assert float(tab.number_input("Kp").input_value()) == kp
        assert tab.slider_thumb("Kp").get_attribute("aria-valuenow") == f"{kp:g}"
    assert len({id(t.session) for t in tabs}) == 3


def test_a_diverging_run_shows_its_notice(open_tab):
    tab = open_tab()
    tab.pick("Lesson", _lesson_label(tab, "pid-routh"))
    assert wait_until(lambda: tab.session.lesson.id == "pid-routh", timeout=10)
    tab.page.get_by_text("Routh array").first.wait_for(timeout=15_000)
    tab.set_number("Ki", 100)
    assert wait_until(lambda: tab.session.built.controller.ki == 100.0, timeout=10)
    assert wait_until(lambda: tab.session.state == "diverged", timeout=60)
    notice = tab.page.get_by_text("Run diverged at t =").first
    notice.wait_for(timeout=15_000)
    text = notice.inner_text()
    assert "Routh bound 44.7" in text and "Ki = 100" in text
    q = tab.session.frame().q
    assert np.all(np.isfinite(q))
    tab.screenshot("03-diverged")
    tab.page.get_by_role("button", name="Reset", exact=True).click()
    assert wait_until(lambda: tab.session.state == "running", timeout=10)


def test_screenshot_of_every_lesson(open_tab, lab_server):
    tab = open_tab()
    for i, lesson in enumerate(lab_server.lessons):
        label = _lesson_label(tab, lesson.id)
        if tab.session.lesson.id != lesson.id:
            tab.pick("Lesson", label)
        assert wait_until(lambda lesson=lesson: tab.session.lesson.id == lesson.id, timeout=15)
        assert wait_until(lambda lesson=lesson: tab.session.frame().t > min(2.5, lesson.duration - 0.01), timeout=30)
        assert wait_until(
            lambda lesson=lesson: (
                "error" not in lesson.plots
                or ((d := tab.uplot_data("error")) is not None and sum(v is not None for v in d[1]) > 10)
            ),
            timeout=15,
        ), f"{lesson.id}: the error plot is empty"
        time.sleep(0.5)
        render = tab.app.client.get_render(300, 400, transport_format="png", timeout=30)
        assert render[..., :3].std() > 5.0, f"{lesson.id}: the 3D view is blank"
        tab.screenshot(f"lesson-{i + 1:02d}-{lesson.id}")


def test_moving_the_target_moves_the_arm_in_the_browser(open_tab):
    """Task space: the target moved through the server API; the hand follows it, and the
    3D view in the browser ends on a different pose than the lesson's own motion."""
    import pinocchio as pin

    tab = open_tab()
    tab.pick("Lesson", _lesson_label(tab, "task-space"))
    assert wait_until(lambda: tab.session.lesson.id == "task-space", timeout=15)
    s = tab.session

    def finish_and_render():
        assert wait_until(lambda: s.state == "complete", timeout=60)
        time.sleep(1.0)  # let the last pose reach the browser
        return tab.app.client.get_render(300, 400, transport_format="png", timeout=30)[..., :3].astype(float)

    s.reset()
    own = finish_and_render()
    s.reset()
    assert wait_until(lambda: s.frame().t > 0.3, timeout=30)
    X_end = s.se3_reference()(10.0).X
    target = X_end.translation + np.array([0.0, 0.12, -0.12])
    x, y, z, w = pin.Quaternion(X_end.rotation).coeffs()
    s.set_target(target, [w, x, y, z])
    moved = finish_and_render()
    robot = s.built.robot
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, s.frame().q)
    hand = data.oMf[robot.model.getFrameId(robot.ee_frame)].translation
    assert np.linalg.norm(hand - target) < 0.01  # the arm followed the moved target
    assert np.abs(moved - own).mean() > 0.5, "the browser's 3D view did not show the arm move"
    tab.screenshot("04-target-moved")
