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

A robot is checked when it loads, before Pinocchio reads it
(:func:`check_urdf`): every link's inertial must be a physical rigid body (a
finite mass >= 0, > 0 where the link has rotational inertia; a finite inertia
matrix that is positive semi-definite with principal moments obeying the
triangle inequality) and every collision and visual mesh file must exist, found
the way Pinocchio finds it. A ``package://NAME/...`` mesh is found as ROS tools
and yourdfpy find it: a folder ``NAME`` among the URDF's folder and its ancestors
(``ws/src/NAME/urdf/robot.urdf``, or a sibling package ``ws/src/NAME``), then in
the config's ``robot.package_dirs`` and ``$ROS_PACKAGE_PATH``
(:func:`find_package`); no environment variable is needed. The loaded model's body inertias are checked the
same way (:func:`check_model_inertias`). Either gives a
:class:`~chaosplan.errors.RobotError` naming the link (and the mesh file).
"""

from __future__ import annotations

import functools
import importlib.metadata
import math
import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np
import pinocchio as pin

from chaosplan.errors import ConfigError, RobotError, not_found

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
        continuous_joints: The joints the URDF declares ``type="continuous"``, which
            the model holds as revolute joints without position limits (one angle each;
            see :func:`load_robot`).
    """

    name: str
    urdf_path: Path
    model: pin.Model
    collision_model: pin.GeometryModel
    package_dirs: list[str] = field(default_factory=list)
    continuous_joints: list[str] = field(default_factory=list)

    @property
    def joint_names(self) -> list[str]:
        """Names of the joints with degrees of freedom, in configuration order."""
        return [str(n) for n in list(self.model.names)[1:]]

    @property
    def frame_names(self) -> list[str]:
        """Names of every frame of the model."""
        return [f.name for f in self.model.frames]

    def frame_id(self, name: str, path: str = "") -> int:
        """Index of the frame a frame key ``name`` names (:func:`resolve_frame`: the body when a
        name is both a link and another frame, ``TYPE:NAME`` to choose another type)."""
        return resolve_frame(self.model, name, path, robot=self.name)

    def joint_id(self, name: str, path: str = "") -> int:
        """Index of joint ``name`` (:func:`resolve_joint`)."""
        return resolve_joint(self.model, name, path, robot=self.name)

    def body_frame_of_link(self, link: str, path: str = "") -> int:
        """Frame index of URDF link ``link`` (a BODY frame, :func:`resolve_link`)."""
        return resolve_link(self.model, link, path, robot=self.name)

    def visual_model(self) -> pin.GeometryModel:
        """The visual shapes (meshes resolved through :attr:`package_dirs`)."""
        return _build_geometry(self.model, self.urdf_path, pin.VISUAL, self.package_dirs)


# --------------------------------------------------------------------------- names
#: The frame types a frame key may name explicitly as ``TYPE:NAME`` (docs/config.md, "Names").
FRAME_TYPES: dict[str, pin.FrameType] = {
    "body": pin.FrameType.BODY,
    "joint": pin.FrameType.JOINT,
    "fixed_joint": pin.FrameType.FIXED_JOINT,
    "op_frame": pin.FrameType.OP_FRAME,
    "sensor": pin.FrameType.SENSOR,
}
_TYPE_NAMES = {v: k for k, v in FRAME_TYPES.items()}


def frame_type_name(frame_type: pin.FrameType) -> str:
    """The ``TYPE`` of a ``TYPE:NAME`` frame key for a Pinocchio frame type (``body``, ``fixed_joint``...)."""
    return _TYPE_NAMES.get(frame_type, str(frame_type).rsplit(".", 1)[-1].lower())


class NameResolutionError(ConfigError, RobotError):
    """A config key's frame, link or joint name that is missing or ambiguous: a ConfigError (it has the
    key path, exit status 2) and a RobotError (it is about the robot, as a name looked up without a key path)."""


def _name_error(path: str, message: str, robot: str | None) -> ConfigError | RobotError:
    """A :class:`NameResolutionError` at ``path`` (a config key), else a RobotError (a caller without a key path)."""
    if path:
        return NameResolutionError(path, message)
    return RobotError(message + (f" (robot {robot})" if robot else ""))


def _frames_named(model: pin.Model, name: str) -> list[int]:
    return [i for i, f in enumerate(model.frames) if f.name == name]


