"""Data for the browser's plots, as plain numpy: no viser here, so it is testable alone.

uPlot draws aligned series: one shared, ascending x array and one y array per series.
The live plots use a fixed time grid over the whole run (at most MAX_POINTS samples);
samples the run has not reached yet are NaN, which uPlot leaves undrawn, so the
variants (run to the end at once) and the live run share one x axis. The root locus
puts every locus point on one sorted array of real parts, each branch NaN elsewhere.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

from lab.se3 import pose_error_samples

MAX_POINTS = 250  # samples per live curve: enough for the eye, small to send at 4 Hz
MAX_POINTS_MULTI = 150  # the same with several joints (a UR5 plot has 6 to 10 curves)
JOINT_COLORS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#17becf")
VARIANT_COLORS = ("#7f7f7f", "#bcbd22", "#e377c2", "#17becf", "#8c564b", "#9467bd")
LIMIT_COLOR = "#d62728"


class PlotData(NamedTuple):
    """What one uPlot needs: a layout key (series change -> new chart), series and data.

    uPlot's automatic range gives up on a series whose first value is NaN (nothing is
    drawn): the live curves always have their t = 0 sample; the root locus, NaN almost
    everywhere, comes with fixed `scales` instead.
    """

    key: tuple
    series: tuple[dict[str, Any], ...]
    data: tuple[np.ndarray, ...]
    scales: dict[str, Any] | None = None


class TimeGrid:
    """Sample indices of the servo log shown in the plots: every `stride`-th cycle."""

    def __init__(self, duration: float, dt: float, points: int = MAX_POINTS) -> None:
        """`points`: samples on the grid (fewer for many joints: every curve is resent each update)."""
        n_total = round(duration / dt)  # the run logs n_total + 1 samples
        self.stride = max(1, math.ceil((n_total + 1) / points))
        self.idx = np.arange(0, n_total + 1, self.stride)  # (P,)
        self.t = self.idx * dt  # (P,) [s]
        self.dt = dt

    def live(self, values: np.ndarray, n: int) -> np.ndarray:
        """Rows of a (n, k) log array at the grid; NaN where the run has not got to."""
        out = np.full((self.idx.size, values.shape[1]), np.nan)
        m = int(np.searchsorted(self.idx, n))  # grid samples already logged
        if m:
            out[:m] = values[self.idx[:m]]
        return out

    def resample(self, t_src: np.ndarray, y_src: np.ndarray) -> np.ndarray:
        """A (m, k) series at times t_src onto the grid (another dt or duration); NaN past its end."""
        out = np.full((self.t.size, y_src.shape[1]), np.nan)
        if t_src.size == 0:
            return out
        inside = self.t <= t_src[-1] + 1e-12
        for j in range(y_src.shape[1]):
            out[inside, j] = np.interp(self.t[inside], t_src, y_src[:, j])
        return out


def _line(label: str, color: str, width: float = 1.5, dash: tuple[float, ...] | None = None) -> dict:
    s: dict[str, Any] = {"label": label, "stroke": color, "width": width}
    if dash:
        s["dash"] = dash
    return s


def joint_label(name: str, j: int, nv: int) -> str:
    return name if nv == 1 else f"{name}[{j}]"


class Overlay(NamedTuple):
    """One variant run, for overlaying on the live plots."""

    name: str
    label: str
    t: np.ndarray  # (m,) [s]
    e: np.ndarray  # (m, nv_variant) [rad]
    effort: np.ndarray  # (m,) cumulative effort [N^2 m^2 s]
    diverged: bool = False
    pose_t: np.ndarray | None = None  # (k,) [s] times of pose_err
    pose_err: np.ndarray | None = None  # (k, 2) position [m] and rotation [rad] error of the hand


def overlay_of(name: str, label: str, log, dt: float, diverged: bool = False, pose=None) -> Overlay:
    tau = np.asarray(log.tau)
    pose_t, pose_err = pose if pose is not None else (None, None)
    return Overlay(
        name,
        label,
        np.asarray(log.t),
        np.asarray(log.e),
        np.cumsum(np.sum(tau**2, axis=1)) * dt,
        diverged,
        pose_t,
        pose_err,
    )


def _clip(y: np.ndarray, bound: float) -> np.ndarray:
    """A diverging variant's curve is cut where it leaves +-bound (it would flatten the rest)."""
    out = y.copy()
    out[np.abs(out) > bound] = np.nan
    return out


