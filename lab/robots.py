"""Robot registry: a name (or a URDF path) -> a pinocchio model and the URDF to draw.

Registry names live in robots/registry.toml: URDFs written for the lab (single_joint,
planar_2r) and arms from example-robot-data (ur5, panda, double_pendulum). A lesson may
instead name a URDF file of its own.
"""

from __future__ import annotations

import functools
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin

from lab.exceptions import RobotLoadError
from lab.paths import robots_dir


@dataclass(frozen=True)
class Robot:
    """A loaded robot: its dynamics model and where its URDF and meshes are."""

    name: str
    model: pin.Model  # the full dynamics model, gravity (0, 0, -9.81)
    urdf_path: Path
    package_dirs: tuple[Path, ...]  # roots that `package://` mesh paths resolve against
    ee_frame: str
    q_home: np.ndarray  # (nq,) a sensible starting configuration [rad]
    locked: dict[str, float] = field(default_factory=dict)  # joints held fixed
    description: str = ""

    @property
    def nv(self) -> int:
        return self.model.nv

    @property
    def joint_names(self) -> list[str]:
        return [self.model.names[i] for i in range(1, self.model.njoints)]

    def resolve_mesh(self, filename: str) -> str:
        """Turn a URDF mesh path (`package://...` or relative) into a file path."""
        if filename.startswith("package://"):
            rest = filename[len("package://") :]
            for root in self.package_dirs:
                for candidate in (root / rest, root / rest.split("/", 1)[-1]):
                    if candidate.exists():
                        return str(candidate)
            return str(self.package_dirs[0] / rest) if self.package_dirs else rest
        path = Path(filename)
        return str(path if path.is_absolute() else self.urdf_path.parent / path)


@functools.cache
def registry() -> dict[str, dict]:
    """The robots the lab knows by name, read from robots/registry.toml."""
    with open(robots_dir() / "registry.toml", "rb") as f:
        return tomllib.load(f)


def robot_names() -> list[str]:
    return list(registry())


def _erd_paths(loader_name: str) -> tuple[Path, tuple[Path, ...]]:
    try:
        from example_robot_data import robots_loader
    except ImportError as exc:  # pragma: no cover - a broken install
        raise RobotLoadError(
            "robot: example-robot-data-loaders is not installed (pip install example-robot-data-loaders)"
        ) from exc
    loader = robots_loader.ROBOTS[loader_name]
    root = Path(robots_loader.getModelPath(loader.path))
    urdf = root / loader.path / loader.urdf_subpath / loader.urdf_filename
    # Mesh paths read package://example-robot-data/robots/<robot>/meshes/...
    return urdf, (root.parent.parent, root)


def _build(name: str, urdf: Path, package_dirs, entry: dict) -> Robot:
    try:
        model = pin.buildModelFromUrdf(str(urdf))
    except Exception as exc:  # pinocchio raises ValueError/RuntimeError with C++ text
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise RobotLoadError(f"robot: URDF {urdf} does not load ({first})") from exc
    locked: dict[str, float] = {}
    lock = entry.get("lock_joints", [])
    if lock:
        ids = [model.getJointId(j) for j in lock]
        missing = [j for j, i in zip(lock, ids) if i >= model.njoints]
        if missing:
            raise RobotLoadError(f"robot {name}: lock_joints {missing} are not joints of the URDF")
        q_neutral = pin.neutral(model)
        locked = {j: float(q_neutral[model.joints[i].idx_q]) for j, i in zip(lock, ids)}
        model = pin.buildReducedModel(model, ids, q_neutral)
    if model.nq != model.nv or model.nv == 0:
        raise RobotLoadError(
            f"robot {name}: only revolute and prismatic joints are supported (got nq={model.nq}, nv={model.nv})"
        )
    ee = entry.get("ee_frame") or model.frames[len(model.frames) - 1].name
    if not model.existFrame(ee):
        raise RobotLoadError(f"robot {name}: ee_frame {ee!r} is not a frame of the URDF")
    home = np.array(entry.get("home", np.zeros(model.nq)), dtype=float)
    if home.shape != (model.nq,):
        raise RobotLoadError(f"robot {name}: home has {home.size} values, the robot has {model.nq} joints")
    return Robot(
        name=name,
        model=model,
        urdf_path=urdf,
        package_dirs=tuple(Path(p) for p in package_dirs),
        ee_frame=ee,
        q_home=home,
        locked=locked,
        description=entry.get("description", ""),
    )


@functools.cache
def _load_cached(name_or_path: str) -> Robot:
    reg = registry()
    if name_or_path in reg:
        entry = reg[name_or_path]
        if "urdf" in entry:
            urdf = robots_dir() / entry["urdf"]
            return _build(name_or_path, urdf, (robots_dir(),), entry)
        urdf, pkgs = _erd_paths(entry["example_robot_data"])
        return _build(name_or_path, urdf, pkgs, entry)
    path = Path(name_or_path).expanduser()
    if path.suffix.lower() == ".urdf" or path.exists():
        if not path.is_file():
            raise RobotLoadError(f"robot: URDF file {path} does not exist")
        return _build(path.stem, path.resolve(), (path.resolve().parent,), {})
    raise RobotLoadError(f"robot: unknown robot {name_or_path!r}; allowed: {', '.join(reg)} or a path to a .urdf file")


def load_robot(name_or_path: str) -> Robot:
    """Load a registry robot or a URDF file; raises RobotLoadError naming the problem.

    Models are cached: treat `Robot.model` as read-only (copy it with `pin.Model(model)`).
    """
    return _load_cached(str(name_or_path))