def resolve_frame(model: pin.Model, name: str, path: str = "", robot: str | None = None) -> int:
    """The index of the frame a frame key names: chaosplan's one rule for frame names.

    Pinocchio gives a URDF link a BODY frame and a joint a JOINT (or FIXED_JOINT) frame, so
    one name may name several frames (so100's ``gripper`` is a link and a joint; z1's
    ``gripperStator`` a link and a fixed joint), and ``model.getFrameId`` then either
    raises or takes the first. The rule (docs/config.md, "Names"):

    1. a name that is exactly one frame's name is that frame;
    2. a name that several frames bear means the body (link) frame, when one of them is a body;
    3. ``TYPE:NAME`` (``TYPE`` a key of :data:`FRAME_TYPES`) is the frame of that type named ``NAME``,
       unless a frame is named ``TYPE:NAME`` exactly (then rule 1);
    4. anything else (no such frame, several frames none of which is a body, two of a type) is refused.

    Args:
        model: The robot's model (the reduced one, with ``robot.locked_joints`` fixed), or
            anything with its ``frames``.
        name: The frame key as the config writes it.
        path: The config key path (``robot.payloads[0].frame``) for the error, or "".
        robot: The robot's name, for an error without a key path.

    Returns:
        The frame index into ``model.frames``.

    Raises:
        NameResolutionError: (with ``path``) or RobotError (without): one line naming the key path,
            the name and the candidates.
    """
    if not isinstance(name, str) or not name:
        raise _name_error(path, f"expected a frame name, got {name!r}", robot)
    ids = _frames_named(model, name)
    if not ids and ":" in name:
        prefix, rest = name.split(":", 1)
        if prefix in FRAME_TYPES:
            named = _frames_named(model, rest)
            typed = [i for i in named if model.frames[i].type == FRAME_TYPES[prefix]]
            if len(typed) == 1:
                return typed[0]
            if not typed:
                if named:
                    have = ", ".join(f"{frame_type_name(model.frames[i].type)}:{rest}" for i in named)
                    raise _name_error(path, f"{name!r}: no {prefix} frame is named {rest!r}; the frames of that name: {have}", robot)
                of_type = sorted(f.name for f in model.frames if f.type == FRAME_TYPES[prefix])
                raise _name_error(path, f"{name!r}: no {prefix} frame is named {rest!r}; the {prefix} frames: "
                                  f"{', '.join(of_type) or '(none)'}", robot)
            ids = typed  # two frames of one type: ambiguous below
        else:
            raise _name_error(path, not_found("frame", name, [f.name for f in model.frames])
                              + f"; a TYPE:NAME key takes TYPE one of {', '.join(FRAME_TYPES)}", robot)
    if not ids:
        raise _name_error(path, not_found("frame", name, [f.name for f in model.frames]), robot)
    if len(ids) == 1:
        return ids[0]
    bodies = [i for i in ids if model.frames[i].type == pin.FrameType.BODY]
    if len(bodies) == 1:  # a link and a joint (or another frame) of one name: the link
        return bodies[0]
    types = [frame_type_name(model.frames[i].type) for i in ids]
    base = model.frames[ids[0]].name
    if len(set(types)) == len(types):
        hint = "write " + " or ".join(f"{t}:{base}" for t in types)
    else:
        hint = "frames of one type that no TYPE:NAME tells apart: rename one in the URDF"
    raise _name_error(path, f"{name!r} names {len(ids)} frames ({', '.join(types)}): {hint}", robot)


def frame_key(model: pin.Model, frame_id: int) -> str:
    """The frame key that :func:`resolve_frame` reads as frame ``frame_id``: its name, or ``TYPE:NAME``
    where the name alone means another frame (what a run writes where it names a frame it chose)."""
    f = model.frames[frame_id]
    try:
        if resolve_frame(model, f.name) == frame_id:
            return f.name
    except (ConfigError, RobotError):
        pass
    return f"{frame_type_name(f.type)}:{f.name}"


def _other_frames_hint(model: pin.Model, name: str, wanted: str) -> str:
    """``; 'x' is a fixed_joint frame, not a joint`` when frames of another kind bear the name."""
    kinds = sorted({frame_type_name(model.frames[i].type) for i in _frames_named(model, name)})
    if not kinds:
        return ""
    fixed = " (a fixed joint, or one locked by robot.locked_joints)" if kinds == ["fixed_joint"] else ""
    return f"; {name!r} is a {'/'.join(kinds)} frame{fixed}, not {wanted}"


