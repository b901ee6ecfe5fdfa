"""One browser tab's lab: a lesson, its simulation thread, its lock. No viser in here.

A `Session` owns the lesson as the student has edited it, the `Built` simulation of it
and a thread that steps that simulation at wall-clock speed (times the speed factor).
The GUI (lab/app/gui.py) only calls the methods below; the benchmark and the server
tests drive sessions the same way, without a browser.

Real time: every TICK the thread works out how far the simulation should have got,
`t_target = t_anchor + speed * (wall - wall_anchor)`, and steps servo cycles (under the
lock) until it is there; then it releases the lock and calls `on_tick` (the GUI draws).
A gain change wakes the thread at once, so the new gain is in the very next servo cycle.

Edits: a gain change goes straight into the running controller (`set_gains`, the run
continues); every other change (controller, model error, limits, sensing, servo period,
gravity) rebuilds the simulation from the edited lesson and restarts it.

Analysis (theory numbers, root locus, the lesson's variants run headless) is computed
off the simulation thread on a job executor, debounced, and published with a version
number; stale results are dropped.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import threading
import time
from collections import deque
from collections.abc import Callable
from concurrent.futures import Executor, ThreadPoolExecutor
from typing import Any, NamedTuple

import numpy as np

from lab import analysis
from lab.exceptions import LabError
from lab.lessons import Lesson
from lab.metrics import error_metrics
from lab.runner import Built, build, likely_cause, metrics_of, run_one, theory

TICK = 1.0 / 30.0  # [s] one simulation chunk and one frame (the 3D view updates at 30 Hz)
MAX_LAG = 0.25  # [s] of simulated time behind the wall clock before the run re-anchors
MAX_CATCH_UP = 4.0  # a late tick may step at most this many ticks' worth of cycles
ANALYSIS_DELAY = 0.3  # [s] debounce: analysis waits for the sliders to rest this long
SPEED_RANGE = (0.1, 1.0)

RUNNING, PAUSED, COMPLETE, DIVERGED = "running", "paused", "complete", "diverged"
GAIN_NAMES = ("kp", "ki", "kd")


class LogSnapshot(NamedTuple):
    """The first `n` rows of a run log, safe to read outside the lock.

    Rows below `n` are never written again (the log only appends, and a reset makes a new
    log), so a reference to the log plus its row count is a consistent snapshot.
    """

    t: np.ndarray  # (n,) [s]
    q: np.ndarray  # (n, nv) [rad]
    q_des: np.ndarray  # (n, nv) [rad]
    qdot: np.ndarray  # (n, nv) true velocity [rad/s]
    tau: np.ndarray  # (n, nv) applied torque [N m]

    @property
    def n(self) -> int:
        return self.t.shape[0]

    @property
    def nv(self) -> int:
        return self.q.shape[1]

    @property
    def e(self) -> np.ndarray:  # (n, nv) [rad]
        return self.q_des - self.q


def snapshot_of(log, n: int | None = None) -> LogSnapshot:
    n = log.n if n is None else n
    return LogSnapshot(log.t[:n], log.q[:n], log.q_des[:n], log.qdot[:n], log.tau[:n])


class Frame(NamedTuple):
    """What the GUI needs to draw one frame (taken under the lock, read outside it)."""

    version: int  # bumps on every change of state, settings or analysis
    run_id: int  # bumps on every reset or rebuild (a new run)
    state: str  # running | paused | complete | diverged
    t: float  # simulated time of the last logged sample [s]
    q: np.ndarray  # (nv,) the last sane configuration [rad]
    q_des: np.ndarray  # (nv,) the desired configuration at t [rad]
    log: LogSnapshot
    notice: str | None  # divergence notice, or None
    speed: float


@dataclasses.dataclass
class Analysis:
    """Results computed off the simulation thread for the current settings."""

    generation: int
    theory: dict[str, Any] = dataclasses.field(default_factory=dict)
    root_locus: analysis.RootLocus | None = None
    locus_mb: tuple[float, float] | None = None  # (M, b) the locus was drawn with
    gains: tuple[float, float, float] | None = None  # (kp, kd, ki) the theory was computed for
    variants: dict[str, Any] = dataclasses.field(default_factory=dict)  # name -> RunResult
    variant_errors: dict[str, str] = dataclasses.field(default_factory=dict)
    variant_pose: dict[str, Any] = dataclasses.field(default_factory=dict)  # name -> (t, (k, 2) pose error)
    final_metrics: dict[str, Any] | None = None  # metrics_of the completed run
    variants_done: bool = False


@dataclasses.dataclass
class RealTimeStats:
    """How well the session keeps real time (for the benchmark and the status line)."""

    wall_running: float = 0.0  # [s] wall time spent in the running state
    sim_advanced: float = 0.0  # [s] simulated time stepped while running
    slips: int = 0  # times the run fell MAX_LAG behind and was re-anchored
    slipped: float = 0.0  # [s] simulated time given up by those re-anchors
    ticks: int = 0
    step_time: float = 0.0  # [s] wall time spent stepping (inside the lock)
    tick_time: float = 0.0  # [s] wall time spent in on_tick (outside the lock)

    @property
    def realtime_factor(self) -> float:
        """Simulated seconds per wall second, divided by the speed factor."""
        return self.sim_advanced / self.wall_running if self.wall_running > 0 else math.nan


def _scalar_mb(built: Built) -> tuple[float, float] | None:
    """(M, b) of the single-joint error dynamics the theory uses (Eq. 11.27-11.30)."""
    dyn = built.plant.dyn
    if not dyn.scalar or built.lesson.controller.type not in ("pd", "pid", "computed_torque"):
        return None
    if built.lesson.controller.type == "computed_torque":
        return 1.0, 0.0  # the desired error dynamics e'' + Kd e' + Kp e (+ Ki int e) = 0
    return float(dyn.M), float(dyn.b)


def divergence_notice(built: Built, status) -> str:
    """One line: when the run diverged and the likely cause (the same words as `lab run`)."""
    t = status.t_diverged if status.t_diverged is not None else float("nan")
    try:
        cause = likely_cause(built, theory(built), status.reason)
    except Exception:  # noqa: BLE001 - the notice must never fail
        cause = status.reason or "the state left the sane range"
    return f"Run diverged at t = {t:.3f} s. Likely cause: {cause}."


class Session:
    """One tab's lesson, simulation thread and analysis. Thread-safe; lock is `self.lock`."""

    def __init__(
        self,
        lesson: Lesson,
        *,
        jobs: Executor | None = None,
        runs: Executor | None = None,
        on_tick: Callable[[Session], None] | None = None,
        analysis: bool = True,
        tick: float = TICK,
    ) -> None:
        self.lock = threading.RLock()
        self._cond = threading.Condition(self.lock)
        self._own_jobs = jobs is None
        self._jobs = jobs if jobs is not None else ThreadPoolExecutor(1, thread_name_prefix="lab-analysis")
        self._runs = runs  # where the variants run (a process pool keeps them off this GIL)
        self.on_tick = on_tick
        self.tick = float(tick)
        self._analysis_enabled = analysis
        self.lesson = lesson
        self.built = build(lesson)
        self.state = RUNNING
        self.speed = 1.0
        self.version = 0
        self.run_id = 0
        self.notice: str | None = None
        self.analysis = Analysis(0)
        self.stats = RealTimeStats()
        self.gain_latencies: deque[float] = deque(maxlen=1000)  # [s] set_gains -> first step with it
        self.gain_applied_at: deque[float] = deque(maxlen=1000)  # perf_counter of those first steps
        self._gain_request: float | None = None
        self._pending_gains: deque = deque()  # (gains, t_request) queued for the simulation thread
        self._wake = threading.Event()  # wakes the simulation thread from its wait between ticks
        self._force_step = False
        self._dirty = True
        self._closed = False
        self._analysis_gen = 0
        self._analysis_due: float | None = time.perf_counter()  # right away for the first lesson
        self.se3_target = None  # a FixedTarget once the student has dragged the target (task space)
        self._anchor()
        self._thread = threading.Thread(target=self._run, name=f"lab-session-{id(self):x}", daemon=True)

    # --- lifecycle ------------------------------------------------------------------

    def start(self) -> Session:
        self._thread.start()
        return self

    def close(self, timeout: float = 5.0) -> None:
        """Stop the thread and drop the simulation (a closed tab frees its memory)."""
        with self._cond:
            self._closed = True
            self.on_tick = None
            self._cond.notify_all()
            self._wake.set()
        if self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join(timeout)
        if self._own_jobs:
            self._jobs.shutdown(wait=False, cancel_futures=True)
        with self.lock:
            self.built = None  # type: ignore[assignment]
            self.analysis = Analysis(-1)

    @property
    def alive(self) -> bool:
        return self._thread.is_alive()

    @property
    def closed(self) -> bool:
        return self._closed

    # --- controls -------------------------------------------------------------------

    def play(self) -> None:
        """Run on; a finished or diverged run starts again."""
        self._start_running(always_restart=False)

    def pause(self) -> None:
        with self._cond:
            if self._closed:
                return
            self._apply_pending_locked()
            if self.state == RUNNING:
                self.state = PAUSED
                self._changed()

    def reset(self) -> None:
        """Back to t = 0 with the current settings, and run."""
        self._start_running(always_restart=True)

    def _start_running(self, always_restart: bool) -> None:
        with self._cond:  # the state is read under the lock: a run may finish meanwhile
            if self._closed:
                return
            if always_restart or self.state in (COMPLETE, DIVERGED):
                self._restart_locked()
            self.state = RUNNING
            self._anchor()
            self._changed()

    def step_once(self) -> None:
        """Pause and advance one servo cycle."""
        with self._cond:
            if self._closed:
                return
            if self.state == RUNNING:
                self.state = PAUSED
            if self.state == PAUSED:
                self._step_locked(1)
                self._after_steps_locked()
            self._changed()

    @property
    def task_space(self) -> bool:
        """Does the lesson have an SE(3) reference (a target pose for the hand)?"""
        return getattr(self.built, "se3_ref", None) is not None

    def se3_reference(self):
        """The hand's reference now: the lesson's SE(3) motion, or the dragged target."""
        with self.lock:
            if self._closed:
                return None
            return self.se3_target if self.se3_target is not None else getattr(self.built, "se3_ref", None)

    def notices(self) -> str | None:
        """The controller's or the IK reference's notice (out of reach, near a singularity)."""
        with self.lock:
            if self._closed:
                return None
            parts = [getattr(self.built.controller, "notice", None), getattr(self.built.reference, "notice", None)]
        return "; ".join(p for p in parts if p) or None

    def set_target(self, position, wxyz) -> None:
        """Move the hand's target to a fixed pose (the browser's gizmo); the run goes on.

        The task-space controller or the inverse-kinematics reference takes it from the
        next servo cycle (`set_target` in lab.controllers.task_space and lab.ik).
        """
        import pinocchio as pin

        from lab.se3 import FixedTarget

        w, x, y, z = (float(v) for v in wxyz)
        X = pin.SE3(pin.Quaternion(w, x, y, z).normalized().toRotationMatrix(), np.asarray(position, dtype=float))
        with self._cond:
            if self._closed or not self.task_space:
                return
            c, ref = self.built.controller, self.built.reference
            if hasattr(c, "set_target") and self.lesson.controller.type == "task_space":
                c.set_target(X)
            elif hasattr(ref, "set_target"):
                ref.set_target(X)
            else:
                raise LabError("reference: this lesson's reference cannot be moved")
            self.se3_target = FixedTarget(X)
            self._force_step = self.state == RUNNING
            self._changed()

    def saved_lesson(self) -> Lesson:
        """The current settings as a lesson; a dragged target is kept as an se3_fixed reference."""
        import pinocchio as pin

        with self.lock:
            lesson, target = self.lesson, self.se3_target
        if target is None:
            return lesson
        X = target.X_end
        return lesson.apply(
            {
                "reference.type": "se3_fixed",
                "reference.position": [float(v) for v in X.translation],
                "reference.rpy": [float(v) for v in pin.rpy.matrixToRpy(X.rotation)],
            }
        )

    def set_speed(self, speed: float) -> None:
        with self._cond:
            if self._closed:
                return
            self.speed = float(min(max(speed, SPEED_RANGE[0]), SPEED_RANGE[1]))
            self._anchor()
            self._changed()

    def set_gains(self, requested_at: float | None = None, **gains) -> None:
        """New gains on the running controller (the run continues; e_int is kept).

        Values are floats (all joints) or per-joint lists. Raises LabError if invalid,
        leaving the session unchanged. `requested_at` (perf_counter time of the GUI
        event) is where the gain-latency measurement starts; default: now.

        Never waits for the simulation's lock while the run is going: the gains are
        checked here (on a copy of the controller), queued, and the simulation thread,
        woken at once, puts them in before its next servo cycle. So this is safe to call
        from viser's event loop.
        """
        t_request = time.perf_counter() if requested_at is None else requested_at
        if self._closed:
            return
        built, lesson = self.built, self.lesson
        allowed = set(built.controller.gain_names) | set(GAIN_NAMES)
        bad = [k for k in gains if k not in allowed]
        if bad:
            raise LabError(f"controller.{bad[0]}: not a gain; allowed {', '.join(GAIN_NAMES)}")
        gains = {k: _plain(v) for k, v in gains.items()}
        lesson.apply({f"controller.{k}": v for k, v in gains.items()})  # LessonError if bad
        copy.copy(built.controller).set_gains(**gains)  # InvalidGain if bad; the real one is untouched
        self._pending_gains.append((gains, t_request))
        self._wake.set()
        if self.state != RUNNING:  # nobody is stepping: put them in now
            with self._cond:
                self._apply_pending_locked()

    def _apply_pending_locked(self) -> None:
        """Queued gain changes into the controller and the lesson, in order."""
        if not self._pending_gains or self._closed:
            return
        while self._pending_gains:
            gains, t_request = self._pending_gains.popleft()
            try:
                self.built.controller.set_gains(**gains)
                self.lesson = self.lesson.apply({f"controller.{k}": v for k, v in gains.items()})
            except LabError:  # checked when queued; a rebuild in between may have changed the controller
                continue
            self.built.lesson = self.lesson
            if self.state == RUNNING and self._gain_request is None:
                self._gain_request = t_request
                self._force_step = True
        self._schedule_analysis()
        self._changed()

    def change(self, settings: dict[str, Any]) -> None:
        """Apply dotted-key settings (e.g. {"model_error.mass": 0.2}), rebuild, restart.

        Raises LabError (one line) if the settings are invalid; the session is unchanged.
        """
        lesson = self.lesson.apply({k: _plain(v) for k, v in settings.items()})
        self.load(lesson)

    def load(self, lesson: Lesson) -> None:
        """Switch to another lesson (or an edited one): rebuild and restart."""
        built = build(lesson)  # outside the lock: may take a few ms; raises LabError
        with self._cond:
            if self._closed:
                return
            self._pending_gains.clear()  # meant for the controller being replaced
            was_paused = self.state == PAUSED
            self.lesson, self.built = lesson, built
            self.se3_target = None
            self.notice = None
            self.run_id += 1
            self.state = PAUSED if was_paused else RUNNING
            self._anchor()
            self.analysis = Analysis(self._analysis_gen + 1)
            self._schedule_analysis(delay=0.0)
            self._changed()

    # --- what the GUI reads -----------------------------------------------------------

    def frame(self) -> Frame:
        with self.lock:
            sim = self.built.sim
            log = sim.log
            n = log.n
            snap = snapshot_of(log, n)
            if n:
                q, q_des = snap.q[-1].copy(), snap.q_des[-1].copy()
                t = float(snap.t[-1])
            else:
                q = np.atleast_1d(np.asarray(sim.q, dtype=float)).copy()
                q_des = np.atleast_1d(np.asarray(self.built.reference(0.0).q, dtype=float)).copy()
                t = 0.0
            return Frame(self.version, self.run_id, self.state, t, q, q_des, snap, self.notice, self.speed)

    def csv(self) -> str:
        from lab.runner import csv_text

        with self.lock:
            if self._closed:
                return ""
            snap = snapshot_of(self.built.sim.log)
        return csv_text(snap)

    def live_metrics(self, frame: Frame | None = None) -> dict[str, Any]:
        """Measured numbers of the run so far (cheap enough for ~2 Hz on long logs).

        overshoot and settling_time treat the current error as the final one (the run
        may not have settled yet); once the run is complete use `analysis.final_metrics`,
        the numbers `lab run` prints.
        """
        frame = frame or self.frame()
        log = frame.log
        out: dict[str, Any] = {"t": frame.t}
        if log.n < 2:
            return out
        setpoint = self.lesson.reference.type == "setpoint"
        return out | error_metrics(log, setpoint=setpoint, diverged=frame.state == DIVERGED, dt=self.lesson.dt)

    # --- the simulation thread ------------------------------------------------------------

    def _run(self) -> None:
        next_tick = time.perf_counter()
        while True:
            with self._cond:
                while not self._closed and not self._has_work():
                    self._cond.wait(timeout=self._idle_timeout())
                if self._closed:
                    return
                t0 = time.perf_counter()
                self._tick_locked(t0)
                self._maybe_submit_analysis(t0)
                self._dirty = False
                cb = self.on_tick
            t1 = time.perf_counter()
            self.stats.step_time += t1 - t0
            if cb is not None:
                try:
                    cb(self)  # outside the lock: drawing never blocks the GUI callbacks
                except Exception as exc:  # noqa: BLE001 - a drawing error must not kill the simulation
                    _report(exc)
            t2 = time.perf_counter()
            self.stats.tick_time += t2 - t1
            self.stats.ticks += 1
            next_tick = max(next_tick + self.tick, t2 - self.tick)
            if not (self._closed or self._force_step or self._dirty or self._pending_gains):
                self._wake.wait(timeout=max(0.0, next_tick - time.perf_counter()))
            self._wake.clear()

    def _has_work(self) -> bool:
        if self.state == RUNNING or self._dirty or self._force_step or self._pending_gains:
            return True
        return self._analysis_due is not None and time.perf_counter() >= self._analysis_due

    def _idle_timeout(self) -> float | None:
        if self._analysis_due is None:
            return None
        return max(0.0, self._analysis_due - time.perf_counter())

    def _tick_locked(self, now: float) -> None:
        self._apply_pending_locked()
        if self.state != RUNNING:
            self._force_step = False
            return
        sim, dt = self.built.sim, self.lesson.dt
        wall = now - self._wall_anchor
        target = self._sim_anchor + self.speed * wall
        n_total = self._n_total()
        max_steps = max(1, math.ceil(MAX_CATCH_UP * self.tick * self.speed / dt))
        want = math.floor((target - sim.t) / dt + 1e-9) + 1 if target >= sim.t else 0
        if self._force_step:
            want = max(want, 1)
        steps = min(want, max_steps, n_total + 1 - sim.k)
        t_before = sim.t
        self._step_locked(steps)
        advanced = (sim.t - t_before) / self.speed
        self.stats.sim_advanced += advanced
        # the tick that reaches the end of the run counts only the wall time it needed
        self.stats.wall_running += advanced if sim.k > n_total else now - self._last_tick
        self._last_tick = now
        lag = target - sim.t
        if lag > MAX_LAG * self.speed and self.state == RUNNING:
            self.stats.slips += 1
            self.stats.slipped += lag
            self._anchor()
        self._after_steps_locked()

    def _step_locked(self, steps: int) -> None:
        sim = self.built.sim
        for _ in range(steps):
            if self._pending_gains:  # a gain arrived mid-chunk: it goes into this very cycle
                self._apply_pending_locked()
            if not sim.step():
                break
            if self._gain_request is not None:
                now = time.perf_counter()
                self.gain_latencies.append(now - self._gain_request)
                self.gain_applied_at.append(now)
                self._gain_request = None
        self._force_step = False

    def _after_steps_locked(self) -> None:
        sim = self.built.sim
        if sim.status.diverged and self.state != DIVERGED:
            self.state = DIVERGED
            self.notice = divergence_notice(self.built, sim.status)
            self._changed()
        elif sim.k > self._n_total() and self.state in (RUNNING, PAUSED):
            self.state = COMPLETE
            self._submit_final_metrics()
            self._changed()

    def _n_total(self) -> int:
        return round(self.lesson.duration / self.lesson.dt)

    def _restart_locked(self) -> None:
        if self.se3_target is not None:  # a dragged target: back to the lesson's own reference
            self.built = build(self.lesson)
            self.se3_target = None
        else:
            self.built.sim.reset()
        self.notice = None
        self.run_id += 1
        self.analysis.final_metrics = None

    def _anchor(self) -> None:
        self._wall_anchor = self._last_tick = time.perf_counter()
        self._sim_anchor = self.built.sim.t

    def _changed(self) -> None:
        self.version += 1
        self._dirty = True
        self._cond.notify_all()
        self._wake.set()

    # --- analysis jobs ---------------------------------------------------------------------

    def _schedule_analysis(self, delay: float = ANALYSIS_DELAY) -> None:
        if self._analysis_enabled:
            self._analysis_due = time.perf_counter() + delay

    def _maybe_submit_analysis(self, now: float) -> None:
        if self._analysis_due is None or now < self._analysis_due:
            return
        self._analysis_due = None
        if not self._analysis_enabled:
            return
        self._analysis_gen += 1
        gen, lesson = self._analysis_gen, self.lesson
        try:
            self._jobs.submit(self._analysis_job, gen, lesson)
        except RuntimeError:  # executor shut down: the server is stopping
            pass

    def _publish(self, gen: int, update: Callable[[Analysis], None]) -> bool:
        with self._cond:
            if self._closed or gen != self._analysis_gen:
                return False
            if self.analysis.generation != gen:
                final = self.analysis.final_metrics
                self.analysis = Analysis(gen, final_metrics=final)
            update(self.analysis)
            self._changed()
            return True

    def _analysis_job(self, gen: int, lesson: Lesson) -> None:
        try:
            built = build(lesson)
            th = theory(built)
            rl = gains = None
            mb = _scalar_mb(built)
            if mb is not None:
                c = built.controller
                gains = (float(c.kp), float(c.kd), float(getattr(c, "ki", 0.0)))
                if "root_locus" in lesson.analysis or "routh" in lesson.analysis:
                    rl = analysis.root_locus_ki(mb[0], mb[1], *gains)
        except Exception as exc:  # noqa: BLE001 - a failure here must not take the tab or the server down
            _report(exc)
            return

        def put_theory(a: Analysis) -> None:
            a.theory, a.root_locus, a.locus_mb, a.gains = th, rl, mb, gains

        if not self._publish(gen, put_theory):
            return
        for name in lesson.variants:
            if self._closed or gen != self._analysis_gen:
                return
            try:
                result = self._run_variant(lesson, name, gen)
                if result is None:  # closed, or the settings changed meanwhile
                    return
                err = None
            except LabError as exc:
                result, err = None, str(exc)
            except RuntimeError as exc:  # the run pool is shut down: the server is stopping
                if self._closed:
                    return
                result, err = None, f"{type(exc).__name__}: {exc}"
            except Exception as exc:  # noqa: BLE001 - a variant must never take the session down
                result, err = None, f"{type(exc).__name__}: {exc}"

            pose = _pose_series(result) if result is not None else None

            def put_variant(a: Analysis, name=name, result=result, err=err, pose=pose) -> None:
                if result is not None:
                    a.variants[name] = result
                    if pose is not None:
                        a.variant_pose[name] = pose
                else:
                    a.variant_errors[name] = err or "failed"

            if not self._publish(gen, put_variant):
                return

        def done(a: Analysis) -> None:
            a.variants_done = True

        self._publish(gen, done)

    def _run_variant(self, lesson: Lesson, name: str, gen: int):
        """run_one in the run pool (another process) if there is one; None if no longer wanted."""
        if self._runs is None:
            return run_one(lesson, name)
        future = self._runs.submit(run_one, lesson, name)
        while True:
            try:
                return future.result(timeout=0.2)
            except TimeoutError:
                if self._closed or gen != self._analysis_gen:
                    future.cancel()
                    return None

    def _submit_final_metrics(self) -> None:
        built, log, status = self.built, self.built.sim.log, self.built.sim.status
        run_id = self.run_id
        frozen = dataclasses.replace(built, sim=_FinishedSim(log, status))

        def job() -> None:
            try:
                m = metrics_of(frozen)
            except Exception as exc:  # noqa: BLE001 - a failure here must not take the tab or the server down
                _report(exc)
                return
            with self._cond:
                if self.run_id == run_id and not self._closed:
                    self.analysis.final_metrics = m
                    self._changed()

        try:
            self._jobs.submit(job)
        except RuntimeError:
            pass


