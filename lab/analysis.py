"""Linear theory of single-joint error dynamics (section 11.4.1). Returns data, draws nothing.

- PD, g = 0 (Eq. 11.27-11.28): M e'' + (b + Kd) e' + Kp e = 0,
  zeta = (b + Kd) / (2 sqrt(Kp M)), omega_n = sqrt(Kp / M).
- PD under gravity (Eq. 11.29): at rest Kp e = tau_g(theta_d - e), e.g. m g r cos(theta).
- PID (Eq. 11.30): M s^3 + (b + Kd) s^2 + Kp s + Ki = 0, stable iff
  0 < Ki < (b + Kd) Kp / M (Routh).
- Root locus in Ki: 1 + Ki / (M s^3 + (b + Kd) s^2 + Kp s) = 0 (Figure 11.14), from
  python-control.
Settling times are the 2 % criterion.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import NamedTuple

import control
import numpy as np

SETTLING_THRESHOLD = 0.02  # the 2 % criterion used everywhere in the lab


class SecondOrder(NamedTuple):
    zeta: float  # damping ratio
    omega_n: float  # natural frequency [rad/s]


def pd_error_dynamics(M: float, b: float, kp: float, kd: float) -> SecondOrder:
    """zeta and omega_n of M e'' + (b + Kd) e' + Kp e = 0 (Eq. 11.28)."""
    if kp <= 0:
        return SecondOrder(math.inf if b + kd > 0 else 0.0, 0.0)
    return SecondOrder((b + kd) / (2.0 * math.sqrt(kp * M)), math.sqrt(kp / M))


def predicted_overshoot(zeta: float) -> float:
    """Overshoot fraction of an underdamped second-order response: exp(-pi zeta / sqrt(1 - zeta^2))."""
    if zeta >= 1.0:
        return 0.0
    if zeta <= 0.0:
        return 1.0
    return math.exp(-math.pi * zeta / math.sqrt(1.0 - zeta * zeta))


def predicted_settling_time(zeta: float, omega_n: float) -> float | None:
    """The textbook's 2 % settling time 4 / (zeta omega_n) [s], from the decay envelope."""
    if zeta <= 0 or omega_n <= 0:
        return None
    return 4.0 / (zeta * omega_n)


def error_transfer_function(M: float, b: float, kp: float, kd: float) -> control.TransferFunction:
    """1 - e(t)/e(0) of the PD error dynamics is the step response of Kp / (M s^2 + (b + Kd) s + Kp)."""
    return control.tf([kp], [M, b + kd, kp])


def linear_step_metrics(M: float, b: float, kp: float, kd: float) -> dict[str, float | None]:
    """Overshoot (fraction) and exact 2 % settling time of the linear PD error response.

    None where python-control cannot resolve the response (a vanishing Kp, say).
    """
    try:
        with np.errstate(all="ignore"):
            info = control.step_info(error_transfer_function(M, b, kp, kd), SettlingTimeThreshold=SETTLING_THRESHOLD)
    except (IndexError, ValueError, ZeroDivisionError):
        return {"overshoot": None, "settling_time": None}
    os_, st = float(info["Overshoot"]) / 100.0, float(info["SettlingTime"])
    return {"overshoot": os_ if math.isfinite(os_) else None, "settling_time": st if math.isfinite(st) else None}


def pd_gravity_offset(kp: float, gravity_torque: Callable[[float], float], theta_d: float) -> float | None:
    """Steady-state error e of PD under gravity: the root of Kp e = tau_g(theta_d - e) (Eq. 11.29).

    `gravity_torque(theta)` is the plant's gravity torque, m g r cos(theta) for Figure 11.11.
    Solved by bisection on |e| <= max|tau_g| / Kp; None when Kp does not dominate gravity
    (the rest point is then not unique).
    """
    if kp <= 0:
        return None
    bound = max(abs(gravity_torque(x)) for x in np.linspace(-math.pi, math.pi, 721)) / kp + 1e-12

    def f(e: float) -> float:
        return kp * e - gravity_torque(theta_d - e)

    lo, hi = -bound, bound
    if f(lo) > 0 or f(hi) < 0:
        return None
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if f(mid) > 0:
            hi = mid
        else:
            lo = mid
    return 0.5 * (lo + hi)


