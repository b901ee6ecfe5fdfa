"""SE(3) helpers and the desired end-effector motions of task-space control (section 11.4.3).

Twist order. The book writes a twist as V = (omega, v): angular part first. pinocchio's
`Motion` stores (v, omega): linear part first. Everything this module hands out or takes
as a plain 6-vector is in the BOOK's order (omega, v) [rad/s, m/s]; `to_pin` / `to_book`
convert, and pinocchio objects (SE3, Motion, log6, exp6, SE3.action) are used for the maths.

An SE(3) reference is a callable `ref(t) -> SE3Reference(X, V, Vdot)`:
- X = X_sd: the desired pose of the end-effector frame {d} in the space frame {s};
- V = V_d: the desired body twist, expressed in {d}: [V_d] = X_sd^-1 Xdot_sd (book order);
- Vdot = Vdot_d: its time derivative (book order) [rad/s^2, m/s^2].
References here: `FixedTarget` (a pose the browser's gizmo may move), `ScrewMotion` (a
straight-line screw motion between two poses with quintic time scaling, Chapter 9) and
`Circle` (the position on a circle in a plane, the orientation fixed).

`pose_errors` measures a run against a reference: the position error [m] and the rotation
error, the angle of log3(R_sb^T R_sd) [rad]. `reach_notice` says when a target lies
beyond the arm's reach.
"""

from __future__ import annotations

import math
from typing import NamedTuple, Protocol

import numpy as np
import pinocchio as pin

from lab.exceptions import ConfigError

# book (omega, v) <-> pinocchio (v, omega): the same permutation both ways
_SWAP = np.array([3, 4, 5, 0, 1, 2])


def to_pin(V) -> np.ndarray:
    """A 6-vector in the book's order (omega, v) -> pinocchio's order (v, omega)."""
    return np.asarray(V, dtype=float)[_SWAP]


def to_book(v) -> np.ndarray:
    """A 6-vector in pinocchio's order (v, omega) -> the book's order (omega, v)."""
    return np.asarray(v, dtype=float)[_SWAP]


def twist(V) -> pin.Motion:
    """A book-order twist (omega, v) as a pinocchio Motion."""
    V = np.asarray(V, dtype=float)
    return pin.Motion(V[3:], V[:3])


def adjoint(X: pin.SE3) -> np.ndarray:
    """[Ad_X] (6, 6) acting on book-order twists: Ad_X V = (R w, p x R w + R v)."""
    return X.action[np.ix_(_SWAP, _SWAP)]


def log6(X: pin.SE3) -> np.ndarray:
    """The twist S (book order) with exp([S]) = X, from pin.log6."""
    return to_book(pin.log6(X).vector)


def exp6(S) -> pin.SE3:
    """exp([S]) of a book-order twist S, from pin.exp6."""
    return pin.exp6(twist(S))


def pose(position, rpy=(0.0, 0.0, 0.0)) -> pin.SE3:
    """An SE(3) pose from a position [m] and roll-pitch-yaw angles [rad] (R = Rz(y) Ry(p) Rx(r))."""
    p = np.asarray(position, dtype=float).reshape(3)
    r = np.asarray(rpy, dtype=float).reshape(3)
    if not (np.all(np.isfinite(p)) and np.all(np.isfinite(r))):
        raise ConfigError(f"pose: position and rpy must be finite, got {p.tolist()} and {r.tolist()}")
    return pin.SE3(pin.rpy.rpyToMatrix(r), p)


def rotation_error(R_sb: np.ndarray, R_sd: np.ndarray) -> float:
    """The angle of log3(R_sb^T R_sd) [rad]: how far {b} must turn to line up with {d}."""
    return float(np.linalg.norm(pin.log3(R_sb.T @ R_sd)))


class SE3Reference(NamedTuple):
    """The desired end-effector motion at time t."""

    X: pin.SE3  # X_sd
    V: np.ndarray  # (6,) V_d, body twist in {d}, book order (omega, v) [rad/s, m/s]
    Vdot: np.ndarray  # (6,) dV_d/dt, book order [rad/s^2, m/s^2]


class SE3Trajectory(Protocol):
    """What the task-space controller and the IK route need from an SE(3) reference."""

    moving: bool
    duration: float  # [s] after this the reference holds X_end

    @property
    def X_end(self) -> pin.SE3: ...

    def __call__(self, t: float) -> SE3Reference: ...


_ZERO6 = np.zeros(6)


def _as_se3(X, what: str) -> pin.SE3:
    if not isinstance(X, pin.SE3):
        raise ConfigError(f"{what}: must be a pinocchio SE3, got {type(X).__name__}")
    if not (np.all(np.isfinite(X.homogeneous))):
        raise ConfigError(f"{what}: the pose must be finite")
    return pin.SE3(X)  # own copy


