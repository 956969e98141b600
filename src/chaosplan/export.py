"""Exporting a plan for a robot's controller: the joint trajectory sampled at a fixed rate.

``chaosplan export DIR --rate HZ --format csv|json`` reads a run folder
(:func:`chaosplan.run_folder.load_run_folder`) and writes, at times ``t_k``:

* **inverse** plans (the spline is every joint's path): ``q``, ``qdot``, ``qddot`` of every
  joint from the plan's B-spline and its derivatives (exact, not interpolated); the torque's
  mean and standard deviation where the run folder has them (``trajectories.npz``'s
  ``tau_mean``, ``tau_std`` on its evaluation grid, linearly interpolated to ``t_k``; the std
  is zero for a deterministic robot).
* **forward** plans (``quantity == "tau"``: the torques are the plan): ``q``, ``qdot`` from
  the adaptive open-loop replay of the plan for the **nominal robot**
  (:func:`chaosplan.integrate.replay_forward`, DOP853 at rtol = atol = 1e-10, from
  ``plan.initial_state``), ``qddot`` = ``pin.aba`` at those states and torques; the effort is
  the planned torque spline itself (exact) and its std zero (the input is deterministic).
  The motion is what the nominal robot does without feedback: the header carries the run's
  ``result.json`` ``transcription`` replay error (``max_abs_q_error``) and ``open_loop_gain``.
* **closed-loop** plans (``plan.controller``): the controller's reference ``q``, ``qdot``,
  ``qddot`` (the spline, exact, as an inverse plan), the applied torque's mean and std over the
  family from ``trajectories.npz`` (feedback included), and what the controller adds to the
  reference: the feed-forward ``tau_ff`` of every joint (zero on unactuated ones; the nominal
  robot's ``pin.rnea`` along the reference for ``feedforward: nominal``) and, in the header,
  ``controller`` as ``plan.json`` has it (law, actuated joints, gains at their times).
* **hybrid** plans (``quantity == "q"`` with ``driven_joints``): ``q``, ``qdot``, ``qddot`` of
  every joint and the effort (``pin.rnea``) from :func:`chaosplan.integrate.replay_hybrid` for
  the nominal robot with the plan's passive torques: the driven joints follow the spline, the
  others are integrated. The std is ``trajectories.npz``'s ``tau_std`` (the family's spread,
  zero for a deterministic run), else zero.

The nominal robot of a forward or hybrid plan is rebuilt from the folder's ``config.yaml``
(the scenario's inertias at the nominal parameters, payloads included), as
``chaosplan validate`` does; a folder without one falls back to ``plan.json``'s robot, and the
header says so.

Rate and duration: the samples are ``t_k = k / rate`` for every ``k`` with
``t_k < t_f`` (less 1 ns), then ``t_f`` itself: the last sample is exactly the end of the
plan, and the last interval is the only one that may be shorter than ``1 / rate``. The
first and last positions are the spline's end control points, which are ``task.q0`` and
``task.qf`` bit for bit (a clamped B-spline passes through them).

The JSON has the shape of ROS ``trajectory_msgs/JointTrajectory`` (``joint_names``,
``points[]`` with ``positions``, ``velocities``, ``accelerations``, ``effort`` (the mean
torque) and ``time_from_start: {sec, nanosec}``) plus ``effort_std`` (and, closed loop,
``effort_feedforward``) per point and a
``chaosplan`` header (``formulation``, ``motion``: how the samples were made, ``robot``,
and for forward/hybrid plans ``transcription``); it loads with :mod:`json` alone. The CSV has
one row per sample: ``t``, then ``q_J``, ``qdot_J``, ``qddot_J``, ``tau_mean_J``,
``tau_std_J`` per joint ``J`` (``tau_mean`` is the effort above), and for a closed-loop plan
``tau_ff_J`` per joint and ``kp_A_J``, ``kd_A_J`` for every gain entry (actuated joint ``A``,
joint ``J``) that is not zero throughout. A forward or hybrid plan's
CSV starts with ``#`` comment lines carrying the same header as ``key: value`` (read it with
``numpy.loadtxt(..., delimiter=",", skiprows=...)``, ``pandas.read_csv(..., comment="#")``,
or skip the lines that start with ``#``).
"""