def _bound(live: np.ndarray, overlays_y: list[tuple[bool, np.ndarray]]) -> float:
    """The y extent worth showing: the live run and the variants that did not diverge."""
    parts = [np.nanmax(np.abs(live)) if np.isfinite(live).any() else 0.0]
    parts += [np.nanmax(np.abs(y)) for d, y in overlays_y if not d and np.isfinite(y).any()]
    return 3.0 * max(max(parts), 1e-6)


class PoseErrorCache:
    """The hand's pose error on the grid, computed once per sample against the target of the moment."""

    def __init__(self, grid: TimeGrid, model, frame_id: int) -> None:
        self.grid, self.model, self.fid = grid, model, frame_id
        self.data = model.createData()  # ours: the simulation thread has its own
        self.values = np.full((grid.t.size, 2), np.nan)
        self.done = 0
        self.run_id: int | None = None

    def update(self, log, ref, run_id: int) -> np.ndarray:
        if run_id != self.run_id:
            self.run_id, self.done = run_id, 0
            self.values[:] = np.nan
        m = int(np.searchsorted(self.grid.idx, log.n))
        if ref is not None and m > self.done:
            self.values[self.done : m] = pose_error_samples(
                log, ref, self.model, self.fid, self.grid.idx[self.done : m], self.data
            )
        self.done = max(self.done, m)
        return self.values


def pose_error_plot(grid: TimeGrid, values: np.ndarray, overlays: list[Overlay]) -> PlotData:
    """The hand's position error [m] and rotation error [rad]; variants' position error dashed."""
    series = [
        {"label": "t [s]"},
        _line("position |p_d - p| [m]", JOINT_COLORS[0], 2.0),
        _line("rotation [rad]", JOINT_COLORS[1], 1.5),
    ]
    data = [grid.t, values[:, 0].copy(), values[:, 1].copy()]
    used = [o for o in overlays if o.pose_err is not None]
    ys = [(o.diverged, grid.resample(o.pose_t, o.pose_err[:, :1])[:, 0]) for o in used]
    bound = _bound(values, ys)
    for i, (o, (d, y)) in enumerate(zip(used, ys)):
        series.append(_line(f"{o.label} (position)", VARIANT_COLORS[i % len(VARIANT_COLORS)], 1.5, (6, 4)))
        data.append(_clip(y, bound) if d else y)
    return PlotData(("pose_error", tuple(o.name for o in used)), tuple(series), tuple(data))


def _joint_lines(grid: TimeGrid, values: np.ndarray, n: int, nv: int, name: str):
    """(series, data, live): the time axis and one live line per joint of `values` (n, nv)."""
    series: list = [{"label": "t [s]"}]
    data: list = [grid.t]
    live = grid.live(values, n)
    for j in range(nv):
        series.append(_line(joint_label(name, j, nv), JOINT_COLORS[j % len(JOINT_COLORS)]))
        data.append(live[:, j])
    return series, data, live


def error_plot(grid: TimeGrid, log, nv: int, overlays: list[Overlay]) -> PlotData:
    """e = q_d - q per joint, live; the variants' errors overlaid (dashed).

    One joint: every curve is e itself. Several joints: the variants (which may even have
    another robot) are compared by |e|, drawn with the live |e| in black.
    """
    series, data, live = _joint_lines(grid, log.e, log.n, nv, "e")
    if overlays and nv > 1:
        series.append(_line("|e|", "#000000", 2.0))
        data.append(np.linalg.norm(live, axis=1))
    ys = []
    for ov in overlays:
        res = grid.resample(ov.t, ov.e)
        ys.append((ov.diverged, res[:, 0] if nv == 1 and ov.e.shape[1] == 1 else np.linalg.norm(res, axis=1)))
    bound = _bound(live, ys)
    for i, (ov, (diverged, y)) in enumerate(zip(overlays, ys)):
        color = VARIANT_COLORS[i % len(VARIANT_COLORS)]
        label = ov.label if nv == 1 else f"|e| {ov.label}"
        series.append(_line(label + (" (diverged)" if diverged else ""), color, 1.5, (6, 4)))
        data.append(_clip(y, bound) if diverged else y)
    key = ("error", nv, tuple(o.name for o in overlays))
    return PlotData(key, tuple(series), tuple(data))