class FixedTarget:
    """A constant desired pose X_sd (V_d = Vdot_d = 0). `set_target` moves it live."""

    moving = False
    duration = 0.0

    def __init__(self, X_sd: pin.SE3) -> None:
        self.set_target(X_sd)

    def set_target(self, X_sd: pin.SE3) -> None:
        self._ref = SE3Reference(_as_se3(X_sd, "target"), _ZERO6, _ZERO6)

    @property
    def X_end(self) -> pin.SE3:
        return self._ref.X

    def __call__(self, t: float) -> SE3Reference:
        return self._ref


class ScrewMotion:
    """X(t) = X_start exp([S] s(t)), S = log(X_start^-1 X_end), s quintic from 0 to 1 over T.

    The straight-line motion in SE(3) (a constant screw): V_d = S sdot, Vdot_d = S sddot in
    {d}, because X^-1 Xdot = [S] sdot along the path. Before t0 it holds X_start, after
    t0 + T it holds X_end.
    """

    moving = True

    def __init__(self, X_start: pin.SE3, X_end: pin.SE3, T: float, t0: float = 0.0) -> None:
        if not (math.isfinite(T) and T > 0):
            raise ConfigError(f"reference.T: the move time must be positive [s], got {T}")
        if not (math.isfinite(t0) and t0 >= 0):
            raise ConfigError(f"reference.t0: the start time must be >= 0 [s], got {t0}")
        self.X_start = _as_se3(X_start, "reference.start")
        self._X_end = _as_se3(X_end, "reference.end")
        self.S = log6(self.X_start.actInv(self._X_end))  # (6,) book order
        self._S_motion = twist(self.S)
        self.T, self.t0 = float(T), float(t0)
        self.duration = self.t0 + self.T
        self._start = SE3Reference(self.X_start, _ZERO6, _ZERO6)
        self._end = SE3Reference(self._X_end, _ZERO6, _ZERO6)

    @property
    def X_end(self) -> pin.SE3:
        return self._X_end

    def __call__(self, t: float) -> SE3Reference:
        tau = (t - self.t0) / self.T
        if tau <= 0.0:
            return self._start
        if tau >= 1.0:
            return self._end
        t2 = tau * tau
        s = t2 * tau * (10.0 - 15.0 * tau + 6.0 * t2)
        sd = 30.0 * t2 * (1.0 - 2.0 * tau + t2) / self.T
        sdd = 60.0 * tau * (1.0 - 3.0 * tau + 2.0 * t2) / (self.T * self.T)
        X = self.X_start * pin.exp6(self._S_motion * s)
        return SE3Reference(X, self.S * sd, self.S * sdd)