from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from chaosplan.errors import ChaosplanError
from chaosplan.output import atomic_write
from chaosplan.run_folder import interp_columns, load_run_folder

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
        info: The ``chaosplan`` header's extra entries (``formulation``, ``motion``, ``robot``,
            ``transcription``...).
        feedforward: Closed loop: the feed-forward torque of every joint ``(n, nv)`` [N m], else None.
        columns: Closed loop: further CSV columns by name (the gain entries), ``(n,)`` each.
    """

    joint_names: list[str]
    t: np.ndarray
    q: np.ndarray
    qdot: np.ndarray
    qddot: np.ndarray
    tau_mean: np.ndarray | None
    tau_std: np.ndarray | None
    rate: float
    info: dict[str, Any] = field(default_factory=dict)
    feedforward: np.ndarray | None = None
    columns: dict[str, np.ndarray] = field(default_factory=dict)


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
        ExportError: A bad rate, or a plan of an unknown quantity.
        RunFolderError: The folder cannot be read (or its config.yaml is not the plan's).
        ChaosplanError: The replay of a forward or hybrid plan failed.
    """

    rate = _check_rate(rate)
    run = load_run_folder(folder)
    plan = run.plan
    t = sample_times(plan.t_f, rate)
    if plan.controller is not None:
        return _sample_closed_loop(run, t, rate)
    if plan.quantity == "q" and list(plan.driven) == list(plan.joint_names):
        return _sample_inverse(run, t, rate)
    if plan.quantity not in ("q", "tau"):
        raise ExportError(f"plan of {folder}: cannot export a plan of {plan.quantity!r}")
    return _sample_replayed(run, t, rate)


def _sample_inverse(run: Any, t: np.ndarray, rate: float) -> SampledTrajectory:
    plan = run.plan
    q, qd, qdd = (plan.evaluate(t, k) for k in range(3))
    P = np.asarray(plan.control_points, dtype=float)
    q[0], q[-1] = P[0], P[-1]  # the clamped ends, exactly
    tau_mean = tau_std = None
    traj = run.trajectories
    if traj is not None and getattr(traj, "tau_mean", None) is not None:
        tg = np.asarray(traj.t, dtype=float)
        tau_mean = interp_columns(t, tg, traj.tau_mean)
        std = traj.tau_std if getattr(traj, "tau_std", None) is not None else np.zeros_like(traj.tau_mean)
        tau_std = interp_columns(t, tg, std)
    info = {"formulation": plan.formulation, "motion": "the plan's joint spline and its derivatives (exact)",
            "effort": "trajectories.npz tau_mean / tau_std, linearly interpolated" if tau_mean is not None else "none"}
    return SampledTrajectory(list(plan.joint_names), t, q, qd, qdd, tau_mean, tau_std, rate, info)


def _sample_closed_loop(run: Any, t: np.ndarray, rate: float) -> SampledTrajectory:
    """A closed-loop plan: the reference (exact), the family's applied torque, the feed-forward and the gains."""
    plan = run.plan
    ctrl = plan.controller
    s = _sample_inverse(run, t, rate)
    model = _nominal_model(run)[0] if ctrl.needs_nominal else None  # the controller's model: the nominal inertias
    ff = np.zeros((t.size, len(plan.joint_names)))
    ff[:, ctrl.actuated] = ctrl.feedforward_at(t, plan.t_f, (s.q, s.qdot, s.qddot), model)
    kp, kd = ctrl.gains_at(t, plan.t_f)  # (n, n_a, nv)
    names = list(plan.joint_names)
    columns = {}
    for key, K in (("kp", kp), ("kd", kd)):
        for i, a in enumerate(ctrl.actuated):
            for j, name in enumerate(names):
                if np.any(K[:, i, j] != 0.0):
                    columns[f"{key}_{names[a]}_{name}"] = K[:, i, j]
    s.info.update(motion="the controller's reference q_ref(t) and its derivatives (exact); the robot tracks it under the controller",
                  effort="the applied torque over the family, feedback included: trajectories.npz tau_mean / tau_std, linearly interpolated"
                  if s.tau_mean is not None else "none", controller=ctrl.to_dict(plan.t_f), transcription=_transcription_header(run))
    s.feedforward, s.columns = ff, columns
    return s


def _nominal_model(run: Any) -> tuple[Any, Any, str, Any]:
    """``(model, scenario or None, description, joint effects or None)`` of the nominal robot of a run folder."""
    if run.config_path is not None:
        from chaosplan.finished_run import plan_scenario  # the scenario only where the nominal robot needs it

        scn = plan_scenario(run.path, run.config_path, run.plan)
        model, effects = scn.inertia.robot_at(scn.inertia.nominal)
        return (model, scn, "nominal robot of config.yaml (inertias, payloads and joint effects at the nominal parameters)", effects)
    return run.robot.model, None, "plan.json's robot as loaded (no config.yaml: payloads and inertia changes not applied)", None


def _transcription_header(run: Any) -> dict[str, Any] | None:
    tr = (run.result or {}).get("transcription")
    if not isinstance(tr, dict):
        return None
    keys = ("max_abs_q_error", "max_abs_qdot_error", "max_abs_q_step_error", "open_loop_gain", "tolerance", "within_tolerance")
    return {k: tr[k] for k in keys if k in tr}


