"""One browser tab of the lab: its Session wired to viser's GUI, 3D scene and plots.

Layout: the control panel (lesson picker, run controls, lesson text, controller and
gains, model error, robot and servo settings, presets) docked on the left; the 3D view
in the middle; a "Live plots" panel and an "Analysis" panel docked on the right.

Threads: GUI callbacks run on viser's thread pool; drawing runs on the session's
simulation thread (`on_tick`, outside the session lock). The tab's own lock (`self.lock`)
serializes changes to the GUI's structure against drawing; it is always taken before
the session lock, never after. Gain callbacks reach the session first and only then
take the tab lock, so a frame being drawn never delays a gain.
"""

from __future__ import annotations

import dataclasses
import html
import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
import viser

from lab.app import plots
from lab.app.robot_view import RobotView, TargetView
from lab.app.session import COMPLETE, DIVERGED, PAUSED, RUNNING, Frame, Session
from lab.controllers import CONTROLLERS
from lab.controllers.base import ANTI_WINDUP
from lab.exceptions import LabError, LessonError
from lab.lessons import MAX_PRESET_BYTES, Lesson, lesson_from_text
from lab.robots import load_robot, robot_names
from lab.runner import theory

if TYPE_CHECKING:
    from lab.app.server import LabServer

PLOT_PERIOD = 0.25  # [s] live plots (each update re-sends every curve: keep the classroom WiFi free)
METRICS_PERIOD = 0.5  # [s] measured numbers (step_info on the whole log)
STATUS_PERIOD = 0.2  # [s] the status line
TRAIL_PERIOD = 0.25  # [s] the end-effector trail
PLOT_HEIGHT = 170  # [px]
MODEL_ERROR_RANGE = (-0.9, 2.0)
FRICTION_ERROR_RANGE = (-1.0, 5.0)
DT_RANGE_MS = (0.2, 40.0)
GRAVITY_RANGE = (0.0, 20.0)
SYMBOL = {"kp": "Kp", "ki": "Ki", "kd": "Kd"}
AXES = ({"ticks": {"show": False}}, {"size": 56, "ticks": {"show": False}})  # room for labels like -1,000
LOCUS_AXES = (
    {"label": "Re(s) [1/s]", "ticks": {"show": False}},
    {"label": "Im(s) [1/s]", "size": 60, "ticks": {"show": False}},
)
DEFAULT_GAIN_TOP = {"kp": 20.0, "ki": 20.0, "kd": 10.0}


def nice_ceil(x: float) -> float:
    """The smallest of 1, 2, 5 x 10^k at or above x."""
    if not x > 0 or not math.isfinite(x):
        return 1.0
    k = math.floor(math.log10(x))
    for m in (1.0, 2.0, 5.0, 10.0):
        if m * 10**k >= x * (1 - 1e-12):
            return m * 10**k
    return 10.0 ** (k + 1)


def gain_range(name: str, values: np.ndarray, ki_bound: float | None = None) -> tuple[float, float]:
    """(max, step) of a gain slider: room for 4x the preset and, for Ki, past the Routh bound."""
    top = max(4.0 * float(np.max(values)) if values.size else 0.0, DEFAULT_GAIN_TOP[name])
    if name == "ki" and ki_bound is not None and math.isfinite(ki_bound):
        top = max(top, 2.0 * ki_bound)
    top = nice_ceil(top)
    return top, nice_ceil(top / 1000.0)


def escape(text: str) -> str:
    """Lesson text goes into markdown, which renders raw HTML: escape it (uploads too)."""
    return html.escape(text.strip(), quote=False)


def lesson_markdown(lesson: Lesson) -> str:
    t = lesson.text
    parts = [
        f"**{escape(lesson.title)}**",
        f"**Objective.** {escape(t.objective)}",
        f"**Try this.** {escape(t.try_this)}",
        f"**Watch for.** {escape(t.watch_for)}",
    ]
    if t.key_equation:
        # a code span shows its text literally (no HTML inside it): only backticks must go
        parts.append(f"**Key equation.**\n\n`{t.key_equation.strip().replace('`', chr(39))}`")
    return "\n\n".join(parts)


@dataclass
class GainSliders:
    master: dict[str, Any] = field(default_factory=dict)  # "kp" -> slider labelled Kp
    joints: dict[str, list[Any]] = field(default_factory=dict)  # "kp" -> [Kp[0], Kp[1], ...]