class Circle:
    """Position on a circle in a plane, orientation fixed at R:

        p(t) = c + r (cos phi(t) u + sin phi(t) w),  phi = 2 pi f g(t) + phase

    with n the plane's normal, u the world x axis projected on the plane (the world y axis
    when n is along x) and w = n x u. With `ramp` > 0 the speed rises smoothly from zero
    over the first `ramp` seconds (g' goes 0 -> 1 by the quintic s, so the acceleration is
    continuous); after that g(t) = t - ramp / 2. The body twist in {d} has no angular part:
    V_d = (0, R^T pdot), Vdot_d = (0, R^T pddot).
    """

    moving = True

    def __init__(
        self,
        center,
        radius: float,
        rotation=None,
        normal=(0.0, 0.0, 1.0),
        frequency: float = 0.25,
        phase: float = 0.0,
        ramp: float = 0.5,
        turns: float | None = None,
    ) -> None:
        self.c = np.asarray(center, dtype=float).reshape(3)
        n = np.asarray(normal, dtype=float).reshape(3)
        if not (np.all(np.isfinite(self.c)) and np.all(np.isfinite(n)) and np.linalg.norm(n) > 1e-9):
            raise ConfigError("reference.normal: must be a finite, non-zero 3-vector; center finite")
        if not (math.isfinite(radius) and radius > 0):
            raise ConfigError(f"reference.radius: must be positive [m], got {radius}")
        if not (math.isfinite(frequency) and frequency > 0):
            raise ConfigError(f"reference.frequency: must be positive [Hz], got {frequency}")
        if not (math.isfinite(ramp) and ramp >= 0):
            raise ConfigError(f"reference.ramp: must be >= 0 [s], got {ramp}")
        n = n / np.linalg.norm(n)
        x = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        u = x - (x @ n) * n
        self.n, self.u = n, u / np.linalg.norm(u)
        self.w = np.cross(self.n, self.u)
        self.R = np.eye(3) if rotation is None else np.asarray(rotation, dtype=float).reshape(3, 3)
        if not np.allclose(self.R.T @ self.R, np.eye(3), atol=1e-6) or np.linalg.det(self.R) < 0:
            raise ConfigError("reference.rotation: must be a rotation matrix")
        self.radius, self.omega = float(radius), 2.0 * math.pi * float(frequency)
        self.phase, self.ramp = float(phase), float(ramp)
        # one turn after the ramp by default; the reference keeps turning after `duration`
        self.duration = self.ramp + (1.0 if turns is None else float(turns)) / float(frequency)
        self._RT = self.R.T.copy()

    @classmethod
    def through_start(cls, X_start: pin.SE3, radius: float, normal=(0.0, 0.0, 1.0), **kw) -> Circle:
        """The circle that starts (phase 0) at X_start's position, with X_start's orientation."""
        probe = cls(np.zeros(3), radius, X_start.rotation, normal, **kw)
        return cls(X_start.translation - radius * probe.u, radius, X_start.rotation, normal, **kw)

    @property
    def X_end(self) -> pin.SE3:
        return self(self.duration).X

    @property
    def X_start(self) -> pin.SE3:
        return self(0.0).X

    def _g(self, t: float) -> tuple[float, float, float]:
        """(g, g', g'') of the time warp that ramps the speed up."""
        if t >= self.ramp:
            return t - 0.5 * self.ramp, 1.0, 0.0
        if t <= 0.0:
            return 0.0, 0.0, 0.0
        T = self.ramp
        tau = t / T
        t2 = tau * tau
        g = T * t2 * t2 * (2.5 - 3.0 * tau + t2)
        gd = t2 * tau * (10.0 - 15.0 * tau + 6.0 * t2)
        gdd = 30.0 * t2 * (1.0 - 2.0 * tau + t2) / T
        return g, gd, gdd

    def __call__(self, t: float) -> SE3Reference:
        g, gd, gdd = self._g(t)
        phi = self.omega * g + self.phase
        phid, phidd = self.omega * gd, self.omega * gdd
        c, s = math.cos(phi), math.sin(phi)
        radial = c * self.u + s * self.w  # (3,)
        tangent = -s * self.u + c * self.w
        p = self.c + self.radius * radial
        pd = self.radius * phid * tangent
        pdd = self.radius * (phidd * tangent - phid * phid * radial)
        V = np.zeros(6)
        Vdot = np.zeros(6)
        V[3:] = self._RT @ pd
        Vdot[3:] = self._RT @ pdd
        return SE3Reference(pin.SE3(self.R, p), V, Vdot)


SE3_REFERENCE_TYPES = ("se3_fixed", "se3_screw", "se3_circle")


def build_reference(
    kind: str,
    X_start: pin.SE3,
    *,
    position=None,
    rpy=None,
    T: float = 2.0,
    t0: float = 0.0,
    radius: float = 0.1,
    normal=(0.0, 0.0, 1.0),
    frequency: float = 0.25,
    ramp: float = 0.5,
    center=None,
) -> FixedTarget | ScrewMotion | Circle:
    """An SE(3) reference from lesson fields; X_start is the hand's pose at the initial q.

    se3_fixed: hold (position, rpy); se3_screw: a screw motion from X_start to (position, rpy)
    over T from t0; se3_circle: a circle of `radius` about `normal` at `frequency`, through
    the start position unless `center` is given. rpy defaults to X_start's orientation.
    """
    if kind not in SE3_REFERENCE_TYPES:
        raise ConfigError(f"reference.type: allowed {', '.join(SE3_REFERENCE_TYPES)}; got {kind!r}")
    R = X_start.rotation if rpy is None else pose(np.zeros(3), rpy).rotation
    if kind == "se3_circle":
        if center is None:
            return Circle.through_start(pin.SE3(R, X_start.translation), radius, normal, frequency=frequency, ramp=ramp)
        return Circle(center, radius, R, normal, frequency=frequency, ramp=ramp)
    if position is None:
        raise ConfigError(f"reference.position: a {kind} reference needs a target position [m]")
    target = pin.SE3(R, pose(position).translation)
    if kind == "se3_fixed":
        return FixedTarget(target)
    return ScrewMotion(X_start, target, T, t0)


# --- kinematics of a model ---------------------------------------------------------------


def frame_id(model: pin.Model, frame: int | str) -> int:
    """A frame's id from its id or name (ConfigError naming the frames if unknown)."""
    if isinstance(frame, str):
        if not model.existFrame(frame):
            raise ConfigError(f"ee_frame: {frame!r} is not a frame of the robot")
        return model.getFrameId(frame)
    fid = int(frame)
    if not 0 <= fid < model.nframes:
        raise ConfigError(f"ee_frame: frame id {fid} is not in [0, {model.nframes})")
    return fid