def torque_plot(grid: TimeGrid, log, nv: int, torque_limit) -> PlotData:
    """tau per joint, with the torque limit(s) drawn as red dashed lines at +-limit."""
    series, data, _live = _joint_lines(grid, log.tau, log.n, nv, "tau")
    limits: list[float] = []
    if torque_limit is not None:
        limits = sorted({float(x) for x in np.atleast_1d(np.asarray(torque_limit, dtype=float))})[:3]
    for lim in limits:
        for sign in (1.0, -1.0):
            series.append(_line(f"{'+' if sign > 0 else '-'}limit {lim:g}", LIMIT_COLOR, 1.0, (4, 4)))
            data.append(np.full(grid.t.size, sign * lim))
    return PlotData(("torque", nv, tuple(limits)), tuple(series), tuple(data))


def effort_plot(grid: TimeGrid, log, overlays: list[Overlay]) -> PlotData:
    """Cumulative effort  int tau^T tau dt  (Figure 11.19, right), variants overlaid."""
    series = [{"label": "t [s]"}, _line("effort", JOINT_COLORS[0], 2.0)]
    cum = np.cumsum(np.sum(np.asarray(log.tau) ** 2, axis=1)) * grid.dt if log.n else np.zeros(0)
    data = [grid.t, grid.live(cum[:, None], log.n)[:, 0] if log.n else np.full(grid.t.size, np.nan)]
    ys = [(ov.diverged, grid.resample(ov.t, ov.effort[:, None])[:, 0]) for ov in overlays]
    bound = _bound(data[1], ys)
    for i, (ov, (diverged, y)) in enumerate(zip(overlays, ys)):
        series.append(_line(ov.label, VARIANT_COLORS[i % len(VARIANT_COLORS)], 1.5, (6, 4)))
        data.append(_clip(y, bound) if diverged else y)
    return PlotData(("effort", tuple(o.name for o in overlays)), tuple(series), tuple(data))


def position_plot(grid: TimeGrid, log, nv: int) -> PlotData:
    series = [{"label": "t [s]"}]
    data = [grid.t]
    q, qd = grid.live(log.q, log.n), grid.live(log.q_des, log.n)
    for j in range(nv):
        color = JOINT_COLORS[j % len(JOINT_COLORS)]
        series += [_line(joint_label("q", j, nv), color), _line(joint_label("q_d", j, nv), color, 1.0, (3, 3))]
        data += [q[:, j], qd[:, j]]
    return PlotData(("position", nv), tuple(series), tuple(data))


class LyapunovCache:
    """V(t) = 1/2 e^T Kp e + 1/2 qdot^T M(q) qdot on the grid, computed once per sample.

    `mass_matrix(q)` must not share pinocchio data with the simulation thread.
    """

    def __init__(self, grid: TimeGrid, mass_matrix, scalar_M: float | None) -> None:
        self.grid = grid
        self.mass_matrix = mass_matrix
        self.scalar_M = scalar_M
        self.V = np.full(grid.t.size, np.nan)
        self.done = 0  # grid samples computed
        self.kp_key: tuple | None = None

    def update(self, log, kp) -> np.ndarray:
        kp = np.broadcast_to(np.asarray(kp, dtype=float), (log.nv,))
        key = tuple(kp)
        if key != self.kp_key:  # V depends on Kp: recompute from the start
            self.kp_key, self.done = key, 0
            self.V[:] = np.nan
        m = int(np.searchsorted(self.grid.idx, log.n))
        for i in range(self.done, m):
            k = self.grid.idx[i]
            e, qdot = log.e[k], log.qdot[k]
            kin = (
                0.5 * self.scalar_M * qdot[0] ** 2
                if self.scalar_M is not None
                else 0.5 * qdot @ self.mass_matrix(log.q[k]) @ qdot
            )
            self.V[i] = 0.5 * float(e @ (kp * e)) + kin
        self.done = max(self.done, m)
        return self.V


def lyapunov_plot(grid: TimeGrid, V: np.ndarray) -> PlotData:
    series = ({"label": "t [s]"}, _line("V [J]", "#9467bd", 2.0))
    return PlotData(("lyapunov",), series, (grid.t, V.copy()))


# --- root locus ---------------------------------------------------------------------