def resolve_joint(model: pin.Model, name: str, path: str = "", robot: str | None = None) -> int:
    """The index of joint ``name`` among the model's joints with degrees of freedom: a joint key means the joint.

    Joint names are unique in a model, so a joint key is never ambiguous; a link of the same
    name does not matter. Raises ConfigError (with ``path``) or RobotError, naming the name and the joints.
    """
    if not isinstance(name, str) or not name:
        raise _name_error(path, f"expected a joint name, got {name!r}", robot)
    joints = [str(n) for n in list(model.names)[1:]]
    if name not in joints:
        raise _name_error(path, not_found("joint", name, joints) + _other_frames_hint(model, name, "a joint"), robot)
    return joints.index(name) + 1


def resolve_link(model: pin.Model, name: str, path: str = "", robot: str | None = None) -> int:
    """The BODY frame index of link ``name`` (``body:NAME`` is the same): a link key means the link.

    Raises ConfigError (with ``path``) or RobotError, naming the name and the links.
    """
    if not isinstance(name, str) or not name:
        raise _name_error(path, f"expected a link name, got {name!r}", robot)
    bodies = [i for i, f in enumerate(model.frames) if f.type == pin.FrameType.BODY]
    for key in (name, name[len("body:"):] if name.startswith("body:") else None):
        hits = [i for i in bodies if model.frames[i].name == key]
        if len(hits) == 1:
            return hits[0]
        if len(hits) > 1:
            raise _name_error(path, f"{name!r} names {len(hits)} links: rename one in the URDF", robot)
    raise _name_error(path, not_found("link", name, [model.frames[i].name for i in bodies]) + _other_frames_hint(model, name, "a link"), robot)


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


# --------------------------------------------------------------------------- checks
#: Round-off allowed in the inertia checks [kg m^2]: absolute, and relative to the
#: body's largest principal moment. URDFs written by CAD exporters hold entries of
#: 1e-20 where they mean 0 and six significant digits elsewhere; a real violation
#: (a negative moment, a + b < c) is a sizable fraction of the moments.
INERTIA_ATOL = 1e-12
INERTIA_RTOL = 1e-6

_INERTIA_KEYS = ("ixx", "iyy", "izz", "ixy", "ixz", "iyz")


def inertia_problem(mass: float, inertia: np.ndarray) -> str | None:
    """What makes ``(mass, inertia about the COM)`` not a physical rigid body, or None.

    A finite mass >= 0 (> 0 if there is rotational inertia); a finite, symmetric inertia
    matrix whose principal moments a <= b <= c are >= 0 and obey a + b >= c (the
    conditions under which the pseudo-inertia is positive semi-definite; Wensing,
    Kim, Slotine 2017), up to :data:`INERTIA_ATOL` + :data:`INERTIA_RTOL` * c.
    """
    if not math.isfinite(mass):
        return f"mass {mass} is not a finite number"
    if mass < 0:
        return f"mass {mass:g} kg is negative"
    inertia = np.asarray(inertia, dtype=float)
    if not np.all(np.isfinite(inertia)):
        return f"inertia matrix {inertia.tolist()} has a non-finite entry"
    if not np.allclose(inertia, inertia.T, rtol=0.0, atol=INERTIA_ATOL + INERTIA_RTOL * float(np.abs(inertia).max())):
        return f"inertia matrix {inertia.tolist()} is not symmetric"
    a, b, c = np.linalg.eigvalsh(0.5 * (inertia + inertia.T))
    tol = INERTIA_ATOL + INERTIA_RTOL * max(abs(a), abs(c))
    moments = f"{a:.6g}, {b:.6g}, {c:.6g}"
    if a < -tol:
        return f"inertia matrix is not positive semi-definite (principal moments {moments} kg m^2)"
    if a + b < c - tol:
        return f"principal moments {moments} kg m^2 violate the triangle inequality (the two smaller must sum to at least the largest)"
    if mass == 0 and c > tol:
        return f"mass 0 with rotational inertia (principal moments {moments} kg m^2)"
    return None


def _ros_package_dirs() -> list[str]:
    """The folders Pinocchio also searches for meshes: ``$ROS_PACKAGE_PATH`` and ``$AMENT_PREFIX_PATH``/share."""
    dirs = [d for d in os.environ.get("ROS_PACKAGE_PATH", "").split(os.pathsep) if d]
    dirs += [str(Path(d) / "share") for d in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if d]
    return dirs


def _package_xml_name(folder: Path) -> str | None:
    """The ``<name>`` of ``folder/package.xml``, or None."""
    try:
        el = ET.parse(folder / "package.xml").getroot().find("name")
    except (ET.ParseError, OSError):
        return None
    return el.text.strip() if el is not None and el.text else None


