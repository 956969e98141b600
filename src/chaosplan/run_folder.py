"""Reading a run folder back: the one reader of what ``chaosplan run`` writes.

A run folder holds ``plan.json`` (the plan), ``trajectories.npz``
(:class:`~chaosplan.trajectories.Trajectories`), ``scene.json`` (the world the
plan was made in: :func:`scene_dict`), ``config.yaml`` (the validated config) and,
last, ``result.json``. :func:`load_run_folder` reads whatever is there into a
:class:`RunFolder`; the viewer (``chaosplan view``) needs only ``plan.json``, the
Monte Carlo validation (``chaosplan validate``) a finished folder
(``finished=True``), whose scenario :mod:`chaosplan.finished_run` rebuilds from
``config.yaml``: this reader builds no scenario, so it sits below
:mod:`chaosplan.scenario` and the viewer can use it without the planner. Every
problem is a :class:`RunFolderError` naming the file (``chaosplan`` prints it as one
line and exits with status 2).

``scene.json``'s format lives here with its reader (:data:`SCENE_FORMAT`,
:func:`scene_dict`, :func:`end_effector_frame`).
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from chaosplan.collision import Obstacle
from chaosplan.errors import ChaosplanError, ConfigError
from chaosplan.plan import Plan
from chaosplan.robot import Robot, load_robot
from chaosplan.trajectories import Trajectories, TrajectoriesError

__all__ = [
    "SCENE_FORMAT",
    "Motion",
    "RunFiles",
    "RunFolder",
    "RunFolderError",
    "end_effector_frame",
    "interp_columns",
    "load_run_folder",
    "read_run_files",
    "run_folder_of",
    "scene_dict",
]

SCENE_FORMAT = "chaosplan.scene/1"


class RunFolderError(ChaosplanError):
    """A run folder cannot be read: a file is missing, unreadable or inconsistent with the others."""


# --------------------------------------------------------------------------- #
# scene.json: what the run's config says about the world
# --------------------------------------------------------------------------- #
def end_effector_frame(model: pin.Model) -> str:
    """The frame whose path the viewer draws and ``scene.json`` names: the suggested end effector.

    :func:`chaosplan.robot.suggested_end_effector_frame` (the tool frame at the end of
    the arm's longest chain, fingers and cameras left out), the frame ``chaosplan
    inspect`` suggests and an omitted payload frame goes to.
    """
    from chaosplan.robot import suggested_end_effector_frame

    return suggested_end_effector_frame(model)


def scene_dict(scn: Any) -> dict[str, Any]:
    """The contents of ``scene.json`` for a scenario (README, "Output files").

    Args:
        scn: The scenario the plan was made for (a :class:`chaosplan.scenario.Scenario`:
            its ``robot``, ``obstacles``, ``scenes`` and ``config.constraints.half_spaces``).

    Returns:
        ``format``, ``robot_urdf`` (the URDF file loaded, absolute), ``ee_frame``,
        ``obstacles`` (:meth:`Obstacle.to_dict`: mesh obstacles with their absolute
        ``file`` and ``scale``, a scene URDF's collision shapes as ``SCENE/LINK[/i]``),
        ``scenes`` (:meth:`chaosplan.scene.Scene.to_dict`: ``{name, urdf, pose,
        obstacles}``, the scene URDFs those came from), ``half_spaces``
        (``{frames, normal, offset}``: normal . p_frame >= offset).
    """
    return {
        "format": SCENE_FORMAT,
        "robot_urdf": str(scn.robot.urdf_path),
        "ee_frame": end_effector_frame(scn.robot.model),
        "obstacles": [o.to_dict() for o in scn.obstacles],
        "scenes": [sc.to_dict() for sc in scn.scenes],
        "half_spaces": [h.model_dump() for h in scn.config.constraints.half_spaces],
    }


# --------------------------------------------------------------------------- #
# The motion the robot is shown following
# --------------------------------------------------------------------------- #
@dataclass
class Motion:
    """The configurations a plan drives the robot through.

    Attributes:
        t: Time grid [s], (n_t,).
        q_mean: Mean configuration :math:`\\mu_q(t)`, (n_t, nq) [rad | m]; the
            planned q of an inverse-dynamics plan.
        q_std: Its standard deviation :math:`\\sigma_q(t)`, (n_t, nq) (zeros when deterministic).
        alpha: The :math:`\\alpha` of the :math:`\\mu \\pm \\alpha \\sigma` band.
        q_samples: Configurations of every collocation point or Monte Carlo draw,
            (n_s, n_t, nq), or None when the configuration is deterministic.
        sample_prefix: ``"cp"`` (collocation points) or ``"mc"`` (Monte Carlo draws).
        sample_key: A value per sample that orders them (the first uncertain
            parameter at each collocation point), (n_s,), or None.
        frame_stats: ``(frame, mean, std)``: the gPC mean and standard deviation of
            a frame's world position, (n_t, 3) each [m] (``tip_frame``,
            ``tip_mean``, ``tip_std`` of a forward plan's arrays), or None.
    """

    t: np.ndarray
    q_mean: np.ndarray
    q_std: np.ndarray
    alpha: float = 1.0
    q_samples: np.ndarray | None = None
    sample_prefix: str = "cp"
    sample_key: np.ndarray | None = None
    frame_stats: tuple[str, np.ndarray, np.ndarray] | None = None

    @classmethod
    def from_trajectories(cls, traj: Trajectories) -> Motion:
        """The motion of a run's trajectories: :math:`\\mu_q \\pm \\alpha \\sigma_q`, the per-point
        configurations (``q_points``, else ``q_samples``) and the ``tip_*`` statistics."""
        samples, prefix, key = traj.q_points, "cp", None
        if samples is None and traj.q_samples is not None:
            samples, prefix = traj.q_samples, "mc"
        if samples is not None and samples.shape[0] == 0:
            samples = None
        theta = traj.theta_points
        if samples is not None and prefix == "cp" and theta.shape[0] == samples.shape[0] and theta.shape[1] > 0:
            key = theta[:, 0]
        stats = None if traj.tip is None else (traj.tip.frame, traj.tip.mean, traj.tip.std)
        return cls(t=traj.t, q_mean=traj.q_mean, q_std=traj.q_std, alpha=traj.alpha, q_samples=samples,
                   sample_prefix=prefix, sample_key=key, frame_stats=stats)

    @classmethod
    def from_plan(cls, plan: Plan, n_t: int = 401) -> Motion:
        """The deterministic motion of a plan whose spline gives q, on ``n_t`` times."""
        t = np.linspace(0.0, plan.t_f, n_t)
        q = plan.evaluate(t)
        return cls(t=t, q_mean=q, q_std=np.zeros_like(q))

    @property
    def t_f(self) -> float:
        return float(self.t[-1])

    @property
    def n_samples(self) -> int:
        return 0 if self.q_samples is None else int(self.q_samples.shape[0])

    @property
    def has_band(self) -> bool:
        """Whether :math:`\\sigma_q` is anywhere non-zero."""
        return bool(np.any(self.q_std > 0.0))

    def mean_at(self, t: np.ndarray) -> np.ndarray:
        """:math:`\\mu_q` linearly interpolated at times ``t`` [s]: (len(t), nq)."""
        return interp_columns(np.asarray(t, dtype=float), self.t, self.q_mean)

    def samples_at(self, t: np.ndarray) -> np.ndarray:
        """Every sample's configuration at times ``t``: (n_s, len(t), nq)."""
        if self.q_samples is None:
            return np.zeros((0, len(t), self.q_mean.shape[1]))
        return np.stack([interp_columns(np.asarray(t, dtype=float), self.t, qs) for qs in self.q_samples])


def interp_columns(t: np.ndarray, t_grid: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Column-wise linear interpolation of ``y`` (n_t, n) from ``t_grid`` to ``t``."""
    return np.stack([np.interp(t, t_grid, y[:, j]) for j in range(y.shape[1])], axis=1)


# --------------------------------------------------------------------------- #
# The run folder
# --------------------------------------------------------------------------- #
@dataclass
class RunFolder:
    """A run folder, read: its files, the robot the plan is for, its motion and its world.

    Attributes:
        path: The folder.
        plan: ``plan.json``.
        robot: The plan's robot: the one given to :func:`load_run_folder` (the rebuilt
            scenario's, :func:`chaosplan.finished_run.load_finished_run`), else loaded from
            ``plan.json``'s ``robot`` and ``locked_joints`` (with ``scene.json``'s
            ``robot_urdf`` as a fallback).
        motion: From ``trajectories.npz`` (or the plan's spline without it).
        trajectories: ``trajectories.npz``, or None without one.
        obstacles: From ``scene.json``.
        half_spaces: From ``scene.json``: ``{frames, normal, offset}`` mappings.
        ee_frame: The frame whose path is drawn (``scene.json``'s ``ee_frame``, else
            :func:`end_effector_frame`).
        result: ``result.json``, or None without one (a run still being written).
        config_path: ``config.yaml``, or None without one.
        notes: What could not be read and was left out (an old folder without
            ``scene.json``...), one line each.
    """

    path: Path
    plan: Plan
    robot: Robot
    motion: Motion
    trajectories: Trajectories | None = None
    obstacles: list[Obstacle] = field(default_factory=list)
    half_spaces: list[dict[str, Any]] = field(default_factory=list)
    ee_frame: str = ""
    result: dict[str, Any] | None = None
    config_path: Path | None = None
    notes: list[str] = field(default_factory=list)

    @property
    def arrays(self) -> dict[str, Any]:
        """``trajectories.npz`` as a dict (empty without one); prefer :attr:`trajectories`."""
        return {} if self.trajectories is None else self.trajectories.arrays()


def _read_json(path: Path) -> dict[str, Any]:
    try:
        data = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise RunFolderError(f"cannot read {path}: {exc}") from None
    if not isinstance(data, dict):
        raise RunFolderError(f"{path}: expected a JSON object, got {type(data).__name__}")
    return data


def _is_path_name(name: str) -> bool:
    return name.endswith(".urdf") or "/" in name or os.sep in name


def _load_plan_robot(plan: Plan, folder: Path, recorded_urdf: str | None) -> Robot:
    """The plan's robot; a relative URDF path is looked for beside the plan and in the cwd.

    A robot named by path is relative to the config that named it, which the run
    folder does not know; ``scene.json`` records the file that was loaded. Visual meshes
    are left to the viewer, which names a missing one itself (``MeshNotFoundError``).
    """
    name = plan.robot
    if not _is_path_name(name) or Path(name).is_absolute():
        return load_robot(name, locked_joints=plan.locked_joints, check_visual_meshes=False)
    tried: list[Path] = []
    for base in (folder, Path.cwd()):
        if (base / name).is_file():
            return load_robot(name, base_dir=base, locked_joints=plan.locked_joints, check_visual_meshes=False)
        tried.append(base / name)
    if recorded_urdf and Path(recorded_urdf).is_file():
        return load_robot(recorded_urdf, locked_joints=plan.locked_joints, check_visual_meshes=False)
    places = ", ".join(str(p) for p in tried + ([Path(recorded_urdf)] if recorded_urdf else []))
    raise RunFolderError(f"robot URDF {name!r} of {folder / 'plan.json'} not found; tried {places}")


def _check_files(folder: Path, finished: bool) -> Path:
    """The folder holds the files a (finished) run folder needs; returns where ``config.yaml`` is or would be."""
    if not folder.is_dir():
        raise RunFolderError(f"{folder}: no such folder")
    needed = ("plan.json", "result.json", "trajectories.npz") if finished else ("plan.json",)
    for name in needed:
        if not (folder / name).is_file():
            kind = "finished run folder" if finished else "folder"
            raise RunFolderError(f"{folder}: no {name} (not a {kind} written by 'chaosplan run')")
    cfg_path = folder / "config.yaml"
    if finished and not cfg_path.is_file():
        raise RunFolderError(
            f"{folder}: no config.yaml (the folder was written before 'chaosplan run' kept a copy of the config); "
            "run the config again with 'chaosplan run CONFIG --out DIR' to validate it"
        )
    return cfg_path


def _read_plan(folder: Path) -> Plan:
    """``plan.json``."""
    try:
        return Plan.from_dict(_read_json(folder / "plan.json"))
    except ConfigError as exc:
        raise RunFolderError(f"{folder / 'plan.json'}: {exc}") from None


def _read_scene(folder: Path, notes: list[str]) -> dict[str, Any]:
    """``scene.json`` (its format checked), or ``{}`` with a note when there is none."""
    scene_path = folder / "scene.json"
    if not scene_path.is_file():
        notes.append(f"{folder} has no scene.json: obstacles and half-spaces are not drawn")
        return {}
    scene = _read_json(scene_path)
    if scene.get("format") != SCENE_FORMAT:
        raise RunFolderError(f"{scene_path}: not a chaosplan scene "
                             f"(expected format {SCENE_FORMAT!r}, got {scene.get('format')!r})")
    return scene


def _read_trajectories(npz_path: Path) -> Trajectories | None:
    """``trajectories.npz``, or None when there is none."""
    if not npz_path.is_file():
        return None
    try:
        return Trajectories.from_npz(npz_path)
    except TrajectoriesError as exc:
        raise RunFolderError(str(exc)) from None


def _motion(folder: Path, plan: Plan, robot: Robot, traj: Trajectories | None, notes: list[str]) -> Motion:
    """The motion of ``trajectories.npz`` (checked against the plan and the robot), else of the plan's spline of q."""
    npz_path = folder / "trajectories.npz"
    if traj is not None:
        if traj.formulation != plan.formulation:
            raise RunFolderError(f"{npz_path}: a {traj.formulation!r} run's arrays beside a {plan.formulation!r} plan.json")
        if list(traj.joint_names) != list(plan.joint_names):
            raise RunFolderError(f"{npz_path}: joint_names {list(traj.joint_names)} are not plan.json's {plan.joint_names}")
        if traj.q.shape[1] != robot.model.nq:
            raise RunFolderError(f"{npz_path}: array 'q' has {traj.q.shape[1]} columns, robot {robot.name!r} "
                                 f"has nq = {robot.model.nq}")
        return Motion.from_trajectories(traj)
    if plan.quantity == "q":
        motion = Motion.from_plan(plan)
        notes.append(f"{folder} has no trajectories.npz: the motion is the plan's spline")
        return motion
    raise RunFolderError(f"{folder}: no trajectories.npz, and the plan's spline gives {plan.quantity!r}, not q")


@dataclass
class RunFiles:
    """A run folder's files, read and checked, before any robot is loaded.

    What :func:`read_run_files` gives and :func:`run_folder_of` turns into a
    :class:`RunFolder`; the step between is where a caller that needs the scenario
    (:func:`chaosplan.finished_run.load_finished_run`) rebuilds it, so that the
    folder's robot is the scenario's and the reader imports no scenario.

    Attributes:
        path: The folder.
        config_path: Where ``config.yaml`` is or would be.
        plan: ``plan.json``.
        result: ``result.json``, or None without one.
        scene: ``scene.json`` (its format checked), or ``{}`` without one.
        trajectories: ``trajectories.npz``, or None without one.
        notes: What could not be read and was left out, one line each.
    """

    path: Path
    config_path: Path
    plan: Plan
    result: dict[str, Any] | None
    scene: dict[str, Any]
    trajectories: Trajectories | None
    notes: list[str] = field(default_factory=list)


def read_run_files(path: str | Path, *, finished: bool = False) -> RunFiles:
    """Read and check a run folder's files (``finished``: the ones a finished folder needs too).

    Raises:
        RunFolderError: As :func:`load_run_folder`, for the files themselves.
    """
    folder = Path(path)
    cfg_path = _check_files(folder, finished)
    notes: list[str] = []
    plan = _read_plan(folder)
    result = _read_json(folder / "result.json") if (folder / "result.json").is_file() else None
    scene = _read_scene(folder, notes)
    traj = _read_trajectories(folder / "trajectories.npz")
    return RunFiles(path=folder, config_path=cfg_path, plan=plan, result=result, scene=scene, trajectories=traj, notes=notes)


def run_folder_of(files: RunFiles, robot: Robot | None = None) -> RunFolder:
    """The :class:`RunFolder` of files read by :func:`read_run_files`, for ``robot`` (else the plan's).

    Raises:
        RunFolderError, RobotError, ConfigError: As :func:`load_run_folder`, for the
            robot, the motion and the scene.
    """
    folder, plan, scene, traj, notes = files.path, files.plan, files.scene, files.trajectories, files.notes
    if robot is None:
        robot = _load_plan_robot(plan, folder, scene.get("robot_urdf"))
    if list(robot.joint_names) != list(plan.joint_names):
        raise RunFolderError(f"plan joints {plan.joint_names} do not match robot {robot.name!r}'s joints {robot.joint_names}")
    motion = _motion(folder, plan, robot, traj, notes)

    obstacles = [Obstacle.from_dict(o, f"scene.json obstacles[{i}]") for i, o in enumerate(scene.get("obstacles", []))]
    half_spaces = [dict(h) for h in scene.get("half_spaces", [])]
    ee_frame = scene.get("ee_frame") or end_effector_frame(robot.model)
    robot.frame_id(ee_frame)  # RobotError listing the frames if it does not exist
    cfg_path = files.config_path
    return RunFolder(
        path=folder, plan=plan, robot=robot, motion=motion, trajectories=traj, obstacles=obstacles,
        half_spaces=half_spaces, ee_frame=ee_frame, result=files.result, config_path=cfg_path if cfg_path.is_file() else None,
        notes=notes,
    )


def load_run_folder(path: str | Path, robot: Robot | None = None, *, finished: bool = False) -> RunFolder:
    """Read a run folder written by ``chaosplan run``.

    Args:
        path: The folder. It must hold ``plan.json``; ``trajectories.npz``,
            ``scene.json``, ``config.yaml`` and ``result.json`` are read when present.
        robot: The robot, when the caller has it loaded already (``chaosplan run``);
            otherwise the one ``plan.json`` names.
        finished: Require a finished run folder, as ``chaosplan validate`` does:
            ``result.json``, ``trajectories.npz`` and ``config.yaml`` too (the scenario
            is rebuilt from it above this reader: :func:`chaosplan.finished_run.load_finished_run`).

    Returns:
        The :class:`RunFolder`.

    Raises:
        RunFolderError: No such folder, a required file missing, a file that cannot
            be read or does not fit the others (the message names the file; for
            ``trajectories.npz`` also the array).
        RobotError: The plan's robot cannot be loaded, or ``scene.json``'s
            ``ee_frame`` is not one of its frames.
        ConfigError: An obstacle of ``scene.json`` is ill-formed.
    """
    return run_folder_of(read_run_files(path, finished=finished), robot)
