"""Exporting a plan for a robot's controller: the joint trajectory sampled at a fixed rate.

``chaosplan export DIR --rate HZ --format csv|json`` reads a run folder
(:func:`chaosplan.run_folder.load_run_folder`) and writes, at times ``t_k``:

* ``q``, ``qdot``, ``qddot`` of every joint, from the plan's B-spline and its
  derivatives (exact, not interpolated): inverse plans, whose spline is the joint path;
* the torque's mean and standard deviation of every joint where the run folder has
  them (``trajectories.npz``'s ``tau_mean``, ``tau_std`` on its evaluation grid,
  linearly interpolated to ``t_k``; the std is zero for a deterministic robot).

Rate and duration: the samples are ``t_k = k / rate`` for every ``k`` with
``t_k < t_f`` (less 1 ns), then ``t_f`` itself: the last sample is exactly the end of the
plan, and the last interval is the only one that may be shorter than ``1 / rate``. The
first and last positions are the spline's end control points, which are ``task.q0`` and
``task.qf`` bit for bit (a clamped B-spline passes through them).

The JSON has the shape of ROS ``trajectory_msgs/JointTrajectory`` (``joint_names``,
``points[]`` with ``positions``, ``velocities``, ``accelerations``, ``effort`` (the mean
torque) and ``time_from_start: {sec, nanosec}``) plus ``effort_std`` per point and a
``chaosplan`` header; it loads with :mod:`json` alone. The CSV has one row per sample:
``t``, then ``q_J``, ``qdot_J``, ``qddot_J``, ``tau_mean_J``, ``tau_std_J`` per joint ``J``.
"""

from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from chaosplan.errors import ChaosplanError

__all__ = ["ExportError", "SampledTrajectory", "sample_times", "sample_run", "write_csv", "write_json", "export_run"]

EXPORT_FORMAT = "chaosplan.export/1"
FORMATS = ("csv", "json")


class ExportError(ChaosplanError):
    """A bad export request (rate, format) or a plan that cannot be exported."""


@dataclass
class SampledTrajectory:
    """A plan sampled at a fixed rate.

    Attributes:
        joint_names: The joints, in the model's order.
        t: Sample times [s], ``(n,)``; ``t[-1] == t_f``.
        q, qdot, qddot: Joint positions [rad | m], velocities, accelerations, ``(n, nv)``.
        tau_mean, tau_std: Torque mean and std [N m], ``(n, nv)``, or None without trajectories.
        rate: The requested rate [Hz].
    """

    joint_names: list[str]
    t: np.ndarray
    q: np.ndarray
    qdot: np.ndarray
    qddot: np.ndarray
    tau_mean: np.ndarray | None
    tau_std: np.ndarray | None
    rate: float


def _check_rate(rate: Any) -> float:
    try:
        r = float(rate)
    except (TypeError, ValueError):
        raise ExportError(f"--rate: expected a number of samples per second [Hz], got {rate!r}") from None
    if not math.isfinite(r) or r <= 0.0:
        raise ExportError(f"--rate: must be a finite rate > 0 Hz, got {rate!r}")
    return r


def sample_times(t_f: float, rate: float) -> np.ndarray:
    """``k / rate`` for every ``k`` with ``k / rate < t_f - 1 ns``, then ``t_f`` (see the module docs)."""
    rate = _check_rate(rate)
    n = int(math.floor((t_f - 1e-9) * rate))  # the last k with k / rate < t_f - 1 ns
    t = np.arange(n + 1, dtype=float) / rate
    return np.append(t[t < t_f - 1e-9], float(t_f))


