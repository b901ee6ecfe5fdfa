"""The 3D view of one tab: the lesson's robot, its desired configuration as a ghost, a trail.

The URDF is loaded with yourdfpy (package:// mesh paths resolved by the robot registry)
and drawn with viser.extras.ViserUrdf, twice: the robot, and a translucent green ghost
at q_d. Poses are set straight from the joint angles: each moving joint frame gets
origin * exp(axis q) as one quaternion (no scene-graph forward kinematics per frame),
so drawing a UR5 at 30 Hz costs a few dozen small messages.

In the light mode (`lab serve --lite`) the meshes are simplified by vertex clustering:
software WebGL (a laptop without a GPU, the test browser) renders them several times
faster.
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
import trimesh
import viser
import yourdfpy
from viser.extras import ViserUrdf

from lab.robots import Robot

GHOST_RGBA = (0.2, 0.75, 0.35, 0.3)  # the desired configuration q_d
SKIP_ANGLE = 1e-4  # [rad] a joint that moved less than this since it was last drawn is not resent
GHOST_PERIOD = 1.0 / 15.0  # [s] the ghost follows a moving q_d at 15 Hz (the robot: every frame)
TRAIL_RGB = (230, 90, 20)
TRAIL_POINTS = 600  # end-effector positions kept (sampled at 15 Hz: the last 40 s)
TRAIL_SAMPLE_PERIOD = 1.0 / 15.0  # [s]
LITE_CELLS = 60  # vertex-clustering grid: cells along the robot's largest extent

_load_lock = threading.Lock()


def _cluster(mesh: trimesh.Trimesh, cell: float) -> trimesh.Trimesh:
    """A low-poly copy: vertices snapped to a grid of `cell` [m] and merged; colour kept."""
    if len(mesh.faces) < 2000:  # primitives (boxes, cylinders) are already light
        return mesh
    keys = np.floor(mesh.vertices / cell).astype(np.int64)
    _, first, inverse = np.unique(keys, axis=0, return_index=True, return_inverse=True)
    inverse = inverse.ravel()
    sums = np.zeros((first.size, 3))
    np.add.at(sums, inverse, mesh.vertices)
    vertices = sums / np.bincount(inverse, minlength=first.size)[:, None]
    faces = inverse[mesh.faces]
    keep = (faces[:, 0] != faces[:, 1]) & (faces[:, 1] != faces[:, 2]) & (faces[:, 0] != faces[:, 2])
    faces = faces[keep]
    _, unique_rows = np.unique(np.sort(faces, axis=1), axis=0, return_index=True)
    faces = faces[np.sort(unique_rows)]  # one copy of each face, orientation kept
    if len(faces) < 4:
        return mesh
    color = _main_color(mesh)
    low = trimesh.Trimesh(vertices, faces, process=False)
    low.visual = trimesh.visual.ColorVisuals(low, face_colors=np.tile(color, (len(faces), 1)))
    return low


def _main_color(mesh: trimesh.Trimesh) -> np.ndarray:
    try:
        visual = mesh.visual
        if isinstance(visual, trimesh.visual.TextureVisuals):
            visual = visual.to_color()
        fc = np.asarray(visual.face_colors)
        if fc.size:
            return np.median(fc, axis=0).astype(np.uint8)
    except (AttributeError, ValueError, TypeError):  # a visual trimesh cannot turn into colours
        pass
    return np.array([180, 180, 190, 255], dtype=np.uint8)


_urdf_cache: dict[tuple[str, bool], yourdfpy.URDF] = {}


def load_urdf(robot: Robot, lite: bool = False) -> yourdfpy.URDF:
    """The robot's URDF with its visual meshes (cached per robot; shared read-only by tabs)."""
    key = (str(robot.urdf_path), lite)
    with _load_lock:
        urdf = _urdf_cache.get(key)
        if urdf is None:
            urdf = yourdfpy.URDF.load(
                str(robot.urdf_path),
                build_scene_graph=True,
                load_meshes=True,
                build_collision_scene_graph=False,
                load_collision_meshes=False,
                filename_handler=lambda fname: robot.resolve_mesh(fname),
            )
            if lite and urdf.scene is not None:
                extent = float(np.max(urdf.scene.extents)) if len(urdf.scene.geometry) else 1.0
                cell = max(extent / LITE_CELLS, 1e-4)
                for name, mesh in list(urdf.scene.geometry.items()):
                    if isinstance(mesh, trimesh.Trimesh):
                        urdf.scene.geometry[name] = _cluster(mesh, cell)
            _urdf_cache[key] = urdf
        return urdf


