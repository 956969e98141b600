"""The plan in a browser: a meshcat scene of a run folder, live or as one HTML file.

``chaosplan view DIR`` reads what ``chaosplan run`` wrote into ``DIR``
(``plan.json``, ``trajectories.npz``, ``scene.json``) and shows, in meshcat:

* the robot (its visual meshes, or its collision shapes) following the mean
  configuration :math:`\\mu_q(t)` over time, as a meshcat animation with the
  viewer's playback controls (play, pause, reset, time scrubber, time scale);
* the obstacles and the half-spaces (the wall of Eq. (54));
* the end-effector path as a tube, and, where the configuration is uncertain
  (forward and hybrid plans), the path of every collocation point or Monte
  Carlo draw (``q_points`` / ``q_samples`` in ``trajectories.npz``) and the
  :math:`\\mu \\pm \\alpha \\sigma` band: a tube of radius
  :math:`\\alpha \\sqrt{\\operatorname{tr} \\Sigma_p}` around the mean position where
  its statistics are given (``tip_mean``, ``tip_std``), else the surface between
  the paths of the configurations :math:`\\mu_q \\pm \\alpha \\sigma_q`;
* translucent "ghost" robots following a few of those per-sample motions
  (drawn with the convex hulls of the collision shapes, :func:`ghost_geometry`).

An inverse-dynamics plan has a deterministic configuration (every robot of the
family follows the same q(t); the spread is in the torques, ``torques.png``),
so it shows the robot and its path alone.

The scene is built once by :class:`PlanScene` on a ``meshcat.Visualizer``,
either connected to a meshcat server on loopback (:class:`LiveViewer`,
:func:`serve`) or recording its commands (:func:`scene_html`,
:func:`write_html`). The recorded commands are embedded, with meshcat's
three.js bundle, in one self-contained HTML file replayed in order, so the file
needs neither a server nor a network, and writing it starts no process. How
the run is shown (collision shapes, ghosts, animation) is one
:class:`ViewerOptions`.

The run folder is read by :mod:`chaosplan.run_folder` (``load_run_folder``,
``RunFolder``, ``Motion`` and ``scene_dict`` are importable from here too).

meshcat is imported by this module only, and only when a scene is built: the
planner, ``chaosplan run --no-html`` and the functions here that read a run
folder (:func:`load_run_folder`, :func:`scene_dict`, :func:`robot_geometry`)
work without it.

Scene paths (below meshcat's root ``/meshcat``): ``chaosplan/robot/visuals/<geometry>``
(or ``collisions``), ``chaosplan/ghosts/<cpK>/...``, ``chaosplan/obstacles/<name>``,
``chaosplan/half_spaces/<i>``, ``chaosplan/ee_path/mean``,
``chaosplan/ee_path/samples/<cpK>``, ``chaosplan/ee_path/band/{upper,lower,surface}``.
"""

from __future__ import annotations

import base64
import contextlib
import html
import io
import json
import math
import os
import signal
import subprocess
import sys
import time
import warnings
import xml.etree.ElementTree as ET
from dataclasses import dataclass, fields, replace
from pathlib import Path
from types import FrameType, ModuleType
from typing import Any, Iterator, Mapping, Sequence, TextIO

import coal
import numpy as np
import pinocchio as pin

from chaosplan.collision import convex_hull
from chaosplan.dynamics.numeric import frame_path
from chaosplan.errors import ChaosplanError
from chaosplan.output import atomic_write
from chaosplan.robot import Robot, mesh_dirs, resolve_mesh

# Reading a run folder and scene.json's format live in chaosplan.run_folder; the
# names are kept here for the callers that import them from the viewer.
from chaosplan.run_folder import (
    SCENE_FORMAT,
    Motion,
    RunFolder,
    RunFolderError,
    end_effector_frame,
    load_run_folder,
    scene_dict,
)

__all__ = [
    "SCENE_FORMAT",
    "ViewerError",
    "MeshNotFoundError",
    "MeshcatNotInstalledError",
    "Motion",
    "RunFolder",
    "RunFolderError",
    "ViewerOptions",
    "PlanScene",
    "LiveViewer",
    "scene_dict",
    "end_effector_frame",
    "load_run_folder",
    "robot_geometry",
    "ghost_geometry",
    "mesh_search_dirs",
    "resolve_mesh",
    "choose_samples",
    "scene_html",
    "write_html",
    "serve",
]

#: Root of everything chaosplan draws, below meshcat's ``/meshcat``.
ROOT = "chaosplan"
#: Animation frames per second of plan time.
FPS = 30
#: Ghost robots drawn by default (spread evenly over the samples' parameter values).
DEFAULT_GHOSTS = 5

_OBSTACLE_RGBA = (0.80, 0.22, 0.20, 0.9)
_WALL_RGBA = (0.62, 0.66, 0.72, 0.2)
_MEAN_PATH_RGB = (0.10, 0.10, 0.12)
_BAND_RGBA = (0.35, 0.55, 0.85, 0.25)
# Ghost and per-sample path colours run from the first to the second colour with
# the sample's rank (its value of the first uncertain parameter).
_SAMPLE_RGB_LOW = (0.15, 0.55, 0.90)
_SAMPLE_RGB_HIGH = (0.85, 0.25, 0.65)
_GHOST_OPACITY = 0.3
_BACKGROUND_TOP, _BACKGROUND_BOTTOM = (0.98, 0.98, 0.98), (0.82, 0.82, 0.84)
_PATH_POINTS = 200  # points of a drawn path at most
_MESH_SUFFIXES = (".dae", ".obj", ".stl")
_MIN_SCENE_RADIUS = 0.1  # [m]