def sample_run(folder: str | Path, rate: float) -> SampledTrajectory:
    """Sample a run folder's plan at ``rate`` [Hz].

    Raises:
        ExportError: A bad rate, or a plan whose spline is not the joint path (forward plans).
        RunFolderError: The folder cannot be read.
    """
    from chaosplan.run_folder import load_run_folder

    rate = _check_rate(rate)
    run = load_run_folder(folder)
    plan = run.plan
    if plan.quantity != "q" or list(plan.driven) != list(plan.joint_names):
        raise ExportError(
            f"plan of {folder}: only plans whose spline is every joint's path (inverse) can be exported; "
            f"this one is a {plan.formulation!r} plan of {plan.quantity!r}"
        )
    t = sample_times(plan.t_f, rate)
    q, qd, qdd = (plan.evaluate(t, k) for k in range(3))
    P = np.asarray(plan.control_points, dtype=float)
    q[0], q[-1] = P[0], P[-1]  # the clamped ends, exactly
    tau_mean = tau_std = None
    traj = run.trajectories
    if traj is not None and getattr(traj, "tau_mean", None) is not None:
        tg = np.asarray(traj.t, dtype=float)
        tau_mean = np.stack([np.interp(t, tg, traj.tau_mean[:, j]) for j in range(q.shape[1])], axis=1)
        std = traj.tau_std if getattr(traj, "tau_std", None) is not None else np.zeros_like(traj.tau_mean)
        tau_std = np.stack([np.interp(t, tg, std[:, j]) for j in range(q.shape[1])], axis=1)
    return SampledTrajectory(list(plan.joint_names), t, q, qd, qdd, tau_mean, tau_std, rate)


def _time_from_start(t: float) -> dict[str, int]:
    ns = int(round(t * 1e9))
    return {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000}


def to_joint_trajectory(s: SampledTrajectory) -> dict[str, Any]:
    """The ROS ``trajectory_msgs/JointTrajectory``-shaped mapping of a sampled plan."""
    points = []
    for k in range(len(s.t)):
        p: dict[str, Any] = {
            "positions": s.q[k].tolist(),
            "velocities": s.qdot[k].tolist(),
            "accelerations": s.qddot[k].tolist(),
            "effort": s.tau_mean[k].tolist() if s.tau_mean is not None else [],
            "time_from_start": _time_from_start(float(s.t[k])),
        }
        if s.tau_std is not None:
            p["effort_std"] = s.tau_std[k].tolist()
        points.append(p)
    return {
        "header": {"frame_id": ""},
        "joint_names": list(s.joint_names),
        "points": points,
        "chaosplan": {"format": EXPORT_FORMAT, "rate": s.rate, "t_f": float(s.t[-1]), "n_points": len(s.t),
                      "t": s.t.tolist()},
    }


def write_json(s: SampledTrajectory, path: str | Path) -> Path:
    path = Path(path)
    path.write_text(json.dumps(to_joint_trajectory(s)))
    return path


def write_csv(s: SampledTrajectory, path: str | Path) -> Path:
    path = Path(path)
    names = s.joint_names
    header = ["t"] + [f"{kind}_{j}" for kind in ("q", "qdot", "qddot") for j in names]
    cols = [s.t[:, None], s.q, s.qdot, s.qddot]
    if s.tau_mean is not None and s.tau_std is not None:
        header += [f"{kind}_{j}" for kind in ("tau_mean", "tau_std") for j in names]
        cols += [s.tau_mean, s.tau_std]
    rows = np.hstack(cols)
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        for row in rows:
            w.writerow([repr(float(x)) for x in row])  # repr: the shortest text that reads back bit for bit
    return path


def export_run(folder: str | Path, rate: float, fmt: str = "json", out: str | Path | None = None) -> Path:
    """Sample a run folder's plan at ``rate`` and write it as ``fmt``; default file ``DIR/trajectory_<rate>hz.<fmt>``."""
    if fmt not in FORMATS:
        raise ExportError(f"--format: expected one of {', '.join(FORMATS)}, got {fmt!r}")
    s = sample_run(folder, rate)
    path = Path(out) if out is not None else Path(folder) / f"trajectory_{s.rate:g}hz.{fmt}"
    return write_json(s, path) if fmt == "json" else write_csv(s, path)