@dataclass
class LessonControls:
    """The GUI that depends on the lesson (rebuilt when the lesson changes)."""

    text_folder: Any
    text: Any
    controller_folder: Any
    controller: Any
    gains: GainSliders
    anti_windup: Any
    model_folder: Any
    mass: Any
    com: Any
    friction: Any
    gravity_in_model: Any
    servo_folder: Any
    limit_on: Any
    limit: Any
    velocity: Any
    dt_ms: Any
    gravity: Any


@dataclass
class PlotHandles:
    container: Any
    uplots: dict[str, Any] = field(default_factory=dict)  # name -> GuiUplotHandle
    keys: dict[str, tuple] = field(default_factory=dict)
    orders: dict[str, float] = field(default_factory=dict)


class TabApp:
    """One browser tab: a Session, its controls, its 3D view and its plots."""

    def __init__(self, server: LabServer, client: viser.ClientHandle, lesson: Lesson) -> None:
        self.server, self.client, self.gui = server, client, client.gui
        self.lock = threading.RLock()
        self._local = threading.local()  # .syncing: the tab itself is writing widget values
        self._closed = False
        self.robot_view: RobotView | None = None
        self.target_view: TargetView | None = None
        self._pose_cache: plots.PoseErrorCache | None = None
        self._views = 0
        self.controls: LessonControls | None = None
        self.plot_handles: PlotHandles | None = None
        self._lessons: dict[str, Lesson] = {self._label(i, l): l for i, l in enumerate(server.lessons)}
        self._drawn: dict[str, Any] = {"version": -1, "status": None, "analysis": None, "notice_run": None}
        self._next = {"plot": 0.0, "metrics": 0.0, "status": 0.0, "trail": 0.0}
        self._overlays: list[plots.Overlay] = []
        self._lyap: plots.LyapunovCache | None = None
        self._grid: plots.TimeGrid | None = None
        self.session = Session(lesson, jobs=server.jobs, runs=server.runs, on_tick=self._on_tick)
        with self.lock:
            self._build_static(lesson)
            self._build_lesson(lesson)
            self._layout()
        self.session.start()

    # --- building the GUI ---------------------------------------------------------------

    @staticmethod
    def _label(i: int, lesson: Lesson) -> str:
        return f"{i + 1}. {lesson.title}"

    def _label_of(self, lesson: Lesson) -> str:
        for label, l in self._lessons.items():
            if l.id == lesson.id and l is lesson:
                return label
        for label, l in self._lessons.items():
            if l.id == lesson.id:
                return label
        label = f"{len(self._lessons) + 1}. {lesson.title}"
        self._lessons[label] = lesson
        return label

    def _layout(self) -> None:
        self.gui.main_panel.dock_left()
        self.gui.main_panel.set_width(340)
        self.plots_panel.dock_right()
        self.plots_panel.set_width(460)
        self.analysis_panel.dock_below(self.plots_panel)

    def _build_static(self, lesson: Lesson) -> None:
        gui = self.gui
        gui.add_markdown("**Torque Lab** · Modern Robotics 11.4, motion control with torque inputs", order=0)
        self.lesson_picker = gui.add_dropdown(
            "Lesson",
            list(self._lessons),
            initial_value=self._label_of(lesson),
            order=1,
            hint="Switching loads the lesson's preset",
        )
        self.run_buttons = gui.add_button_group("Run", ("Play", "Pause", "Step", "Reset"), order=2)
        self.speed = gui.add_slider("Speed", 0.1, 1.0, 0.05, 1.0, order=3, hint="Simulated seconds per wall second")
        self.status = gui.add_markdown("starting…", order=4)
        self.lesson_picker.on_update(self._guard(self._on_lesson_picked))
        self.run_buttons.on_click(self._guard(self._on_run_button))
        self.speed.on_update(self._guard(lambda _: self.session.set_speed(self.speed.value)))
        with gui.add_folder("Presets", order=40, expand_by_default=False):
            self.upload = gui.add_upload_button(
                "Upload preset (.toml)",
                icon=viser.Icon.UPLOAD,
                hint=f"A lesson preset, at most {MAX_PRESET_BYTES // 1024} KiB",
            )
            self.save_toml = gui.add_button(
                "Save settings (TOML)",
                icon=viser.Icon.DOWNLOAD,
                hint="The current settings as a preset `lab run` accepts",
            )
            self.save_csv = gui.add_button(
                "Download run (CSV)", icon=viser.Icon.TABLE, hint="The run so far, in the `lab run --csv` format"
            )
            self.preset_message = gui.add_markdown("")
        self.upload.on_upload(self._guard(self._on_upload))
        self.save_toml.on_click(self._guard(self._on_save_toml))
        self.save_csv.on_click(self._guard(self._on_save_csv))
        self.plots_panel = gui.add_panel()
        self.plots_tab = self.plots_panel.add_tab("Live plots", viser.Icon.CHART_LINE)
        self.analysis_panel = gui.add_panel()
        self.analysis_tab = self.analysis_panel.add_tab("Analysis", viser.Icon.MATH_FUNCTION)

    def _build_lesson(self, lesson: Lesson) -> None:
        """Controls, plots, analysis and robot for a (new) lesson."""
        gui = self.gui
        robot = load_robot(lesson.robot)
        nv = robot.nv
        th = self._theory_of(lesson)
        spec = lesson.controller
        with gui.add_folder("Lesson", order=10) as text_folder:
            text = gui.add_markdown(lesson_markdown(lesson))
        with gui.add_folder("Controller", order=11) as controller_folder:
            options = list(dict.fromkeys(lesson.controllers or [spec.type]))
            if spec.type not in options:
                options.insert(0, spec.type)
            controller = gui.add_dropdown(
                "Controller", options, initial_value=spec.type, hint="Control law (Eq. 11.24, 11.36, 11.37)"
            )
            gains = GainSliders()
            for name in ("kp", "ki", "kd"):
                values = np.broadcast_to(np.asarray(getattr(spec, name), dtype=float), (nv,))
                top, step = gain_range(name, values, th.get("ki_bound"))
                gains.master[name] = gui.add_slider(
                    SYMBOL[name], 0.0, top, step, float(values[0]), hint=self._gain_hint(name, spec.type)
                )
            anti_windup = gui.add_dropdown(
                "anti-windup",
                list(ANTI_WINDUP),
                initial_value=spec.anti_windup,
                hint="clamp the error integral, or freeze it while saturated",
            )
            if nv > 1 and spec.type != "task_space":  # task-space gains are per axis of the twist, not per joint
                with gui.add_folder("Per-joint gains", expand_by_default=False):
                    for name in ("kp", "ki", "kd"):
                        values = np.broadcast_to(np.asarray(getattr(spec, name), dtype=float), (nv,))
                        gains.joints[name] = []
                        for j in range(nv):
                            top, step = gain_range(name, values[j : j + 1])
                            gains.joints[name].append(
                                gui.add_slider(
                                    f"{SYMBOL[name]}[{j}]", 0.0, top, step, float(values[j]), hint=robot.joint_names[j]
                                )
                            )
        me = lesson.model_error
        with gui.add_folder("Model error", order=12, expand_by_default=False) as model_folder:
            mass = gui.add_slider(
                "mass error",
                *MODEL_ERROR_RANGE,
                0.05,
                me.mass,
                hint="M~ = (1 + error) M: relative error of masses and inertias",
            )
            com = gui.add_slider(
                "CoM error", *MODEL_ERROR_RANGE, 0.05, me.com, hint="relative error of the centre-of-mass distances"
            )
            friction = gui.add_slider(
                "friction error", *FRICTION_ERROR_RANGE, 0.05, me.friction, hint="b~ = (1 + error) b"
            )
            gravity_in_model = gui.add_checkbox("gravity in model", me.gravity, hint="does h~ include gravity?")
        with gui.add_folder("Robot and servo", order=13, expand_by_default=False) as servo_folder:
            lim = lesson.torque_limit
            lim_max = float(np.max(np.atleast_1d(lim))) if lim is not None else 0.0
            lim_top = nice_ceil(max(3.0 * lim_max, 5.0))
            limit_on = gui.add_checkbox("torque limit on", lim is not None, hint="saturate tau at +-limit")
            limit = gui.add_slider(
                "torque limit",
                0.1,
                lim_top,
                nice_ceil(lim_top / 500.0),
                lim_max if lim is not None else min(lim_top, 2.0),
                disabled=lim is None,
                hint="[N m], all joints",
            )
            velocity = gui.add_dropdown(
                "velocity sensing",
                ["finite_difference", "true"],
                initial_value=lesson.velocity,
                hint="(q_k - q_k-1) / dt as in Figure 11.15, or the true velocity",
            )
            dt_ms = gui.add_slider("servo period [ms]", *DT_RANGE_MS, 0.1, lesson.dt * 1e3, hint="dt")
            gravity = gui.add_slider("gravity [m/s^2]", *GRAVITY_RANGE, 0.01, lesson.gravity, hint="g")
        self.controls = LessonControls(
            text_folder,
            text,
            controller_folder,
            controller,
            gains,
            anti_windup,
            model_folder,
            mass,
            com,
            friction,
            gravity_in_model,
            servo_folder,
            limit_on,
            limit,
            velocity,
            dt_ms,
            gravity,
        )
        self._wire_controls(self.controls, nv)
        self._update_enabled(lesson)
        # plots and analysis
        with self.plots_tab:
            container = gui.add_folder(None)
        self.plot_handles = PlotHandles(container)
        with self.analysis_tab:
            self.analysis_container = gui.add_folder(None)
            self._analysis_order = list(dict.fromkeys([*lesson.analysis, "theory", "routh", "root_locus"]))
            with self.analysis_container:
                self.theory_md = gui.add_markdown("", order=self._panel_order("theory"))
                self.routh_md = gui.add_markdown(
                    "", order=self._panel_order("routh"), visible="routh" in lesson.analysis
                )
                self.variants_md = gui.add_markdown("", order=10, visible=bool(lesson.variants))
        self._locus_handle = None
        self._new_grid(lesson)
        # robot (kept when the robot does not change)
        if self.robot_view is None or self.robot_view.robot.name != robot.name:
            if self.robot_view is not None:
                self.robot_view.remove()
            self._views += 1
            self.robot_view = RobotView(self.client, robot, lite=self.server.lite, prefix=f"/lab{self._views}")
            self.robot_view.place_camera()
        if self.target_view is not None:
            self.target_view.remove()
            self.target_view = None
        if self.session.task_space:
            self._views += 1
            self.target_view = TargetView(
                self.client,
                f"/target{self._views}",
                self._guard_move(self._on_target_moved),
                scale=0.15 if robot.nv > 1 else 0.1,
            )
        self.robot_view.show_ghost(spec.type != "task_space")
        self._drawn.update(version=-1, status=None, analysis=None)
        self._next = dict.fromkeys(self._next, 0.0)

    def _remove_lesson(self) -> None:
        c = self.controls
        for h in (
            c.text_folder,
            c.controller_folder,
            c.model_folder,
            c.servo_folder,
            self.plot_handles.container,
            self.analysis_container,
        ):
            h.remove()
        self.controls = None

    def _new_grid(self, lesson: Lesson) -> None:
        robot = load_robot(lesson.robot)
        points = plots.MAX_POINTS if robot.nv == 1 else plots.MAX_POINTS_MULTI
        self._grid = plots.TimeGrid(lesson.duration, lesson.dt, points)
        model = robot.model
        data = model.createData()
        scalar_M = None
        if robot.nv == 1:
            import pinocchio as pin

            scalar_M = float(pin.crba(model, data, np.zeros(1))[0, 0])

        def mass_matrix(q, model=model, data=data):
            import pinocchio as pin

            M = pin.crba(model, data, np.asarray(q, dtype=float))
            return np.triu(M) + np.triu(M, 1).T

        self._lyap = plots.LyapunovCache(self._grid, mass_matrix, scalar_M)
        self._pose_cache = plots.PoseErrorCache(self._grid, model, model.getFrameId(robot.ee_frame))
        self._overlays = []

    def _panel_order(self, name: str) -> float:
        """Analysis panels in the order the lesson lists them."""
        return float(self._analysis_order.index(name) + 1)

    @staticmethod
    def _gain_hint(name: str, controller: str) -> str:
        units = "acceleration units (computed torque)" if controller == "computed_torque" else "torque units"
        what = {"kp": "stiffness, the virtual spring", "ki": "integral gain", "kd": "damping, the virtual damper"}[name]
        return f"{what}; all joints; {units}"

    @staticmethod
    def _theory_of(lesson: Lesson) -> dict:
        try:
            from lab.runner import build

            return theory(build(lesson))
        except Exception:  # noqa: BLE001 - a failure here must not take the tab or the server down
            return {}

    def _update_enabled(self, lesson: Lesson) -> None:
        c = self.controls
        kind = lesson.controller.type
        cls = CONTROLLERS[kind]
        for name in ("kp", "ki", "kd"):
            off = name not in cls.gain_names or kind == "feedforward"
            for h in [c.gains.master[name], *c.gains.joints.get(name, [])]:
                h.disabled = off
        c.anti_windup.disabled = kind not in ("pid", "computed_torque")
        for h in (c.mass, c.com, c.friction, c.gravity_in_model):
            h.disabled = not cls.uses_model
        c.limit.disabled = not c.limit_on.value

    # --- callbacks -------------------------------------------------------------------------

    def _guard(self, fn: Callable) -> Callable:
        """Callbacks ignore the tab's own widget writes and never raise into viser."""

        def wrapped(event=None):
            if self._closed or getattr(self._local, "syncing", False):
                return
            try:
                fn(event)
            except LabError as exc:
                self._say(str(exc))
            except Exception as exc:  # noqa: BLE001 - keep the tab alive whatever happens
                self._say(f"internal error: {type(exc).__name__}: {exc}")
                import traceback

                traceback.print_exc()

        return wrapped

    def _set_quietly(self, handle, value) -> None:
        self._local.syncing = True
        try:
            handle.value = value
        finally:
            self._local.syncing = False

    def _say(self, message: str) -> None:
        """A one-line message in the status area (bad input, rejected upload, ...)."""
        self._message = message
        with self.lock:
            self._drawn["status"] = None
            if not self._closed:
                self.status.content = self._status_text(self.session.frame())

    def _wire_controls(self, c: LessonControls, nv: int) -> None:
        for name in ("kp", "ki", "kd"):
            c.gains.master[name].on_update(self._gain_callback(name, per_joint=False))
            for h in c.gains.joints.get(name, []):
                h.on_update(self._gain_callback(name, per_joint=True))
        c.controller.on_update(self._guard(lambda e: self._change({"controller.type": c.controller.value})))
        c.anti_windup.on_update(self._guard(lambda e: self._change({"controller.anti_windup": c.anti_windup.value})))
        c.mass.on_update(self._guard(lambda e: self._change({"model_error.mass": c.mass.value})))
        c.com.on_update(self._guard(lambda e: self._change({"model_error.com": c.com.value})))
        c.friction.on_update(self._guard(lambda e: self._change({"model_error.friction": c.friction.value})))
        c.gravity_in_model.on_update(
            self._guard(lambda e: self._change({"model_error.gravity": c.gravity_in_model.value}))
        )
        c.limit_on.on_update(
            self._guard(lambda e: self._change({"torque_limit": c.limit.value if c.limit_on.value else None}))
        )
        c.limit.on_update(
            self._guard(lambda e: self._change({"torque_limit": c.limit.value}) if c.limit_on.value else None)
        )
        c.velocity.on_update(self._guard(lambda e: self._change({"velocity": c.velocity.value})))
        c.dt_ms.on_update(self._guard(lambda e: self._change({"dt": round(c.dt_ms.value, 4) * 1e-3})))
        c.gravity.on_update(self._guard(lambda e: self._change({"gravity": c.gravity.value})))

    def _gain_callback(self, name: str, per_joint: bool):
        """A gain slider's callback, run on viser's event loop (async): no hop to a thread
        pool, and Session.set_gains does not wait for any lock while the run goes on."""

        async def on_gain(event) -> None:
            if self._closed or event.client_id is None:  # our own writes (syncing the sliders)
                return
            try:
                controls = self.controls
                if controls is None:
                    return
                if per_joint:
                    self.session.set_gains(**{name: [float(h.value) for h in controls.gains.joints[name]]})
                else:
                    value = float(controls.gains.master[name].value)
                    self.session.set_gains(**{name: value})
                    if controls.gains.joints.get(name):
                        self.server.jobs.submit(self._sync_joint_sliders, controls, name, value)
                self._message = None
            except LabError as exc:
                self.server.jobs.submit(self._say, str(exc))
            except Exception as exc:  # noqa: BLE001 - never into viser's event loop
                self.server.jobs.submit(self._say, f"internal error: {type(exc).__name__}: {exc}")

        return on_gain

    def _sync_joint_sliders(self, controls: LessonControls, name: str, value: float) -> None:
        """The master slider moved: show its value on every joint's slider."""
        with self.lock:
            if self._closed or controls is not self.controls:
                return
            for h in controls.gains.joints.get(name, []):
                self._set_quietly(h, min(value, h.max))

    def _change(self, settings: dict) -> None:
        """A non-gain setting: rebuild and restart; a bad value is reported and undone."""
        before = self.session.lesson
        try:
            if "torque_limit" in settings and settings["torque_limit"] is not None and before.torque_limit is not None:
                # keep per-joint limits per joint: scale them so that the largest is the slider's value
                old = np.atleast_1d(np.asarray(before.torque_limit, dtype=float))
                if old.size > 1:
                    settings["torque_limit"] = list(old * (float(settings["torque_limit"]) / old.max()))
            self.session.change(settings)
            self._message = None
        except LabError as exc:
            self._say(f"not applied: {exc}")
            with self.lock:
                self._sync_controls(before)
            return
        with self.lock:
            if self.controls is not None:
                self._update_enabled(self.session.lesson)
                self._new_grid(self.session.lesson)
                self._drawn["analysis"] = None

    def _sync_controls(self, lesson: Lesson) -> None:
        """Put the widgets back to a lesson's values (after a rejected change)."""
        c = self.controls
        if c is None:
            return
        self._set_quietly(c.controller, lesson.controller.type)
        self._set_quietly(c.anti_windup, lesson.controller.anti_windup)
        me = lesson.model_error
        for h, v in (
            (c.mass, me.mass),
            (c.com, me.com),
            (c.friction, me.friction),
            (c.gravity_in_model, me.gravity),
            (c.limit_on, lesson.torque_limit is not None),
            (c.velocity, lesson.velocity),
            (c.dt_ms, lesson.dt * 1e3),
            (c.gravity, lesson.gravity),
        ):
            self._set_quietly(h, v)
        self._update_enabled(lesson)

    def _guard_move(self, fn: Callable) -> Callable:
        def wrapped(position, wxyz):
            if self._closed:
                return
            try:
                fn(position, wxyz)
            except LabError as exc:
                self._say(str(exc))

        return wrapped

    def _on_target_moved(self, position, wxyz) -> None:
        self.session.set_target(position, wxyz)

    def _on_run_button(self, event) -> None:
        action = self.run_buttons.value
        {
            "Play": self.session.play,
            "Pause": self.session.pause,
            "Step": self.session.step_once,
            "Reset": self.session.reset,
        }[action]()

    def _on_lesson_picked(self, event) -> None:
        lesson = self._lessons.get(self.lesson_picker.value)
        if lesson is not None:
            self.switch_lesson(lesson)

    def switch_lesson(self, lesson: Lesson) -> None:
        """Load a lesson's preset: new controls, plots and (if another robot) 3D model."""
        load_robot(lesson.robot)  # a bad robot fails here, before anything is torn down
        with self.lock:
            self.session.load(lesson)
            self._remove_lesson()
            self._build_lesson(lesson)
            self._set_quietly(self.lesson_picker, self._label_of(lesson))
            self._message = None

    def _on_upload(self, event) -> None:
        file = self.upload.value
        name = file.name or "preset"
        if len(file.content) > MAX_PRESET_BYTES:
            self._preset_say(
                f"Upload rejected: {name} is {len(file.content) // 1024} KiB; "
                f"a preset is at most {MAX_PRESET_BYTES // 1024} KiB."
            )
            return
        try:
            lesson = lesson_from_text(file.content, name)
            if lesson.robot not in robot_names():
                raise LessonError(
                    f"{name}: robot: an uploaded preset must name one of the lab's robots "
                    f"({', '.join(robot_names())}), got {lesson.robot!r}"
                )
            load_robot(lesson.robot)
        except LabError as exc:
            self._preset_say(f"Upload rejected: {exc}")
            return
        with self.lock:
            label = f"{len(self._lessons) + 1}. {lesson.title} (uploaded)"
            self._lessons[label] = lesson
            self.lesson_picker.options = list(self._lessons)
        self.switch_lesson(lesson)
        self._preset_say(f"Loaded {escape(name)}: lesson `{lesson.id}`.")

    def _preset_say(self, text: str) -> None:
        with self.lock:
            if not self._closed:
                self.preset_message.content = escape(text) if text.startswith("Upload rejected") else text
        if text.startswith("Upload rejected"):
            self._say(text)

    def _on_save_toml(self, event) -> None:
        lesson = self.session.saved_lesson()  # a dragged target is saved as an se3_fixed reference
        self.client.send_file_download(f"{lesson.id}.toml", lesson.to_toml().encode("utf-8"), save_immediately=True)

    def _on_save_csv(self, event) -> None:
        lesson = self.session.lesson
        self.client.send_file_download(
            f"{lesson.id}-run.csv", self.session.csv().encode("utf-8"), save_immediately=True
        )

    # --- drawing (on the simulation thread, outside the session lock) ------------------------

    def _on_tick(self, session: Session) -> None:
        with self.lock:
            if self._closed or self.controls is None:
                return
            now = time.perf_counter()
            f = session.frame()
            moving = f.state == RUNNING
            changed = f.version != self._drawn["version"]
            if moving or changed:
                self.robot_view.show(f.q, f.q_des, f.run_id, moving)
                if self.target_view is not None:
                    ref = session.se3_reference()
                    self.target_view.show(ref(f.t).X if ref is not None else None)
            if now >= self._next["trail"] or (changed and not moving):
                self.robot_view.draw_trail()
                self._next["trail"] = now + TRAIL_PERIOD
            if changed or now >= self._next["status"]:
                text = self._status_text(f)
                if text != self._drawn["status"]:
                    self.status.content = text
                    self._drawn["status"] = text
                self._next["status"] = now + STATUS_PERIOD
            if f.notice and self._drawn["notice_run"] != f.run_id:
                self._drawn["notice_run"] = f.run_id
                self.client.add_notification("Run diverged", f.notice, color="red", with_close_button=True)
            with session.lock:  # the analysis job adds variants while we read
                a = session.analysis
                a = dataclasses.replace(
                    a,
                    variants=dict(a.variants),
                    variant_errors=dict(a.variant_errors),
                    variant_pose=dict(a.variant_pose),
                )
                a_id = id(session.analysis)
            a_key = (a_id, a.generation, len(a.variants), len(a.variant_errors), a.final_metrics is not None)
            analysis_changed = a_key != self._drawn["analysis"]
            if analysis_changed:
                self._drawn["analysis"] = a_key
                self._draw_analysis(session, a)
            if (moving and now >= self._next["plot"]) or changed or analysis_changed:
                self._draw_plots(session, f)
                self._next["plot"] = now + PLOT_PERIOD
            if (moving and now >= self._next["metrics"]) or changed or analysis_changed:
                self._draw_metrics(session, f)
                self._next["metrics"] = now + METRICS_PERIOD
            self._drawn["version"] = f.version

    _message: str | None = None

    def _status_text(self, f: Frame) -> str:
        lesson = self.session.lesson
        state = {
            RUNNING: "running",
            PAUSED: "paused",
            COMPLETE: "**run complete** (Reset restarts)",
            DIVERGED: "**diverged**",
        }[f.state]
        line = f"t = {f.t:6.3f} s of {lesson.duration:g} s · {state} · speed {f.speed:.2g}x"
        if f.notice:
            line += f"\n\n<span style='color:#c92a2a'>**{escape(f.notice)}**</span>"
        hint = self.session.notices() if self.session.task_space else None
        if hint:
            line += f"\n\n<span style='color:#e8590c'>{escape(hint)}</span>"
        if self.target_view is not None:
            line += "\n\nDrag the gizmo to move the hand's target; Reset restores the lesson's motion."
        if self._message:
            line += f"\n\n<span style='color:#c92a2a'>{escape(self._message)}</span>"
        return line

    def _draw_plots(self, session: Session, f: Frame) -> None:
        lesson = session.lesson
        nv = f.log.nv if f.log.n else len(f.q)
        grid = self._grid
        if grid is None or grid.dt != lesson.dt:
            self._new_grid(lesson)
            grid = self._grid
        wanted: list[tuple[str, str, plots.PlotData]] = []
        for name in dict.fromkeys(lesson.plots):  # in the lesson's order
            if name == "error":
                pd = plots.error_plot(grid, f.log, nv, self._overlays)
                title = "error e = q_d - q [rad]" + (" (dashed: variants)" if self._overlays else "")
            elif name == "position":
                pd, title = plots.position_plot(grid, f.log, nv), "q and q_d [rad]"
            elif name == "torque":
                pd, title = plots.torque_plot(grid, f.log, nv, lesson.torque_limit), "torque tau [N m]"
            elif name == "effort":
                pd, title = plots.effort_plot(grid, f.log, self._overlays), "cumulative effort ∫ tau^T tau dt"
            elif name == "pose_error":
                values = self._pose_cache.update(f.log, session.se3_reference(), f.run_id)
                pd, title = plots.pose_error_plot(grid, values, self._overlays), "hand pose error (task space)"
            elif name == "lyapunov":
                V = self._lyap.update(f.log, session.built.controller.kp if session.built else 0.0)
                pd, title = plots.lyapunov_plot(grid, V), "Lyapunov V = ½ e^T Kp e + ½ qdot^T M(q) qdot [J]"
            else:
                continue
            wanted.append((name, title, pd))
        ph = self.plot_handles
        for order, (name, title, pd) in enumerate(wanted):
            handle = ph.uplots.get(name)
            if handle is None or ph.keys.get(name) != pd.key:
                if handle is not None:
                    handle.remove()
                with ph.container:
                    ph.uplots[name] = self.gui.add_uplot(
                        pd.data,
                        pd.series,
                        title=title,
                        scales={"x": {"time": False}, "y": {"auto": True}},
                        axes=AXES,
                        height=PLOT_HEIGHT,
                        order=order,
                        legend={"show": True, "live": False},
                    )
                ph.keys[name] = pd.key
            else:
                handle.data = pd.data

    def _draw_analysis(self, session: Session, a) -> None:
        lesson = session.lesson
        # overlays of the variants (for the error and effort plots)
        overlays = []
        for name, result in a.variants.items():
            overlays.append(
                plots.overlay_of(
                    name,
                    lesson.variant_label(name),
                    result.log,
                    result.lesson.dt,
                    bool(result.metrics.get("diverged")),
                    a.variant_pose.get(name),
                )
            )
        self._overlays = overlays
        if lesson.variants:
            rows = []
            for name in lesson.variants:
                label = escape(lesson.variant_label(name))
                if name in a.variants:
                    m = a.variants[name].metrics
                    extra = " · **diverged**" if m.get("diverged") else ""
                    if m.get("position_error_rms") is not None:  # task space: the hand's error
                        rms, last = m.get("position_error_rms"), m.get("position_error_final")
                        rows.append(
                            f"- *{label}*: hand position error RMS {plots._fmt(rms, ' m')}, "
                            f"final {plots._fmt(last, ' m')}{extra}"
                        )
                    else:
                        rows.append(
                            f"- *{label}*: RMS error {plots._fmt(m.get('rms_error'), ' rad')}, "
                            f"final error {plots._fmt(m.get('steady_state_error'), ' rad')}{extra}"
                        )
                elif name in a.variant_errors:
                    rows.append(f"- *{label}*: {escape(a.variant_errors[name])}")
                else:
                    rows.append(f"- *{label}*: running…")
            head = "**Variants** (dashed in the plots; your settings plus the variant's)"
            self.variants_md.content = head + "\n\n" + "\n".join(rows)
        th = a.theory or {}
        kp, kd, ki = a.gains if a.gains is not None else (0.0, 0.0, 0.0)
        if "routh" in lesson.analysis:
            self.routh_md.content = "**Routh array** of M s³ + (b + Kd) s² + Kp s + Ki\n\n" + plots.routh_markdown(
                th, a.locus_mb, kp, kd, ki
            )
        if "root_locus" in lesson.analysis and a.root_locus is not None:
            pd = plots.root_locus_plot(a.root_locus, ki, th.get("ki_bound"), th.get("ki_crossing"))
            if self._locus_handle is not None:
                self._locus_handle.remove()
            with self.analysis_container:
                self._locus_handle = self.gui.add_uplot(
                    pd.data,
                    pd.series,
                    title="Root locus in Ki (Figure 11.14)",
                    scales=pd.scales,
                    axes=LOCUS_AXES,
                    height=300,
                    order=self._panel_order("root_locus"),
                    legend={"show": True, "live": False},
                )

    def _draw_metrics(self, session: Session, f: Frame) -> None:
        a = session.analysis
        final = f.state == COMPLETE and a.final_metrics is not None
        measured = a.final_metrics if final else session.live_metrics(f)
        th = a.theory or {}
        scalar = len(f.q) == 1
        pid = session.lesson.controller.type in ("pid", "computed_torque") and bool(a.gains and a.gains[2] > 0)
        if session.task_space and measured.get("position_error_final") is None:  # from the grid (cheap)
            measured = dict(measured)
            vals = self._pose_cache.values[: self._pose_cache.done] if self._pose_cache else np.zeros((0, 2))
            vals = vals[np.isfinite(vals).all(axis=1)]
            if len(vals):
                measured.update(
                    position_error_final=float(vals[-1, 0]),
                    rotation_error_final=float(vals[-1, 1]),
                    position_error_rms=float(np.sqrt(np.mean(vals[:, 0] ** 2))),
                )
        self.theory_md.content = "**Theory vs measured**\n\n" + plots.theory_markdown(th, measured, final, scalar, pid)

    # --- for tests and the benchmark ----------------------------------------------------------

    def gain_slider(self, name: str, joint: int | None = None):
        c = self.controls
        return c.gains.master[name] if joint is None else c.gains.joints[name][joint]

    def close(self) -> None:
        """The tab closed: stop the thread, drop the session and the GUI state."""
        with self.lock:
            self._closed = True
        self.session.close()  # joins the thread: must not hold self.lock (on_tick takes it)
        with self.lock:
            self.robot_view = None
            self.target_view = None
            self._pose_cache = None
            self.controls = None
            self.plot_handles = None
            self._overlays = []
            self._lyap = None