POSE_POINTS = 250  # samples of a variant's hand pose error (forward kinematics each)


def _pose_series(result) -> tuple[np.ndarray, np.ndarray] | None:
    """A task-space variant's hand pose error over time, for the overlay (None in joint space)."""
    from lab.se3 import pose_error_samples

    try:
        b = build(result.lesson)
        if getattr(b, "se3_ref", None) is None or result.log.n == 0:
            return None
        idx = np.arange(0, result.log.n, max(1, result.log.n // POSE_POINTS))
        fid = b.robot.model.getFrameId(b.robot.ee_frame)
        return result.log.t[idx], pose_error_samples(result.log, b.se3_ref, b.robot.model, fid, idx)
    except Exception as exc:  # noqa: BLE001 - a failure here must not take the tab or the server down
        _report(exc)
        return None


class _FinishedSim(NamedTuple):
    """A finished run's log and status, standing in for the Simulation in metrics_of."""

    log: Any
    status: Any


def _plain(value):
    """numpy values -> plain Python (pydantic and TOML want floats and lists)."""
    if isinstance(value, np.ndarray):
        return [float(x) for x in value.ravel()]
    if isinstance(value, (list, tuple)):
        return [float(x) for x in value]
    if isinstance(value, (np.floating, np.integer)):
        return value.item()
    return value


def _report(exc: Exception) -> None:
    import traceback

    traceback.print_exception(type(exc), exc, exc.__traceback__, limit=8)
