"""Numbers measured from a run log. All of them are computed on the error e = q_d - q.

- steady_state_error: e at the end of the run, per joint [rad] (signed).
- overshoot, settling_time: set-point runs only. 1 - e(t)/e(0) is the normalized step
  response of each joint with an initial error; python-control's step_info gives the
  overshoot (fraction of the final value) and the 2 % settling time. The worst joint counts.
- rms_error, max_error: of |e(t)| (Euclidean over joints) [rad]; final_rms_error: the RMS
  over the last quarter of the run, what is left once the start-up transient is over.
- effort: integral of tau^T tau dt [N^2 m^2 s] (Figure 11.19, right).
- lyapunov V(t) = 1/2 e^T Kp e + 1/2 qdot^T M(q) qdot (section 11.4.2), and its largest
  increase between two servo cycles [J]; None when there is no stiffness Kp.
"""

from __future__ import annotations

import math

import control
import numpy as np

from lab.analysis import SETTLING_THRESHOLD
from lab.names import MEASURED

MIN_STEP = 1e-6  # [rad] a joint with less initial error than this has no step response


def step_metrics(t: np.ndarray, e: np.ndarray) -> tuple[float | None, float | None]:
    """(overshoot, settling_time) of the worst joint of a set-point error response."""
    overshoots, settlings = [], []
    for j in range(e.shape[1]):
        e0 = e[0, j]
        if abs(e0) < MIN_STEP:
            continue
        y = 1.0 - e[:, j] / e0
        if abs(y[-1]) < 1e-9:  # never moved towards the target: no step response to measure
            continue
        with np.errstate(invalid="ignore", divide="ignore"):
            info = control.step_info(y, t, SettlingTimeThreshold=SETTLING_THRESHOLD)
        overshoots.append(float(info["Overshoot"]) / 100.0)
        settlings.append(float(info["SettlingTime"]))
    if not overshoots:
        return None, None
    worst_os, worst_st = max(overshoots), max(settlings)
    return (worst_os if math.isfinite(worst_os) else None), (worst_st if math.isfinite(worst_st) else None)


def lyapunov(log, kp, dynamics) -> np.ndarray | None:
    """V(t) = 1/2 e^T Kp e + 1/2 qdot^T M(q) qdot at every logged sample [J]."""
    kp = np.broadcast_to(np.asarray(kp, dtype=float), (log.nv,))
    if not np.any(kp > 0):
        return None
    e, qdot = log.e, log.qdot
    V = 0.5 * np.einsum("ij,j,ij->i", e, kp, e)
    if dynamics.scalar:
        V += 0.5 * dynamics.M * qdot[:, 0] ** 2
    else:  # 1/2 qdot^T M(q) qdot is the kinetic energy: one pinocchio call per sample
        ke = dynamics.kinetic_energy
        q = log.q
        V += np.fromiter((ke(q[i], qdot[i]) for i in range(log.n)), float, log.n)
    return V


def error_metrics(log, *, setpoint: bool, diverged: bool, dt: float) -> dict:
    """Steady-state error, overshoot, settling time, RMS and max error and effort of a
    non-empty log; the browser calls this on the run so far, `measure` on the whole run."""
    e = log.e
    err_norm = np.linalg.norm(e, axis=1)
    out: dict = {}
    # a diverged run has no steady state: its last sane sample is not one
    out["steady_state_error"] = None if diverged else [float(x) for x in e[-1]]
    if setpoint and not diverged:
        out["overshoot"], out["settling_time"] = step_metrics(log.t, e)
    else:
        out["overshoot"], out["settling_time"] = None, None
    out["rms_error"] = float(np.sqrt(np.mean(err_norm**2)))
    out["max_error"] = float(err_norm.max())
    out["effort"] = float(np.sum(log.tau**2) * dt)
    return out


def measure(log, status, *, setpoint: bool, kp, dynamics, dt: float) -> dict:
    """The metrics of one run as a JSON-ready dict (None where a number does not apply)."""
    out: dict = {"diverged": status.diverged, "t_diverged": status.t_diverged}
    if status.reason:
        out["diverge_reason"] = status.reason
    if log.n == 0:
        return out | dict.fromkeys(MEASURED)
    out |= error_metrics(log, setpoint=setpoint, diverged=status.diverged, dt=dt)
    err_norm = np.linalg.norm(log.e, axis=1)
    out["final_rms_error"] = float(np.sqrt(np.mean(err_norm[3 * log.n // 4 :] ** 2)))
    out["final_speed"] = None if status.diverged else float(np.linalg.norm(log.qdot[-1]))
    V = lyapunov(log, kp, dynamics)
    out["lyapunov_max_increase"] = None if V is None or V.size < 2 else float(max(0.0, np.diff(V).max()))
    out["lyapunov_initial"] = None if V is None else float(V[0])
    return out