def urdf_package_names(urdf: str | Path) -> list[str]:
    """The package names the ``package://NAME/...`` mesh filenames of a URDF name, in order."""
    try:
        root = ET.parse(urdf).getroot()
    except (ET.ParseError, OSError):
        return []
    names = []
    for mesh in root.iter("mesh"):
        filename = mesh.get("filename") or ""
        if filename.startswith("package://"):
            name = filename[len("package://"):].lstrip("/").split("/", 1)[0]
            if name:
                names.append(name)
    return list(dict.fromkeys(names))


def package_search_roots(urdf: str | Path, extra_dirs: Sequence[str | Path] = ()) -> list[tuple[str, list[Path]]]:
    """Where a ``package://NAME`` folder is looked for, as ``(where, folders)`` in order.

    The URDF's folder and its ancestors (a package holding the URDF, or a sibling of
    one: ``ws/src/NAME``), then ``extra_dirs`` (``robot.package_dirs``), then
    ``$ROS_PACKAGE_PATH`` and ``$AMENT_PREFIX_PATH``/share.
    """
    here = Path(urdf).resolve().parent
    return [
        ("the URDF's folder and its ancestors", [here, *here.parents]),
        ("robot.package_dirs", [Path(d) for d in extra_dirs]),
        ("ROS_PACKAGE_PATH / AMENT_PREFIX_PATH", [Path(d) for d in _ros_package_dirs()]),
    ]


def find_package(name: str, urdf: str | Path, extra_dirs: Sequence[str | Path] = ()) -> Path | None:
    """The folder of ROS package ``name`` for a URDF's ``package://name/...`` meshes, or None.

    As ROS tools and yourdfpy find it: in each folder ``F`` of
    :func:`package_search_roots`, in order, ``F`` itself if it is named ``name`` and
    ``F/name`` if that is a folder. A candidate whose ``package.xml`` names ``name``
    is preferred over one that is merely named so (the first of either wins).
    """
    named: Path | None = None
    for _, folders in package_search_roots(urdf, extra_dirs):
        for folder in folders:
            for cand in (folder, folder / name) if folder.name == name else (folder / name,):
                if cand.is_dir():
                    if _package_xml_name(cand) == name:
                        return cand
                    named = named or cand
    return named


def resolve_package_dirs(urdf: str | Path, extra_dirs: Sequence[str | Path] = ()) -> tuple[list[str], dict[str, str]]:
    """Pinocchio package folders for every ``package://NAME`` a URDF uses, and the packages not found.

    Returns:
        ``(dirs, missing)``: ``dirs`` holds the parent of each package folder found
        (:func:`find_package`; Pinocchio reads ``package://NAME/rest`` as ``dir/NAME/rest``);
        ``missing`` maps each package not found to a description of the folders searched.
    """
    dirs: list[str] = []
    missing: dict[str, str] = {}
    for name in urdf_package_names(urdf):
        pkg = find_package(name, urdf, extra_dirs)
        if pkg is not None:
            dirs.append(str(pkg.parent))
        else:
            roots = package_search_roots(urdf, extra_dirs)
            missing[name] = "; ".join(
                f"{where}: {', '.join(str(f) for f in folders) if folders else '(none)'}" for where, folders in roots
            )
    return list(dict.fromkeys(dirs)), missing


def mesh_dirs(urdf: Path, package_dirs: Sequence[str], kind: str) -> list[str]:
    """The folders a ``collision`` or ``visual`` mesh of ``urdf`` is looked for in, in order.

    Collision meshes: the package folders, then Pinocchio's own (``$ROS_PACKAGE_PATH``,
    ``$AMENT_PREFIX_PATH``/share): what :func:`load_robot` builds the collision shapes
    with. Visual meshes also: the URDF's folder and its three nearest ancestors (a
    ``package://pkg/meshes/x.dae`` beside ``pkg/urdf/``), as the viewer finds them
    (:func:`chaosplan.viewer.mesh_search_dirs`).
    """
    dirs = list(package_dirs)
    if kind == "visual":
        dirs = [str(urdf.parent), *dirs, *(str(p) for p in list(urdf.parent.parents)[:3])]
    return list(dict.fromkeys([*dirs, *_ros_package_dirs()]))


