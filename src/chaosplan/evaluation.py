"""Evaluating a plan with Pinocchio's numeric algorithms, independently of the NLP.

The NLP imposes its constraints at its time nodes with the CasADi transcription.
Here the formulation's replayer (:mod:`chaosplan.replay`: ``pin.rnea`` along an
inverse plan, adaptive integration of a forward, hybrid or closed-loop plan) runs on a finer time
grid for the nominal robot and for every collocation point's robot, the gPC
statistics are formed from those replays with the LSCM projector
(:mod:`chaosplan.pce.projection`), and every constraint's worst margin is measured on
that grid. A deterministic plan is evaluated over the declared distribution the same
way, which shows what the family of robots does with a plan made for the nominal one
(the paper's argument of Fig. 5-6 and 10-11). Monte Carlo validation
(:mod:`chaosplan.validation`) runs the same replayers over draws instead.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.integrate import simpson

from chaosplan.dynamics.numeric import frame_path
from chaosplan.integrate import (
    closed_loop_transition,
    forward_transition,
    hybrid_transition,
    replay_closed_loop,
    replay_forward,
    replay_hybrid,
)
from chaosplan.pce.projection import coefficients, mean_std
from chaosplan.plan import Plan
from chaosplan.replay import (
    REPLAY_ATOL,
    REPLAY_RTOL,
    DrawReplay,
    Replayer,
    closed_loop_replayer,
    controller_nominal,
    forward_replayer,
    hybrid_replayer,
    inverse_replayer,
)
from chaosplan.uncertainty.effects import start_of
from chaosplan.robot import frame_key
from chaosplan.scenario import Scenario
from chaosplan.transcription import compare_with_replays


@dataclass
class Evaluation:
    """A plan replayed on a time grid.

    ``arrays`` holds what ``trajectories.npz`` stores (:class:`chaosplan.trajectories.Trajectories`, docs/outputs.md); ``margins`` the
    worst margin of every constraint (negative = violated) for the robot the plan
    was made for (the family for an uncertain plan, the nominal robot for a
    deterministic one); ``margins_family`` the same with the torque bounds taken on
    mu +/- alpha sigma over the declared distribution (None without one).

    ``places`` says where: for every hard constraint group of ``margins`` (``torque_upper``,
    ``torque_lower``, ``joint_limits``, ``velocity_limits``, ``half_space[i]:frame``,
    ``collision``), one entry per joint, frame or collision pair ``{name, margin, t}``: its
    worst margin on the grid and the time [s] of it (what the dense-grid check and the
    refinement of :func:`chaosplan.runner.run_scenario` read).
    """

    arrays: dict[str, np.ndarray]
    margins: dict[str, float]
    margins_family: dict[str, float] | None
    places: dict[str, list[dict[str, Any]]] = field(default_factory=dict)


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


def report_frame(scn: Scenario) -> str:
    """The frame whose path and terminal std are reported: ``terminal.frame`` or the model's last frame
    (as a frame key that resolves to it, :func:`chaosplan.robot.frame_key`)."""
    model = scn.robot.model
    return scn.config.terminal.frame or frame_key(model, len(model.frames) - 1)


@dataclass
class FamilyReplay:
    """A plan replayed for the nominal robot and every collocation point's robot.

    Attributes:
        t: The grid [s], ``(n_t,)``.
        nominal: The nominal robot's replay.
        thetas: The collocation points ``(n_cp, n_params)`` (``(0, 0)`` without a distribution).
        projector: The LSCM projector ``(n_b, n_cp)``, None without a distribution.
        points: Every point's replay.
    """

    t: np.ndarray
    nominal: DrawReplay
    thetas: np.ndarray
    projector: np.ndarray | None
    points: list[DrawReplay]

    def stack(self, key: str) -> np.ndarray:
        """``(n_cp, n_t, ...)`` of one field of the points' replays."""
        return np.stack([getattr(r, key) for r in self.points])


