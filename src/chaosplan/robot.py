"""Loading robots: URDF files into a Pinocchio model and a coal geometry model.

A robot is named in one of three ways:

* a name of one of the project's robots in ``robots/`` (``"planar_2link"``),
* ``"erd:NAME"`` for a robot of example-robot-data (``"erd:ur5"``, ``"erd:panda"``),
* a path to a URDF file (absolute, or relative to a base folder such as the
  folder of the YAML config that names it).

example-robot-data 6 on PyPI ships only data: its URDFs and meshes sit under the
``share`` folder of the cmeel prefix in site-packages. We find that folder from
the installed distribution's file list, never from a hard-coded path, and pass it
to Pinocchio as the package directory for ``package://`` meshes.
"""

from __future__ import annotations

import functools
import importlib.metadata
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping, Sequence

import pinocchio as pin

from chaosplan.errors import RobotError, not_found

#: The project's own robots: ``<repo>/robots`` next to ``src/``.
PROJECT_ROBOTS_DIR = Path(__file__).resolve().parents[2] / "robots"

#: Extra folders with robots, separated by ``os.pathsep``.
ROBOT_PATH_ENV = "CHAOSPLAN_ROBOT_PATH"

#: Short names of example-robot-data robots (path below its ``robots/`` folder).
#: Any other URDF in the package is reachable by its file stem (``erd:ur10_robot``).
ERD_ALIASES: dict[str, str] = {
    "ur3": "ur_description/urdf/ur3_robot.urdf",
    "ur5": "ur_description/urdf/ur5_robot.urdf",
    "ur10": "ur_description/urdf/ur10_robot.urdf",
    "panda": "panda_description/urdf/panda.urdf",
    "kinova": "kinova_description/robots/kinova.urdf",
    "z1": "z1_description/urdf/z1.urdf",
    "xarm7": "xarm_description/urdf/xarm7.urdf",
    "so100": "so_arm_description/urdf/so100.urdf",
    "so101": "so_arm_description/urdf/so101.urdf",
    "double_pendulum": "double_pendulum_description/urdf/double_pendulum.urdf",
}


@dataclass
class Robot:
    """A robot loaded from URDF.

    Attributes:
        name: The name it was loaded by (``"planar_2link"``, ``"erd:ur5"``, a path).
        urdf_path: The URDF file.
        model: Pinocchio kinematic/dynamic model.
        collision_model: coal collision shapes (Pinocchio ``GeometryModel``).
        package_dirs: Folders searched for ``package://`` mesh paths.
    """

    name: str
    urdf_path: Path
    model: pin.Model
    collision_model: pin.GeometryModel
    package_dirs: list[str] = field(default_factory=list)

    @property
    def joint_names(self) -> list[str]:
        """Names of the joints with degrees of freedom, in configuration order."""
        return [str(n) for n in list(self.model.names)[1:]]

    @property
    def frame_names(self) -> list[str]:
        """Names of every frame of the model."""
        return [f.name for f in self.model.frames]

    def frame_id(self, name: str) -> int:
        """Index of frame ``name``; raises :class:`RobotError` listing the frames."""
        if not self.model.existFrame(name):
            raise RobotError(not_found("frame", name, self.frame_names) + f" (robot {self.name})")
        return self.model.getFrameId(name)

    def joint_id(self, name: str) -> int:
        """Index of joint ``name``; raises :class:`RobotError` listing the joints."""
        if not self.model.existJointName(name):
            raise RobotError(not_found("joint", name, self.joint_names) + f" (robot {self.name})")
        return self.model.getJointId(name)

    def body_frame_of_link(self, link: str) -> int:
        """Frame index of URDF link ``link`` (a BODY frame)."""
        bodies = [f.name for f in self.model.frames if f.type == pin.FrameType.BODY]
        if link not in bodies:
            raise RobotError(not_found("link", link, bodies) + f" (robot {self.name})")
        return self.model.getFrameId(link, pin.FrameType.BODY)

    def visual_model(self) -> pin.GeometryModel:
        """The visual shapes (meshes resolved through :attr:`package_dirs`)."""
        return _build_geometry(self.model, self.urdf_path, pin.VISUAL, self.package_dirs)


@functools.lru_cache(maxsize=1)
def erd_share_dir() -> Path | None:
    """The ``share`` folder holding ``example-robot-data/robots``, or None if not installed."""
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError:
        return None
    for f in dist.files or []:
        parts = Path(str(f)).parts
        if "example-robot-data" in parts and "robots" in parts:
            i = parts.index("example-robot-data")
            return Path(str(dist.locate_file(Path(*parts[:i]))))
    return None