def frame_pose(model: pin.Model, data: pin.Data, q: np.ndarray, fid: int) -> pin.SE3:
    """X_sb = T(q): the pose of frame `fid` at q (a copy)."""
    pin.forwardKinematics(model, data, q)
    return pin.SE3(pin.updateFramePlacement(model, data, fid))


def _chain(model: pin.Model, fid: int) -> list[int]:
    """The joints from the root to the frame's parent joint, root first."""
    j = model.frames[fid].parentJoint
    chain = []
    while j > 0:
        chain.append(j)
        j = model.parents[j]
    return chain[::-1]


def reach(model: pin.Model, fid: int) -> tuple[np.ndarray, float] | None:
    """(base point [m], reach [m]): an upper bound on how far frame `fid` gets from the
    origin of the first joint, the sum of the lengths of the fixed links in between
    (triangle inequality). None when a prismatic joint makes the reach unbounded by links."""
    chain = _chain(model, fid)
    if not chain or any(model.joints[j].shortname().removeprefix("JointModel").startswith("P") for j in chain):
        return None
    base = model.jointPlacements[chain[0]]  # chain[0] hangs from the fixed world
    length = sum(float(np.linalg.norm(model.jointPlacements[j].translation)) for j in chain[1:])
    length += float(np.linalg.norm(model.frames[fid].placement.translation))
    return base.translation.copy(), length


def reach_notice(model: pin.Model, fid: int, poses) -> str | None:
    """'target 1.30 m from the base is out of reach (...)' for the farthest pose beyond reach, else None."""
    r = reach(model, fid)
    if r is None:
        return None
    base, length = r
    far = max((float(np.linalg.norm(X.translation - base)) for X in poses), default=0.0)
    if far > length:
        return f"target {far:.2f} m from the base is out of reach (the arm reaches at most {length:.2f} m)"
    return None


def sample_poses(ref: SE3Trajectory, n: int = 24) -> list[pin.SE3]:
    """Poses of a reference at n times over [0, duration] (the reach check's samples)."""
    if not ref.moving or ref.duration <= 0:
        return [ref(0.0).X]
    return [ref(ref.duration * i / (n - 1)).X for i in range(n)]


# --- metrics ---------------------------------------------------------------------------


class PoseErrors(NamedTuple):
    """Pose error of a run against its SE(3) reference."""

    position_final: float  # |p_sd - p_sb| at the last sample [m]
    position_rms: float  # [m]
    position_max: float  # [m]
    rotation_final: float  # angle of log3(R_sb^T R_sd) at the last sample [rad]
    rotation_rms: float  # [rad]
    rotation_max: float  # [rad]

    def as_metrics(self) -> dict[str, float]:
        """Metric names for a run's JSON: position_error_final, rotation_error_rms, ..."""
        out = {}
        for key, value in self._asdict().items():
            kind, stat = key.split("_")
            out[f"{kind}_error_{stat}"] = float(value)
        return out


def pose_error_samples(
    log, ref: SE3Trajectory, model: pin.Model, frame: int | str, idx=None, data: pin.Data | None = None
) -> np.ndarray:
    """(len(idx), 2): |p_d - p| [m] and the rotation error angle [rad] at log rows `idx`
    (default: every row). A row whose q is not finite stays NaN."""
    fid = frame_id(model, frame)
    data = data if data is not None else model.createData()
    idx = np.arange(log.t.size) if idx is None else np.asarray(idx)
    out = np.full((idx.size, 2), np.nan)
    for i, k in enumerate(idx):
        q = np.asarray(log.q[k], dtype=float)
        if not np.all(np.isfinite(q)):
            continue
        pin.forwardKinematics(model, data, q)
        X_sb = pin.updateFramePlacement(model, data, fid)
        X_sd = ref(float(log.t[k])).X
        out[i] = (np.linalg.norm(X_sd.translation - X_sb.translation), rotation_error(X_sb.rotation, X_sd.rotation))
    return out


def pose_errors(log, ref: SE3Trajectory, model: pin.Model, frame: int | str) -> PoseErrors | None:
    """Position and rotation error of the frame along a run log (lab.sim.RunLog: .t, .q).

    Kinematics only: `model` may be the plant's or the controller's (model error changes
    inertias, not link lengths). None for an empty log.
    """
    if log.t.size == 0:
        return None
    pos, rot = pose_error_samples(log, ref, model, frame).T
    return PoseErrors(
        float(pos[-1]),
        float(np.sqrt(np.mean(pos**2))),
        float(pos.max()),
        float(rot[-1]),
        float(np.sqrt(np.mean(rot**2))),
        float(rot.max()),
    )