def replay_family(scn: Scenario, replayer: Replayer, t: np.ndarray) -> FamilyReplay:
    """Run ``replayer`` for the nominal robot and (with a declared distribution) every collocation point."""
    nominal = replayer.replay(*scn.inertia.robot_at(scn.inertia.nominal))
    if scn.gpc is None:
        return FamilyReplay(t, nominal, np.zeros((0, 0)), None, [])
    coll = scn.gpc.collocation
    thetas = np.asarray(coll.physical_points)
    return FamilyReplay(t, nominal, thetas, np.asarray(coll.projector), [replayer.replay(*scn.inertia.robot_at(th)) for th in thetas])


def worst_places(values: np.ndarray, t: np.ndarray, names: list[str]) -> list[dict[str, Any]]:
    """Per column of margins ``values`` ``(n_t, n)`` on grid ``t``: ``{name, margin, t}`` of its worst time."""
    if values.size == 0:
        return []
    k = np.argmin(values, axis=0)
    return [{"name": str(n), "margin": float(values[k[j], j]), "t": float(t[k[j]])} for j, n in enumerate(names)]


def torque_places(mean: np.ndarray, spread: np.ndarray, lower: np.ndarray, upper: np.ndarray, t: np.ndarray,
                  names: list[str]) -> dict[str, list[dict[str, Any]]]:
    """``places`` of ``torque_upper`` and ``torque_lower`` per joint with a finite bound (:class:`Evaluation`)."""
    up, lo = np.isfinite(upper), np.isfinite(lower)
    return {
        "torque_upper": worst_places((upper - (mean + spread))[:, up], t, [n for n, k in zip(names, up) if k]),
        "torque_lower": worst_places(((mean - spread) - lower)[:, lo], t, [n for n, k in zip(names, lo) if k]),
    }


def _torque_margins(mean: np.ndarray, spread: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> dict[str, float]:
    return {
        "torque_upper": float(np.min(upper - (mean + spread))),
        "torque_lower": float(np.min((mean - spread) - lower)),
    }


def evaluate_plan(scn: Scenario, plan: Plan, n_grid: int = 401) -> Evaluation:
    """Replay an inverse-dynamics plan with ``pin.rnea`` and measure its statistics and margins."""
    t = np.linspace(0.0, plan.t_f, n_grid)
    fam = replay_family(scn, inverse_replayer(scn, plan, t), t)
    q, v, a, tau_nominal = fam.nominal.q, fam.nominal.v, fam.nominal.a, fam.nominal.tau
    if fam.projector is not None:
        tau_points = fam.stack("tau")  # (n_cp, n_t, nv)
        tau_mean, tau_std = mean_std(fam.projector, tau_points)
    else:
        tau_points = np.zeros((0, n_grid, scn.nv))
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
        "theta_points": fam.thetas,
        **label_arrays(scn, plan),
        "formulation": np.array("inverse"),
    }
    places: dict[str, list[dict[str, Any]]] = {}
    geometric = geometric_margins(scn, q[None], v[None], np.ones((1, 1)), t, places)
    family = None
    if fam.projector is not None:
        family = {**_torque_margins(tau_mean, scn.alpha * tau_std, scn.tau_lower, scn.tau_upper), **geometric}
    names = list(plan.joint_names)
    if scn.uncertain:
        assert family is not None
        margins = family
        places.update(torque_places(tau_mean, scn.alpha * tau_std, scn.tau_lower, scn.tau_upper, t, names))
    else:
        margins = {**_torque_margins(tau_nominal, np.zeros_like(tau_nominal), scn.tau_lower, scn.tau_upper), **geometric}
        places.update(torque_places(tau_nominal, np.zeros_like(tau_nominal), scn.tau_lower, scn.tau_upper, t, names))
    return Evaluation(arrays=arrays, margins=margins, margins_family=family, places=places)


# --------------------------------------------------------------------------- forward and hybrid plans


@dataclass
class ForwardEvaluation(Evaluation):
    """A forward (or hybrid) plan replayed adaptively (:func:`evaluate_forward`, :func:`evaluate_hybrid`).

    Besides :class:`Evaluation`'s ``arrays``, ``margins`` and ``margins_family``:

    Attributes:
        transcription: The measured transcription error (:func:`transcription_error`);
            None when no NLP states were given.
        terminal: Terminal statistics: ``nominal`` (the nominal robot), ``family``
            (gPC over the declared distribution, from the replays; None without one),
            ``nlp`` (what the NLP's own states predict; None without states).
    """

    transcription: dict[str, Any] | None = None
    terminal: dict[str, Any] = field(default_factory=dict)

    def result_fields(self) -> dict[str, Any]:
        """What ``result.json`` adds for a forward plan: ``transcription`` and ``terminal``."""
        return {"transcription": self.transcription, "terminal": self.terminal}