# --------------------------------------------------------------------------- #
# Errors
# --------------------------------------------------------------------------- #
class ViewerError(ChaosplanError):
    """The viewer cannot show a run (a shape meshcat cannot draw, no meshcat server, ...).

    A run folder that cannot be read is a :class:`~chaosplan.run_folder.RunFolderError`.
    """


class MeshNotFoundError(ViewerError):
    """A mesh file named in the URDF does not exist.

    Attributes:
        filename: The file name as the URDF writes it (``package://...``, relative or absolute).
    """

    def __init__(self, filename: str, message: str) -> None:
        self.filename = filename
        super().__init__(message)


class MeshcatNotInstalledError(ViewerError):
    """meshcat is not installed (``pip install meshcat``)."""


def _meshcat() -> ModuleType:
    """Import meshcat (and the submodules used here) or raise :class:`MeshcatNotInstalledError`."""
    try:
        with warnings.catch_warnings():
            # meshcat 0.3 imports pyzmq's deprecated zmq.eventloop.ioloop; nothing a user can act on
            warnings.simplefilter("ignore", DeprecationWarning)
            import meshcat
            import meshcat.animation
            import meshcat.geometry
    except ImportError as exc:
        raise MeshcatNotInstalledError(f"meshcat is not installed ({exc}): pip install meshcat") from None
    return meshcat


def _meshcat_visualizer_class() -> type:
    """Pinocchio's ``MeshcatVisualizer`` (its module imports meshcat).

    ``pinocchio.visualize`` imports all of Pinocchio's visualizers, and the viser one imports trimesh before it
    finds viser missing: 0.5-0.7 s of every ``plan.html`` for nothing. Without viser (and with trimesh not loaded
    yet) trimesh's import is refused for that while (``sys.modules[name] = None``, Python's way of saying a
    module is not there), so the viser visualizer sees what it would have found anyway; trimesh stays importable.
    """
    _meshcat()
    from importlib.util import find_spec

    skip = "pinocchio.visualize" not in sys.modules and "trimesh" not in sys.modules and find_spec("viser") is None
    if skip:
        sys.modules["trimesh"] = None  # type: ignore[assignment]
    try:
        from pinocchio.visualize import MeshcatVisualizer
    finally:
        if skip:
            del sys.modules["trimesh"]
    return MeshcatVisualizer


# --------------------------------------------------------------------------- #
# How a run is shown
# --------------------------------------------------------------------------- #
@dataclass(frozen=True)
class ViewerOptions:
    """How a run is shown: the options of ``chaosplan view`` and of every function here that builds a scene.

    Attributes:
        collision: Show the collision shapes instead of the visual meshes (``--collision``).
        n_ghosts: Ghost robots for an uncertain configuration (``--ghosts``; 0 or less: none).
        animate: Record the motion as a meshcat animation (playback controls).
        play: Start playing it when the scene opens.
        t_display: Time [s] at which the robots are placed before (or without) the animation.
    """

    collision: bool = False
    n_ghosts: int = DEFAULT_GHOSTS
    animate: bool = True
    play: bool = True
    t_display: float = 0.0

    @classmethod
    def of(cls, options: ViewerOptions | None = None, **overrides: Any) -> ViewerOptions:
        """``options`` (default: the defaults) with the fields named by keyword replaced.

        The functions of this module take ``options`` and, for the callers written
        before it, the same fields as keywords (``write_html(run, path, n_ghosts=3)``).

        Raises:
            TypeError: A keyword that is not a field (every such keyword is named).
        """
        base = cls() if options is None else options
        if not isinstance(base, cls):
            raise TypeError(f"options must be a ViewerOptions, got {type(base).__name__}")
        unknown = sorted(set(overrides) - {f.name for f in fields(cls)})
        if unknown:
            raise TypeError(f"unknown viewer option{'s' if len(unknown) > 1 else ''} {', '.join(unknown)}; "
                            f"ViewerOptions has {', '.join(f.name for f in fields(cls))}")
        return replace(base, **overrides) if overrides else base


# --------------------------------------------------------------------------- #
# Meshes
# --------------------------------------------------------------------------- #
def mesh_search_dirs(robot: Robot) -> list[str]:
    """Folders visual meshes are looked for in, in order (:func:`chaosplan.robot.mesh_dirs`).

    The URDF's own folder (for relative paths), the robot's package folders, the
    URDF folder's ancestors (``package://pkg/meshes/x.stl`` with the URDF in
    ``pkg/urdf/``), ``$ROS_PACKAGE_PATH`` and ``$AMENT_PREFIX_PATH``/share: the folders
    ``load_robot`` checks visual meshes in, so the two never disagree.
    """
    dirs = mesh_dirs(robot.urdf_path, robot.package_dirs, "visual")
    return list(dict.fromkeys(os.path.abspath(d) for d in dirs))