def resolve_mesh(filename: str, dirs: Sequence[str]) -> Path | None:
    """The mesh file a URDF ``filename`` names, found as Pinocchio finds it, or None.

    ``package://rest`` and relative paths are ``dir/rest`` for the first folder of
    ``dirs`` where that is a file; ``file://path`` and absolute paths are taken as they are.
    """
    if filename.startswith("file://"):
        path = Path(filename[len("file://"):])
        return path if path.is_file() else None
    rest = filename[len("package://"):] if filename.startswith("package://") else filename
    if not filename.startswith("package://") and Path(rest).is_absolute():
        return Path(rest) if Path(rest).is_file() else None
    for d in dirs:
        path = Path(f"{d}/{rest}")  # joined as text, as Pinocchio does: package:///pkg/mesh is dir/pkg/mesh
        if path.is_file():
            return path
    return None


def check_urdf(
    urdf: str | Path, package_dirs: Sequence[str] = (), visual_meshes: bool = True, extra_package_dirs: Sequence[str | Path] = ()
) -> None:
    """Check a URDF's links before Pinocchio reads them.

    Read with ``xml.etree`` (not yourdfpy: we need the raw attribute text of the
    inertials and meshes, with no mesh loading and no repairs of its own): every
    link's ``<inertial>`` must be a physical rigid body (:func:`inertia_problem`) and
    every ``<collision>`` mesh (and, with ``visual_meshes``, every ``<visual>`` mesh)
    must exist (:func:`resolve_mesh` in :func:`mesh_dirs`, with the ``package://``
    packages found by :func:`resolve_package_dirs` from the URDF's ancestors,
    ``extra_package_dirs`` and ``$ROS_PACKAGE_PATH``). Pinocchio would accept a
    negative or NaN mass (urdfdom turns NaN into 0), and a negative inertia only
    fails later, in ``pin.Inertia``, as a RuntimeError.

    Raises:
        RobotError: Naming the link, the URDF and what is wrong (for a mesh: the file
            as the URDF writes it and the folders searched; for a package not found,
            the folders searched for it).
    """
    urdf = Path(urdf)
    try:
        root = ET.parse(urdf).getroot()
    except (ET.ParseError, OSError) as exc:
        raise RobotError(f"cannot read URDF {urdf}: {exc}") from None
    found, missing = resolve_package_dirs(urdf, extra_package_dirs)
    package_dirs = list(dict.fromkeys([*package_dirs, *found]))
    kinds = ("collision", "visual") if visual_meshes else ("collision",)
    dirs = {kind: mesh_dirs(urdf, package_dirs, kind) for kind in kinds}
    for link in root.findall("link"):  # the links urdfdom reads: children of <robot>
        name = link.get("name", "?")
        where = f"link {name!r} in {urdf}"
        inertial = link.find("inertial")  # urdfdom reads the first one
        if inertial is not None:
            mass_el = inertial.find("mass")
            mass = _attribute_float(mass_el, "value", f"{where}: inertial mass") if mass_el is not None else 0.0
            inertia_el = inertial.find("inertia")
            if inertia_el is not None:
                ixx, iyy, izz, ixy, ixz, iyz = (
                    _attribute_float(inertia_el, key, f"{where}: inertia {key}", default=0.0) for key in _INERTIA_KEYS
                )
                inertia = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
            else:
                inertia = np.zeros((3, 3))
            problem = inertia_problem(mass, inertia)
            if problem is not None:
                raise RobotError(f"{where}: {problem}")
        for kind in kinds:
            for shape in link.findall(kind):
                for mesh in shape.findall("geometry/mesh"):
                    filename = mesh.get("filename") or ""
                    if not filename or resolve_mesh(filename, dirs[kind]) is None:
                        package = filename[len("package://"):].lstrip("/").split("/", 1)[0] if filename.startswith("package://") else ""
                        if package in missing:
                            raise RobotError(
                                f"{kind} mesh {filename!r} of link {name!r} in {urdf} not found: no folder of package "
                                f"{package!r} (a folder named so, ideally with a package.xml naming it) in {missing[package]}; "
                                "add the folder holding it to robot.package_dirs or $ROS_PACKAGE_PATH"
                            )
                        raise RobotError(
                            f"{kind} mesh {filename!r} of link {name!r} in {urdf} not found; searched {', '.join(dirs[kind]) or '(no folder)'}"
                        )


def _attribute_float(element: ET.Element, key: str, what: str, default: float | None = None) -> float:
    text = element.get(key)
    if text is None:
        if default is not None:
            return default
        raise RobotError(f"{what}: missing attribute {key!r}")
    try:
        return float(text)
    except ValueError:
        raise RobotError(f"{what}: {text!r} is not a number") from None