@dataclass
class HybridEvaluation(ForwardEvaluation):
    """A hybrid plan replayed adaptively (:func:`evaluate_hybrid`).

    Attributes:
        objective_replay: The objective terms recomputed from the replays (``power``
            and ``effort`` of the actuated torques, nominal and over the family).
        actuated: Names of the actuated joints.
    """

    objective_replay: dict[str, Any] = field(default_factory=dict)
    actuated: list[str] = field(default_factory=list)

    def result_fields(self) -> dict[str, Any]:
        """What ``result.json`` adds for a hybrid plan: ``transcription``, ``terminal``, ``objective_replay``, ``actuated_joints``."""
        return {**super().result_fields(), "objective_replay": self.objective_replay, "actuated_joints": self.actuated}


def transcription_error(scn: Scenario, plan: Plan, states: Any, rtol: float = REPLAY_RTOL, atol: float = REPLAY_ATOL) -> dict[str, Any]:
    r"""How far the NLP's states are from an adaptive integration of the same plan.

    Every state trajectory of the NLP (one per collocation point) is replayed with
    :func:`chaosplan.integrate.replay_forward` (forward plans) or
    :func:`~chaosplan.integrate.replay_hybrid` (hybrid plans) on
    ``UncertainInertia.model_at(theta)`` and compared at the nodes and midpoints
    (:func:`chaosplan.transcription.compare_with_replays`): once from the start state
    (the replay error, which the tolerance judges), and interval by interval from the
    NLP's own node states (the one-interval error). The open-loop gain
    :math:`\|\partial x(t_f)/\partial x(0)\|_2` (:func:`~chaosplan.integrate.forward_transition`,
    :func:`~chaosplan.integrate.hybrid_transition`) says how much the dynamics amplify
    the one-interval errors into the replay error; for a closed-loop plan
    (:func:`~chaosplan.integrate.replay_closed_loop`, :func:`~chaosplan.integrate.closed_loop_transition`)
    it is the gain of the loop the controller closes.
    """
    q0, v0 = plan.initial_state(scn)

    def robot(theta: np.ndarray, start: tuple[float, np.ndarray, np.ndarray] | None = None) -> tuple[Any, Any, tuple[float, np.ndarray, np.ndarray]]:
        """The robot at ``theta``, its effects and where its replay starts (the plan's start moved by its offsets)."""
        model, effects = scn.inertia.robot_at(theta)
        return model, effects, start or (0.0, *start_of(effects, q0, v0))

    if plan.formulation == "closed_loop":
        passive = plan.passive_torques(scn)
        nominal = controller_nominal(scn, plan)
        info = {"method": "DOP853", "integrator": "replay_closed_loop", "rtol": rtol, "atol": atol}

        def replay(theta: np.ndarray, t: np.ndarray, start: tuple[float, np.ndarray, np.ndarray] | None = None) -> Any:
            model, effects, (t_a, q_a, v_a) = robot(theta, start)
            return replay_closed_loop(model, plan, q_a, v_a, t, nominal, passive, rtol=rtol, atol=atol, t_start=t_a, effects=effects)

        def gain(theta: np.ndarray) -> float:
            model, effects, (_, q_a, v_a) = robot(theta)
            return float(np.linalg.norm(closed_loop_transition(model, plan, q_a, v_a, nominal, passive, effects=effects), 2))
    elif plan.formulation == "hybrid":
        passive = plan.passive_torques(scn)
        info = {"method": "DOP853", "integrator": "replay_hybrid", "rtol": rtol, "atol": atol}

        def replay(theta: np.ndarray, t: np.ndarray, start: tuple[float, np.ndarray, np.ndarray] | None = None) -> Any:
            model, effects, (t_a, q_a, v_a) = robot(theta, start)
            return replay_hybrid(model, plan, q_a, v_a, t, passive, rtol=rtol, atol=atol, t_start=t_a, effects=effects)

        def gain(theta: np.ndarray) -> float:
            model, effects, (_, q_a, v_a) = robot(theta)
            return float(np.linalg.norm(hybrid_transition(model, plan, q_a, v_a, passive, effects=effects), 2))
    else:
        info = {"method": "DOP853", "rtol": rtol, "atol": atol}

        def replay(theta: np.ndarray, t: np.ndarray, start: tuple[float, np.ndarray, np.ndarray] | None = None) -> Any:
            model, effects, (t_a, q_a, v_a) = robot(theta, start)
            return replay_forward(model, plan, q_a, v_a, t, rtol=rtol, atol=atol, t_start=t_a, effects=effects)

        def gain(theta: np.ndarray) -> float:
            model, effects, (_, q_a, v_a) = robot(theta)
            return float(np.linalg.norm(forward_transition(model, plan, q_a, v_a, effects=effects), 2))

    tr = scn.config.transcription
    out = compare_with_replays(states.thetas, states.t, states.t_mid, (states.q, states.q_mid), (states.v, states.v_mid), replay, tr.tolerance, gain)
    return {"method": "hermite_simpson", **out, "replay": info}  # the one transcription (chaosplan.transcription)