def _urdf_meshes(urdf: Path, kind: pin.GeometryType) -> list[tuple[str, str]]:
    """(link, mesh file name) of every ``<visual>`` or ``<collision>`` mesh in a URDF."""
    tag = "visual" if kind == pin.VISUAL else "collision"
    try:
        root = ET.parse(urdf).getroot()
    except (OSError, ET.ParseError) as exc:
        raise ViewerError(f"cannot read URDF {urdf}: {exc}") from None
    out = []
    for link in root.iter("link"):
        for element in link.findall(tag):
            for mesh in element.iter("mesh"):
                out.append((link.get("name", "?"), mesh.get("filename", "")))
    return out


def robot_geometry(robot: Robot, collision: bool = False) -> pin.GeometryModel:
    """The robot's visual shapes (or its collision shapes), every mesh file checked.

    Args:
        robot: The robot (its model may be reduced by locked joints).
        collision: The collision shapes instead of the visual ones.

    Returns:
        A geometry model on ``robot.model``.

    Raises:
        MeshNotFoundError: A mesh named in the URDF is not found; the message names
            the file, its link, the URDF and the folders searched.
    """
    kind = pin.COLLISION if collision else pin.VISUAL
    dirs = mesh_search_dirs(robot)
    for link, filename in _urdf_meshes(robot.urdf_path, kind):
        if resolve_mesh(filename, dirs) is None:
            raise MeshNotFoundError(
                filename,
                f"{kind.name.lower()} mesh {filename!r} of link {link!r} in {robot.urdf_path} not found; "
                f"searched {', '.join(dirs)}",
            )
    if collision:
        geom = robot.collision_model
    else:
        try:
            geom = pin.buildGeomFromUrdf(robot.model, str(robot.urdf_path), pin.VISUAL, package_dirs=dirs)
        except (ValueError, RuntimeError, OSError) as exc:  # Pinocchio names the mesh it cannot load
            raise ViewerError(f"cannot load the visual shapes of {robot.urdf_path}: {exc}") from None
    for obj in geom.geometryObjects:
        if obj.meshPath and Path(obj.meshPath).suffix.lower() in _MESH_SUFFIXES and not Path(obj.meshPath).is_file():
            raise MeshNotFoundError(
                obj.meshPath, f"mesh file {obj.meshPath!r} of geometry {obj.name!r} ({robot.urdf_path}) not found"
            )
    return geom


def ghost_geometry(robot: Robot) -> pin.GeometryModel:
    """The shapes of a ghost robot: the collision shapes, every mesh replaced by its convex hull.

    That is what the collision constraint checks (:class:`~chaosplan.collision.SignedDistance`
    uses the hulls), and, unlike the visual meshes, it is small enough to repeat
    for every ghost in one HTML file.
    """
    geom = robot.collision_model.copy()
    for obj in geom.geometryObjects:
        if isinstance(obj.geometry, coal.BVHModelBase):
            obj.geometry = convex_hull(obj.geometry)  # in the mesh's frame, scale applied
            obj.meshPath = ""
            obj.meshScale = np.ones(3)
    return geom


# --------------------------------------------------------------------------- #
# Geometry helpers (numpy only)
# --------------------------------------------------------------------------- #
def choose_samples(n_samples: int, n_ghosts: int, key: np.ndarray | None = None) -> list[int]:
    """Which samples get a ghost robot: ``n_ghosts`` spread evenly over the samples' order.

    Args:
        n_samples: Number of samples (collocation points or draws).
        n_ghosts: Ghosts wanted (0: none).
        key: A value per sample to order them by (the first uncertain parameter),
            so that the extremes of the distribution are among the ghosts; index order if None.

    Returns:
        Sample indices, in the order of ``key``.
    """
    if n_ghosts <= 0 or n_samples <= 0:
        return []
    order = np.argsort(key, kind="stable") if key is not None else np.arange(n_samples)
    if n_ghosts >= n_samples:
        return [int(i) for i in order]
    picks = np.unique(np.round(np.linspace(0, n_samples - 1, n_ghosts)).astype(int))
    return [int(order[p]) for p in picks]


def _joint_positions(model: pin.Model, q: np.ndarray) -> np.ndarray:
    """World positions of every joint origin along ``q`` (n, nq): (n * njoints, 3) [m]."""
    data = model.createData()
    pts = []
    for qk in q:
        pin.forwardKinematics(model, data, qk)
        pts.extend(data.oMi[j].translation.copy() for j in range(model.njoints))
    return np.array(pts)


def _thin(n: int, n_max: int = _PATH_POINTS) -> np.ndarray:
    """Indices of at most ``n_max`` points spread over ``range(n)``, ends included."""
    return np.unique(np.round(np.linspace(0, n - 1, min(n, n_max))).astype(int))