def check_model_inertias(model: pin.Model, robot: str) -> None:
    """Check every body inertia of a loaded Pinocchio model (:func:`inertia_problem`).

    The second line behind :func:`check_urdf`: a body is a joint's child link with
    the links fixed to it merged in by Pinocchio.

    Raises:
        RobotError: Naming the joint and its link.
    """
    for j in range(1, model.njoints):
        body = model.inertias[j]
        problem = inertia_problem(float(body.mass), np.asarray(body.inertia))
        if problem is not None:
            links = [f.name for f in model.frames if f.type == pin.FrameType.BODY and f.parentJoint == j]
            link = f"link {links[0]!r}" if links else "its link"
            raise RobotError(f"robot {robot}: the body of joint {model.names[j]!r} ({link}): {problem}")


#: The limits written into a continuous joint made revolute (urdfdom reads no ``inf``);
#: in the loaded model they are -inf / +inf.
_UNBOUNDED = 1e300


def _continuous_as_revolute(urdf: Path) -> tuple[str | None, list[str]]:
    """The URDF's text with every continuous joint made revolute, and those joints' names.

    Pinocchio gives a continuous joint two coordinates, ``(cos, sin)`` of its angle
    (``JointModelRUBX``); every part of chaosplan that takes one angle per joint (the
    B-spline plan, the replays, the limits, the export) would need a map for it. A
    revolute joint of unbounded range is the same joint with one coordinate: the same
    kinematics and dynamics at ``theta`` as the continuous one at ``(cos, sin)(theta)``,
    and an angle that may wind past 2 pi, as ROS takes a continuous joint's position.
    Its ``<limit>`` keeps the effort and velocity (none given: unbounded, as urdfdom
    reads a continuous joint without one). None when the URDF has no continuous joint.
    """
    root = ET.parse(urdf).getroot()
    names = []
    for joint in root.findall("joint"):  # the joints urdfdom reads: children of <robot>
        if joint.get("type") != "continuous":
            continue
        joint.set("type", "revolute")
        limit = joint.find("limit")
        if limit is None:
            limit = ET.SubElement(joint, "limit", effort=f"{_UNBOUNDED:g}", velocity=f"{_UNBOUNDED:g}")
        limit.set("lower", f"{-_UNBOUNDED:g}")
        limit.set("upper", f"{_UNBOUNDED:g}")
        names.append(str(joint.get("name")))
    return (ET.tostring(root, encoding="unicode") if names else None), names


def find_srdf(urdf: str | Path) -> Path | None:
    """The SRDF of a URDF, where ROS description packages and example-robot-data keep it, or None.

    Looked for as ``<package>/srdf/<stem>.srdf`` beside ``<package>/urdf/<stem>.urdf``, then
    with a ``_robot`` suffix of the stem dropped (example-robot-data's ``ur5_robot.urdf``
    has ``ur5.srdf``), then ``<stem>.srdf`` next to the URDF.
    """
    urdf = Path(urdf)
    stems = [urdf.stem] + ([urdf.stem[: -len("_robot")]] if urdf.stem.endswith("_robot") else [])
    for folder in (urdf.parent.parent / "srdf", urdf.parent):
        for stem in stems:
            path = folder / f"{stem}.srdf"
            if path.is_file():
                return path
    return None


def _build_geometry(model: pin.Model, urdf: Path, kind: pin.GeometryType, package_dirs: Sequence[str]) -> pin.GeometryModel:
    try:
        return pin.buildGeomFromUrdf(model, str(urdf), kind, package_dirs=list(package_dirs))
    except (ValueError, RuntimeError, OSError) as exc:  # Pinocchio raises these for bad files
        raise RobotError(f"cannot load the {kind.name.lower()} shapes of {urdf}: {exc}") from exc