def terminal_stats(scn: Scenario, q: np.ndarray, v: np.ndarray, tip: np.ndarray, projector: np.ndarray) -> dict[str, Any]:
    """gPC statistics of the end state from per-point values ``q, v`` ``(n_cp, nv)``, ``tip`` ``(n_cp, 3)``."""
    term = scn.config.terminal
    (qm, qs), (vm, vs), (pm, ps) = mean_std(projector, q), mean_std(projector, v), mean_std(projector, tip)
    if term.error == "q":
        em, es = qm - scn.qf, qs
    elif term.error == "q_qdot":
        em, es = np.concatenate([qm - scn.qf, vm - scn.vf]), np.concatenate([qs, vs])
    else:
        model = scn.robot.model
        target = frame_path(model, scn.robot.frame_id(str(term.frame)), scn.qf[None, :])[0]
        em, es = pm - target, ps
    return {
        "q_mean": qm,
        "q_std": qs,
        "qdot_mean": vm,
        "qdot_std": vs,
        "frame_mean": pm,
        "frame_std": ps,
        "max_abs_q_mean_error": float(np.max(np.abs(qm - scn.qf))),
        "max_abs_qdot_mean_error": float(np.max(np.abs(vm - scn.vf))),
        "error_mean": em,
        "error_mean_norm": float(np.linalg.norm(em)),
        "error_variance": float(np.sum(es**2)),
    }


def _distance_margins(scn: Scenario, q_points: np.ndarray, projector: np.ndarray, t: np.ndarray | None = None,
                      places: dict[str, list[dict[str, Any]]] | None = None) -> dict[str, float]:
    """Collision margins of the configured form from per-point configurations ``(n_cp, n_t, nq)``.

    With ``places`` (and the grid ``t``), ``places["collision"]`` gets every pair's worst
    margin of the configured form and its time (:class:`Evaluation`).
    """
    assert scn.distance is not None
    margin = float(scn.config.constraints.collision.margin)
    n_cp, n_t, _ = q_points.shape
    D = np.stack([[scn.distance.distances(q_points[k, i]) for i in range(n_t)] for k in range(n_cp)])  # (n_cp, n_t, n_pairs)
    out = {"min_distance_points": float(np.min(D))}
    pairs = scn.distance.pair_names
    if n_cp == 1:
        out["collision"] = float(np.min(D) - margin)
        out["min_distance"] = float(np.min(D))
        if places is not None and t is not None:
            places["collision"] = worst_places(D[0] - margin, t, pairs)
        return out
    alpha = scn.alpha
    mu_d, sd_d = mean_std(projector, D)
    mu_q, sd_q = mean_std(projector, q_points)
    d_conf = np.stack([scn.distance.distances(x) for x in np.concatenate([mu_q + alpha * sd_q, mu_q - alpha * sd_q])])
    out["collision_configuration"] = float(np.min(d_conf) - margin)
    out["collision_distance"] = float(np.min(mu_d - alpha * sd_d) - margin)
    out["collision"] = out[f"collision_{scn.config.constraints.collision.form}"]
    if places is not None and t is not None:
        per_pair = (mu_d - alpha * sd_d if scn.config.constraints.collision.form == "distance"
                    else np.minimum(d_conf[:n_t], d_conf[n_t:]))
        places["collision"] = worst_places(per_pair - margin, t, pairs)
    out["min_distance_mean"] = float(np.min(mu_d))
    return out