def _sample_replayed(run: Any, t: np.ndarray, rate: float) -> SampledTrajectory:
    """A forward or hybrid plan: the nominal robot's adaptive replay at ``t``."""
    import pinocchio as pin

    from chaosplan.integrate import replay_forward, replay_hybrid
    from chaosplan.replay import REPLAY_ATOL, REPLAY_RTOL
    from chaosplan.uncertainty.effects import start_of

    plan = run.plan
    model, scn, robot, effects = _nominal_model(run)
    q0, v0 = plan.initial_state(scn)
    q0, v0 = start_of(effects, q0, v0)
    info: dict[str, Any] = {"formulation": plan.formulation, "robot": robot,
                            "replay": {"method": "scipy solve_ivp DOP853", "rtol": REPLAY_RTOL, "atol": REPLAY_ATOL}}
    if plan.quantity == "tau":
        r = replay_forward(model, plan, q0, v0, t, rtol=REPLAY_RTOL, atol=REPLAY_ATOL, effects=effects)
        tau = plan.evaluate(t, 0)
        data = model.createData()
        applied = tau if effects is None else np.stack([effects.applied(model, data, r.q[k], r.v[k], tau[k], float(t[k])) for k in range(t.size)])
        qdd = np.stack([pin.aba(model, data, r.q[k], r.v[k], applied[k]).copy() for k in range(t.size)])
        q, qd, tau_std = r.q, r.v, np.zeros_like(tau)
        info["motion"] = ("open-loop replay of the planned torques for the nominal robot "
                          "(chaosplan.integrate.replay_forward); qddot = pin.aba; a real robot needs feedback to follow it")
        info["effort"] = "the planned torque spline (exact); effort_std 0: the input is deterministic"
    else:
        r = replay_hybrid(model, plan, q0, v0, t, passive=plan.passive_torques(scn), rtol=REPLAY_RTOL, atol=REPLAY_ATOL, effects=effects)
        q, qd, qdd, tau = r.q, r.v, r.a, r.tau
        traj = run.trajectories
        if traj is not None and getattr(traj, "tau_std", None) is not None:
            tau_std = interp_columns(t, np.asarray(traj.t, dtype=float), traj.tau_std)
        else:
            tau_std = np.zeros_like(tau)
        info["motion"] = ("replay for the nominal robot (chaosplan.integrate.replay_hybrid): the driven joints "
                          f"{list(plan.driven)} follow the spline, the others are integrated open loop")
        info["driven_joints"] = list(plan.driven)
        info["effort"] = "pin.rnea along the replay; effort_std from trajectories.npz tau_std (0 without it)"
    tr = _transcription_header(run)
    info["transcription"] = tr
    return SampledTrajectory(list(plan.joint_names), np.asarray(t, dtype=float), np.asarray(q), np.asarray(qd),
                             np.asarray(qdd), np.asarray(tau), tau_std, rate, info)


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
        if s.feedforward is not None:
            p["effort_feedforward"] = s.feedforward[k].tolist()
        points.append(p)
    return {
        "header": {"frame_id": ""},
        "joint_names": list(s.joint_names),
        "points": points,
        "chaosplan": {"format": EXPORT_FORMAT, "rate": s.rate, "t_f": float(s.t[-1]), "n_points": len(s.t),
                      **s.info, "t": s.t.tolist()},
    }


def write_json(s: SampledTrajectory, path: str | Path) -> Path:
    """Write :func:`to_joint_trajectory` as JSON, atomically."""
    path = Path(path)
    text = json.dumps(to_joint_trajectory(s))
    atomic_write(path, lambda fh: fh.write(text))
    return path


def write_csv(s: SampledTrajectory, path: str | Path) -> Path:
    path = Path(path)
    names = s.joint_names
    header = ["t"] + [f"{kind}_{j}" for kind in ("q", "qdot", "qddot") for j in names]
    cols = [s.t[:, None], s.q, s.qdot, s.qddot]
    if s.tau_mean is not None and s.tau_std is not None:
        header += [f"{kind}_{j}" for kind in ("tau_mean", "tau_std") for j in names]
        cols += [s.tau_mean, s.tau_std]
    if s.feedforward is not None:
        header += [f"tau_ff_{j}" for j in names] + list(s.columns)
        cols += [s.feedforward] + [c[:, None] for c in s.columns.values()]
    rows = np.hstack(cols)

    def write(f: Any) -> None:
        if s.info.get("formulation") not in (None, "inverse"):
            for key, value in s.info.items():
                f.write(f"# {key}: {json.dumps(value) if isinstance(value, (dict, list)) else value}\n")
        w = csv.writer(f)
        w.writerow(header)
        for row in rows:
            w.writerow([repr(float(x)) for x in row])  # repr: the shortest text that reads back bit for bit

    atomic_write(path, write)
    return path


def export_run(folder: str | Path, rate: float, fmt: str = "json", out: str | Path | None = None) -> Path:
    """Sample a run folder's plan at ``rate`` and write it as ``fmt``; default file ``DIR/trajectory_<rate>hz.<fmt>``."""
    if fmt not in FORMATS:
        raise ExportError(f"--format: expected one of {', '.join(FORMATS)}, got {fmt!r}")
    s = sample_run(folder, rate)
    path = Path(out) if out is not None else Path(folder) / f"trajectory_{s.rate:g}hz.{fmt}"
    return write_json(s, path) if fmt == "json" else write_csv(s, path)