def load_robot(
    name: str,
    base_dir: str | Path | None = None,
    locked_joints: Mapping[str, float] | None = None,
    check_visual_meshes: bool = True,
    package_dirs: Sequence[str | Path] = (),
) -> Robot:
    """Load a robot's Pinocchio model and its collision shapes.

    Args:
        name: ``"planar_2link"``, ``"erd:ur5"`` or a URDF path (see module docs).
        base_dir: Folder a relative URDF path is taken from.
        locked_joints: Joints to lock at the given position (rad or m), removed
            from the model with ``pin.buildReducedModel`` (e.g. a gripper's fingers).
        check_visual_meshes: Also check that every visual mesh file exists (the collision
            meshes, the inertias and the model are always checked). False for a caller
            that reports missing visual meshes itself.
        package_dirs: More folders to look for ``package://NAME`` packages in (each is
            a package folder named NAME or holds one), searched after the URDF's
            ancestors and before ``$ROS_PACKAGE_PATH`` (:func:`find_package`).

    Returns:
        The :class:`Robot`. A joint the URDF declares continuous is a revolute joint of
        the model, of unbounded range (:func:`_continuous_as_revolute`), listed in
        :attr:`Robot.continuous_joints`.

    Raises:
        RobotError: For a name that does not exist, a URDF Pinocchio cannot read, a link
            that is not a physical rigid body, or a mesh file that does not exist (the
            message names the link, and the file); see :func:`check_urdf`.
    """
    urdf, dirs = resolve_robot(name, base_dir)
    extra = [str(Path(d)) for d in package_dirs]
    check_urdf(urdf, dirs, visual_meshes=check_visual_meshes, extra_package_dirs=extra)
    package_dirs = list(dict.fromkeys([*dirs, *resolve_package_dirs(urdf, extra)[0]]))
    revolute_text, continuous = _continuous_as_revolute(urdf)
    try:
        model = pin.buildModelFromXML(revolute_text) if continuous else pin.buildModelFromUrdf(str(urdf))
    except (ValueError, RuntimeError, OSError) as exc:
        raise RobotError(f"cannot read URDF {urdf}: {exc}") from exc
    if continuous:
        for key in ("lowerPositionLimit", "upperPositionLimit", "effortLimit", "velocityLimit"):
            limit = np.array(getattr(model, key), dtype=float)
            limit[np.abs(limit) >= _UNBOUNDED] *= np.inf
            setattr(model, key, limit)
    check_model_inertias(model, name)
    collision = _build_geometry(model, urdf, pin.COLLISION, package_dirs)
    if locked_joints:
        model, collision = _lock_joints(model, collision, locked_joints, name)
    locked = set(locked_joints or ())
    return Robot(
        name=name, urdf_path=urdf, model=model, collision_model=collision, package_dirs=package_dirs,
        continuous_joints=[j for j in continuous if j not in locked],
    )


def _lock_joints(model: pin.Model, collision: pin.GeometryModel, locked: Mapping[str, float], robot: str) -> tuple[pin.Model, pin.GeometryModel]:
    """``pin.buildReducedModel`` with the joints ``locked`` fixed at their values (``robot.locked_joints``).

    Each key is a joint key (:func:`resolve_joint`). ``buildReducedModel`` looks frames up by
    name alone, and fails ("Several frames match the filter") where a joint and a link share a
    name (so100's ``gripper``): the model is reduced with every shared frame name made unique,
    and the names are given back after.

    Raises:
        NameResolutionError: A name that is not a joint, at ``robot.locked_joints.NAME``.
        ConfigError: A joint of several coordinates, or a value outside the joint's limits.
    """
    q_ref = pin.neutral(model)
    ids = []
    for joint, value in locked.items():
        path = f"robot.locked_joints.{joint}"
        jid = resolve_joint(model, joint, path, robot)
        jm = model.joints[jid]
        if jm.nq != 1:
            raise ConfigError(path, f"joint {joint!r} has {jm.nq} coordinates; only joints of one coordinate can be locked")
        lo, hi = float(model.lowerPositionLimit[jm.idx_q]), float(model.upperPositionLimit[jm.idx_q])
        if lo < hi and not lo - 1e-12 <= float(value) <= hi + 1e-12:
            raise ConfigError(path, f"{float(value):g} is outside the joint's limits [{lo:g}, {hi:g}]")
        q_ref[jm.idx_q] = float(value)
        ids.append(jid)
    counts: dict[str, int] = {}
    for f in model.frames:
        counts[f.name] = counts.get(f.name, 0) + 1
    shared = {n for n, c in counts.items() if c > 1}
    if not shared:
        return pin.buildReducedModel(model, collision, sorted(ids), q_ref)
    model = model.copy()
    original: dict[str, str] = {}
    for j in range(1, model.njoints):  # a joint's name and its JOINT frame's name must stay equal
        if model.names[j] in shared:
            temp = f"__chaosplan_joint_{j}__"
            original[temp] = model.names[j]
            model.names[j] = temp
    for i, f in enumerate(model.frames):
        if f.name in shared:
            temp = model.names[f.parentJoint] if f.type == pin.FrameType.JOINT else f"__chaosplan_frame_{i}__"
            original[temp] = f.name
            model.frames[i].name = temp
    reduced, reduced_collision = pin.buildReducedModel(model, collision, sorted(ids), q_ref)
    for j in range(1, reduced.njoints):
        reduced.names[j] = original.get(reduced.names[j], reduced.names[j])
    for i, f in enumerate(reduced.frames):
        if f.name in original:
            reduced.frames[i].name = original[f.name]
    return reduced, reduced_collision