def geometric_margins(scn: Scenario, q_points: np.ndarray, v_points: np.ndarray, projector: np.ndarray,
                      t: np.ndarray | None = None, places: dict[str, list[dict[str, Any]]] | None = None) -> dict[str, float]:
    """Joint/velocity limits (every point), half-spaces (mu - alpha sigma) and collision of ``(n_cp, n_t, nv)`` trajectories.

    With ``places`` and the grid ``t``, the worst place of every joint, frame and pair is
    added to ``places`` (:class:`Evaluation`).
    """
    model = scn.robot.model
    out: dict[str, float] = {}
    lo, hi, nv = scn.state_lower, scn.state_upper, scn.nv
    x = np.concatenate([q_points, v_points], axis=2)
    where = places is not None and t is not None
    names = list(scn.robot.joint_names)
    for name, sl in (("joint_limits", slice(0, nv)), ("velocity_limits", slice(nv, 2 * nv))):
        keep = np.isfinite(lo[sl])
        if keep.any():
            xs = x[:, :, sl][:, :, keep]
            m = np.min(np.minimum(xs - lo[sl][keep], hi[sl][keep] - xs), axis=0)  # (n_t, n_kept)
            out[name] = float(np.min(m))
            if where:
                places[name] = worst_places(m, t, [n for n, k in zip(names, keep) if k])
    for h in scn.half_spaces:
        for frame in h.frames:
            fid = scn.robot.frame_id(frame)
            y = np.stack([h.value(frame_path(model, fid, qk)) for qk in q_points])  # (n_cp, n_t)
            mu, sd = mean_std(projector, y)
            out[h.group(frame)] = float(np.min(mu - scn.alpha * sd))
            if where:
                places[h.group(frame)] = worst_places((mu - scn.alpha * sd)[:, None], t, [frame])
    if scn.distance is not None:
        out.update(_distance_margins(scn, q_points, projector, t, places))
    return out


def objective_from_replays(scn: Scenario, t: np.ndarray, tau_a: np.ndarray, v_a: np.ndarray, joints: np.ndarray, projector: np.ndarray | None) -> dict[str, float]:
    """``power`` (E|tau qdot|, surrogate on the Gauss rule) and ``effort`` (E tau^2) over time by Simpson's rule.

    Args:
        tau_a: Torques of ``joints``, ``(n_cp, n_t, n_a)`` (one row without a family).
        v_a: Their velocities ``(n_t, n_a)`` when deterministic, else per point ``(n_cp, n_t, n_a)``.
        joints: The joints' indices (their weights ``objective.joint_weights``).
        projector: LSCM projector, None for a single robot.
    """
    z = scn.joint_weights[joints]
    v_pts = v_a if v_a.ndim == 3 else v_a[None]
    if projector is None:
        tau_q, v_q, w_q = tau_a, v_pts, np.ones(1)
        e2 = tau_a[0] ** 2
    else:
        c = coefficients(projector, tau_a)  # (n_b, n_t, n_a)
        psi, w_q = scn.quadrature
        tau_q = np.tensordot(psi, c, axes=(1, 0))  # (n_q, n_t, n_a)
        v_q = np.tensordot(psi, coefficients(projector, v_pts), axes=(1, 0)) if v_a.ndim == 3 else v_pts
        e2 = np.sum(c**2, axis=0)
    abs_power = np.tensordot(w_q, np.abs(tau_q * v_q), axes=(0, 0))  # (n_t, n_a)
    return {"power": float(simpson(abs_power @ z, x=t)), "effort": float(simpson(e2 @ z, x=t))}