def root_locus_plot(rl, ki: float, ki_bound: float | None, ki_crossing: float | None) -> PlotData:
    """The roots of M s^3 + (b + Kd) s^2 + Kp s + Ki = 0 as Ki grows (Figure 11.14).

    x is Re(s) (sorted), y is Im(s): an upper, a lower and a real-axis branch set, the
    open-loop poles (Ki = 0), the current closed-loop poles and, when the locus crosses
    into the right half-plane, the crossing points on the imaginary axis (at the Routh
    bound on Ki).
    """
    # the Ki = 0 row is left out of the branches: python-control returns the double pole of a
    # critically damped PD with a spurious +-0.03j there (a double root is ill-conditioned)
    roots = np.asarray(rl.roots)[1:].ravel()
    roots = roots[np.isfinite(roots)]
    scale = max(1.0, float(np.max(np.abs(roots)))) if roots.size else 1.0
    eps = 2e-3 * scale  # a double root splits with round-off imaginary parts: call those real
    upper = roots[roots.imag > eps]
    lower = roots[roots.imag < -eps]
    real = roots[np.abs(roots.imag) <= eps]
    open_loop = np.asarray(rl.roots[0], dtype=complex) if len(rl.roots) else np.zeros(0, complex)
    open_loop = np.where(np.abs(open_loop.imag) < 0.05 * scale, open_loop.real + 0j, open_loop)
    current = np.asarray(rl.poles, dtype=complex)
    crossing = np.zeros(0, complex)
    if ki_crossing is not None and ki_crossing > 0 and len(rl.gains):
        r = np.asarray(rl.roots[int(np.argmin(np.abs(np.asarray(rl.gains) - ki_crossing)))])
        crossing = r[np.argsort(-r.real)[:2]]  # the pair that crosses the jw axis
    groups = [
        ("upper", upper),
        ("lower", lower),
        ("real", real),
        ("Ki = 0", open_loop),
        ("current Ki", current),
        ("crossing", crossing),
    ]
    xs = np.concatenate([g.real for _, g in groups])
    order = np.argsort(xs, kind="stable")
    x = xs[order]
    columns = []
    offset = 0
    for name, g in groups:
        col = np.full(xs.size, np.nan)
        col[offset : offset + g.size] = 0.0 if name == "real" else g.imag
        offset += g.size
        columns.append(col[order])
    im_extent = max(float(np.max(np.abs(roots.imag))) if roots.size else 1.0, 1e-3)
    bound = f"{ki_bound:.3g}" if ki_bound is not None else "n/a"
    finite = np.concatenate([g for _, g in groups])
    lo, hi = float(np.min(finite.real)), max(float(np.max(finite.real)), 0.0)
    pad = 0.06 * max(hi - lo, 1e-3)
    y_top = 1.15 * max(im_extent, 0.15 * (hi - lo))
    scales = {
        "x": {"time": False, "auto": False, "range": [lo - pad, hi + pad]},
        "y": {"auto": False, "range": [-y_top, y_top]},
    }
    series = (
        {"label": "Re(s)"},
        _line("locus Im>0", "#1f77b4", 2.0),
        _line("locus Im<0", "#1f77b4", 2.0),
        _line("real axis", "#1f77b4", 2.0),
        _points("poles at Ki = 0", "#555555", 7),
        _points(f"poles at Ki = {ki:.3g}", "#d62728", 10),
        _points(f"jw crossing (Ki = {bound})", "#ff7f0e", 9),
    )
    return PlotData(("root_locus",), series, (x, *columns), scales)


def _points(label: str, color: str, size: float) -> dict:
    return {
        "label": label,
        "stroke": color,
        "fill": color,
        "width": 0,
        "points": {"show": True, "size": size, "fill": color, "stroke": color},
    }