def _tube(points: np.ndarray, radius: float | np.ndarray, sides: int = 8) -> tuple[np.ndarray, np.ndarray] | None:
    """A tube around a polyline (n, 3): (vertices (m, 3), faces (k, 3)), or None for a point.

    WebGL draws lines one pixel wide whatever their ``linewidth``; a tube is seen.
    The rings follow the polyline by parallel transport of their normal.

    Args:
        points: The polyline [m].
        radius: The tube's radius [m], one for all or one per point, (n,).
        sides: Vertices per ring.
    """
    radii = np.broadcast_to(np.asarray(radius, dtype=float), (len(points),))
    steps = np.linalg.norm(np.diff(points, axis=0), axis=1) if len(points) > 1 else np.zeros(0)
    if np.all(steps > 2e-9):  # no point repeats the one before (by a wide margin of round-off): every point is kept
        keep = list(range(len(points)))
    else:
        keep = [0]
        for k in range(1, len(points)):
            if np.linalg.norm(points[k] - points[keep[-1]]) > 1e-9:
                keep.append(k)
    p, radii = points[keep], radii[keep]
    if len(p) < 2:
        return None
    tangents = np.gradient(p, axis=0)
    tangents /= np.linalg.norm(tangents, axis=1, keepdims=True)
    ref = np.eye(3)[int(np.argmin(np.abs(tangents[0])))]
    normal = np.cross(tangents[0], ref)
    normal /= np.linalg.norm(normal)
    angles = np.linspace(0.0, 2.0 * np.pi, sides, endpoint=False)
    normals = np.empty_like(tangents)
    for i, t in enumerate(tangents):  # the transport is sequential; what follows is per ring, on all rings at once
        normal = normal - (normal @ t) * t
        norm = np.linalg.norm(normal)
        if norm < 1e-9:  # the path turned back on itself: any perpendicular
            normal = np.cross(t, np.eye(3)[int(np.argmin(np.abs(t)))])
            norm = np.linalg.norm(normal)
        normal = normal / norm
        normals[i] = normal
    binormals = np.cross(tangents, normals)
    rings = np.cos(angles)[None, :, None] * normals[:, None, :] + np.sin(angles)[None, :, None] * binormals[:, None, :]
    vertices = (p[:, None, :] + radii[:, None, None] * rings).reshape(-1, 3)
    a = (np.arange(len(p) - 1)[:, None] * sides + np.arange(sides)[None, :]).reshape(-1)
    b = (np.arange(len(p) - 1)[:, None] * sides + (np.arange(sides)[None, :] + 1) % sides).reshape(-1)
    faces = np.stack([np.stack([a, b, b + sides], axis=1), np.stack([a, b + sides, a + sides], axis=1)], axis=1)
    return vertices, faces.reshape(-1, 3)