def _evaluate_states(scn: Scenario, plan: Plan, replayer: Replayer, states: Any, t: np.ndarray, torque_joints: np.ndarray,
                     measure_transcription: bool = True) -> tuple[FamilyReplay, dict[str, Any], dict[str, Any]]:
    """What forward and hybrid evaluations share: the replays, ``trajectories.npz`` arrays and the result fields.

    Returns:
        The replays, the arrays and ``fields``: ``margins``, ``margins_family``,
        ``transcription`` and ``terminal`` of :class:`ForwardEvaluation`.
    """
    model = scn.robot.model
    fam = replay_family(scn, replayer, t)
    nom = fam.nominal
    frame = report_frame(scn)
    fid = scn.robot.frame_id(frame)
    tip_nominal = frame_path(model, fid, nom.q)
    one = np.ones((1, 1))
    if fam.projector is not None:
        q_points, v_points = fam.stack("q"), fam.stack("v")  # (n_cp, n_t, nv)
        tip_points = np.stack([frame_path(model, fid, r.q) for r in fam.points])  # (n_cp, n_t, 3)
        (q_mean, q_std), (v_mean, v_std), (tip_mean, tip_std) = (mean_std(fam.projector, x) for x in (q_points, v_points, tip_points))
    else:
        q_points, v_points, tip_points = (np.zeros((0, t.size, d)) for d in (scn.nv, scn.nv, 3))
        q_mean, v_mean, tip_mean = nom.q, nom.v, tip_nominal
        q_std, v_std, tip_std = np.zeros_like(nom.q), np.zeros_like(nom.v), np.zeros_like(tip_nominal)
    if replayer.torque_deterministic or fam.projector is None:
        tau_points = np.zeros((0, t.size, scn.nv))
        tau_mean, tau_std = nom.tau, np.zeros_like(nom.tau)
    else:
        tau_points = fam.stack("tau")
        tau_mean, tau_std = mean_std(fam.projector, tau_points)
    arrays: dict[str, Any] = {
        "t": t, "tau": nom.tau, "tau_mean": tau_mean, "tau_std": tau_std, "tau_nominal": nom.tau, "tau_points": tau_points,
        "q": nom.q, "qdot": nom.v, "q_mean": q_mean, "q_std": q_std, "qdot_mean": v_mean, "qdot_std": v_std,
        "q_points": q_points, "qdot_points": v_points, "tip_frame": np.array(frame), "tip_nominal": tip_nominal,
        "tip_mean": tip_mean, "tip_std": tip_std, "tip_points": tip_points, "theta_points": fam.thetas,
        **label_arrays(scn, plan), "formulation": np.array(plan.formulation),
    }
    if states is not None:
        arrays.update(states.arrays())

    cols = torque_joints
    lo, hi = scn.tau_lower[cols], scn.tau_upper[cols]
    bound = scn.config.terminal.variance_max
    terminal: dict[str, Any] = {
        "error": scn.config.terminal.error, "frame": frame, "variance_max": bound,
        "nominal": terminal_stats(scn, nom.q[-1:], nom.v[-1:], tip_nominal[-1:], one), "family": None, "nlp": None,
    }
    names = [scn.robot.joint_names[i] for i in cols]
    nominal_places = torque_places(nom.tau[:, cols], np.zeros_like(nom.tau[:, cols]), lo, hi, t, names)
    nominal_margins = {**_torque_margins(nom.tau[:, cols], np.zeros_like(nom.tau[:, cols]), lo, hi),
                       **geometric_margins(scn, nom.q[None], nom.v[None], one, t, nominal_places)}
    family = None
    family_places = torque_places(tau_mean[:, cols], scn.alpha * tau_std[:, cols], lo, hi, t, names)
    if fam.projector is not None:
        terminal["family"] = terminal_stats(scn, q_points[:, -1], v_points[:, -1], tip_points[:, -1], fam.projector)
        family = {**_torque_margins(tau_mean[:, cols], scn.alpha * tau_std[:, cols], lo, hi),
                  **geometric_margins(scn, q_points, v_points, fam.projector, t, family_places if scn.uncertain else None)}
        if bound is not None:
            family["terminal_variance"] = float(bound) - terminal["family"]["error_variance"]
    transcription = None
    if states is not None:
        tip_nlp = np.stack([frame_path(model, fid, qk[-1:])[0] for qk in states.q])
        terminal["nlp"] = terminal_stats(scn, states.q[:, -1], states.v[:, -1], tip_nlp, states.projector)
        transcription = transcription_error(scn, plan, states) if measure_transcription else None
    uncertain = scn.uncertain and family is not None
    margins = family if uncertain else nominal_margins
    fields = {"margins": margins, "margins_family": family, "transcription": transcription, "terminal": terminal,
              "places": family_places if uncertain else nominal_places}
    return fam, arrays, fields