# --------------------------------------------------------------------------- #
# The suggested end-effector frame
# --------------------------------------------------------------------------- #

#: Names of tool frames, best first (matched on the lower-case frame name, at a word
#: boundary of ``_``/``-``/digits): a TCP, ROS-Industrial's ``tool0``, an end-effector link,
#: a flange, a hand, a tool.
_TOOL_PATTERNS: tuple[str, ...] = (
    r"tcp", r"tool0", r"end_?effector|endeffector|eef|ee", r"flange", r"hand", r"tool", r"gripper",
)

#: Names of frames and joints that are not where a tool is mounted: fingers, jaws, cameras, sensors.
_NOT_TOOL = r"finger|jaw|knuckle|thumb|camera|cam_|optical|depth|laser|imu|sensor|mover|pad|tip_|_tip|rotor|wheel"

#: Joints that move a gripper rather than the arm (stripped from the end of the chain), matched anywhere in the name.
_GRIPPER_JOINT = ("finger", "jaw", "knuckle", "thumb", "gripper")


def _name_matches(pattern: str, name: str) -> bool:
    import re

    return re.search(rf"(^|[_\-\d.])({pattern})($|[_\-\d.])", name.lower()) is not None


def kinematic_chain(model: pin.Model) -> list[int]:
    """The joints from the root to the deepest joint of the model (its longest chain), in order.

    Ties go to the joint first in the model's order. Empty for a model without joints.
    """
    depth = [0] * model.njoints
    for j in range(1, model.njoints):
        depth[j] = depth[model.parents[j]] + 1
    if model.njoints <= 1:
        return []
    tip = max(range(1, model.njoints), key=lambda j: (depth[j], -j))
    chain = []
    while tip > 0:
        chain.append(tip)
        tip = model.parents[tip]
    return chain[::-1]


def arm_chain(model: pin.Model) -> list[int]:
    """The longest chain (:func:`kinematic_chain`) without the gripper joints at its end.

    A joint at the end of the chain is a gripper's when its name says so (it holds
    finger, jaw, knuckle, thumb or gripper) or when its parent joint has other child
    joints too (the fingers of a parallel gripper). Names are not used when every
    joint of the chain has such a name (a finger robot); at least one joint is kept.
    """
    chain = kinematic_chain(model)
    n_children = np.bincount(np.asarray(list(model.parents)[1:], dtype=int), minlength=model.njoints)

    def named(j: int) -> bool:
        return any(word in model.names[j].lower() for word in _GRIPPER_JOINT)

    by_name = not all(named(j) for j in chain)
    while len(chain) > 1 and ((by_name and named(chain[-1])) or n_children[model.parents[chain[-1]]] > 1):
        chain.pop()
    return chain


def suggested_end_effector_frame(model: pin.Model) -> str:
    """The frame a payload, a tool path or ``scene.json`` goes to when no frame is given.

    The rule (one for every fixed-base arm): take the arm's chain (:func:`arm_chain`: the
    longest chain from the root, a gripper's finger joints at its end dropped) and, among
    the link (BODY) frames on its last joint, the best-named tool frame (``tcp``,
    ``tool0``, ``*end_effector*`` / ``*eef*`` / ``*ee*``, ``flange``, ``hand``, ``tool``,
    ``gripper``; the deepest first within a name); fingers, jaws, cameras and sensors are
    never chosen. Without a tool-named frame: the last link frame on that joint. A model
    without joints gives its last frame.

    Returns:
        The frame's key (:func:`frame_key`): its name, which resolves to this link frame
        under the frame-name rule (a link wins a shared name).
    """
    chain = arm_chain(model)
    if not chain:
        return model.frames[len(model.frames) - 1].name
    last = chain[-1]
    bodies = [i for i, f in enumerate(model.frames) if f.type == pin.FrameType.BODY and f.parentJoint == last]
    usable = [i for i in bodies if not _name_matches(_NOT_TOOL, model.frames[i].name)] or bodies
    if not usable:  # a joint without a link frame of its own (a reduced model): any frame on it
        usable = [i for i, f in enumerate(model.frames) if f.parentJoint == last] or [len(model.frames) - 1]
    chosen = usable[-1]
    for pattern in _TOOL_PATTERNS:
        hits = [i for i in usable if _name_matches(pattern, model.frames[i].name)]
        if hits:
            chosen = hits[-1]
            break
    return frame_key(model, chosen)
