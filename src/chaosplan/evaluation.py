"""Evaluating a plan with Pinocchio's numeric algorithms, independently of the NLP.

The NLP imposes its constraints at its time nodes with the CasADi transcription.
Here the plan is replayed on a finer time grid with ``pin.rnea`` on a copy of the
model carrying each collocation point's inertias, the gPC statistics are formed
from those torques with the LSCM projector, and every constraint's worst margin is
measured on that grid. A deterministic plan is evaluated over the declared
distribution the same way, which shows what the family of robots does with a plan
made for the nominal one (the paper's argument of Fig. 5-6 and 10-11).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin

from chaosplan.plan import Plan
from chaosplan.scenario import Scenario


def rnea_trajectory(model: pin.Model, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
    """``pin.rnea`` along a trajectory: (n_t, nv) each -> torques (n_t, nv) [N m]."""
    data = model.createData()
    return np.stack([pin.rnea(model, data, q[k], v[k], a[k]).copy() for k in range(q.shape[0])])


def frame_path(model: pin.Model, frame_id: int, q: np.ndarray) -> np.ndarray:
    """World positions ``(n_t, 3)`` [m] of a frame along configurations ``q`` ``(n_t, nq)``."""
    data = model.createData()
    out = np.empty((q.shape[0], 3))
    for i, qi in enumerate(q):
        pin.framesForwardKinematics(model, data, qi)
        out[i] = data.oMf[frame_id].translation
    return out


@dataclass
class Evaluation:
    """A plan replayed on a time grid.

    ``arrays`` holds what ``trajectories.npz`` stores (see README); ``margins`` the
    worst margin of every constraint (negative = violated) for the robot the plan
    was made for (the family for an uncertain plan, the nominal robot for a
    deterministic one); ``margins_family`` the same with the torque bounds taken on
    mu +/- alpha sigma over the declared distribution (None without one).
    """

    arrays: dict[str, np.ndarray]
    margins: dict[str, float]
    margins_family: dict[str, float] | None


def label_arrays(scn: Scenario, plan: Plan) -> dict[str, np.ndarray]:
    """The labels and bounds every ``trajectories.npz`` carries, whatever the formulation."""
    return {
        "parameter_names": np.array(scn.inertia.names, dtype=str),
        "alpha": np.float64(scn.config.constraints.alpha),
        "tau_lower": scn.tau_lower,
        "tau_upper": scn.tau_upper,
        "joint_names": np.array(plan.joint_names, dtype=str),
        "mode": np.array(plan.mode),
        "q_goal": np.asarray(scn.qf, dtype=float),
    }


def _torque_margins(mean: np.ndarray, spread: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> dict[str, float]:
    return {
        "torque_upper": float(np.min(upper - (mean + spread))),
        "torque_lower": float(np.min((mean - spread) - lower)),
    }


def evaluate_plan(scn: Scenario, plan: Plan, n_grid: int = 401) -> Evaluation:
    """Replay an inverse-dynamics plan with Pinocchio and measure its statistics and margins."""
    cfg = scn.config
    model = scn.robot.model
    nv = model.nv
    t = np.linspace(0.0, plan.t_f, n_grid)
    q, v, a = (plan.evaluate(t, k) for k in range(3))
    alpha = float(cfg.constraints.alpha)
    tau_nominal = rnea_trajectory(scn.inertia.model_at(scn.inertia.nominal), q, v, a)

    if scn.gpc is not None:
        thetas = scn.gpc.collocation.physical_points
        tau_points = np.stack([rnea_trajectory(scn.inertia.model_at(th), q, v, a) for th in thetas])  # (n_cp, n_t, nv)
        coeffs = np.asarray(scn.gpc.collocation.coefficients(tau_points))  # (n_b, n_t, nv)
        tau_mean = coeffs[0]
        tau_std = np.sqrt(np.sum(coeffs[1:] ** 2, axis=0))
    else:
        thetas = np.zeros((0, 0))
        tau_points = np.zeros((0, n_grid, nv))
        tau_mean, tau_std = tau_nominal, np.zeros_like(tau_nominal)

    zeros = np.zeros_like(q)
    arrays: dict[str, Any] = {
        "t": t,
        "q": q,
        "qdot": v,
        "qddot": a,
        "q_mean": q,
        "q_std": zeros,
        "qdot_mean": v,
        "qdot_std": zeros,
        "tau_nominal": tau_nominal,
        "tau_mean": tau_mean,
        "tau_std": tau_std,
        "tau_points": tau_points,
        "theta_points": thetas,
        **label_arrays(scn, plan),
        "formulation": np.array("inverse"),
    }

    geometric = _geometric_margins(scn, q, v)
    family = None
    if scn.gpc is not None:
        family = {**_torque_margins(tau_mean, alpha * tau_std, scn.tau_lower, scn.tau_upper), **geometric}
    if scn.uncertain:
        assert family is not None
        margins = family
    else:
        margins = {**_torque_margins(tau_nominal, np.zeros_like(tau_nominal), scn.tau_lower, scn.tau_upper), **geometric}
    return Evaluation(arrays=arrays, margins=margins, margins_family=family)


def _geometric_margins(scn: Scenario, q: np.ndarray, v: np.ndarray) -> dict[str, float]:
    """Worst margins of the joint, velocity, half-space and collision constraints on the grid."""
    cfg = scn.config
    model = scn.robot.model
    out: dict[str, float] = {}
    lo, hi = np.asarray(model.lowerPositionLimit), np.asarray(model.upperPositionLimit)
    if cfg.constraints.joint_limits:
        keep = np.isfinite(lo) & np.isfinite(hi) & (lo < hi)
        if keep.any():
            out["joint_limits"] = float(np.min(np.minimum(q[:, keep] - lo[keep], hi[keep] - q[:, keep])))
    if cfg.constraints.velocity_limits:
        vmax = np.asarray(model.velocityLimit)
        keep = np.isfinite(vmax) & (vmax > 0)
        if keep.any():
            out["velocity_limits"] = float(np.min(vmax[keep] - np.abs(v[:, keep])))
    for i, hs in enumerate(cfg.constraints.half_spaces):
        normal = np.asarray(hs.normal, dtype=float) / np.linalg.norm(hs.normal)
        for frame in hs.frames:
            y = frame_path(model, scn.robot.frame_id(frame), q) @ normal - float(hs.offset)
            out[f"half_space[{i}]:{frame}"] = float(np.min(y))
    if scn.distance is not None:
        d = np.stack([scn.distance.distances(qk) for qk in q])
        out["collision"] = float(np.min(d) - float(cfg.constraints.collision.margin))
        out["min_distance"] = float(np.min(d))
    return out