def evaluate_forward(scn: Scenario, plan: Plan, states: Any = None, n_grid: int = 401, transcription: bool = True) -> ForwardEvaluation:
    """Replay a forward plan adaptively and measure its statistics, margins and transcription error.

    The nominal robot and (with a declared distribution) every collocation point's
    robot are integrated (:func:`chaosplan.replay.forward_replayer`); the gPC
    statistics come from those replays with the LSCM projector, so nothing here
    trusts the NLP's transcription. ``margins`` are for the robot(s) the plan was made
    for (the family for an uncertain plan, the nominal robot otherwise),
    ``margins_family`` over the declared distribution (None without one).

    ``arrays`` (``trajectories.npz``): ``t`` (n_t,) [s]; ``tau`` (n_t, nv) [N m], also
    as ``tau_mean``/``tau_nominal`` with ``tau_std`` zeros (the input is
    deterministic); ``q``, ``qdot`` the nominal robot's (n_t, nv); ``q_mean``,
    ``q_std``, ``qdot_mean``, ``qdot_std`` (n_t, nv) over the family (the nominal
    robot's with zero std without one); ``q_points``, ``qdot_points``
    (n_cp, n_t, nv); ``tip_nominal``, ``tip_mean``, ``tip_std`` (n_t, 3) [m] and
    ``tip_points`` (n_cp, n_t, 3) of frame ``tip_frame``; ``theta_points``
    (n_cp, n_params); and with ``states`` the NLP's own ``nlp_*`` arrays.

    ``transcription=False`` leaves the replay check out (``transcription`` None; most of an evaluation's time):
    the refinement's rounds need the margins only (:mod:`chaosplan.runner`).
    """
    t = np.linspace(0.0, plan.t_f, n_grid)
    _, arrays, fields = _evaluate_states(scn, plan, forward_replayer(scn, plan, t), states, t, np.arange(scn.nv), transcription)
    return ForwardEvaluation(arrays=arrays, **fields)


def evaluate_hybrid(scn: Scenario, plan: Plan, states: Any = None, n_grid: int = 401, transcription: bool = True) -> HybridEvaluation:
    """Replay a hybrid plan adaptively and measure its statistics, margins and transcription error.

    As :func:`evaluate_forward`, with :func:`chaosplan.replay.hybrid_replayer`; the torque
    bounds are on ``mu +/- alpha sigma`` of the actuated torques and ``terminal_variance``
    is the slack of ``terminal.variance_max``. ``arrays`` adds ``qddot`` (the nominal
    robot's accelerations), ``actuated`` (n_a,) the actuated joint names, and has
    ``tau_mean``, ``tau_std``, ``tau_points`` from the replayed torques (``pin.rnea``;
    unactuated columns: the passive torque).
    """
    assert scn.hybrid is not None
    act = scn.hybrid.actuated
    t = np.linspace(0.0, plan.t_f, n_grid)
    fam, arrays, fields = _evaluate_states(scn, plan, hybrid_replayer(scn, plan, t), states, t, act, transcription)
    arrays["qddot"] = fam.nominal.a
    arrays["actuated"] = np.array(scn.hybrid.actuated_names, dtype=str)
    fields["terminal"] = {"error": fields["terminal"].pop("error"), "error_joints": scn.hybrid.unactuated_names, **fields["terminal"]}
    nom = fam.nominal
    objective_replay: dict[str, Any] = {"nominal": objective_from_replays(scn, t, nom.tau[None][:, :, act], nom.v[:, act], act, None), "family": None}
    if fam.projector is not None:
        objective_replay["family"] = objective_from_replays(scn, t, fam.stack("tau")[:, :, act], nom.v[:, act], act, fam.projector)
    return HybridEvaluation(arrays=arrays, **fields, objective_replay=objective_replay, actuated=scn.hybrid.actuated_names)


