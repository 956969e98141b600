"""Scene URDFs: a table, a shelf, a bin written as a URDF, whose collision geometry becomes obstacles.

``constraints.scene: {urdf: PATH, pose: {position, rpy}}`` (or a list of them)
places a static URDF in the world. Every ``<collision>`` element of every link
(box, cylinder, sphere, mesh) becomes one :class:`chaosplan.collision.Obstacle`,
named ``SCENE/LINK`` (``SCENE/LINK/i`` when the link has several), at

.. math:: T_{world,obstacle} = T_{pose}\\, T_{base,link}\\, T_{link,collision}

with ``T_base,link`` the chain of the scene's fixed joints from its root link.

This is what chaosplan uses **yourdfpy** for: it parses the scene URDF
(``yourdfpy.URDF.load(..., build_scene_graph=True, load_meshes=False)``), gives
the links' collision elements and their transforms (``URDF.get_transform``), and
resolves mesh file names (``package://``, relative) with its
``filename_handler_magic``. The robot itself is loaded by Pinocchio
(:mod:`chaosplan.robot`). A scene is static: a URDF with a joint that is not
``fixed`` is refused.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import pinocchio as pin

from chaosplan.collision import Obstacle
from chaosplan.errors import ConfigError

__all__ = ["Scene", "load_scene", "scenes_from_config"]


@dataclass(frozen=True)
class Scene:
    """One scene URDF placed in the world and the obstacles it became.

    Attributes:
        name: The obstacles' name prefix (the config's ``name``, else the URDF's robot name).
        urdf: The URDF file (absolute path).
        position: Position of the scene's root link in the world [m].
        rpy: Its roll, pitch, yaw [rad].
        obstacles: Its collision geometry as obstacles, in URDF order.
    """

    name: str
    urdf: str
    position: tuple[float, float, float]
    rpy: tuple[float, float, float]
    obstacles: tuple[Obstacle, ...] = field(default=())

    def to_dict(self) -> dict[str, Any]:
        """The ``scenes`` entry of scene.json."""
        return {
            "name": self.name, "urdf": self.urdf, "pose": {"position": list(self.position), "rpy": list(self.rpy)},
            "obstacles": [o.name for o in self.obstacles],
        }


def _pose(T: np.ndarray) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """(position, rpy) of a homogeneous transform."""
    R = np.asarray(T[:3, :3], dtype=float)
    return tuple(float(x) for x in T[:3, 3]), tuple(float(x) for x in pin.rpy.matrixToRpy(R))


def load_scene(
    urdf: str | Path,
    position: Sequence[float] = (0.0, 0.0, 0.0),
    rpy: Sequence[float] = (0.0, 0.0, 0.0),
    name: str | None = None,
    path: str = "constraints.scene",
) -> Scene:
    """The obstacles of a scene URDF placed at ``(position, rpy)`` in the world.

    Args:
        urdf: The scene's URDF file.
        position: Where its root link is in the world [m].
        rpy: Its roll, pitch, yaw [rad] (URDF convention).
        name: Prefix of the obstacle names; the URDF's robot name when None.
        path: Key path for error messages.

    Raises:
        ConfigError: The file is missing or not a URDF (``path.urdf``), a joint is
            not fixed, a collision element has no geometry or a mesh is missing.
    """
    import yourdfpy

    file = Path(urdf)
    if not file.is_file():
        raise ConfigError(f"{path}.urdf", f"scene URDF {str(file)!r} not found")
    file = file.resolve()
    try:
        model = yourdfpy.URDF.load(str(file), build_scene_graph=True, load_meshes=False)
    except Exception as exc:  # yourdfpy raises lxml, ValueError, KeyError... on a bad file
        raise ConfigError(f"{path}.urdf", f"cannot read scene URDF {str(file)!r}: {type(exc).__name__}: {exc}") from None
    moving = [f"{j.name!r} ({j.type})" for j in model.robot.joints if j.type != "fixed"]
    if moving:
        raise ConfigError(
            f"{path}.urdf",
            f"scene URDF {file.name!r} has joints that are not fixed: {', '.join(moving)}; a scene is static "
            "(make them fixed, or plan for them as a robot)",
        )
    prefix = name if name is not None else model.robot.name
    if not isinstance(prefix, str) or not prefix:
        raise ConfigError(f"{path}.name", f"expected a non-empty name, got {prefix!r}")
    T_world = pin.SE3(pin.rpy.rpyToMatrix(*rpy), np.asarray(position, dtype=float)).homogeneous
    obstacles: list[Obstacle] = []
    for link in model.robot.links:
        cols = link.collisions
        T_link = T_world @ model.get_transform(frame_to=link.name, frame_from=model.base_link)
        for i, col in enumerate(cols):
            ob_name = f"{prefix}/{link.name}" + (f"/{i}" if len(cols) > 1 else "")
            where = f"{path}: link {link.name!r} collision {i}"
            T = T_link @ (col.origin if col.origin is not None else np.eye(4))
            p, r = _pose(T)
            g = col.geometry
            if g.box is not None:
                kw: dict[str, Any] = {"shape": "box", "size": tuple(float(x) for x in g.box.size)}
            elif g.cylinder is not None:
                kw = {"shape": "cylinder", "radius": float(g.cylinder.radius), "length": float(g.cylinder.length)}
            elif g.sphere is not None:
                kw = {"shape": "sphere", "radius": float(g.sphere.radius)}
            elif g.mesh is not None:
                mesh_file = yourdfpy.filename_handler_magic(g.mesh.filename, dir=str(file.parent))
                if not Path(mesh_file).is_file():
                    raise ConfigError(f"{path}.urdf", f"{where}: mesh {g.mesh.filename!r} not found (looked for {mesh_file!r})")
                scale = g.mesh.scale if g.mesh.scale is not None else 1.0
                scale = np.broadcast_to(np.asarray(scale, dtype=float), (3,)).tolist()
                kw = {"shape": "mesh", "file": str(mesh_file), "scale": scale}
            else:
                raise ConfigError(f"{path}.urdf", f"{where}: no box, cylinder, sphere or mesh geometry")
            try:
                obstacles.append(Obstacle.from_dict({"name": ob_name, "position": list(p), "rpy": list(r), **kw}, where))
            except ConfigError as exc:
                raise ConfigError(f"{path}.urdf", str(exc)) from None
    return Scene(prefix, str(file), tuple(float(x) for x in position), tuple(float(x) for x in rpy), tuple(obstacles))


def scenes_from_config(entries: Any, base_dir: str | Path, path: str = "constraints.scene") -> list[Scene]:
    """The scenes of ``constraints.scene`` (validated :class:`chaosplan.config.SceneConfig` objects, one or a list).

    URDF paths are relative to ``base_dir`` (the config's folder).
    """
    if entries is None:
        return []
    many = isinstance(entries, (list, tuple))
    scenes = []
    for i, e in enumerate(entries if many else [entries]):
        p = f"{path}[{i}]" if many else path
        urdf = Path(e.urdf).expanduser()
        if not urdf.is_absolute():
            urdf = Path(base_dir) / urdf
        scenes.append(load_scene(urdf, e.pose.position, e.pose.rpy, e.name, p))
    return scenes