def erd_robots() -> dict[str, Path]:
    """Robots of example-robot-data by name: the aliases, then every URDF's file stem."""
    share = erd_share_dir()
    if share is None:
        return {}
    root = share / "example-robot-data" / "robots"
    found: dict[str, Path] = {}
    for alias, rel in ERD_ALIASES.items():
        if (root / rel).is_file():
            found[alias] = root / rel
    for urdf in sorted(root.rglob("*.urdf")):
        found.setdefault(urdf.stem, urdf)
    return found


def project_robots() -> dict[str, Path]:
    """The project's robots (``robots/*.urdf`` and ``$CHAOSPLAN_ROBOT_PATH``) by stem."""
    dirs = [PROJECT_ROBOTS_DIR]
    dirs += [Path(p) for p in os.environ.get(ROBOT_PATH_ENV, "").split(os.pathsep) if p]
    found: dict[str, Path] = {}
    for d in dirs:
        if d.is_dir():
            for urdf in sorted(d.glob("*.urdf")):
                found.setdefault(urdf.stem, urdf)
    return found


def available_robots() -> list[str]:
    """Every robot name :func:`load_robot` accepts besides a path."""
    return sorted(project_robots()) + sorted(f"erd:{n}" for n in erd_robots())


def resolve_robot(name: str, base_dir: str | Path | None = None) -> tuple[Path, list[str]]:
    """The URDF file and the package folders for a robot name.

    Args:
        name: ``"planar_2link"``, ``"erd:ur5"`` or a URDF path.
        base_dir: Folder a relative path is taken from (default: the current one).

    Raises:
        RobotError: If nothing of that name exists; the message lists the names that do.
    """
    if name.startswith("erd:"):
        short = name[4:]
        robots = erd_robots()
        if not robots:
            raise RobotError("example-robot-data is not installed: pip install example-robot-data")
        if short not in robots:
            raise RobotError(not_found("example-robot-data robot", short, [f"erd:{n}" for n in robots]))
        return robots[short], [str(erd_share_dir())]
    if name.endswith(".urdf") or os.sep in name or "/" in name:
        path = Path(name)
        if not path.is_absolute() and base_dir is not None:
            path = Path(base_dir) / path
        if not path.is_file():
            raise RobotError(f"URDF file {str(path)!r} not found")
        return path.resolve(), [str(path.resolve().parent)]
    robots = project_robots()
    if name not in robots:
        raise RobotError(not_found("robot", name, available_robots()))
    return robots[name], [str(robots[name].parent)]


def _build_geometry(model: pin.Model, urdf: Path, kind: pin.GeometryType, package_dirs: Sequence[str]) -> pin.GeometryModel:
    try:
        return pin.buildGeomFromUrdf(model, str(urdf), kind, package_dirs=list(package_dirs))
    except (ValueError, RuntimeError, OSError) as exc:  # Pinocchio raises these for bad files
        raise RobotError(f"cannot load the {kind.name.lower()} shapes of {urdf}: {exc}") from exc


def load_robot(name: str, base_dir: str | Path | None = None, locked_joints: Mapping[str, float] | None = None) -> Robot:
    """Load a robot's Pinocchio model and its collision shapes.

    Args:
        name: ``"planar_2link"``, ``"erd:ur5"`` or a URDF path (see module docs).
        base_dir: Folder a relative URDF path is taken from.
        locked_joints: Joints to lock at the given position (rad or m), removed
            from the model with ``pin.buildReducedModel`` (e.g. a gripper's fingers).

    Returns:
        The :class:`Robot`.

    Raises:
        RobotError: For a name that does not exist or a URDF Pinocchio cannot read.
    """
    urdf, package_dirs = resolve_robot(name, base_dir)
    try:
        model = pin.buildModelFromUrdf(str(urdf))
    except (ValueError, RuntimeError, OSError) as exc:
        raise RobotError(f"cannot read URDF {urdf}: {exc}") from exc
    collision = _build_geometry(model, urdf, pin.COLLISION, package_dirs)
    if locked_joints:
        names = [str(n) for n in list(model.names)[1:]]
        q_ref = pin.neutral(model)
        ids = []
        for joint, value in locked_joints.items():
            if joint not in names:
                raise RobotError(not_found("joint", joint, names) + f" (locked_joints of robot {name})")
            jid = model.getJointId(joint)
            if model.joints[jid].nq != 1:
                raise RobotError(f"locked joint {joint!r} has {model.joints[jid].nq} coordinates; only 1-coordinate joints can be locked")
            q_ref[model.joints[jid].idx_q] = float(value)
            ids.append(jid)
        model, collision = pin.buildReducedModel(model, collision, ids, q_ref)
    return Robot(name=name, urdf_path=urdf, model=model, collision_model=collision, package_dirs=package_dirs)