# --------------------------------------------------------------------------- closed-loop plans


@dataclass
class ClosedLoopEvaluation(HybridEvaluation):
    r"""A closed-loop plan replayed adaptively under its controller (:func:`evaluate_closed_loop`).

    Attributes:
        tracking: The tracking error :math:`q - q_{ref}` [rad] per joint over the grid:
            ``nominal_max_abs`` (the nominal robot), ``mean_max_abs`` (:math:`\max_t |E[q] - q_{ref}|`
            over the family) and ``std_max`` (:math:`\max_t \sigma_q`); the family's are None without a distribution.
        controller: The law, the actuated joints and the range of the gains.
    """

    tracking: dict[str, Any] = field(default_factory=dict)
    controller: dict[str, Any] = field(default_factory=dict)

    def result_fields(self) -> dict[str, Any]:
        """``result.json``'s additions: those of a hybrid plan, plus ``tracking`` and ``controller``."""
        return {**super().result_fields(), "tracking": self.tracking, "controller": self.controller}


def evaluate_closed_loop(scn: Scenario, plan: Plan, states: Any = None, n_grid: int = 401, transcription: bool = True) -> ClosedLoopEvaluation:
    """Replay a closed-loop plan under its controller and measure its statistics, margins and transcription error.

    As :func:`evaluate_hybrid`, with :func:`chaosplan.replay.closed_loop_replayer`: the
    torque bounds are on ``mu +/- alpha sigma`` of the applied actuated torques (feedback
    included); ``arrays`` adds ``q_ref``, ``qdot_ref``, ``qddot_ref`` (the reference, (n_t, nv)),
    ``tau_ff`` (n_t, n_a), ``qddot`` (the nominal robot's accelerations) and ``actuated``.
    """
    ctrl = plan.controller
    if ctrl is None:
        raise ValueError("evaluate_closed_loop needs a closed-loop plan (plan.controller)")
    act = ctrl.actuated
    t = np.linspace(0.0, plan.t_f, n_grid)
    fam, arrays, fields = _evaluate_states(scn, plan, closed_loop_replayer(scn, plan, t), states, t, act, transcription)
    ref = [plan.evaluate(t, k) for k in range(3)]
    names = [scn.robot.joint_names[i] for i in act]
    arrays.update(q_ref=ref[0], qdot_ref=ref[1], qddot_ref=ref[2], tau_ff=ctrl.feedforward_at(t, plan.t_f, tuple(ref), controller_nominal(scn, plan)), qddot=fam.nominal.a,
                  actuated=np.array(names, dtype=str))
    fields["terminal"] = {"error": fields["terminal"].pop("error"), "error_joints": list(scn.robot.joint_names), **fields["terminal"]}
    nom = fam.nominal
    objective_replay: dict[str, Any] = {"nominal": objective_from_replays(scn, t, nom.tau[None][:, :, act], nom.v[:, act], act, None), "family": None}
    tracking: dict[str, Any] = {"joints": list(scn.robot.joint_names), "nominal_max_abs": np.abs(nom.q - ref[0]).max(axis=0).tolist(),
                                "mean_max_abs": None, "std_max": None}
    if fam.projector is not None:
        objective_replay["family"] = objective_from_replays(scn, t, fam.stack("tau")[:, :, act], fam.stack("v")[:, :, act], act, fam.projector)
        tracking["mean_max_abs"] = np.abs(arrays["q_mean"] - ref[0]).max(axis=0).tolist()
        tracking["std_max"] = arrays["q_std"].max(axis=0).tolist()
    controller = {"law": ctrl.law, "actuated_joints": names, "gain_points": ctrl.n_g, "feedforward": ctrl.feedforward is not None,
                  "kp_abs_max": float(np.abs(ctrl.kp).max()), "kd_abs_max": float(np.abs(ctrl.kd).max())}
    return ClosedLoopEvaluation(arrays=arrays, **fields, objective_replay=objective_replay, actuated=names, tracking=tracking, controller=controller)