def routh_markdown(theory: dict, M_b: tuple[float, float] | None, kp: float, kd: float, ki: float) -> str:
    """The Routh array's first column for M s^3 + (b + Kd) s^2 + Kp s + Ki, and the Ki bound."""
    col = theory.get("routh_first_column")
    if not col or M_b is None:
        return "The Routh table applies to the single-joint PID error dynamics (Eq. 11.30)."
    M, b = M_b
    rows = ["s^3", "s^2", "s^1", "s^0"]
    exprs = ["M", "b + Kd", "Kp - M Ki / (b + Kd)", "Ki"]
    lines = ["| row | first column | value |", "|---|---|---|"]
    for r, ex, v in zip(rows, exprs, col):
        mark = "" if v > 0 else " **(not positive)**"
        lines.append(f"| {r} | {ex} | {v:.4g}{mark} |")
    bound = theory.get("ki_bound")
    n_rhp = theory.get("rhp_poles") or 0
    verdict = (
        "stable: all three poles in the left half-plane"
        if n_rhp == 0
        else f"**unstable: {n_rhp} poles in the right half-plane**"
    )
    lines.append("")
    lines.append(f"M = {M:.4g}, b = {b:.4g}: 0 < Ki < (b + Kd) Kp / M = **{bound:.4g}**. Now Ki = {ki:.4g}: {verdict}.")
    return "\n".join(lines)


def _fmt(v, unit: str = "", pct: bool = False) -> str:
    if isinstance(v, (list, tuple)):
        v = [x for x in v if isinstance(x, (int, float)) and math.isfinite(x)]
        v = max(v, key=abs) if v else None
    if isinstance(v, bool) or not isinstance(v, (int, float, np.floating)) or not math.isfinite(v):
        return "–"
    if pct:
        return f"{100 * v:.2f} %"
    return f"{v:.4g}{unit}"


def theory_markdown(theory: dict, measured: dict, final: bool, scalar: bool, pid: bool = False) -> str:
    """Predicted (linear theory) vs measured numbers as a table."""
    label = "measured" if final else "measured so far"
    extra = ""
    pose = [
        (name, key, unit)
        for name, key, unit in (
            ("hand position error, final", "position_error_final", " m"),
            ("hand position error, RMS", "position_error_rms", " m"),
            ("hand rotation error, final", "rotation_error_final", " rad"),
        )
        if measured.get(key) is not None
    ]
    if pose:
        extra = (
            "\n\n| task space | "
            + label
            + " |\n|---|---|\n"
            + "\n".join(f"| {name} | {_fmt(measured.get(key), unit)} |" for name, key, unit in pose)
        )
    if not scalar:
        lines = [f"| | {label} |", "|---|---|"]
        for name, key, unit, pct in (
            ("overshoot (worst joint)", "overshoot", "", True),
            ("settling time (2 %, worst joint)", "settling_time", " s", False),
            ("final error (largest joint)", "steady_state_error", " rad", False),
            ("RMS error ‖e‖", "rms_error", " rad", False),
            ("effort", "effort", "", False),
        ):
            if pose and key != "effort" and measured.get(key) is None:
                continue  # task space: the joint errors against a dummy q_d mean nothing
            lines.append(f"| {name} | {_fmt(measured.get(key), unit, pct)} |")
        note = "Linear theory (zeta, omega_n, Routh) is for the single joint."
        return note + "\n\n" + ("\n".join(lines) if len(lines) > 2 else "") + extra
    lines = [f"| | predicted | {label} |", "|---|---|---|"]
    lines.append(
        f"| overshoot | {_fmt(theory.get('predicted_overshoot'), pct=True)} "
        f"| {_fmt(measured.get('overshoot'), pct=True)} |"
    )
    lines.append(
        f"| settling time (2 %, 4/(zeta omega_n)) | {_fmt(theory.get('predicted_settling_time'), ' s')} "
        f"| {_fmt(measured.get('settling_time'), ' s')} |"
    )
    lines.append(f"| settling time (2 %, exact linear) | {_fmt(theory.get('linear_settling_time'), ' s')} | |")
    lines.append(
        f"| steady-state error | {_fmt(theory.get('predicted_steady_state_error'), ' rad')} "
        f"| {_fmt(measured.get('steady_state_error'), ' rad')} |"
    )
    lines.append(f"| RMS error | | {_fmt(measured.get('rms_error'), ' rad')} |")
    lines.append(f"| effort | | {_fmt(measured.get('effort'))} |")
    head = ""
    if theory.get("zeta") is not None:
        head = f"zeta = {_fmt(theory.get('zeta'))}, omega_n = {_fmt(theory.get('omega_n'), ' rad/s')}\n\n"
    tail = ""
    if pid:
        tail = (
            "\n\nPredictions are the PD part's second-order numbers (Ki = 0); with Ki > 0 the error "
            "dynamics are third order: see the root locus and the Routh array."
        )
    return head + "\n".join(lines) + tail