def _ribbon(upper: np.ndarray, lower: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The surface between two polylines of n points each: (vertices (2n, 3), faces)."""
    vertices = np.empty((2 * len(upper), 3))
    vertices[0::2], vertices[1::2] = upper, lower
    faces = []
    for k in range(len(upper) - 1):
        a = 2 * k
        faces += [(a, a + 1, a + 2), (a + 1, a + 3, a + 2)]
    return vertices, np.array(faces)


def _hex(rgb: Sequence[float]) -> int:
    r, g, b = (round(255 * min(max(float(c), 0.0), 1.0)) for c in rgb[:3])
    return (r << 16) | (g << 8) | b


def _sample_rgb(rank: float) -> tuple[float, float, float]:
    lo, hi = np.array(_SAMPLE_RGB_LOW), np.array(_SAMPLE_RGB_HIGH)
    c = (1.0 - rank) * lo + rank * hi
    return (float(c[0]), float(c[1]), float(c[2]))


def _translation(p: Sequence[float]) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = p
    return T


# --------------------------------------------------------------------------- #
# The scene
# --------------------------------------------------------------------------- #
class _RobotNodes:
    """One robot in the scene: Pinocchio's ``MeshcatVisualizer`` under ``root``.

    Every warning Pinocchio's loader gives (an unreadable mesh, a texture not
    found, an unsupported shape: it would leave the object out) is an error here.
    """

    def __init__(
        self,
        vis: Any,
        model: pin.Model,
        geom: pin.GeometryModel,
        collision: bool,
        root: str,
        rgba: Sequence[float] | None = None,
    ) -> None:
        from pinocchio.deprecation import DeprecatedWarning

        self.kind = pin.COLLISION if collision else pin.VISUAL
        if rgba is not None:
            geom = geom.copy()  # the caller's model is not modified
            for obj in geom.geometryObjects:
                obj.overrideMaterial = True  # also colour (and make translucent) Collada meshes
        self.model, self.geom = model, geom
        cls = _meshcat_visualizer_class()
        empty = pin.GeometryModel()  # MeshcatVisualizer needs both kinds; the other one is drawn empty
        self.viz = cls(model, collision_model=geom if collision else empty, visual_model=empty if collision else geom)
        self.viz.initViewer(viewer=vis)
        color = None if rgba is None else list(rgba)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            self.viz.loadViewerModel(rootNodeName=root, visual_color=color, collision_color=color)
            if collision:
                self.viz.displayCollisions(True)
        problems = [str(w.message) for w in caught
                    if issubclass(w.category, UserWarning) and not issubclass(w.category, DeprecatedWarning)]
        if problems:
            raise ViewerError(f"meshcat cannot show robot {root!r}: " + "; ".join(" ".join(p.split()) for p in problems))
        self.nodes = [self.viz.getViewerNodeName(obj, self.kind) for obj in geom.geometryObjects]
        self._scales = [np.diag([*obj.meshScale, 1.0]) for obj in geom.geometryObjects]
        self._data = model.createData()
        self._gdata = geom.createData()

    def display(self, q: np.ndarray) -> None:
        """Place the robot at configuration ``q`` (sends one transform per shape)."""
        self.viz.display(np.asarray(q, dtype=float))

    def transforms(self, q: np.ndarray) -> Iterator[tuple[str, np.ndarray]]:
        """(node, world transform) of every shape at ``q``, as ``MeshcatVisualizer.display`` sets them."""
        pin.forwardKinematics(self.model, self._data, np.asarray(q, dtype=float))
        pin.updateGeometryPlacements(self.model, self._data, self.geom, self._gdata)
        for i, node in enumerate(self.nodes):
            yield node, self._gdata.oMg[i].homogeneous @ self._scales[i]


class PlanScene:
    """The meshcat scene of one run: robot, ghosts, obstacles, half-spaces, paths, animation.

    Args:
        vis: A ``meshcat.Visualizer`` (connected to a server, or recording).
        run: The run folder, read.
        options: How to show it (:class:`ViewerOptions`; default: the defaults).
        **overrides: Fields of :class:`ViewerOptions` to replace (``collision``,
            ``n_ghosts``, ``animate``, ``play``, ``t_display``).

    Raises:
        MeshcatNotInstalledError: meshcat is missing.
        MeshNotFoundError, ViewerError: A mesh or shape that cannot be shown.
    """

    def __init__(
        self,
        vis: Any,
        run: RunFolder,
        options: ViewerOptions | None = None,
        **overrides: Any,
    ) -> None:
        opts = ViewerOptions.of(options, **overrides)
        self._mc = _meshcat()
        self.vis = vis
        self.run = run
        self.options = opts
        motion = run.motion
        model = run.robot.model
        geom = robot_geometry(run.robot, collision=opts.collision)

        self.robot = _RobotNodes(vis, model, geom, opts.collision, f"{ROOT}/robot")
        self.ghost_samples = choose_samples(motion.n_samples, opts.n_ghosts, motion.sample_key)
        ranks = self._sample_ranks()
        ghost_geom = ghost_geometry(run.robot) if self.ghost_samples else None
        self.ghosts = [
            _RobotNodes(vis, model, ghost_geom, True, f"{ROOT}/ghosts/{self.sample_name(i)}",
                        rgba=(*_sample_rgb(ranks[i]), _GHOST_OPACITY))
            for i in self.ghost_samples
        ]
        paths, band = self._ee_paths()
        centre, radius = self._extent(paths)
        self.centre, self.radius = centre, radius  # [m]
        self._draw_background()
        self._draw_obstacles()
        self._draw_half_spaces(centre, radius)
        self._draw_paths(paths, band, radius, ranks)
        self._set_camera(centre, radius)
        self.display_time(opts.t_display)
        if opts.animate:
            self._animate(opts.play)

    # -- names and data ------------------------------------------------------ #
    def sample_name(self, i: int) -> str:
        """Scene name of sample ``i``: ``cp3`` (collocation point 3) or ``mc3`` (draw 3)."""
        return f"{self.run.motion.sample_prefix}{i}"

    def _sample_ranks(self) -> np.ndarray:
        n = self.run.motion.n_samples
        if n == 0:
            return np.zeros(0)
        key = self.run.motion.sample_key
        order = np.argsort(key, kind="stable") if key is not None else np.arange(n)
        ranks = np.empty(n)
        ranks[order] = np.arange(n) / max(n - 1, 1)
        return ranks

    def _ee_paths(self) -> tuple[dict[str, np.ndarray], np.ndarray | None]:
        """End-effector paths (n, 3) [m] and the radius (n,) [m] of the band around ``mean``, if known.

        ``mean`` is the mean position of the frame where its statistics are given
        (a forward plan's ``tip_mean``), else the path of :math:`\\mu_q`; then one
        path per sample; without samples or statistics but with :math:`\\sigma_q > 0`,
        ``upper`` and ``lower``, the paths of :math:`\\mu_q \\pm \\alpha \\sigma_q`
        (the joints' correlations are lost: an indication of the spread, not an envelope).
        The band's radius is :math:`\\alpha \\sqrt{\\operatorname{tr} \\Sigma_p}`, with
        :math:`\\Sigma_p` the position's covariance (its diagonal, ``tip_std`` squared).
        """
        run, motion = self.run, self.run.motion
        model = run.robot.model
        fid = run.robot.frame_id(run.ee_frame)
        idx = _thin(len(motion.t))
        paths = {"mean": frame_path(model, fid, motion.q_mean[idx])}
        band = None
        if motion.frame_stats is not None and motion.frame_stats[0] == run.ee_frame:
            _, mean, std = motion.frame_stats
            paths["mean"] = mean[idx]
            band = motion.alpha * np.linalg.norm(std[idx], axis=1)
        if motion.q_samples is not None:
            for i, qs in enumerate(motion.q_samples):
                paths[self.sample_name(i)] = frame_path(model, fid, qs[idx])
        elif band is None and motion.has_band:
            spread = motion.alpha * motion.q_std[idx]
            paths["upper"] = frame_path(model, fid, motion.q_mean[idx] + spread)
            paths["lower"] = frame_path(model, fid, motion.q_mean[idx] - spread)
        return paths, band

    def _extent(self, paths: Mapping[str, np.ndarray]) -> tuple[np.ndarray, float]:
        """Centre and radius [m] of a sphere holding the motion, the paths and the obstacles."""
        motion = self.run.motion
        idx = _thin(len(motion.t), 25)
        pts = [_joint_positions(self.run.robot.model, motion.q_mean[idx]), *paths.values()]
        pts += [np.array([ob.position]) for ob in self.run.obstacles]
        pts_all = np.concatenate(pts)
        centre = 0.5 * (pts_all.min(axis=0) + pts_all.max(axis=0))
        radius = float(np.max(np.linalg.norm(pts_all - centre, axis=1)))
        for ob in self.run.obstacles:
            if ob.shape == "mesh":  # the hull's farthest vertex from the mesh's frame
                half = float(np.max(np.linalg.norm(np.asarray(ob.geometry().points(), dtype=float), axis=1)))
            else:
                size = ob.size if ob.size is not None else (2.0 * (ob.radius or 0.0) + (ob.length or 0.0),) * 3
                half = 0.5 * float(np.linalg.norm(size))
            radius = max(radius, float(np.linalg.norm(np.array(ob.position) - centre)) + half)
        return centre, max(radius, _MIN_SCENE_RADIUS)

    # -- drawing ------------------------------------------------------------- #
    def _material(self, rgba: Sequence[float], basic: bool = False) -> Any:
        mg = self._mc.geometry
        cls = mg.MeshBasicMaterial if basic else mg.MeshPhongMaterial
        return cls(color=_hex(rgba), opacity=float(rgba[3]) if len(rgba) > 3 else 1.0)

    def _draw_background(self) -> None:
        self.vis["/Background"].set_property("top_color", list(_BACKGROUND_TOP))
        self.vis["/Background"].set_property("bottom_color", list(_BACKGROUND_BOTTOM))

    def _draw_obstacles(self) -> None:
        """Every obstacle as coal checks it: primitives, and mesh obstacles (scene URDF meshes too) as their convex hulls.

        A scene URDF's obstacles are named ``SCENE/LINK[/i]``: meshcat nests them under ``obstacles/SCENE``.
        """
        for ob in self.run.obstacles:
            shape = pin.GeometryObject(ob.name, 0, pin.SE3.Identity(), ob.geometry())
            node = self.vis[f"{ROOT}/obstacles/{ob.name}"]
            node.set_object(self.robot.viz.loadPrimitive(shape), self._material(_OBSTACLE_RGBA))
            node.set_transform(ob.placement.homogeneous)

    def _draw_half_spaces(self, centre: np.ndarray, radius: float) -> None:
        """Each half-space normal . p >= offset as a translucent slab on its forbidden side."""
        mg = self._mc.geometry
        side, thickness = 2.0 * radius, 0.01 * radius
        for i, hs in enumerate(self.run.half_spaces):
            n = np.asarray(hs["normal"], dtype=float)
            n /= np.linalg.norm(n)
            offset = float(hs.get("offset", 0.0))
            on_plane = centre - (n @ centre - offset) * n  # the scene centre projected onto the plane
            T = np.eye(4)
            T[:3, :3] = pin.Quaternion.FromTwoVectors(np.array([0.0, 0.0, 1.0]), n).toRotationMatrix()
            T[:3, 3] = on_plane - 0.5 * thickness * n
            node = self.vis[f"{ROOT}/half_spaces/{i}"]
            node.set_object(mg.Box([side, side, thickness]), self._material(_WALL_RGBA))
            node.set_transform(T)

    def _draw_tube(self, name: str, points: np.ndarray, radius: float | np.ndarray, rgba: Sequence[float]) -> None:
        tube = _tube(points, radius)
        if tube is not None:
            geometry = self._mc.geometry.TriangularMeshGeometry(*tube)
            self.vis[f"{ROOT}/ee_path/{name}"].set_object(geometry, self._material(rgba))

    def _draw_paths(self, paths: Mapping[str, np.ndarray], band: np.ndarray | None, scene_radius: float,
                    ranks: np.ndarray) -> None:
        r = 0.006 * scene_radius  # tube radius of the mean path [m]
        self._draw_tube("mean", paths["mean"], r, (*_MEAN_PATH_RGB, 1.0))
        if band is not None:
            self._draw_tube("band/surface", paths["mean"], np.maximum(band, r), _BAND_RGBA)
        if "upper" in paths:
            self._draw_tube("band/upper", paths["upper"], 0.5 * r, _BAND_RGBA[:3] + (0.8,))
            self._draw_tube("band/lower", paths["lower"], 0.5 * r, _BAND_RGBA[:3] + (0.8,))
            surface = self._mc.geometry.TriangularMeshGeometry(*_ribbon(paths["upper"], paths["lower"]))
            self.vis[f"{ROOT}/ee_path/band/surface"].set_object(surface, self._material(_BAND_RGBA))
        for i in range(self.run.motion.n_samples):
            self._draw_tube(f"samples/{self.sample_name(i)}", paths[self.sample_name(i)], 0.4 * r,
                            (*_sample_rgb(ranks[i]), 0.9))

    def _set_camera(self, centre: np.ndarray, radius: float) -> None:
        """Look at the scene from above, tilted towards -y and +x, the whole of it in view.

        The view is that of ``snapshots.png`` for a robot moving in the x-y plane
        (x to the right, y up), tilted so that depth and a wall x = 0 show.

        meshcat's orbit controls turn about the three.js origin, so the world is
        shifted to put the scene's centre there (``/meshcat``, ``/Grid`` and
        ``/Axes`` together: the grid and the axes still mark the world's z = 0 and origin).
        """
        shift = _translation(-centre)
        for path in ("/meshcat", "/Grid", "/Axes"):
            self.vis[path].set_transform(shift)
        direction = np.array([0.3, -0.6, 1.0])
        direction /= np.linalg.norm(direction)
        distance = radius / math.sin(math.radians(75.0 / 2.0))  # meshcat's vertical field of view: 75 deg
        x, y, z = 1.1 * distance * direction
        # The camera node is rotated for z up: its (x, y, z) is the world's (x, z, -y).
        self.vis["/Cameras/default/rotated/<object>"].set_property("position", [float(x), float(z), float(-y)])

    # -- motion -------------------------------------------------------------- #
    def display_time(self, t: float) -> None:
        """Place the robot and the ghosts at time ``t`` [s] of the plan (clipped to [0, t_f])."""
        motion = self.run.motion
        tq = np.array([min(max(float(t), 0.0), motion.t_f)])
        self.robot.display(motion.mean_at(tq)[0])
        if self.ghosts:
            samples = motion.samples_at(tq)[:, 0]
            for ghost, i in zip(self.ghosts, self.ghost_samples, strict=True):
                ghost.display(samples[i])

    def display(self, q: np.ndarray) -> None:
        """Place the robot at configuration ``q`` (nq,) [rad | m]."""
        q = np.asarray(q, dtype=float)
        if q.shape != (self.run.robot.model.nq,):
            raise ViewerError(f"configuration of shape {q.shape}, expected ({self.run.robot.model.nq},)")
        self.robot.display(q)

    def _animate(self, play: bool) -> None:
        """The motion as a meshcat animation: a keyframe every 1/FPS s of plan time."""
        motion = self.run.motion
        n_frames = math.ceil(motion.t_f * FPS - 1e-9) + 1
        t = np.minimum(np.arange(n_frames) / FPS, motion.t_f)
        q_mean = motion.mean_at(t)
        samples = motion.samples_at(t) if self.ghosts else None
        anim = self._mc.animation.Animation(default_framerate=FPS)
        for k in range(n_frames):
            frame = anim.at_frame(self.vis, k)
            robots = [(self.robot, q_mean[k])]
            if samples is not None:
                robots += [(g, samples[i, k]) for g, i in zip(self.ghosts, self.ghost_samples, strict=True)]
            for robot, q in robots:
                for node, T in robot.transforms(q):
                    frame[node].set_transform(T)
        self.vis.set_animation(anim, play=play, repetitions=1)


# --------------------------------------------------------------------------- #
# Self-contained HTML
# --------------------------------------------------------------------------- #
class _RecordingWindow:
    """Stands in for meshcat's ``ViewerWindow``: keeps the commands instead of sending them."""

    def __init__(self) -> None:
        self.commands: list[bytes] = []  # msgpack, in the order sent

    def send(self, command: Any) -> None:
        import umsgpack  # meshcat's own dependency

        self.commands.append(umsgpack.packb(command.lower()))


_HTML_TEMPLATE = """<!DOCTYPE html>
<html>
<head>
<meta charset="utf-8">
<title>{title}</title>
<style>
body {{ margin: 0; }}
#meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}
#chaosplan-caption {{ position: fixed; left: 8px; bottom: 6px; font: 13px sans-serif; color: #333;
  background: rgba(255, 255, 255, 0.7); padding: 2px 6px; border-radius: 3px; }}
</style>
</head>
<body>
<div id="meshcat-pane"></div>
<div id="chaosplan-caption">{caption}</div>
<script>
{meshcat_js}
</script>
<script>
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
(function () {{
  var commands = {commands};
  for (var i = 0; i < commands.length; i++) {{
    var bytes = atob(commands[i]);
    var data = new Uint8Array(bytes.length);
    for (var j = 0; j < bytes.length; j++) data[j] = bytes.charCodeAt(j);
    viewer.handle_command_bytearray(data);
  }}
}})();
</script>
</body>
</html>
"""


def _meshcat_js() -> str:
    mc = _meshcat()
    path = Path(mc.__file__).resolve().parent / "viewer" / "dist" / "main.min.js"
    if not path.is_file():
        raise ViewerError(f"meshcat's viewer bundle {path} is missing; reinstall meshcat")
    return path.read_text(encoding="utf-8")


def _caption(run: RunFolder) -> str:
    plan, motion = run.plan, run.motion
    parts = [f"{run.path.resolve().name}: {plan.formulation} {plan.mode} plan, t_f = {plan.t_f:.3f} s, robot {plan.robot}"]
    if motion.n_samples:
        parts.append(f"{motion.n_samples} {'collocation points' if motion.sample_prefix == 'cp' else 'draws'}")
    return ", ".join(parts)


def scene_html(run: RunFolder, options: ViewerOptions | None = None, **overrides: Any) -> str:
    """The scene of a run as one self-contained HTML page (meshcat's three.js bundle inline).

    The scene's commands are recorded (no server is started) and replayed in
    order by the page. ``options`` and ``overrides`` as :class:`PlanScene`.
    """
    opts = ViewerOptions.of(options, **overrides)
    mc = _meshcat()
    window = _RecordingWindow()
    PlanScene(mc.Visualizer(window=window), run, opts)
    commands = json.dumps([base64.b64encode(c).decode("ascii") for c in window.commands])
    return _HTML_TEMPLATE.format(
        title=html.escape(f"chaosplan: {run.path.resolve().name}"),
        caption=html.escape(_caption(run)),
        meshcat_js=_meshcat_js(),
        commands=commands,
    )


def write_html(
    run: RunFolder | str | Path,
    path: str | Path,
    options: ViewerOptions | None = None,
    **overrides: Any,
) -> Path:
    """Write the self-contained HTML of a run (atomically).

    Args:
        run: A :class:`RunFolder` or the folder's path.
        path: The HTML file to write.
        options: How to show the run (:class:`ViewerOptions`; default: the defaults).
        **overrides: Fields of :class:`ViewerOptions` to replace (``collision``,
            ``n_ghosts``, ``animate``, ``play``, ``t_display``).

    Returns:
        ``path``.
    """
    opts = ViewerOptions.of(options, **overrides)
    if not isinstance(run, RunFolder):
        run = load_run_folder(run)
    text = scene_html(run, opts)
    out = Path(path)
    atomic_write(out, lambda fh: fh.write(text))
    return out


# --------------------------------------------------------------------------- #
# Live viewer
# --------------------------------------------------------------------------- #
def _check_server(zmq_url: str, timeout_s: float = 3.0) -> None:
    """Raise :class:`ViewerError` unless a meshcat server answers at ``zmq_url``.

    meshcat's own client would wait for an answer for ever.
    """
    import zmq  # meshcat's own dependency

    context = zmq.Context.instance()
    socket = context.socket(zmq.REQ)
    socket.setsockopt(zmq.LINGER, 0)
    socket.setsockopt(zmq.RCVTIMEO, int(1000 * timeout_s))
    try:
        socket.connect(zmq_url)
        socket.send(b"url")
        socket.recv()
    except zmq.ZMQError as exc:
        raise ViewerError(f"no meshcat server answers at {zmq_url} ({exc}); start one with 'meshcat-server'") from None
    finally:
        socket.close()


class LiveViewer:
    """A run shown by a meshcat server on loopback.

    Without ``zmq_url`` a meshcat server process is started (its web server on
    127.0.0.1, port 7000 or the next free one) and :meth:`close` stops it; with
    ``zmq_url`` the scene is sent to a running ``meshcat-server``, which is left running.
    Use it as a context manager.

    Args:
        run: The run folder, read.
        zmq_url: A running meshcat server's ZeroMQ address (``tcp://127.0.0.1:6000``).
        options: How to show the run (:class:`ViewerOptions`).
        **overrides: Fields of :class:`ViewerOptions` to replace, as :class:`PlanScene`.
    """

    def __init__(self, run: RunFolder, zmq_url: str | None = None, options: ViewerOptions | None = None,
                 **overrides: Any) -> None:
        opts = ViewerOptions.of(options, **overrides)  # a bad option fails before a server is started
        mc = _meshcat()
        if zmq_url is not None:
            _check_server(zmq_url)
        with contextlib.redirect_stdout(io.StringIO()):  # meshcat prints its URL; we print ours
            self._vis = mc.Visualizer(zmq_url=zmq_url)
        try:
            self.scene = PlanScene(self._vis, run, opts)
        except BaseException:
            self.close()
            raise

    @property
    def url(self) -> str:
        """The page to open in a browser."""
        return str(self._vis.url())

    @property
    def server_pid(self) -> int | None:
        """The PID of the meshcat server this viewer started (None if it connected to one)."""
        proc = self._vis.window.server_proc
        return None if proc is None else int(proc.pid)

    def display(self, q: np.ndarray) -> None:
        """Place the robot at configuration ``q`` (nq,)."""
        self.scene.display(q)

    def display_time(self, t: float) -> None:
        """Place the robot and the ghosts at time ``t`` [s] of the plan."""
        self.scene.display_time(t)

    def close(self) -> None:
        """Disconnect, and stop the server process if this viewer started it (idempotent)."""
        window = self._vis.window
        window.zmq_socket.close(linger=0)
        proc = window.server_proc
        if proc is not None:
            if proc.poll() is None:
                proc.terminate()
                try:
                    proc.wait(timeout=5.0)
                except subprocess.TimeoutExpired:  # it ignored SIGTERM
                    proc.kill()
                    proc.wait()
            for pipe in (proc.stdout, proc.stderr):
                if pipe is not None:
                    pipe.close()

    def __enter__(self) -> LiveViewer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def serve(
    run: RunFolder,
    *,
    zmq_url: str | None = None,
    out: TextIO | None = None,
    options: ViewerOptions | None = None,
    **overrides: Any,
) -> None:
    """Show a run in a live meshcat viewer until Ctrl-C (SIGINT) or SIGTERM, then shut the server down.

    Args:
        run: The run folder, read.
        zmq_url: Connect to a running meshcat server instead of starting one.
        out: Where the URL is printed (default: stdout).
        options: How to show the run (:class:`ViewerOptions`).
        **overrides: Fields of :class:`ViewerOptions` to replace, as :class:`PlanScene`.
    """
    opts = ViewerOptions.of(options, **overrides)
    out = sys.stdout if out is None else out

    def stop(signum: int, frame: FrameType | None) -> None:
        raise KeyboardInterrupt

    # Handled explicitly: a shell starts background jobs with SIGINT ignored.
    previous = {s: signal.signal(s, stop) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        with LiveViewer(run, zmq_url=zmq_url, options=opts) as viewer:
            print(f"chaosplan: viewing {run.path} at {viewer.url} (Ctrl-C to stop)", file=out, flush=True)
            while True:
                time.sleep(3600.0)
    except KeyboardInterrupt:
        pass  # the with block has closed the viewer and stopped its server
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
    print("chaosplan: viewer stopped", file=out, flush=True)