def _quat_from_matrix(R: np.ndarray) -> np.ndarray:
    return viser.transforms.SO3.from_matrix(R).wxyz


def _quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ]
    )


@dataclass
class _JointPose:
    """How one URDF joint frame moves: T_parent_child = origin * motion(q)."""

    frame: viser.SceneNodeHandle
    kind: str  # "revolute" | "prismatic" | "fixed"
    q_index: int | None  # index into the lab's joint vector (None: fixed or locked)
    q_fixed: float  # value for locked joints (and mimic offsets)
    multiplier: float
    origin_wxyz: np.ndarray  # (4,)
    origin_pos: np.ndarray  # (3,)
    origin_R: np.ndarray  # (3, 3)
    axis: np.ndarray  # (3,) unit
    sent: float = math.nan  # the joint value last drawn

    def pose(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        angle = self.q_fixed if self.q_index is None else self.multiplier * float(q[self.q_index]) + self.q_fixed
        if self.kind == "revolute":
            h = 0.5 * angle
            turn = np.concatenate([[math.cos(h)], math.sin(h) * self.axis])
            return _quat_mul(self.origin_wxyz, turn), self.origin_pos
        if self.kind == "prismatic":
            return self.origin_wxyz, self.origin_pos + self.origin_R @ (self.axis * angle)
        return self.origin_wxyz, self.origin_pos


class _UrdfPoser:
    """Sets the joint frames of one ViserUrdf from the lab's joint vector."""

    def __init__(self, vis: ViserUrdf, urdf: yourdfpy.URDF, robot: Robot) -> None:
        frames = getattr(vis, "_joint_frames", None)
        joints = getattr(vis, "_joint_map_values", None)
        self._vis, self._urdf = vis, urdf
        self._fallback = frames is None or joints is None or len(frames) != len(joints)
        self._moving: list[_JointPose] = []
        self._all: list[_JointPose] = []
        names = robot.joint_names
        if self._fallback:
            self._cfg_names = list(urdf.actuated_joint_names)
            return
        for frame, joint in zip(frames, joints):
            origin = np.eye(4) if joint.origin is None else np.asarray(joint.origin, dtype=float)
            kind = {"revolute": "revolute", "continuous": "revolute", "prismatic": "prismatic"}.get(joint.type, "fixed")
            source, mult, offset = joint.name, 1.0, 0.0
            if joint.mimic is not None:
                source, mult, offset = joint.mimic.joint, joint.mimic.multiplier, joint.mimic.offset
            q_index = names.index(source) if source in names else None
            q_fixed = offset
            if q_index is None and kind != "fixed":
                q_fixed = mult * robot.locked.get(source, 0.0) + offset  # a locked joint
                mult = 0.0
            axis = np.asarray(joint.axis if joint.axis is not None else [1.0, 0.0, 0.0], dtype=float)
            axis = axis / (np.linalg.norm(axis) or 1.0)
            jp = _JointPose(
                frame,
                kind,
                q_index,
                q_fixed,
                mult,
                _quat_from_matrix(origin[:3, :3]),
                origin[:3, 3].copy(),
                origin[:3, :3].copy(),
                axis,
            )
            self._all.append(jp)
            if kind != "fixed" and q_index is not None:
                self._moving.append(jp)

    def set_all(self, q: np.ndarray) -> None:
        if self._fallback:
            return self._set_cfg(q)
        for jp in self._all:
            jp.frame.wxyz, jp.frame.position = jp.pose(q)
            jp.sent = float(q[jp.q_index]) if jp.q_index is not None else math.nan

    def set(self, q: np.ndarray) -> None:
        if self._fallback:
            return self._set_cfg(q)
        for jp in self._moving:
            angle = float(q[jp.q_index])
            if abs(angle - jp.sent) < SKIP_ANGLE:
                continue  # this joint has not moved visibly: no message
            jp.sent = angle
            wxyz, pos = jp.pose(q)
            jp.frame.wxyz = wxyz
            if jp.kind == "prismatic":
                jp.frame.position = pos

    def _set_cfg(self, q: np.ndarray) -> None:  # pragma: no cover - only if ViserUrdf changes
        self._vis.update_cfg(np.asarray(q, dtype=float)[: len(self._cfg_names)])


class RobotView:
    """The robot, its ghost at q_d and (several joints) the end-effector trail, in one tab."""

    def __init__(self, client: viser.ClientHandle, robot: Robot, lite: bool = False, prefix: str = "/lab") -> None:
        """`prefix`: a scene path of its own (a new one per view: a name viser has just
        removed is not reused)."""
        self.client, self.robot, self.prefix = client, robot, prefix
        urdf = load_urdf(robot, lite)
        scene = client.scene
        self.root = scene.add_frame(f"{prefix}/robot", show_axes=False)
        self.ghost_root = scene.add_frame(f"{prefix}/ghost", show_axes=False)
        with _load_lock:  # ViserUrdf reads the shared URDF's scene graph
            self._vis = ViserUrdf(client, urdf, root_node_name=f"{prefix}/robot")
            self._ghost = ViserUrdf(client, urdf, root_node_name=f"{prefix}/ghost", mesh_color_override=GHOST_RGBA)
        for mesh in getattr(self._ghost, "_meshes", []):  # the ghost shows the moving links only
            if mesh.name.rsplit("/", 1)[0] == f"{prefix}/ghost/visual":  # fixed to the world: the stand
                mesh.visible = False
        self._pose = _UrdfPoser(self._vis, urdf, robot)
        self._ghost_pose = _UrdfPoser(self._ghost, urdf, robot)
        q0 = np.asarray(robot.q_home, dtype=float)
        self._pose.set_all(q0)
        self._ghost_pose.set_all(q0)
        self._last_q_des: np.ndarray | None = None
        self._ghost_due = 0.0
        self._trail_due = 0.0
        # the end-effector trail (several joints): pinocchio FK on our own data
        self.multi = robot.nv > 1
        self._data = robot.model.createData()
        self._ee = robot.model.getFrameId(robot.ee_frame)
        self._trail: deque[np.ndarray] = deque(maxlen=TRAIL_POINTS)
        self._trail_handle = None
        self._trail_drawn = 0
        self._run_id: int | None = None
        has_meshes = urdf.scene is not None and len(urdf.scene.geometry)
        bounds = urdf.scene.bounds if has_meshes else np.array([[-0.5] * 3, [0.5] * 3])
        self.bounds = np.asarray(bounds, dtype=float)
        self._floor = scene.add_grid(
            f"{prefix}/grid",
            width=4.0,
            height=4.0,
            cell_size=0.1,
            section_size=0.5,
            position=(0.0, 0.0, float(min(self.bounds[0, 2], 0.0)) - 1e-3),
        )

    def place_camera(self) -> None:
        """Look at the robot from the front (-y), a little from above."""
        lo, hi = self.bounds
        if self.multi:  # the sphere the arm can reach, seen from the front
            r = max(self._reach(), 0.3)
            center = r * np.array([0.2, 0.0, 0.15])
            pos = center + r * np.array([0.8, -2.4, 0.9])
        else:  # one link turning in the x-z plane about the origin: the circle it sweeps
            link = max(float(np.max(np.abs(hi[:1]))), float(np.max(np.abs(lo[:1]))), 0.1)
            center = np.array([0.0, 0.0, -0.1 * link])
            pos = center + link * np.array([1.0, -3.6, 1.2])
        cam = self.client.camera
        cam.up_direction = (0.0, 0.0, 1.0)
        cam.position = tuple(pos)
        cam.look_at = tuple(center)

    def _reach(self) -> float:
        lo, hi = self.bounds
        return float(np.max(np.maximum(np.abs(lo), np.abs(hi))))

    def show(self, q: np.ndarray, q_des: np.ndarray, run_id: int, moving: bool) -> None:
        """Draw the robot at q and the ghost at q_d; extend the trail while the run moves."""
        q = np.asarray(q, dtype=float)
        if not np.all(np.isfinite(q)):
            return  # keep the last sane pose
        self._pose.set(q)
        q_des = np.asarray(q_des, dtype=float)
        now = time.perf_counter()
        moved = self._last_q_des is None or (
            now >= self._ghost_due and not np.allclose(q_des, self._last_q_des, atol=1e-6)
        )
        if moved and np.all(np.isfinite(q_des)):
            self._ghost_pose.set(q_des)
            self._last_q_des = q_des.copy()
            self._ghost_due = now + GHOST_PERIOD
        if self.multi:
            if run_id != self._run_id:
                self._trail.clear()
                self._run_id = run_id
            if (moving and now >= self._trail_due) or not self._trail:
                pin.framesForwardKinematics(self.robot.model, self._data, q)
                self._trail.append(self._data.oMf[self._ee].translation.copy())
                self._trail_due = now + TRAIL_SAMPLE_PERIOD

    def draw_trail(self) -> None:
        """Send the trail (a few times a second: it is the heaviest message)."""
        if not self.multi or len(self._trail) == self._trail_drawn:
            return
        self._trail_drawn = len(self._trail)
        if len(self._trail) < 2:
            if self._trail_handle is not None:
                self._trail_handle.remove()
                self._trail_handle = None
            return
        pts = np.asarray(self._trail, dtype=np.float64)  # (N, 3)
        # one polyline node, replaced on each update (12 bytes a point: cheap to resend)
        self._trail_handle = self.client.scene.add_spline_catmull_rom(
            f"{self.prefix}/trail",
            pts,
            curve_type="centripetal",
            tension=0.0,
            thickness=3.0,
            thickness_units="screen",
            color=TRAIL_RGB,
            segments=max(1, len(pts) - 1),
        )

    def clear_trail(self) -> None:
        self._trail.clear()
        self._trail_drawn = -1

    @property
    def robot_visible(self) -> bool:
        return self.root.visible

    @robot_visible.setter
    def robot_visible(self, visible: bool) -> None:
        self.root.visible = visible
        self.ghost_root.visible = visible and self.ghost_wanted

    ghost_wanted = True

    def show_ghost(self, wanted: bool) -> None:
        """The ghost shows q_d; a task-space controller has none (its q_d is only logged)."""
        self.ghost_wanted = wanted
        self.ghost_root.visible = wanted and self.root.visible

    def remove(self) -> None:
        # removing a frame removes everything under it (ViserUrdf's frames and meshes)
        for handle in (self._trail_handle, self._floor, self.root, self.ghost_root):
            if handle is not None:
                handle.remove()


class TargetView:
    """The hand's target in task-space lessons: a frame at X_sd(t) and a gizmo to drag it.

    While nobody drags it, the gizmo follows the lesson's reference; dragging calls
    `on_move(position, wxyz)` (the session moves the target), and from then on the
    target stays where the student left it.
    """

    def __init__(self, client: viser.ClientHandle, prefix: str, on_move, scale: float = 0.18) -> None:
        self.client = client
        self.frame = client.scene.add_frame(f"{prefix}/target", axes_length=0.6 * scale, axes_radius=0.04 * scale)
        self.gizmo = client.scene.add_transform_controls(
            f"{prefix}/target_gizmo", scale=scale, depth_test=False, opacity=0.8
        )
        self.dragging = False
        self._due = 0.0
        self._on_move = on_move

        @self.gizmo.on_update
        def _(event) -> None:
            self.dragging = event.phase != "end"
            if event.client is None:
                return  # our own pose update
            self.frame.position, self.frame.wxyz = self.gizmo.position, self.gizmo.wxyz
            self._on_move(np.asarray(self.gizmo.position), np.asarray(self.gizmo.wxyz))

    def show(self, X_sd) -> None:
        """Put the frame and the gizmo at the desired pose (15 Hz; never under the student's hand)."""
        now = time.perf_counter()
        if self.dragging or now < self._due or X_sd is None:
            return
        self._due = now + GHOST_PERIOD
        wxyz = _quat_from_matrix(np.asarray(X_sd.rotation))
        pos = np.asarray(X_sd.translation, dtype=float)
        self.frame.position, self.frame.wxyz = pos, wxyz
        self.gizmo.position, self.gizmo.wxyz = pos, wxyz

    def remove(self) -> None:
        self.frame.remove()
        self.gizmo.remove()
