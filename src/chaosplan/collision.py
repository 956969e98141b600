"""Signed distances between a robot's collision shapes and static obstacles.

Collision avoidance enters the NLP as ``d_k(q(t_i)) >= margin`` for every pair
``k`` (robot collision object, obstacle) and every time node ``t_i`` (the
paper's Eq. (49) and (54)). This module computes ``d`` with coal and its
gradient from coal's witness points and normal with Pinocchio joint Jacobians,
and exposes both to CasADi as a numeric callback.

Conventions (checked against coal 3.0.3 in ``tests/test_collision.py``):

* ``coal.distance`` / ``coal.ComputeDistance`` with
  ``DistanceRequest.enable_signed_distance = True`` returns the separation
  distance when the shapes are apart and minus the penetration depth (from
  GJK/EPA) when they overlap.
* ``DistanceResult.normal`` is the unit vector from object 1 (here always the
  robot shape) to object 2 (the obstacle), in the world frame, in both cases;
  the nearest points ``p_1`` (robot side) and ``p_2`` (obstacle side) are in the
  world frame and satisfy ``p_2 - p_1 = d n``.

With the obstacle static and ``p_1`` a point fixed to the geometry's parent
joint, the envelope theorem gives

.. math::
    \\frac{\\partial d}{\\partial q} = -n^T J_{p_1}(q),
    \\qquad J_{p_1} = J_v - [p_1 - o_j]_\\times J_\\omega,

with ``(J_v, J_omega)`` the parent joint's Jacobian in the LOCAL_WORLD_ALIGNED
frame and ``o_j`` its origin. In penetration ``-n`` still points into the
direction that increases ``d`` (pulling the robot out along the normal), so the
same formula holds.

Self-collision pairs (two of the robot's own collision objects, ``a`` and ``b``,
on parent joints ``j_a`` and ``j_b``) are the same query with the second shape
moving too: with ``p_1`` fixed to ``j_a`` and ``p_2`` fixed to ``j_b``,

.. math::
    \\frac{\\partial d}{\\partial q} = -n^T \\left(J_{p_1}(q) - J_{p_2}(q)\\right).

Which pairs to check is :func:`self_collision_pairs`'s business (the SRDF's
``disable_collisions`` through ``pin.removeCollisionPairs``, or adjacency and the
start configuration).

Pitfall: a flat box in a planar problem can make EPA choose the out-of-plane
normal, whose gradient is zero in the plane; give obstacles real depth.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass
from numbers import Real
from pathlib import Path
from typing import Any, Mapping, Sequence

import casadi as ca
import coal
import numpy as np
import pinocchio as pin

from chaosplan.errors import ConfigError, RobotError, not_found

__all__ = [
    "mesh_hull", "Obstacle", "SelfCollisionPairs", "SignedDistance", "convex_hull", "obstacles_from_config", "self_collision_pairs", "SHAPE_PARAMETERS",
]

#: Separator of the two names in a pair name (``"<robot geometry>~<obstacle or robot geometry>"``).
PAIR_SEPARATOR = "~"

#: The parameters each obstacle shape takes (besides name, shape, position, rpy).
SHAPE_PARAMETERS: dict[str, tuple[str, ...]] = {
    "box": ("size",),
    "sphere": ("radius",),
    "cylinder": ("radius", "length"),
    "capsule": ("radius", "length"),
    "mesh": ("file", "scale"),
}
#: Parameters a shape may leave out (with their default).
_OPTIONAL_PARAMETERS = {"scale": (1.0, 1.0, 1.0)}
_PARAMETER_KEYS = ("size", "radius", "length", "file", "scale")
_POSE_KEYS = ("position", "rpy")
_ALL_KEYS = ("name", "shape") + _PARAMETER_KEYS + _POSE_KEYS

# GJK/EPA tolerances [m]. coal's defaults (1e-6) make finite differences of the
# distance noisy and the IPOPT Jacobian inconsistent with the values at that level.
_GJK_TOLERANCE = 1e-9
_EPA_TOLERANCE = 1e-9
#: Difference step [rad or m] of the distances' curvature (:meth:`SignedDistance.hessians`).
HESSIAN_STEP = 1e-5
#: Multipliers below this fraction of the largest give the Lagrangian's Hessian no distance curvature.
CURVATURE_CUTOFF = 1e-3
#: How near a hull's plane [m] the witness point is on it (curvature(): vertex, edge or face).
FEATURE_TOLERANCE = 1e-9
#: Obstacle shapes that are strictly convex: the distance to them is C^1 and gets a curvature.
SMOOTH_SHAPES = ("sphere", "capsule")


# --------------------------------------------------------------------------- #
# Validation helpers
# --------------------------------------------------------------------------- #
def _is_number(x: Any) -> bool:
    return isinstance(x, Real) and not isinstance(x, bool)


def _positive(value: Any, path: str) -> float:
    if not _is_number(value) or not math.isfinite(float(value)):
        raise ConfigError(path, f"expected a finite number, got {value!r}")
    if float(value) <= 0.0:
        raise ConfigError(path, f"must be positive, got {value!r}")
    return float(value)


def _vector3(value: Any, path: str, positive: bool = False) -> tuple[float, float, float]:
    """Three finite floats (positive ones if asked); errors name ``path`` itself."""
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if not isinstance(value, (list, tuple)) or len(value) != 3:
        raise ConfigError(path, f"expected a list of 3 numbers, got {value!r}")
    for i, x in enumerate(value):
        if not _is_number(x) or not math.isfinite(float(x)):
            raise ConfigError(path, f"entry {i}: expected a finite number, got {x!r}")
        if positive and float(x) <= 0.0:
            raise ConfigError(path, f"entry {i}: must be positive, got {x!r}")
    return (float(value[0]), float(value[1]), float(value[2]))


# --------------------------------------------------------------------------- #
# Obstacles
# --------------------------------------------------------------------------- #
@dataclass(frozen=True)
class Obstacle:
    """A static obstacle: a coal primitive placed in the world frame.

    Shapes and their parameters (all in [m]):

    * ``"box"``: ``size`` = full extents ``(x, y, z)`` along the obstacle's axes;
    * ``"sphere"``: ``radius``;
    * ``"cylinder"``: ``radius`` and ``length``, axis = the obstacle's z axis;
    * ``"capsule"``: ``radius`` and ``length`` of the cylindrical part (the
      hemispherical caps add ``radius`` at each end), axis = z;
    * ``"mesh"``: ``file`` (an STL, OBJ or DAE file, read by coal's assimp loader;
      absolute here, relative to the config's folder in a config) and ``scale``
      (per axis, applied in the mesh's frame). The obstacle is the mesh's convex
      hull (:func:`mesh_hull`), with a warning when the mesh is not convex.

    The pose is ``T_world_obstacle`` with translation ``position`` [m] and
    rotation ``rpy`` [rad] (URDF convention, ``R = Rz(yaw) Ry(pitch) Rx(roll)``).

    Give boxes real depth in every direction: a flat box lets EPA pick an
    out-of-plane normal during penetration, whose gradient vanishes in a planar
    problem.

    Attributes:
        name: Unique name, used in pair names ``"<robot geometry>~<name>"``.
        shape: One of ``"box"``, ``"sphere"``, ``"cylinder"``, ``"capsule"``.
        position: Position of the obstacle frame in the world [m].
        rpy: Roll, pitch, yaw of the obstacle frame [rad].
        size: Full extents of a box [m].
        radius: Radius of a sphere, cylinder or capsule [m].
        length: Length of a cylinder or of a capsule's cylindrical part [m].
        file: The mesh file of a ``"mesh"`` obstacle (absolute path).
        scale: The mesh's scale per axis (default 1).
    """

    name: str
    shape: str
    position: tuple[float, float, float]
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)
    size: tuple[float, float, float] | None = None
    radius: float | None = None
    length: float | None = None
    file: str | None = None
    scale: tuple[float, float, float] | None = None

    def __post_init__(self) -> None:
        path = f"obstacle {self.name!r}" if isinstance(self.name, str) else "obstacle"
        _check_name_and_shape(self.name, self.shape, path)
        params = SHAPE_PARAMETERS[self.shape]
        if self.shape == "mesh" and self.scale is None:
            object.__setattr__(self, "scale", _OPTIONAL_PARAMETERS["scale"])
        for key in _PARAMETER_KEYS:
            value = getattr(self, key)
            if key in params and value is None:
                raise ConfigError(f"{path}.{key}", f"missing (required for shape {self.shape!r})")
            if key not in params and value is not None:
                raise ConfigError(
                    f"{path}.{key}",
                    f"not a parameter of shape {self.shape!r}; it takes: {', '.join(params)}",
                )
        # Normalise to floats and tuples (frozen dataclass: go through object.__setattr__).
        object.__setattr__(self, "position", _vector3(self.position, f"{path}.position"))
        object.__setattr__(self, "rpy", _vector3(self.rpy, f"{path}.rpy"))
        if self.size is not None:
            object.__setattr__(self, "size", _vector3(self.size, f"{path}.size", positive=True))
        if self.radius is not None:
            object.__setattr__(self, "radius", _positive(self.radius, f"{path}.radius"))
        if self.length is not None:
            object.__setattr__(self, "length", _positive(self.length, f"{path}.length"))
        if self.scale is not None:
            object.__setattr__(self, "scale", _scale(self.scale, f"{path}.scale"))
        if self.file is not None:
            object.__setattr__(self, "file", _mesh_file(self.file, None, f"{path}.file"))
            mesh_hull(self.file, self.scale, f"{path}.file")  # unreadable: ConfigError now, not in the solver

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], path: str = "obstacles[0]", base_dir: str | Path | None = None) -> "Obstacle":
        """Build an obstacle from a configuration mapping, validating every key.

        Example::

            {"name": "box", "shape": "box", "size": [0.2, 0.2, 0.4],
             "position": [1.6, 0.0, 0.0], "rpy": [0.0, 0.0, 0.0]}

        Args:
            d: Mapping with keys ``name``, ``shape``, the shape's parameters
                (see :data:`SHAPE_PARAMETERS`), ``position`` and optionally ``rpy``.
            path: Key path of ``d`` in the configuration, used in error messages
                (e.g. ``"task.obstacles[0]"``).
            base_dir: The folder a relative mesh ``file`` is relative to (the
                config's folder); the current folder when None.

        Returns:
            The obstacle.

        Raises:
            ConfigError: On a missing, unknown or invalid key; ``error.path``
                names it, e.g. ``"task.obstacles[0].size"``.
        """
        if not isinstance(d, Mapping):
            raise ConfigError(path, f"expected a mapping, got {type(d).__name__}")
        for key in d:
            if key not in _ALL_KEYS:
                raise ConfigError(f"{path}.{key}", f"unknown key; allowed: {', '.join(_ALL_KEYS)}")
        for key in ("name", "shape", "position"):
            if key not in d:
                raise ConfigError(f"{path}.{key}", "missing")
        _check_name_and_shape(d["name"], d["shape"], path, keyed=True)
        shape = d["shape"]
        params = SHAPE_PARAMETERS[shape]
        for key in _PARAMETER_KEYS:
            if key in params and key not in d and key not in _OPTIONAL_PARAMETERS:
                raise ConfigError(f"{path}.{key}", f"missing (required for shape {shape!r})")
            if key not in params and key in d:
                raise ConfigError(
                    f"{path}.{key}",
                    f"not a parameter of shape {shape!r}; it takes: {', '.join(params)}",
                )
        kwargs: dict[str, Any] = {
            "position": _vector3(d["position"], f"{path}.position"),
            "rpy": _vector3(d.get("rpy", (0.0, 0.0, 0.0)), f"{path}.rpy"),
        }
        if "size" in d:
            kwargs["size"] = _vector3(d["size"], f"{path}.size", positive=True)
        if "radius" in d:
            kwargs["radius"] = _positive(d["radius"], f"{path}.radius")
        if "length" in d:
            kwargs["length"] = _positive(d["length"], f"{path}.length")
        if "scale" in d:
            kwargs["scale"] = _scale(d["scale"], f"{path}.scale")
        if "file" in d:
            kwargs["file"] = _mesh_file(d["file"], base_dir, f"{path}.file")
            mesh_hull(kwargs["file"], kwargs.get("scale", _OPTIONAL_PARAMETERS["scale"]), f"{path}.file")
        return cls(name=d["name"], shape=shape, **kwargs)

    def to_dict(self) -> dict[str, Any]:
        """The configuration mapping of this obstacle (inverse of :meth:`from_dict`)."""
        out: dict[str, Any] = {"name": self.name, "shape": self.shape}
        if self.size is not None:
            out["size"] = list(self.size)
        if self.radius is not None:
            out["radius"] = self.radius
        if self.length is not None:
            out["length"] = self.length
        if self.file is not None:
            out["file"] = self.file
        if self.scale is not None:
            out["scale"] = list(self.scale)
        out["position"] = list(self.position)
        out["rpy"] = list(self.rpy)
        return out

    def geometry(self) -> coal.CollisionGeometry:
        """A new coal primitive of this obstacle, in its own frame."""
        if self.shape == "box":
            assert self.size is not None
            return coal.Box(*self.size)
        if self.shape == "sphere":
            return coal.Sphere(self.radius)
        if self.shape == "cylinder":
            return coal.Cylinder(self.radius, self.length)
        if self.shape == "mesh":
            assert self.file is not None and self.scale is not None
            return mesh_hull(self.file, self.scale)
        return coal.Capsule(self.radius, self.length)

    @property
    def placement(self) -> pin.SE3:
        """``T_world_obstacle``: the obstacle frame in the world frame."""
        return pin.SE3(pin.rpy.rpyToMatrix(*self.rpy), np.array(self.position))


def _check_name_and_shape(name: Any, shape: Any, path: str, keyed: bool = False) -> None:
    name_path = f"{path}.name" if keyed else path
    shape_path = f"{path}.shape"
    if not isinstance(name, str) or not name:
        raise ConfigError(name_path, f"expected a non-empty string name, got {name!r}")
    if not isinstance(shape, str) or shape not in SHAPE_PARAMETERS:
        raise ConfigError(
            shape_path, f"unknown shape {shape!r}; allowed: {', '.join(SHAPE_PARAMETERS)}"
        )


def _scale(value: Any, path: str) -> tuple[float, float, float]:
    """A mesh scale: a positive finite number (every axis) or three of them."""
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if _is_number(value):
        s = _positive(value, path)
        return (s, s, s)
    if not isinstance(value, (list, tuple)):
        raise ConfigError(path, f"expected a positive number or a list of 3, got {value!r}")
    return _vector3(value, path, positive=True)


def _mesh_file(value: Any, base_dir: str | Path | None, path: str) -> str:
    """The absolute path of a mesh file (relative to ``base_dir``), which must exist."""
    if not isinstance(value, (str, Path)) or not str(value):
        raise ConfigError(path, f"expected a mesh file path (STL, OBJ or DAE), got {value!r}")
    f = Path(value).expanduser()
    if not f.is_absolute():
        f = (Path(base_dir) if base_dir is not None else Path.cwd()) / f
    if not f.is_file():
        raise ConfigError(path, f"mesh file {str(f)!r} not found")
    return str(f.resolve())


_HULLS: dict[tuple[str, tuple[float, float, float]], coal.ConvexBase] = {}


def mesh_hull(file: str, scale: Sequence[float] = (1.0, 1.0, 1.0), path: str = "file") -> coal.ConvexBase:
    """The convex hull of a mesh file (coal's assimp loader, then qhull), scale applied, in the mesh's frame.

    What a ``shape: mesh`` obstacle is checked as (a triangle soup has no inside,
    so coal could not report a penetration depth). A mesh that is not convex
    (trimesh's ``is_convex`` of the loaded triangles) warns that the hull is used
    and by how much it is larger. Hulls are cached by (file, scale) and kept alive
    (coal's distance solvers hold raw pointers to them).

    Raises:
        ConfigError: ``path`` names the key, if the file cannot be read as a mesh
            or has no volume.
    """
    import warnings

    key = (str(file), tuple(float(x) for x in scale))
    hull = _HULLS.get(key)
    if hull is not None:
        return hull
    try:
        bvh = coal.MeshLoader().load(str(file), np.asarray(key[1], dtype=float))
    except (ValueError, RuntimeError) as exc:
        msg = str(exc).split("message:")[-1].strip().replace("\n", " ")
        raise ConfigError(path, f"cannot read mesh {str(file)!r}: {msg}") from None
    if bvh.num_vertices < 4 or bvh.num_tris < 1:
        raise ConfigError(path, f"mesh {str(file)!r} has {bvh.num_vertices} vertices and {bvh.num_tris} triangles: no volume")
    try:
        hull = convex_hull(bvh)
    except (ValueError, RuntimeError) as exc:
        raise ConfigError(path, f"mesh {str(file)!r} has no convex hull (flat or degenerate?): {exc}") from None
    import trimesh

    vertices = np.asarray(bvh.vertices(), dtype=float)
    faces = np.array([[bvh.tri_indices(i)[j] for j in range(3)] for i in range(bvh.num_tris)], dtype=np.int64)
    mesh = trimesh.Trimesh(vertices, faces, process=True)
    if not mesh.is_convex:
        hull_volume = float(trimesh.Trimesh(vertices).convex_hull.volume)
        mesh_volume = abs(float(mesh.volume)) if mesh.is_watertight else float("nan")
        warnings.warn(
            f"{path}: mesh {Path(file).name!r} is not convex; its convex hull is used (coal signed distances need a "
            f"closed convex shape): hull volume {hull_volume:.4g} m^3"
            + (f" vs mesh {mesh_volume:.4g} m^3" if math.isfinite(mesh_volume) else " (the mesh is not closed)"),
            stacklevel=3,
        )
    _HULLS[key] = hull
    return hull


def obstacles_from_config(items: Any, path: str = "obstacles", base_dir: str | Path | None = None) -> list[Obstacle]:
    """Build a list of obstacles from a configuration list.

    Args:
        items: A list of obstacle mappings (see :meth:`Obstacle.from_dict`).
        path: Key path of the list, e.g. ``"task.obstacles"``.
        base_dir: The folder relative mesh files are relative to.

    Returns:
        The obstacles, in order.

    Raises:
        ConfigError: If ``items`` is not a list, an entry is invalid, or two
            obstacles share a name.
    """
    if not isinstance(items, (list, tuple)):
        raise ConfigError(path, f"expected a list of obstacles, got {type(items).__name__}")
    obstacles = [Obstacle.from_dict(item, f"{path}[{i}]", base_dir) for i, item in enumerate(items)]
    seen: dict[str, int] = {}
    for i, ob in enumerate(obstacles):
        if ob.name in seen:
            raise ConfigError(
                f"{path}[{i}].name", f"duplicate obstacle name {ob.name!r} (also {path}[{seen[ob.name]}])"
            )
        seen[ob.name] = i
    return obstacles


# --------------------------------------------------------------------------- #
# Signed distance
# --------------------------------------------------------------------------- #
def _planes(g: coal.CollisionGeometry) -> tuple[np.ndarray, np.ndarray] | None:
    """A polytope's face planes ``(N, offsets)``, ``N x + offsets = 0`` on a face (coal's convention); None for the others."""
    if isinstance(g, coal.ConvexBase) and g.num_normals_and_offsets:
        return np.asarray(g.normals(), dtype=float), np.asarray(g.offsets(), dtype=float)
    if isinstance(g, coal.Box):
        h = np.asarray(g.halfSide, dtype=float)
        return np.vstack((np.eye(3), -np.eye(3))), -np.concatenate((h, h))
    return None


def _distinct_directions(normals: np.ndarray, tol: float = 1e-6) -> list[np.ndarray]:
    """Up to three of the unit normals that differ (qhull splits a face into triangles: one plane several times)."""
    out: list[np.ndarray] = []
    rest = normals
    while len(rest) and len(out) < 3:
        out.append(rest[0])
        if len(rest) == 1:
            break
        d = rest - rest[0]
        rest = rest[np.einsum("ij,ij->i", d, d) > tol * tol]  # |n - n_0| > tol
    return out


def _plane_incidences(planes: tuple[np.ndarray, np.ndarray], x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The (point, plane) pairs of the points ``x`` (E, 3) and the planes within :data:`FEATURE_TOLERANCE` of each
    other, by point, then plane: a point is on a few of a hull's hundreds of planes."""
    N, offsets = planes
    # (E, F) residuals, a hull having up to ~1500 planes (the xarm7's links): by components, not x @ N.T, whose
    # BLAS call with an inner size of 3 took 2 ms on a loaded machine (its threads), and flat (np.nonzero of a 2-D
    # mask cost 10x np.flatnonzero there)
    r = x[:, :1] * N[:, 0]
    r += x[:, 1:2] * N[:, 1]
    r += x[:, 2:] * N[:, 2]
    r += offsets
    e, f = np.divmod(np.flatnonzero(np.abs(r, out=r) < FEATURE_TOLERANCE), len(N))  # coal's planes: n . x + offset = 0
    return e, f


def _feature_normals(N: np.ndarray, e: np.ndarray, f: np.ndarray, n_points: int, tol: float = 1e-6) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`_distinct_directions` of the planes through each of ``n_points`` points, all points at once, from their
    incidences ``(e, f)`` (point ``e`` on the plane of normal ``N[f]``; by point, then plane).

    Returns how many distinct normals the planes of each point have (0 to 3, 3 meaning three or more: a vertex)
    and the first two of them (n_points, 3 each; meaningful where there are as many): the first plane's normal, and
    the first one that differs from it by more than ``tol``.
    """
    count, n0, n1 = np.zeros(n_points, dtype=int), np.zeros((n_points, 3)), np.zeros((n_points, 3))

    def first(e: np.ndarray, f: np.ndarray, out: np.ndarray) -> np.ndarray:
        """Each point's first normal among the incidences (e, f) into ``out``; the incidences whose normal differs from it."""
        points, at = np.unique(e, return_index=True)
        out[points] = N[f[at]]
        count[points] += 1
        d = N[f] - out[e]
        return np.einsum("ij,ij->i", d, d) > tol * tol  # |n_f - n| > tol

    other = first(e, f, n0)
    e, f = e[other], f[other]
    other = first(e, f, n1)
    count[np.unique(e[other])] += 1
    return count, n0, n1


def _cross(a: np.ndarray, b: np.ndarray, axis: int = 1) -> np.ndarray:
    """``a x b`` along ``axis`` (stacked vectors, 3 long on that axis, broadcast), by components: ``np.cross`` moves the
    axes and checks its arguments on every call, which cost more than the products on a pair's 3-vectors (0.6 s of a
    Panda benchmark problem's curvature; 1.8 s of the differenced gradients of an xArm7 one). The same products and
    differences as ``np.cross``, so the same numbers bit for bit."""
    at = (slice(None),) * axis
    a0, a1, a2 = a[at + (0,)], a[at + (1,)], a[at + (2,)]
    b0, b1, b2 = b[at + (0,)], b[at + (1,)], b[at + (2,)]
    return np.stack((a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0), axis=axis)


def convex_hull(geometry: coal.BVHModelBase) -> coal.ConvexBase:
    """The convex hull of a mesh (its vertices in the mesh's frame, scale applied), by qhull.

    What :class:`SignedDistance` checks instead of a mesh, and what the viewer draws
    for a ghost robot.
    """
    vertices = coal.StdVec_Vec3s()
    vertices.extend(np.asarray(v, dtype=float) for v in geometry.vertices())
    return coal.Convex.convexHull(vertices, True, "Qt")


@dataclass
class _Witnesses:
    """coal's results at every column of one ``Q``: what the distances, their Jacobian and their curvature are made of.

    CasADi calls the value, Jacobian and Hessian callbacks at one iterate one after the other (and the value callback
    twice); :meth:`SignedDistance._witnesses` keeps the last of these per number of columns, so coal runs once an
    iterate and the Jacobian is made only when asked for (the line search's trial points need the values only).
    """

    key: bytes
    d: np.ndarray  # (n_pairs, n_nodes), C order: the callback's output
    normal: np.ndarray  # (n_nodes, n_pairs, 3): from the robot shape to the other one
    p1: np.ndarray  # (n_nodes, n_pairs, 3): the robot shape's witness point
    p2: np.ndarray  # (n_nodes, n_self_pairs, 3): a self pair's second witness point
    jw: np.ndarray  # (n_nodes, 6, nv): every joint's twist in the WORLD frame (Pinocchio's data.J)
    Q: np.ndarray  # (nq, n_nodes)
    jac: np.ndarray | None = None  # (n_nodes, n_pairs, nv), when first asked for


def _checked_obstacles(obstacles: Sequence[Obstacle]) -> tuple[Obstacle, ...]:
    """The obstacles of a :class:`SignedDistance`, each an :class:`Obstacle` with a name no other has.

    Raises:
        ConfigError: Not an Obstacle, or a name used twice (pair names must be unique).
    """
    out = tuple(obstacles)
    seen: set[str] = set()
    for i, ob in enumerate(out):
        if not isinstance(ob, Obstacle):
            raise ConfigError(f"obstacles[{i}]", f"expected an Obstacle, got {type(ob).__name__}")
        if ob.name in seen:
            raise ConfigError(f"obstacles[{i}].name", f"duplicate obstacle name {ob.name!r}")
        seen.add(ob.name)
    return out


def _robot_geometry_names(all_names: list[str], robot_geometries: Sequence[str] | str | None) -> list[str]:
    """The robot collision objects checked against the obstacles: all of them (model order) when None.

    Raises:
        RobotError: A name is not a collision object of the model (the message lists
            those that exist), or is listed twice.
    """
    if robot_geometries is None:
        return list(all_names)
    if isinstance(robot_geometries, str):
        robot_geometries = [robot_geometries]
    names = list(robot_geometries)
    for name in names:
        if name not in all_names:
            raise RobotError(not_found("collision geometry", name, all_names))
    dupes = sorted({n for n in names if names.count(n) > 1})
    if dupes:
        raise RobotError(f"collision geometries listed more than once: {', '.join(dupes)}")
    return names


def _checked_self_pairs(model: pin.Model, geom_model: pin.GeometryModel, all_names: list[str],
                        self_pairs: Sequence[tuple[str, str]]) -> list[tuple[str, ...]]:
    """The self-collision pairs as tuples, each of two collision objects on different joints.

    Raises:
        RobotError: A name is not a collision object, or both shapes move with one
            joint (their distance never changes, so the pair says nothing).
    """
    pairs = [tuple(p) for p in self_pairs]
    for a, b in pairs:
        for name in (a, b):
            if name not in all_names:
                raise RobotError(not_found("collision geometry", name, all_names) + " (self-collision pair)")
        ja = geom_model.geometryObjects[geom_model.getGeometryId(a)].parentJoint
        jb = geom_model.geometryObjects[geom_model.getGeometryId(b)].parentJoint
        if a == b or ja == jb:
            raise RobotError(f"self-collision pair {a}~{b}: both shapes move with joint {model.names[ja]!r}; their distance never changes")
    return pairs


def _distance_request() -> coal.DistanceRequest:
    """coal's distance request of every pair: signed distances (penetration depth when overlapping), our tolerances."""
    request = coal.DistanceRequest()
    request.enable_signed_distance = True
    request.gjk_tolerance = _GJK_TOLERANCE
    request.epa_tolerance = _EPA_TOLERANCE
    return request


class SignedDistance:
    """Signed distances of every (robot collision object, obstacle) pair and their gradients.

    ``d_k(q)`` is the separation distance [m] of pair ``k`` when apart and minus
    the penetration depth when overlapping (coal GJK/EPA). Pairs are ordered
    robot-geometry-major: pair ``r * n_obstacles + o`` is robot geometry ``r``
    against obstacle ``o``; the self-collision pairs (``self_pairs``) follow, in
    the order given, named ``"<geometry a>~<geometry b>"``. A :meth:`subset` keeps
    some of the pairs, in that order.

    Robot meshes (``BVHModel``) are replaced by their convex hulls by default: a
    triangle soup has no inside, so coal cannot report a penetration depth for
    it (a sphere inside a UR5 link mesh reads about 0 instead of -0.1 m). The
    hull is conservative for collision avoidance. Primitive shapes are used as
    they are.

    The object keeps its own ``pin.Data`` and ``pin.GeometryData`` and is not
    thread-safe. The given model and geometry model are not modified.

    Args:
        model: The robot's kinematic model.
        geom_model: Its collision geometry model (``pin.COLLISION``).
        obstacles: Static obstacles (unique names).
        robot_geometries: Names of the robot collision objects to check; all of
            them (in ``geom_model`` order) when ``None``.
        convex_hull_meshes: Use the convex hull of every mesh collision object
            (``True``, default) or the raw triangle mesh (``False``: only
            separation distances are meaningful).
        self_pairs: Pairs of the robot's own collision objects (by name) to check
            as well, e.g. from :func:`self_collision_pairs`; the obstacles may be
            empty then.

    Raises:
        RobotError: If a name in ``robot_geometries`` or ``self_pairs`` is not a
            collision object of ``geom_model`` (the message lists those that
            exist), or a self pair names one object twice or two objects on the
            same joint (their distance never changes).
        ConfigError: If two obstacles share a name.
    """

    def __init__(
        self,
        model: pin.Model,
        geom_model: pin.GeometryModel,
        obstacles: Sequence[Obstacle],
        robot_geometries: Sequence[str] | None = None,
        convex_hull_meshes: bool = True,
        self_pairs: Sequence[tuple[str, str]] = (),
    ) -> None:
        self._model = model
        self._geom_model = geom_model
        self._data = model.createData()
        self._obstacles: tuple[Obstacle, ...] = _checked_obstacles(obstacles)
        all_names = [go.name for go in geom_model.geometryObjects]
        names = _robot_geometry_names(all_names, robot_geometries)
        self._robot_names: tuple[str, ...] = tuple(names)
        # Self pairs: both objects move; each gets a slot in the robot-geometry tables.
        self_pairs = _checked_self_pairs(model, geom_model, all_names, self_pairs)
        slots = list(names) + [n for n in dict.fromkeys(x for p in self_pairs for x in p) if n not in names]
        self._geom_ids = [geom_model.getGeometryId(n) for n in slots]
        self._init_shapes(convex_hull_meshes)
        self._request = _distance_request()
        self._self_pairs: tuple[tuple[str, str], ...] = tuple((str(a), str(b)) for a, b in self_pairs)
        self._init_pairs(slots)
        self._parent_joints = [geom_model.geometryObjects[g].parentJoint for g in self._geom_ids]
        self._jacobian_mask = self._support_mask()  # (n_pairs, nv) bool
        smooth_robot = [isinstance(g, (coal.Sphere, coal.Capsule)) for g in self._robot_shapes]
        self._smooth_pairs = np.array(
            [self._obstacles[o].shape in SMOOTH_SHAPES if o >= 0 else (smooth_robot[r] and smooth_robot[other])
             for r, o, other in zip(self._pair_robot, self._pair_obstacle, self._pair_other)],
            dtype=bool,
        )

        # Pairs whose curvature is in closed form (curvature()): a robot hull or sphere against a sphere obstacle
        self._hull_planes = [_planes(g) for g in self._robot_shapes]
        # Every hull's normals in one array, slot r's from row _hull_start[r] (_feature_projectors)
        sizes = [0 if p is None else len(p[0]) for p in self._hull_planes]
        self._hull_start = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(np.intp)
        self._hull_normals = np.concatenate([p[0] for p in self._hull_planes if p is not None] or [np.zeros((0, 3))])
        self._closed_form_pairs = np.array(
            [o >= 0 and self._obstacles[o].shape == "sphere" and (self._hull_planes[r] is not None or isinstance(self._robot_shapes[r], coal.Sphere))
             for r, o in zip(self._pair_robot, self._pair_obstacle)], dtype=bool)

        # casadi.Callback objects by n_nodes (CasADi does not own them).
        self._callbacks: dict[int, tuple[ca.Callback, ...]] = {}
        self._init_queries()

    def _init_shapes(self, convex_hull_meshes: bool) -> None:
        """The coal shapes of the robot slots (mesh hulls by default) and of the obstacles, with their placements.

        Cached as Python objects because coal's ComputeDistance holds raw pointers to
        the geometries: they must stay alive as long as the solvers.
        """
        self._robot_shapes: list[coal.CollisionGeometry] = []
        for gid in self._geom_ids:
            g = self._geom_model.geometryObjects[gid].geometry
            if convex_hull_meshes and isinstance(g, coal.BVHModelBase):
                g = convex_hull(g)
            self._robot_shapes.append(g)
        self._obstacle_shapes = [ob.geometry() for ob in self._obstacles]

    def _init_pairs(self, slots: list[str]) -> None:
        """The pair tables, robot-geometry-major (every robot geometry against every obstacle), then the self pairs.

        One name per pair; a self pair's second shape is a robot slot (``_pair_other``),
        its obstacle index -1.
        """
        self._pair_robot: list[int] = []  # index into self._geom_ids
        self._pair_obstacle: list[int] = []  # index into self._obstacles, or -1 for a self pair
        self._pair_other: list[int] = []  # self pairs: the second shape's index into self._geom_ids, else -1
        self._pair_names: list[str] = []
        for r, rname in enumerate(self._robot_names):
            for o, ob in enumerate(self._obstacles):
                self._pair_robot.append(r)
                self._pair_obstacle.append(o)
                self._pair_other.append(-1)
                self._pair_names.append(f"{rname}{PAIR_SEPARATOR}{ob.name}")
        for a, b in self._self_pairs:
            ra, rb = slots.index(a), slots.index(b)
            self._pair_robot.append(ra)
            self._pair_obstacle.append(-1)
            self._pair_other.append(rb)
            self._pair_names.append(f"{a}{PAIR_SEPARATOR}{b}")

    # ----------------------------------------------------------------- info
    @property
    def pair_names(self) -> list[str]:
        """Pair names ``"<robot geometry>~<obstacle>"``, in output order."""
        return list(self._pair_names)

    @property
    def n_pairs(self) -> int:
        """Number of (robot geometry, obstacle) pairs."""
        return len(self._pair_names)

    @property
    def robot_geometries(self) -> list[str]:
        """Names of the robot collision objects that are checked against the obstacles."""
        return list(self._robot_names)

    @property
    def self_pairs(self) -> list[tuple[str, str]]:
        """The self-collision pairs (two robot collision objects), in output order after the obstacle pairs."""
        return list(self._self_pairs)

    @property
    def n_obstacle_pairs(self) -> int:
        """Number of (robot geometry, obstacle) pairs: the first rows of the output."""
        return sum(1 for o in self._pair_obstacle if o >= 0)

    def subset(self, keep: Sequence[int]) -> "SignedDistance":
        """The same evaluator on the pairs ``keep`` only (indices into :attr:`pair_names`).

        The pairs keep their order and names; the view has its own Pinocchio data,
        coal solvers and results and CasADi callbacks (the broad phase, :mod:`chaosplan.broad_phase`,
        gives the NLP this view while the evaluation checks every pair).

        Raises:
            ValueError: An index is not a pair of this evaluator.
        """
        idx = sorted({int(k) for k in keep})
        bad = [k for k in idx if not 0 <= k < self.n_pairs]
        if bad:
            raise ValueError(f"pair indices {bad} out of range: this evaluator has {self.n_pairs} pairs")
        sub = copy.copy(self)
        sub._data = self._model.createData()
        for name in ("_pair_robot", "_pair_obstacle", "_pair_other", "_pair_names"):
            setattr(sub, name, [getattr(self, name)[k] for k in idx])
        names = set(sub._pair_names)
        sub._self_pairs = tuple(p for p in self._self_pairs if f"{p[0]}{PAIR_SEPARATOR}{p[1]}" in names)
        sub._jacobian_mask = self._jacobian_mask[idx]
        sub._smooth_pairs = self._smooth_pairs[idx]
        sub._closed_form_pairs = self._closed_form_pairs[idx]
        sub._callbacks = {}
        sub._init_queries()
        return sub

    @property
    def box_pairs(self) -> np.ndarray:
        """Which pairs are a robot shape and a box obstacle, (n_pairs,) bool."""
        return np.array([o >= 0 and self._obstacles[o].shape == "box" for o in self._pair_obstacle], dtype=bool)

    def with_box_curvature(self) -> "SignedDistance":
        """The same evaluator with the box obstacles' pairs curved too (``solver.box_curvature``): their Hessian by
        differences of the gradient (:meth:`hessians`), which is the distance's own within a pair of witness features and
        an average across a change of them (a box's distance is not twice differentiable there)."""
        sub = self.subset(range(self.n_pairs))
        sub._smooth_pairs = self._smooth_pairs | self.box_pairs
        return sub

    def _init_queries(self) -> None:
        """The queries of this evaluator's pairs, and the tables of their gradient rows and curvature.

        One Pinocchio geometry model holds the robot slots' shapes (mesh hulls) on their joints and the obstacles on
        the universe joint, with the pairs as its collision pairs, in order: ``pin.computeDistances`` runs coal's
        ``ComputeDistance`` on every pair in C++ with the same shapes, request and placements as a query from Python
        (the same results, bit for bit, ``tests/test_collision.py``), where a Python loop over the pairs cost about
        1 us of calls a pair beside coal's own 0.3-1 us. The results' Python wrappers are made once: they refer to
        the results Pinocchio overwrites at every query.
        """
        gm = pin.GeometryModel()
        for gid, shape in zip(self._geom_ids, self._robot_shapes):
            go = self._geom_model.geometryObjects[gid]
            gm.addGeometryObject(pin.GeometryObject(go.name, go.parentJoint, go.placement, shape))
        n_slots = len(self._geom_ids)
        for o, (ob, shape) in enumerate(zip(self._obstacles, self._obstacle_shapes)):
            gm.addGeometryObject(pin.GeometryObject(f"{PAIR_SEPARATOR}obstacle {o}", 0, ob.placement, shape))
        for r, o, other in zip(self._pair_robot, self._pair_obstacle, self._pair_other):
            gm.addCollisionPair(pin.CollisionPair(r, n_slots + o if o >= 0 else other))
        gd = pin.GeometryData(gm)
        for k in range(self.n_pairs):
            gd.distanceRequests[k] = self._request
        self._pair_model, self._pair_data = gm, gd
        self._results = list(gd.distanceResults)
        self._placements = list(gd.oMg)  # the same: wrappers of the placements Pinocchio updates
        self._witness_cache: dict[int, _Witnesses] = {}
        # Gradient rows: the supports of each pair's shapes (a self pair's second shape apart), 0/1 per velocity.
        self._self_rows = np.flatnonzero(np.asarray(self._pair_other, dtype=int) >= 0)
        self._support_a = self._supports([self._parent_joints[r] for r in self._pair_robot])
        self._support_b = self._supports([self._parent_joints[self._pair_other[k]] for k in self._self_rows])
        # The closed-form curvature's sphere obstacles: centre and radius, and the robot sphere's radius (else 0)
        sphere = [o >= 0 and self._obstacles[o].shape == "sphere" for o in self._pair_obstacle]
        self._sphere_centre = np.array([self._obstacles[o].position if s else (0.0, 0.0, 0.0)
                                        for o, s in zip(self._pair_obstacle, sphere)], dtype=float).reshape(-1, 3)
        self._sphere_radius = np.array([float(self._obstacles[o].radius) if s else 0.0 for o, s in zip(self._pair_obstacle, sphere)])
        self._robot_radius = np.array([float(self._robot_shapes[r].radius) if isinstance(self._robot_shapes[r], coal.Sphere) else 0.0
                                       for r in self._pair_robot])
        self._moving = np.array([self._parent_joints[r] != 0 for r in self._pair_robot], dtype=bool)

    def _supports(self, joints: Sequence[int]) -> np.ndarray:
        """(len(joints), nv) 0/1: the velocities that move a point fixed to each joint (none for the universe)."""
        model = self._model
        out = np.zeros((len(joints), model.nv))
        for k, j in enumerate(joints):
            for a in model.supports[j]:
                if a != 0:
                    jm = model.joints[a]
                    out[k, jm.idx_v : jm.idx_v + jm.nv] = 1.0
        return out

    @property
    def obstacles(self) -> list[Obstacle]:
        """The obstacles, in order."""
        return list(self._obstacles)

    @property
    def jacobian_sparsity(self) -> np.ndarray:
        """Structural nonzeros of the (n_pairs, nv) Jacobian: the joints that move each robot shape."""
        return self._jacobian_mask.copy()

    def _support_mask(self) -> np.ndarray:
        model = self._model
        mask = np.zeros((self.n_pairs, model.nv), dtype=bool)
        for k, (r, other) in enumerate(zip(self._pair_robot, self._pair_other)):
            joints = set(model.supports[self._parent_joints[r]])
            if other >= 0:  # a self pair: the joints that move one shape and not the other
                joints ^= set(model.supports[self._parent_joints[other]])
            for j in joints:
                if j == 0:
                    continue
                jm = model.joints[j]
                mask[k, jm.idx_v : jm.idx_v + jm.nv] = True
        return mask

    # ------------------------------------------------------------ numerics
    def _check_q(self, q: Any) -> np.ndarray:
        q = np.asarray(q, dtype=float).reshape(-1)
        if q.shape != (self._model.nq,):
            raise ValueError(f"q must have {self._model.nq} entries, got shape {q.shape}")
        return q

    def _query(self, q: np.ndarray, pairs: Any = None) -> None:
        """coal on every pair (or on ``pairs``) at configuration ``q`` (contiguous, (nq,)): the results in
        ``self._results``, the joints' WORLD twists in ``self._data.J``.

        A pair's coal solver starts its support search where its last query ended (coal warm-starts it always), which
        can move a distance by far less than the GJK tolerance: the results are a function of each pair's sequence of
        queries, not of ``q`` alone, and the pairs not asked for keep theirs.
        """
        model, data = self._model, self._data
        pin.computeJointJacobians(model, data, q)  # runs the forward kinematics too
        pin.updateGeometryPlacements(model, data, self._pair_model, self._pair_data)
        if pairs is None:
            pin.computeDistances(self._pair_model, self._pair_data)
        else:
            for k in pairs:
                pin.computeDistance(self._pair_model, self._pair_data, int(k))

    def _read(self, d: np.ndarray, normal: np.ndarray, p1: np.ndarray, p2: np.ndarray) -> None:
        """The last query's distances (n_pairs,), normals and robot witness points (n_pairs, 3) and the self pairs'
        second witness points (n_self_pairs, 3), written into the arrays given."""
        res = self._results
        if not res:
            return
        d[:] = [r.min_distance for r in res]
        normal[:] = [r.normal for r in res]
        p1[:] = [r.getNearestPoint1() for r in res]
        if self._self_rows.size:
            p2[:] = [res[k].getNearestPoint2() for k in self._self_rows]

    def distances(self, q: np.ndarray) -> np.ndarray:
        """Signed distances [m] of every pair at configuration ``q``.

        Args:
            q: Configuration, shape (nq,).

        Returns:
            Signed distances, shape (n_pairs,); negative in penetration.
        """
        self._query(self._check_q(q))
        return np.array([r.min_distance for r in self._results], dtype=float).reshape(self.n_pairs)

    def closest_points(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Witness points and normals of every pair, in the world frame.

        Args:
            q: Configuration, shape (nq,).

        Returns:
            ``(p_robot, p_obstacle, normal)``, each (n_pairs, 3): the robot-side
            and obstacle-side witness points [m] and the unit normal from the
            robot shape to the obstacle, with ``p_obstacle - p_robot = d * normal``.
        """
        self._query(self._check_q(q))
        p1, p2, n = np.empty((self.n_pairs, 3)), np.empty((self.n_pairs, 3)), np.empty((self.n_pairs, 3))
        for k, res in enumerate(self._results):
            p1[k] = res.getNearestPoint1()
            p2[k] = res.getNearestPoint2()
            n[k] = res.normal
        return p1, p2, n

    def distances_and_jacobian(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Signed distances and their Jacobian at configuration ``q``.

        .. math:: \\frac{\\partial d_k}{\\partial q} = -n_k^T J_{p_k}(q)

        with ``p_k`` the robot-side witness point (attached to the geometry's
        parent joint) and ``n_k`` the unit normal from the robot shape to the
        obstacle. The Jacobian is with respect to the velocity (tangent) space,
        which is ``dq`` for revolute and prismatic joints.

        Args:
            q: Configuration, shape (nq,).

        Returns:
            ``(d, J)``: signed distances [m], shape (n_pairs,), and their
            Jacobian [m/rad or m/m], shape (n_pairs, nv).
        """
        q = self._check_q(q)
        d = np.empty(self.n_pairs)
        jac = np.zeros((self.n_pairs, self._model.nv))
        self._node(q, d, jac)
        return d, jac

    def _node(self, q: np.ndarray, d: np.ndarray, jac: np.ndarray, pairs: Any = None) -> None:
        """Fill d (n_pairs,) and jac (n_pairs, nv) at one configuration (only the rows of ``pairs``, when given)."""
        n = self.n_pairs
        dk, normal, p1, p2 = np.empty(n), np.empty((1, n, 3)), np.empty((1, n, 3)), np.empty((1, self._self_rows.size, 3))
        self._query(np.ascontiguousarray(q, dtype=float), pairs)
        self._read(dk, normal[0], p1[0], p2[0])  # the pairs not asked for: their last results, not used
        rows = self._gradient_rows(normal, p1, p2, self._data.J[None])[0]
        rows_of = slice(None) if pairs is None else pairs
        d[rows_of] = dk[rows_of]
        jac[rows_of] = rows[rows_of]

    def _gradient_rows(self, normal: np.ndarray, p1: np.ndarray, p2: np.ndarray, jw: np.ndarray) -> np.ndarray:
        r"""The distances' gradients (n_nodes, n_pairs, nv) from the witnesses (:class:`_Witnesses`' arrays).

        With the WORLD twists :math:`(V_a, W_a)` of the joints (Pinocchio's ``data.J``) the point ``p`` fixed to a
        joint moves with :math:`V_a + W_a \times p` for each joint ``a`` that supports it, so
        :math:`n^T J_p = (n^T V + (p \times n)^T W)` masked by the supports: one matrix product for every pair of
        every node, where a loop built each pair's row from its joint's LOCAL_WORLD_ALIGNED Jacobian (the same
        number, summed in another order: within 1e-15 of the row's largest entry).
        """
        rows = np.matmul(np.concatenate((normal, _cross(p1, normal, 2)), axis=2), jw) * self._support_a
        s = self._self_rows
        if s.size:  # a self pair: the second witness point moves with its own joint
            ns = normal[:, s]
            rows[:, s] -= np.matmul(np.concatenate((ns, _cross(p2, ns, 2)), axis=2), jw) * self._support_b
        return np.negative(rows, out=rows)

    def _witnesses(self, Q: np.ndarray) -> _Witnesses:
        """coal's results at every column of ``Q`` (nq, n_nodes): the last ones per number of columns, or new ones."""
        Q = np.ascontiguousarray(Q, dtype=float)
        key, n_nodes = Q.tobytes(), Q.shape[1]
        w = self._witness_cache.get(n_nodes)
        if w is not None and w.key == key:
            return w
        n, nv = self.n_pairs, self._model.nv
        d = np.empty((n_nodes, n))
        w = _Witnesses(key, d, np.empty((n_nodes, n, 3)), np.empty((n_nodes, n, 3)), np.empty((n_nodes, self._self_rows.size, 3)),
                       np.empty((n_nodes, 6, nv)), Q.copy())
        for i, q in enumerate(np.ascontiguousarray(Q.T)):
            self._query(q)
            self._read(d[i], w.normal[i], w.p1[i], w.p2[i])
            w.jw[i] = self._data.J
        w.d = np.ascontiguousarray(d.T)
        self._witness_cache[n_nodes] = w
        return w

    def hessians(self, q: np.ndarray, step: float = HESSIAN_STEP) -> np.ndarray:
        r"""Second derivatives of every pair's signed distance at ``q``, by central differences of the gradient.

        .. math:: \frac{\partial^2 d_k}{\partial q_m \partial q} \approx
                  \frac{\nabla d_k(q + h e_m) - \nabla d_k(q - h e_m)}{2h}

        coal gives the gradient (witness points and normal) but no curvature, so the
        curvature is differenced from the analytic gradient (``2 nv`` distance queries);
        the result is symmetrised and accurate to about ``step^2`` plus the GJK
        tolerance over ``step``. Only pairs whose obstacle is strictly convex (sphere,
        capsule: the distance to it is continuously differentiable in the robot's
        pose) get a curvature; the others (box, cylinder: flat faces, where the
        witness points jump between faces and edges) get zero, because a differenced
        "curvature" across such a jump is an artefact (with it, IPOPT ended at a worse
        local optimum past a box post).

        Args:
            q: Configuration, shape (nq,).
            step: Difference step ``h`` [rad or m].

        Returns:
            Hessians, shape (n_pairs, nv, nv).
        """
        q = self._check_q(q)
        return self._node_hessians(q, step)

    def curvature(self, q: np.ndarray, lam: np.ndarray) -> np.ndarray:
        r"""The multiplier-weighted curvature :math:`\sum_k \lambda_k \nabla^2 d_k(q)`, (nv, nv).

        Closed form for a pair of a robot mesh's hull (or a robot box or sphere) and a sphere obstacle
        of centre ``c`` and radius ``R``: :math:`d = \varphi(x(q)) - R` with :math:`x = M_g(q)^{-1} c`
        the centre in the shape's frame and :math:`\varphi` the distance to the fixed shape, whose
        Hessian is :math:`(I - m m^T - T)/\rho` (``m`` the unit normal towards ``c``, :math:`\rho = d + R`,
        ``T`` the projector on the witness feature's tangent space: 0 at a vertex, :math:`e e^T` on an
        edge of direction ``e``, :math:`I - m m^T` on a face; the feature is read from the hull's
        planes through the witness point). With the world-frame joint twists
        :math:`S_a = (v_a, \omega_a)` (Pinocchio's ``WORLD`` Jacobian), :math:`J_c = V + W \times c`
        the Jacobian of the body point at ``c`` and :math:`\partial S_a / \partial q_b = S_b \times S_a`
        for ``b`` supporting ``a``:

        .. math:: \nabla^2 d_{ab} = \frac{(J_c^T (I - m m^T - T) J_c)_{ab}}{\rho}
                  + m \cdot (\omega_b \times J_{c,a})
                  - [b \preceq a]\, m \cdot (\omega_b \times v_a + v_b \times \omega_a + (\omega_b \times \omega_a) \times c)

        One coal query per pair (the value callback's, at the same iterate), where :meth:`hessians` differences the
        gradient with ``2 nv`` queries per pair (62 % of a Panda benchmark problem's time); the two agree
        where the witness feature does not change within the difference step
        (``tests/test_collision.py``). The other pairs with curvature (capsule obstacles, robot
        primitives other than spheres, self pairs of spheres and capsules) keep :meth:`hessians`;
        boxes, cylinders and meshes as obstacles get zero, as there.

        Args:
            q: Configuration, shape (nq,).
            lam: Weights, shape (n_pairs,).
        """
        q = self._check_q(q)
        lam = np.asarray(lam, dtype=float).reshape(-1, 1)
        return self._hessian_blocks(q[:, None], lam)[0]

    def _hessian_blocks(self, Q: np.ndarray, lam: np.ndarray) -> np.ndarray:
        """:meth:`curvature` at every column of ``Q`` (nq, n_nodes) with the weights ``lam`` (n_pairs, n_nodes): (n_nodes, nv, nv)."""
        nv = self._model.nv
        blocks = np.zeros((Q.shape[1], nv, nv))
        weighted = self._smooth_pairs[:, None] & (lam != 0.0)
        rest = weighted & ~self._closed_form_pairs[:, None]
        for i in np.flatnonzero(rest.any(axis=0)):
            ks = np.flatnonzero(rest[:, i])
            blocks[i] += np.tensordot(lam[ks, i], self._node_hessians(np.ascontiguousarray(Q[:, i], dtype=float), HESSIAN_STEP, ks)[ks], axes=1)
        closed = weighted & (self._closed_form_pairs & self._moving)[:, None]
        if closed.any():
            self._add_closed_form(blocks, self._witnesses(Q), lam, closed)
        return blocks

    def _add_closed_form(self, blocks: np.ndarray, w: _Witnesses, lam: np.ndarray, closed: np.ndarray) -> None:
        """Add :meth:`curvature`'s closed form of the entries ``closed`` (n_pairs, n_nodes) to ``blocks``, all entries at once.

        The entries are the (node, pair) ones in node-major order; each one's terms are stacked as the loop over one
        node's pairs stacked them, and summed per node (``np.add.reduceat``).
        """
        node, k = np.nonzero(closed.T)
        rho = w.d[k, node] + self._sphere_radius[k] + self._robot_radius[k]
        keep = rho > 1e-9  # in contact: no curvature
        node, k, rho = node[keep], k[keep], rho[keep]
        if node.size == 0:
            return
        weight = lam[k, node]
        c, m = self._sphere_centre[k], w.normal[node, k]
        P = self._feature_projectors(w, node, k)
        S = w.jw[node] * self._support_a[k][:, None, :]  # the parent joint's WORLD Jacobian
        V, W = S[:, :3], S[:, 3:]  # (E, 3, nv)
        Jc = V - _cross(c[:, :, None], W)  # the body point at c: v_a + omega_a x c
        mxW, mxV = _cross(m[:, :, None], W), _cross(m[:, :, None], V)  # column b: m x omega_b, m x v_b
        cxmxW = _cross(_cross(c, m)[:, :, None], W)
        JcT = np.swapaxes(Jc, 1, 2)
        supported = np.matmul(np.swapaxes(V, 1, 2), mxW) + np.matmul(np.swapaxes(W, 1, 2), mxV + cxmxW)  # b supporting a
        terms = (weight / rho)[:, None, None] * np.matmul(JcT, np.matmul(P, Jc)) + weight[:, None, None] * np.matmul(JcT, mxW)
        nodes, starts = np.unique(node, return_index=True)
        Hc = np.add.reduceat(terms, starts, axis=0) - np.tril(np.add.reduceat(weight[:, None, None] * supported, starts, axis=0))
        blocks[nodes] += 0.5 * (Hc + np.swapaxes(Hc, 1, 2))

    def _feature_projectors(self, w: _Witnesses, node: np.ndarray, k: np.ndarray) -> np.ndarray:
        """``I - m m^T - T`` of the entries (node, pair ``k``; node-major), (E, 3, 3): ``T`` the projector on the tangent
        space of the robot hull's witness feature (0 at a vertex, ``e e^T`` on an edge of direction ``e``,
        ``I - m m^T`` on a face), read from the hull's planes through the witness point."""
        m = w.normal[node, k]
        P = np.eye(3) - m[:, :, None] * m[:, None, :]
        slot = np.asarray(self._pair_robot)[k]
        hull = np.flatnonzero([self._hull_planes[r] is not None for r in slot])
        if hull.size == 0:
            return P
        R, t = self._slot_placements(w, node[hull], slot[hull])
        x = np.einsum("eji,ej->ei", R, w.p1[node[hull], k[hull]] - t)  # the witness point in the shape's frame
        # The incidences slot by slot (each point against its own hull's planes), the features of all at once: one
        # pass for the 15 slots of a Panda instead of one each (6.6 -> 2.1 ms a call with every entry weighted)
        at, on = [], []
        for r in np.unique(slot[hull]):
            of = np.flatnonzero(slot[hull] == r)
            e, f = _plane_incidences(self._hull_planes[r], x[of])
            at.append(of[e])
            on.append(f + self._hull_start[r])
        e, f = np.concatenate(at), np.concatenate(on)
        order = np.argsort(e, kind="stable")  # by point, each point's planes in their order
        count, n0, n1 = _feature_normals(self._hull_normals, e[order], f[order], len(x))
        P[hull[count == 1]] = 0.0  # a face
        edge = count == 2
        if edge.any():
            d = np.einsum("eij,ej->ei", R[edge], _cross(n0[edge], n1[edge]))
            d /= np.sqrt(np.einsum("ei,ei->e", d, d))[:, None]
            P[hull[edge]] -= d[:, :, None] * d[:, None, :]
        return P

    def _slot_placements(self, w: _Witnesses, node: np.ndarray, slot: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Rotations (E, 3, 3) and translations (E, 3) of the robot slots ``slot`` at the configurations ``node``
        (ascending) of ``w``: the kinematics again, once a node, as the value pass keeps no placement (reading them
        there would cost about as much as its queries, for the few entries the curvature weighs)."""
        model, data, placements = self._model, self._data, self._placements
        H = np.empty((node.size, 4, 4))
        bounds = np.flatnonzero(np.r_[True, node[1:] != node[:-1], True])
        for a, b in zip(bounds[:-1].tolist(), bounds[1:].tolist()):
            pin.computeJointJacobians(model, data, np.ascontiguousarray(w.Q[:, node[a]]))
            pin.updateGeometryPlacements(model, data, self._pair_model, self._pair_data)
            H[a:b] = [placements[r].homogeneous for r in slot[a:b].tolist()]
        return H[:, :3, :3], H[:, :3, 3]

    def _node_hessians(self, q: np.ndarray, step: float, pairs: np.ndarray | None = None) -> np.ndarray:
        nv = self._model.nv
        H = np.zeros((self.n_pairs, nv, nv))
        smooth = np.flatnonzero(self._smooth_pairs) if pairs is None else pairs  # the others have no curvature
        if smooth.size == 0:
            return H
        d = np.empty(self.n_pairs)
        jp, jm = np.zeros((self.n_pairs, nv)), np.zeros((self.n_pairs, nv))
        for m in range(nv):
            # Only the pairs joint m moves: the others' gradient does not change with q_m (on an arm's
            # chain about half the queries; the Panda's curvature was 0.23 s of every Hessian around a sphere).
            moved = smooth[self._jacobian_mask[smooth, m]]
            if moved.size == 0:
                continue
            e = np.zeros(nv)
            e[m] = step
            self._node(q + e, d, jp, moved)
            self._node(q - e, d, jm, moved)
            H[moved, m, :] = (jp[moved] - jm[moved]) / (2.0 * step)
        return 0.5 * (H + np.transpose(H, (0, 2, 1)))

    def _evaluate_nodes(self, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Distances (n_pairs, n_nodes) and Jacobians (n_nodes, n_pairs, nv) of every column of Q."""
        w = self._witnesses(Q)
        if w.jac is None:
            w.jac = self._gradient_rows(w.normal, w.p1, w.p2, w.jw)
        return w.d, w.jac

    # ------------------------------------------------------------- CasADi
    def casadi_function(self, n_nodes: int) -> ca.Function:
        """A named CasADi function of the signed distances at ``n_nodes`` nodes.

        ``signed_distance(q) -> d`` with ``q`` of shape (nq, n_nodes), one
        column per time node, and ``d`` of shape (n_pairs, n_nodes). It is a
        numeric ``casadi.Callback`` (no symbolic expansion: ``Function.expand``
        and code generation do not apply; embed it in MX graphs). Its Jacobian
        is another callback whose declared sparsity is block-diagonal (column
        ``i`` of ``d`` depends only on column ``i`` of ``q``, and pair ``k``
        only on the joints that move its robot shape). Its second derivative
        is declared structurally zero, so IPOPT's exact Hessian of the rest of
        the NLP can be used ("zero declared curvature" of the distance).

        The callbacks are kept alive by this object (CasADi does not own
        them): keep the ``SignedDistance`` alive while the function is used.
        Repeated calls with the same ``n_nodes`` return the same function.

        Args:
            n_nodes: Number of time nodes (columns of ``q``).

        Returns:
            The ``casadi.Function`` named ``"signed_distance"``.

        Raises:
            RobotError: If the model has nq != nv (e.g. continuous or free-flyer
                joints): the Jacobian is with respect to the tangent space.
        """
        if int(n_nodes) != n_nodes or n_nodes < 1:
            raise ValueError(f"n_nodes must be a positive integer, got {n_nodes!r}")
        n_nodes = int(n_nodes)
        if self._model.nq != self._model.nv:
            raise RobotError(
                f"signed-distance callback needs nq == nv (revolute/prismatic joints); "
                f"model {self._model.name!r} has nq={self._model.nq}, nv={self._model.nv}"
            )
        if n_nodes not in self._callbacks:
            jac_cb = _DistanceJacobianCallback(self, n_nodes)
            fun_cb = _DistanceCallback(self, n_nodes, jac_cb)
            self._callbacks[n_nodes] = (fun_cb, jac_cb)
        return self._callbacks[n_nodes][0]

    def lagrangian_hessian_function(self, n_nodes: int) -> ca.Function:
        r"""The curvature of multiplier-weighted distances, for an NLP's Hessian of the Lagrangian.

        ``signed_distance_hess(q, lam) -> H`` with ``q`` (nq, n_nodes), ``lam``
        (n_pairs, n_nodes) and ``H`` the (nq n_nodes, nq n_nodes) block-diagonal matrix
        :math:`\sum_{k,i} \lambda_{k,i} \nabla^2_{q} d_k(q_i)` over ``vec(q)``
        (column-major, as CasADi flattens), from :meth:`hessians`. The function
        returned by :meth:`casadi_function` declares zero curvature (CasADi cannot
        differentiate a callback twice); a problem that assembles its own Hessian adds
        this one at the distance arguments' variables. Kept alive by this object.

        Args:
            n_nodes: Number of configurations (columns of ``q``).
        """
        if int(n_nodes) != n_nodes or n_nodes < 1:
            raise ValueError(f"n_nodes must be a positive integer, got {n_nodes!r}")
        n_nodes = int(n_nodes)
        key = -n_nodes  # the value and Jacobian callbacks use the positive key
        if key not in self._callbacks:
            self._callbacks[key] = (_DistanceHessianCallback(self, n_nodes),)
        return self._callbacks[key][0]

    def _casadi_hess_sparsity(self, n_nodes: int) -> ca.Sparsity:
        """Block-diagonal (nq n_nodes)^2 sparsity: per node, the joints that move any robot shape."""
        nq = self._model.nq
        moved = np.flatnonzero(self._jacobian_mask.any(axis=0))
        block = np.zeros((nq, nq), dtype=bool)
        block[np.ix_(moved, moved)] = True
        rows, cols = np.nonzero(np.kron(np.eye(n_nodes, dtype=bool), block))
        return ca.Sparsity.triplet(nq * n_nodes, nq * n_nodes, rows.tolist(), cols.tolist())

    def _casadi_jac_sparsity(self, n_nodes: int) -> ca.Sparsity:
        """Block-diagonal (n_pairs n_nodes, nq n_nodes) sparsity of d(vec d)/d(vec q).

        CasADi vectorises column-major: entry (k, i) of d is row i*n_pairs + k,
        entry (j, i) of q is column i*nq + j.
        """
        n_pairs, nq = self.n_pairs, self._model.nq
        rows_b, cols_b = np.nonzero(self._jacobian_mask)
        rows = (rows_b[None, :] + n_pairs * np.arange(n_nodes)[:, None]).ravel()
        cols = (cols_b[None, :] + nq * np.arange(n_nodes)[:, None]).ravel()
        return ca.Sparsity.triplet(n_pairs * n_nodes, nq * n_nodes, rows.tolist(), cols.tolist())

    def _casadi_jac_nonzeros(self, J: np.ndarray) -> np.ndarray:
        """Nonzeros of the block-diagonal Jacobian in CasADi's (column-compressed) order.

        Args:
            J: Per-node Jacobians, shape (n_nodes, n_pairs, nv).
        """
        # Per block, column-major: columns j ascending, rows k ascending within a column.
        mask_t = self._jacobian_mask.T  # (nv, n_pairs)
        return np.transpose(J, (0, 2, 1))[:, mask_t].ravel()


def _matrix(buffer: memoryview, n_cols: int) -> np.ndarray:
    """A dense callback input from CasADi's buffer (its nonzeros, column-major) as an (n_rows, n_cols) array, copied."""
    return np.frombuffer(buffer, dtype=np.float64).reshape(n_cols, -1).T.copy()


def _output(buffer: memoryview) -> np.ndarray:
    """A callback output's buffer (its nonzeros, in CasADi's order) as a writable array.

    The callbacks work on CasADi's buffers (``eval_buffer``), not on DMs: making a DM of a numpy array cost about
    50 ns an entry (0.15 ms of a Panda plan's 1.6 ms Hessian call, most of its 0.6 ms Jacobian call)."""
    return np.frombuffer(buffer, dtype=np.float64)


class _DistanceCallback(ca.Callback):
    """Numeric CasADi callback q (nq, n_nodes) -> d (n_pairs, n_nodes)."""

    def __init__(self, owner: SignedDistance, n_nodes: int, jac_cb: "_DistanceJacobianCallback") -> None:
        ca.Callback.__init__(self)
        self._owner = owner
        self._n_nodes = n_nodes
        self._jac_cb = jac_cb
        self._jac_sp = owner._casadi_jac_sparsity(n_nodes)
        self.construct("signed_distance", {})

    def get_n_in(self) -> int:
        return 1

    def get_n_out(self) -> int:
        return 1

    def get_name_in(self, i: int) -> str:
        return "q"

    def get_name_out(self, i: int) -> str:
        return "d"

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        return ca.Sparsity.dense(self._owner._model.nq, self._n_nodes)

    def get_sparsity_out(self, i: int) -> ca.Sparsity:
        return ca.Sparsity.dense(self._owner.n_pairs, self._n_nodes)

    def has_eval_buffer(self) -> bool:
        return True

    def eval_buffer(self, arg: tuple, res: tuple) -> int:
        if res[0] is not None:
            _output(res[0])[:] = self._owner._witnesses(_matrix(arg[0], self._n_nodes)).d.ravel(order="F")
        return 0

    def has_jac_sparsity(self, oind: int, iind: int) -> bool:
        return True

    def get_jac_sparsity(self, oind: int, iind: int, symmetric: bool) -> ca.Sparsity:
        return self._jac_sp

    def has_jacobian(self) -> bool:
        return True

    def get_jacobian(self, name: str, inames: list, onames: list, opts: dict) -> ca.Function:
        return self._jac_cb


class _DistanceJacobianCallback(ca.Callback):
    """Numeric CasADi callback (q, d) -> d(vec d)/d(vec q), block-diagonal, zero curvature."""

    def __init__(self, owner: SignedDistance, n_nodes: int) -> None:
        ca.Callback.__init__(self)
        self._owner = owner
        self._n_nodes = n_nodes
        self._sp = owner._casadi_jac_sparsity(n_nodes)
        self._hess: ca.Function | None = None
        self.construct("signed_distance_jac", {})

    def get_n_in(self) -> int:
        return 2  # the inputs and the nominal outputs of signed_distance

    def get_n_out(self) -> int:
        return 1

    def get_name_in(self, i: int) -> str:
        return ("q", "out_d")[i]

    def get_name_out(self, i: int) -> str:
        return "jac_d_q"

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        if i == 0:
            return ca.Sparsity.dense(self._owner._model.nq, self._n_nodes)
        return ca.Sparsity.dense(self._owner.n_pairs, self._n_nodes)

    def get_sparsity_out(self, i: int) -> ca.Sparsity:
        return self._sp

    def has_eval_buffer(self) -> bool:
        return True

    def eval_buffer(self, arg: tuple, res: tuple) -> int:
        if res[0] is not None:
            _, J = self._owner._evaluate_nodes(_matrix(arg[0], self._n_nodes))
            _output(res[0])[:] = self._owner._casadi_jac_nonzeros(J)
        return 0

    def has_jac_sparsity(self, oind: int, iind: int) -> bool:
        return True

    def get_jac_sparsity(self, oind: int, iind: int, symmetric: bool) -> ca.Sparsity:
        return ca.Sparsity(self._sp.numel(), self.sparsity_in(iind).numel())

    def has_jacobian(self) -> bool:
        return True

    def get_jacobian(self, name: str, inames: list, onames: list, opts: dict) -> ca.Function:
        # Zero declared curvature: the Jacobian of the Jacobian is structurally zero.
        ins = [ca.MX.sym(n, self.sparsity_in(i)) for i, n in enumerate(inames[:2])]
        ins.append(ca.MX.sym(inames[2], self._sp))
        outs = [ca.MX(ca.Sparsity(self._sp.numel(), self.sparsity_in(i).numel())) for i in range(2)]
        return ca.Function(name, ins, outs, inames, onames, opts)


class _DistanceHessianCallback(ca.Callback):
    """Numeric CasADi callback (q, lam) -> sum_k lam_k Hess d_k, block-diagonal over the nodes."""

    def __init__(self, owner: SignedDistance, n_nodes: int) -> None:
        ca.Callback.__init__(self)
        self._owner = owner
        self._n_nodes = n_nodes
        self._sp = owner._casadi_hess_sparsity(n_nodes)
        nq = owner._model.nq
        rows, cols = (np.asarray(x) for x in self._sp.get_triplet())  # column-major: the nonzeros' order
        self._node_of, self._row_of, self._col_of = rows // nq, rows % nq, cols % nq
        self.construct("signed_distance_hess", {})

    def get_n_in(self) -> int:
        return 2

    def get_n_out(self) -> int:
        return 1

    def get_name_in(self, i: int) -> str:
        return ("q", "lam")[i]

    def get_name_out(self, i: int) -> str:
        return "hess_lam_d_q"

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        rows = self._owner._model.nq if i == 0 else self._owner.n_pairs
        return ca.Sparsity.dense(rows, self._n_nodes)

    def get_sparsity_out(self, i: int) -> ca.Sparsity:
        return self._sp

    def has_eval_buffer(self) -> bool:
        return True

    def eval_buffer(self, arg: tuple, res: tuple) -> int:
        if res[0] is None:
            return 0
        owner = self._owner
        Q, lam = _matrix(arg[0], self._n_nodes), _matrix(arg[1], self._n_nodes)
        # The pairs whose multiplier is a small fraction of the largest get no curvature: inactive constraints'
        # multipliers (IPOPT's barrier over the slack) are far below the active ones', and their curvature was most
        # of a plan's time (a Panda problem: 30 -> 21 s at 1e-3, the same plan; 1e-2 was faster there but turned a
        # UR5 problem infeasible that 1e-3 and 0 solve)
        lam = np.where(np.abs(lam) >= CURVATURE_CUTOFF * np.abs(lam).max(initial=0.0), lam, 0.0)
        blocks = owner._hessian_blocks(Q, lam)
        _output(res[0])[:] = blocks[self._node_of, self._row_of, self._col_of]  # the declared nonzeros, in order
        return 0


# --------------------------------------------------------------------------- #
# Self-collision pairs
# --------------------------------------------------------------------------- #
@dataclass(frozen=True)
class SelfCollisionPairs:
    """Which pairs of the robot's own collision objects are checked, and why the others are not.

    Attributes:
        kept: The pairs checked, ``(a, b)`` with ``a`` before ``b`` in the geometry model.
        rule: ``"srdf"`` (the SRDF's ``disable_collisions`` removed) or ``"default"``
            (adjacent links and pairs in contact at the start removed).
        srdf: The SRDF file for rule ``"srdf"``, else None.
        n_candidates: Pairs of collision objects on different joints (Pinocchio's
            ``addAllCollisionPairs``).
        dropped_srdf: Pairs the SRDF disables (rule ``"srdf"``).
        dropped_adjacent: Pairs on a joint and its parent joint (rule ``"default"``).
        dropped_in_contact: Pairs within the margin at a fixed end configuration
            (``task.q0`` or ``task.qf``), with their distance [m] there: a constraint on them
            could not hold at that node.
    """

    kept: tuple[tuple[str, str], ...]
    rule: str
    srdf: str | None = None
    n_candidates: int = 0
    dropped_srdf: tuple[tuple[str, str], ...] = ()
    dropped_adjacent: tuple[tuple[str, str], ...] = ()
    dropped_in_contact: tuple[tuple[str, str, float], ...] = ()

    def to_dict(self) -> dict[str, Any]:
        """The ``self_collision`` entry of result.json (pairs as ``"a~b"`` names)."""
        name = PAIR_SEPARATOR.join
        return {
            "rule": self.rule,
            "srdf": self.srdf,
            "n_candidates": self.n_candidates,
            "n_kept": len(self.kept),
            "kept": [name(p) for p in self.kept],
            "dropped_srdf": [name(p) for p in self.dropped_srdf],
            "dropped_adjacent": [name(p) for p in self.dropped_adjacent],
            "dropped_in_contact": [{"pair": name((a, b)), "distance": d} for a, b, d in self.dropped_in_contact],
        }


def self_collision_pairs(
    model: pin.Model,
    geom_model: pin.GeometryModel,
    srdf: str | Path | None = None,
    end_configurations: Sequence[np.ndarray] = (),
    margin: float = 0.0,
) -> SelfCollisionPairs:
    """The self-collision pairs to check: the SRDF's rule, or the default one without an SRDF.

    Candidates are every pair of collision objects on different joints (Pinocchio's
    ``GeometryModel.addAllCollisionPairs``; two shapes on one joint never move
    apart). With an SRDF, Pinocchio's ``removeCollisionPairs`` drops its
    ``disable_collisions`` (link names, which Pinocchio maps to the links' shapes).
    Without one, the default drops pairs on adjacent links (a joint and its parent
    joint: they touch at the joint by construction). Either way, pairs within
    ``margin`` at a fixed end configuration are dropped as well (the constraint could
    not hold there); their distance is that of :class:`SignedDistance` (mesh convex
    hulls), and a warning names them.

    Args:
        model: The robot's kinematic model (after any locked joints are removed).
        geom_model: Its collision geometry model (not modified: a copy gets the pairs).
        srdf: The SRDF file, or None for the default rule.
        end_configurations: The configurations the plan is fixed at (start, goal).
        margin: The least distance [m] the constraint asks for.

    Raises:
        RobotError: If Pinocchio cannot read the SRDF.
    """
    import warnings

    gm = geom_model.copy()
    gm.addAllCollisionPairs()
    names = [go.name for go in geom_model.geometryObjects]

    def pairs_of(g: pin.GeometryModel) -> list[tuple[str, str]]:
        return [(names[p.first], names[p.second]) for p in g.collisionPairs]

    candidates = pairs_of(gm)
    dropped_srdf: list[tuple[str, str]] = []
    dropped_adjacent: list[tuple[str, str]] = []
    if srdf is not None:
        try:
            pin.removeCollisionPairs(model, gm, str(srdf))
        except (ValueError, RuntimeError, OSError) as exc:
            raise RobotError(f"cannot read SRDF {srdf}: {exc}") from exc
        kept = pairs_of(gm)
        dropped_srdf = [p for p in candidates if p not in set(kept)]
    else:
        kept = []
        for a, b in candidates:
            ja = geom_model.geometryObjects[geom_model.getGeometryId(a)].parentJoint
            jb = geom_model.geometryObjects[geom_model.getGeometryId(b)].parentJoint
            (dropped_adjacent if model.parents[ja] == jb or model.parents[jb] == ja else kept).append((a, b))
    in_contact: dict[tuple[str, str], float] = {}
    if kept and len(end_configurations):
        sd = SignedDistance(model, geom_model, [], robot_geometries=[], self_pairs=kept)
        for q in end_configurations:
            for pair, d in zip(kept, sd.distances(q)):
                if d <= margin:
                    in_contact[pair] = min(float(d), in_contact.get(pair, math.inf))
    if in_contact:
        warnings.warn(
            "self-collision: not checking "
            + ", ".join(f"{PAIR_SEPARATOR.join(p)} ({d:.3g} m)" for p, d in in_contact.items())
            + f": within the margin {margin:g} m already at the start or goal configuration",
            stacklevel=2,
        )
    return SelfCollisionPairs(
        kept=tuple(p for p in kept if p not in in_contact),
        rule="srdf" if srdf is not None else "default",
        srdf=str(srdf) if srdf is not None else None,
        n_candidates=len(candidates),
        dropped_srdf=tuple(dropped_srdf),
        dropped_adjacent=tuple(dropped_adjacent),
        dropped_in_contact=tuple((a, b, d) for (a, b), d in in_contact.items()),
    )