def pid_characteristic(M: float, b: float, kp: float, kd: float, ki: float) -> np.ndarray:
    """Coefficients of M s^3 + (b + Kd) s^2 + Kp s + Ki (Eq. 11.30), highest power first."""
    return np.array([M, b + kd, kp, ki], dtype=float)


def routh_table(coeffs) -> np.ndarray:
    """The Routh array of a polynomial (highest power first); rows s^n ... s^0.

    A zero in the first column is replaced by a small epsilon (the textbook's trick), so
    the sign count still tells the number of right-half-plane roots.
    """
    c = np.trim_zeros(np.asarray(coeffs, dtype=float), "f")
    n = c.size - 1
    width = (n // 2) + 1
    table = np.zeros((n + 1, width))
    table[0, : len(c[0::2])] = c[0::2]
    table[1, : len(c[1::2])] = c[1::2]
    eps = 1e-12 * max(1.0, np.abs(c).max())
    with np.errstate(over="ignore", invalid="ignore"):  # huge coefficients give inf/nan rows, not a crash
        _fill_routh_rows(table, n, width, eps)
    return table


def _fill_routh_rows(table: np.ndarray, n: int, width: int, eps: float) -> None:
    for i in range(2, n + 1):
        if table[i - 1, 0] == 0.0:
            table[i - 1, 0] = eps
        for j in range(width - 1):
            table[i, j] = (table[i - 1, 0] * table[i - 2, j + 1] - table[i - 2, 0] * table[i - 1, j + 1]) / table[
                i - 1, 0
            ]


def routh_first_column(coeffs) -> np.ndarray:
    return routh_table(coeffs)[:, 0]


def rhp_roots_by_routh(coeffs) -> int:
    """Number of right-half-plane roots: sign changes in the Routh first column."""
    col = routh_first_column(coeffs)
    signs = np.sign(col[col != 0])
    return int(np.sum(signs[1:] != signs[:-1]))


def ki_bound(M: float, b: float, kp: float, kd: float) -> float:
    """The Routh upper bound on Ki: (b + Kd) Kp / M."""
    return (b + kd) * kp / M


class RootLocus(NamedTuple):
    gains: np.ndarray  # (k,) values of Ki
    roots: np.ndarray  # (k, 3) closed-loop poles for each Ki
    poles: np.ndarray  # (3,) closed-loop poles at the current Ki
    ki_crossing: float | None  # smallest Ki with a pole in the right half-plane


def loop_transfer_ki(M: float, b: float, kp: float, kd: float) -> control.TransferFunction:
    """L(s) with 1 + Ki L(s) = 0 equal to Eq. 11.30: 1 / (M s^3 + (b + Kd) s^2 + Kp s)."""
    return control.tf([1.0], [M, b + kd, kp, 0.0])


def root_locus_ki(
    M: float, b: float, kp: float, kd: float, ki: float, ki_max: float | None = None, n: int = 600
) -> RootLocus:
    """The locus of Eq. 11.30's roots as Ki goes from 0 to ki_max (python-control)."""
    bound = ki_bound(M, b, kp, kd)
    top = ki_max if ki_max is not None else max(2.0 * bound, 1.5 * ki, 1.0)
    gains = np.linspace(0.0, top, n)
    rl = control.root_locus_map(loop_transfer_ki(M, b, kp, kd), gains)
    roots = np.asarray(rl.loci, dtype=complex)  # (k, 3)
    # at Ki = 0 the loci start on the open-loop poles; a double pole there (critical
    # damping) comes back split by round-off, so take the open-loop poles themselves
    roots[gains == 0.0] = np.sort_complex(np.roots([M, b + kd, kp, 0.0]))
    unstable = np.max(roots.real, axis=1) > 0.0
    crossing = None
    if unstable.any():
        i = int(np.argmax(unstable))
        if i > 0:  # interpolate the max real part to zero between gains i-1 and i
            r0, r1 = np.max(roots[i - 1].real), np.max(roots[i].real)
            crossing = float(gains[i - 1] + (gains[i] - gains[i - 1]) * (-r0) / (r1 - r0))
        else:
            crossing = 0.0
    poles = np.roots(pid_characteristic(M, b, kp, kd, ki))
    return RootLocus(gains, roots, poles, crossing)
