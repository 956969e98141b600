"""End-to-end behaviour of the planner, checked against independent truth.

The reference for every torque here is Pinocchio's own ``pin.rnea`` on models
built in this file (the payload added with ``pin.Inertia`` at the parent joint of
the ``tip`` frame), never chaosplan's uncertainty code; positions come from
hand-written planar kinematics and ``pin.framesForwardKinematics``; distances from
coal on shapes built by Pinocchio's URDF parser. Reference optima come from
docs/design.md (Crocoddyl, Drake and CasADi agree on them).

Two facts make sharp checks possible (docs/design.md, "Dynamics in CasADi"):

* the payload mass enters RNEA affinely while q(t) is deterministic, so for every
  time ``tau(m) = tau(1) + (m - 1) dtau/dm`` exactly: the mean over the payload law
  is ``tau(1)`` and the standard deviation is ``0.5 |dtau/dm|``;
* hence any payload draw with ``|m - 1| <= sigma_m`` keeps its torques inside
  ``mu +/- sigma`` (alpha = 1), and the uncertain feasible set is a subset of the
  deterministic one (mu is the nominal robot's torque), so the uncertain
  time-optimal plan cannot be faster.

Every test that solves an NLP is marked ``slow``.
"""

from __future__ import annotations

import dataclasses

import json
import math
import re
from pathlib import Path
from typing import Any

import casadi as ca
import coal
import numpy as np
import pinocchio as pin
import pytest
import scipy.integrate
import scipy.stats
import yaml
from scipy.interpolate import BSpline
from scipy.stats import qmc

from chaosplan import cli
from chaosplan.bspline import evaluate_plan_dict
from chaosplan.config import parse_config
from chaosplan.errors import ConfigError, PlanningError
from chaosplan.evaluation import evaluate_plan
from chaosplan.formulations.inverse import torque_coefficient_function
from chaosplan.nlp import NLPBuilder
from chaosplan.robot import erd_robots
from chaosplan.run_writer import write_outputs

from conftest import CONFIGS, DETERMINISTIC_CONFIG, ROBOTS, UNCERTAIN_CONFIG, config_dict, scenario_from_dict

# The paper's payload: uniform with mean 1 kg and standard deviation 0.5 kg.
M_MEAN, M_STD = 1.0, 0.5
M_LOW, M_HIGH = M_MEAN - M_STD * math.sqrt(3.0), M_MEAN + M_STD * math.sqrt(3.0)  # U[0.134, 1.866]
TAU_MAX = 10.0  # |tau| <= 10 N m in the Sec. 5.2 configs
Q0 = np.array([math.pi / 6, math.pi / 6])
QF = -Q0
SUCCESS = {"Solve_Succeeded", "Solved_To_Acceptable_Level"}
BETWEEN_NODES_TAU_TOL = 0.1  # [N m]: the NLP bounds torques at its nodes only


# --------------------------------------------------------------------------- helpers
def arm_model() -> pin.Model:
    """The planar 2-link arm straight from its URDF (no payload)."""
    return pin.buildModelFromUrdf(str(ROBOTS / "planar_2link.urdf"))


def with_payload(model: pin.Model, frame: str, mass: float, com: np.ndarray | None = None) -> pin.Model:
    """A copy of ``model`` carrying a point mass [kg] at ``com`` [m] in ``frame``."""
    out = model.copy()
    f = out.frames[out.getFrameId(frame)]
    c = np.zeros(3) if com is None else np.asarray(com, dtype=float)
    out.inertias[f.parentJoint] = out.inertias[f.parentJoint] + f.placement.act(pin.Inertia(mass, c, np.zeros((3, 3))))
    return out


def rnea_along(model: pin.Model, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
    """pin.rnea at every row: (n_t, nv) -> (n_t, nv) [N m]."""
    data = model.createData()
    return np.stack([pin.rnea(model, data, q[k], v[k], a[k]).copy() for k in range(len(q))])


def states(plan, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    return tuple(plan.evaluate(t, k) for k in range(3))  # type: ignore[return-value]


def torques_over_masses(model: pin.Model, frame: str, masses: np.ndarray, q, v, a) -> np.ndarray:
    """Monte Carlo: pin.rnea along (q, v, a) for every payload mass: (n_masses, n_t, nv)."""
    mdl = model.copy()
    data = mdl.createData()
    f = mdl.frames[mdl.getFrameId(frame)]
    base = model.inertias[f.parentJoint]
    out = np.empty((len(masses), len(q), mdl.nv))
    for i, m in enumerate(masses):
        mdl.inertias[f.parentJoint] = base + f.placement.act(pin.Inertia(float(m), np.zeros(3), np.zeros((3, 3))))
        for k in range(len(q)):
            out[i, k] = pin.rnea(mdl, data, q[k], v[k], a[k])
    return out


def affine_statistics(model: pin.Model, plan, t: np.ndarray, std: float = M_STD, mean: float = M_MEAN, frame: str = "tip", com=None):
    """Closed-form mean and std of the torques over a payload law: tau is affine in the mass."""
    q, v, a = states(plan, t)
    tau_mean = rnea_along(with_payload(model, frame, mean, com), q, v, a)
    slope = rnea_along(with_payload(model, frame, mean + 1.0, com), q, v, a) - tau_mean  # dtau/dm, exact
    return tau_mean, np.abs(slope) * std, slope


def node_times(res) -> np.ndarray:
    return res.scenario.s_nodes * res.plan.t_f


def interp_columns(t: np.ndarray, grid: np.ndarray, values: np.ndarray) -> np.ndarray:
    return np.stack([np.interp(t, grid, values[:, j]) for j in range(values.shape[1])], axis=1)


def payload_draws(n: int, seed: int, stratified: bool = False) -> np.ndarray:
    """Payload masses from scipy.stats.uniform on [M_LOW, M_HIGH]."""
    law = scipy.stats.uniform(loc=M_LOW, scale=M_HIGH - M_LOW)
    if stratified:  # Latin hypercube in 1-D: one draw in each of n equal-probability strata
        return law.ppf(qmc.LatinHypercube(d=1, seed=seed).random(n)[:, 0])
    return law.rvs(size=n, random_state=np.random.default_rng(seed))


def coal_distances(model: pin.Model, geom_model: pin.GeometryModel, obstacle: dict, Q: np.ndarray) -> np.ndarray:
    """Signed distance [m] of every collision object to a box obstacle at every row of Q, with coal."""
    assert obstacle["shape"] == "box" and "rpy" not in obstacle
    box = coal.Box(*[float(s) for s in obstacle["size"]])
    tf_box = coal.Transform3s(np.eye(3), np.asarray(obstacle["position"], dtype=float))
    data, gdata = model.createData(), pin.GeometryData(geom_model)
    req = coal.DistanceRequest()
    req.enable_signed_distance = True
    res = coal.DistanceResult()
    out = np.empty((len(Q), geom_model.ngeoms))
    for k, q in enumerate(Q):
        pin.updateGeometryPlacements(model, data, geom_model, gdata, q)
        for g, go in enumerate(geom_model.geometryObjects):
            res.clear()
            M = gdata.oMg[g]
            coal.distance(go.geometry, coal.Transform3s(M.rotation, M.translation), box, tf_box, req, res)
            out[k, g] = res.min_distance
    return out


def arm_geometry() -> tuple[pin.Model, pin.GeometryModel]:
    model = arm_model()
    return model, pin.buildGeomFromUrdf(model, str(ROBOTS / "planar_2link.urdf"), pin.COLLISION)


# --------------------------------------------------------------------------- NLP building block
def test_two_dimensional_bounds_line_up_with_the_expression() -> None:
    """min |X|^2 s.t. X >= LB elementwise has the solution X = LB (LB > 0)."""
    b = NLPBuilder()
    X = b.variable("X", (2, 3), x0=0.0)
    LB = np.array([[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]])
    b.constrain("lower", X, lb=LB)
    b.minimize("norm", ca.sumsqr(X))
    sol = b.build().solve()
    np.testing.assert_allclose(sol.values["X"], LB, atol=1e-6)


def test_a_warm_start_from_the_same_nlp_with_other_bounds_takes_few_iterations() -> None:
    """Problem.warm: IPOPT starts from a solution's variables and multipliers (a refinement round); the optimum is the
    cold solve's, in a fraction of its iterations; a solution of another size is not used."""
    def build(bound: float):
        b = NLPBuilder()
        x = b.variable("x", (8, 1), x0=0.0)
        b.constrain("ring", ca.sumsqr(x - np.arange(8.0)[:, None]), ub=bound)
        b.constrain("floor", x, lb=0.5)
        b.minimize("pull", ca.sum1(x) + 0.1 * ca.sumsqr(x))
        return b.build()

    first = build(4.0).solve()
    cold = build(3.9).solve()
    p = build(3.9)
    p.warm = first
    warm = p.solve()
    np.testing.assert_allclose(warm.x, cold.x, atol=1e-7)
    assert warm.iterations <= cold.iterations // 2, (warm.iterations, cold.iterations)
    other = build(3.9)
    other.warm = dataclasses.replace(first, x=first.x[:4])
    assert other.solve().iterations == cold.iterations


def test_mumps_ordering_reaches_ipopt_and_leaves_the_optimum(monkeypatch: pytest.MonkeyPatch) -> None:
    """MUMPS's ordering: IPOPT's default (7) unless given, passed to IPOPT with MUMPS only; every ordering solves the
    same NLP to the same optimum (it changes the factorisation's fill, not the linear system)."""
    seen = []
    nlpsol = ca.nlpsol

    def spy(name, plugin, nlp, opts):
        seen.append(dict(opts))
        return nlpsol(name, plugin, nlp, opts)

    monkeypatch.setattr("chaosplan.nlp.ca.nlpsol", spy)
    b = NLPBuilder()
    x = b.variable("x", (6, 1), x0=0.0)
    b.constrain("ring", ca.sumsqr(x - np.arange(6.0)[:, None]), ub=4.0)
    b.minimize("pull", ca.sum1(x) + 0.1 * ca.sumsqr(x))
    problem = b.build()
    solutions = [problem.solve()] + [problem.solve(mumps_pivot_order=k) for k in (0, 2)]
    assert [o["ipopt.mumps_pivot_order"] for o in seen] == [7, 0, 2]
    for sol in solutions[1:]:
        np.testing.assert_allclose(sol.x, solutions[0].x, atol=1e-8)
    seen.clear()
    with pytest.raises((PlanningError, RuntimeError)):  # no HSL solver on this machine: IPOPT cannot start
        problem.solve(linear_solver="ma27")
    assert "ipopt.mumps_pivot_order" not in seen[0]  # a MUMPS option only


def test_the_formulations_choose_mumps_ordering_unless_the_config_does() -> None:
    """solver.mumps_pivot_order: auto, AMD (0) for inverse and closed-loop plans and MUMPS's own choice (7) for
    forward and hybrid ones (docs/benchmarks_arms.md "MUMPS's ordering"); a number is used as written; a number
    that is no ordering of MUMPS is refused, naming the key."""
    from chaosplan.api import load_scenario
    from chaosplan.formulations import get_formulation

    configs = {"inverse": "pick_place_inverse_time_deterministic", "closed_loop": "ur5_closed_loop",
               "forward": "pick_place_forward_effort_deterministic", "hybrid": "double_pendulum_hybrid_power_deterministic"}
    scenarios = {name: load_scenario(CONFIGS / f"{stem}.yaml") for name, stem in configs.items()}
    chosen = {name: get_formulation(name).solver_options(scn)["mumps_pivot_order"] for name, scn in scenarios.items()}
    assert chosen == {"inverse": 0, "closed_loop": 0, "forward": 7, "hybrid": 7}
    d = config_dict(CONFIGS / "pick_place_inverse_time_deterministic.yaml")
    d["solver"] = {**d.get("solver", {}), "mumps_pivot_order": 5}
    assert get_formulation("inverse").solver_options(load_scenario(d, CONFIGS))["mumps_pivot_order"] == 5
    assert parse_config(config_dict(UNCERTAIN_CONFIG)).solver.mumps_pivot_order == "auto"
    assert parse_config({**config_dict(UNCERTAIN_CONFIG), "solver": {"mumps_pivot_order": 2}}).solver.mumps_pivot_order == 2
    for bad in (8, -1, "amd"):
        with pytest.raises(ConfigError, match="solver.mumps_pivot_order"):
            parse_config({**config_dict(UNCERTAIN_CONFIG), "solver": {"mumps_pivot_order": bad}})


# --------------------------------------------------------------------------- Monte Carlo
@pytest.mark.slow
def test_monte_carlo_over_the_payload_matches_the_predicted_torque_statistics(uncertain_run) -> None:
    """MC with pin.rnea over U[0.134, 1.866] kg against evaluation's tau_mean / tau_std."""
    res = uncertain_run
    arrays = res.evaluation.arrays
    t = np.sort(np.random.default_rng(20240611).uniform(0.0, res.plan.t_f, 60))
    q, v, a = states(res.plan, t)
    predicted_mean = interp_columns(t, arrays["t"], arrays["tau_mean"])
    predicted_std = interp_columns(t, arrays["t"], arrays["tau_std"])
    scale_mean = np.max(np.abs(predicted_mean))
    scale_std = np.max(predicted_std)
    assert scale_std > 1.0  # the payload matters: a test of the spread is not vacuous

    model = arm_model()
    # Stratified (Latin hypercube) draws: the 1% bars hold for 4000 samples.
    taus = torques_over_masses(model, "tip", payload_draws(4000, seed=1, stratified=True), q, v, a)
    err_mean = np.max(np.abs(taus.mean(axis=0) - predicted_mean)) / scale_mean
    err_std = np.max(np.abs(taus.std(axis=0, ddof=1) - predicted_std)) / scale_std
    assert err_mean < 0.01, f"MC mean differs by {100 * err_mean:.3f}% of max |tau|"
    assert err_std < 0.01, f"MC std differs by {100 * err_std:.3f}% of max std"

    # Plain Monte Carlo: within 4.5 standard errors (for a uniform law the standard
    # error of the sample std is std * sqrt(0.8 / (4 n)), from its kurtosis 1.8).
    n = 4000
    taus = torques_over_masses(model, "tip", payload_draws(n, seed=2), q, v, a)
    mc_mean, mc_std = taus.mean(axis=0), taus.std(axis=0, ddof=1)
    se_mean = mc_std / math.sqrt(n)
    se_std = mc_std * math.sqrt(0.8 / (4 * n))
    slack = 1e-6 * scale_mean  # interpolation of the 401-point grid
    assert np.all(np.abs(mc_mean - predicted_mean) <= 4.5 * se_mean + slack)
    assert np.all(np.abs(mc_std - predicted_std) <= 4.5 * se_std + slack)


@pytest.mark.slow
@pytest.mark.parametrize("which", ["uncertain", "deterministic"])
def test_torque_statistics_equal_the_affine_closed_form(which, uncertain_run, deterministic_run) -> None:
    """tau is affine in the payload mass: mean = tau(1 kg), std = 0.5 |dtau/dm|, to 1e-9."""
    res = uncertain_run if which == "uncertain" else deterministic_run
    arrays = res.evaluation.arrays
    mean, std, _ = affine_statistics(arm_model(), res.plan, arrays["t"])
    np.testing.assert_allclose(arrays["tau_mean"], mean, rtol=0, atol=1e-9)
    np.testing.assert_allclose(arrays["tau_std"], std, rtol=0, atol=1e-9)
    np.testing.assert_allclose(arrays["tau_nominal"], mean, rtol=0, atol=1e-9)  # nominal = mean payload


# --------------------------------------------------------------------------- the paper's Sec. 5.2 in kind
@pytest.mark.slow
def test_uncertain_plan_is_slower_than_the_deterministic_one(uncertain_run, deterministic_run) -> None:
    for res in (uncertain_run, deterministic_run):
        assert res.result["status"] in SUCCESS
    t_unc, t_det = uncertain_run.plan.t_f, deterministic_run.plan.t_f
    assert t_unc > t_det + 0.05, (t_unc, t_det)  # paper: 1.2 s vs 1.12 s
    # The obstacle and the wall only add constraints to the 1.2431 s obstacle-free optimum.
    assert t_det > 1.2431 * 0.99


@pytest.mark.slow
def test_deterministic_plan_breaks_the_bounds_over_the_payload_family(deterministic_run) -> None:
    res = deterministic_run
    fam = res.result["margins_family"]
    assert min(fam["torque_upper"], fam["torque_lower"]) < -1.0, fam
    assert min(res.result["margins_nlp"]["torque"], 0.0) >= -1e-6  # the nominal robot is within bounds

    # Recomputed from our own Monte Carlo at the NLP's nodes.
    t = node_times(res)
    q, v, a = states(res.plan, t)
    masses = payload_draws(2000, seed=3)
    taus = torques_over_masses(arm_model(), "tip", masses, q, v, a)
    mu, sigma = taus.mean(axis=0), taus.std(axis=0, ddof=1)
    excess = np.max(np.abs(mu) + sigma) - TAU_MAX
    assert excess > 1.0, f"max over time of |mu| + sigma exceeds the bound by only {excess:.3g} N m"
    # The time-optimal plan saturates torques in both directions for the nominal payload
    # (bang-bang), so nearly every heavier or lighter draw breaks a bound somewhere. (The
    # uncertain plan can fail only draws with |m - 1| > sigma_m: at most 1 - 1/sqrt(3) = 42%.)
    violating = np.any(np.abs(taus) > TAU_MAX + 0.01, axis=(1, 2))
    assert violating.mean() > 0.9, violating.mean()


@pytest.mark.slow
def test_uncertain_plan_keeps_mu_pm_sigma_within_the_bounds(uncertain_run) -> None:
    res = uncertain_run
    alpha = res.result["alpha"]
    assert alpha == 1.0
    nlp = res.result["margins_nlp"]
    for name in ("torque_upper", "torque_lower", "sigma_epigraph"):
        assert nlp[name] >= -1e-6, (name, nlp[name])

    model = arm_model()
    # At the NLP nodes, from the closed form with pin.rnea.
    mean, std, _ = affine_statistics(model, res.plan, node_times(res))
    worst_nodes = np.max(np.abs(mean) + alpha * std) - TAU_MAX
    assert worst_nodes <= 1e-6, f"mu +/- sigma exceeds the bound at a node by {worst_nodes:.3g} N m"

    # Between the nodes the NLP imposes nothing: allow a small excess and report it.
    t_fine = np.linspace(0.0, res.plan.t_f, 2001)
    mean, std, _ = affine_statistics(model, res.plan, t_fine)
    worst_fine = np.max(np.abs(mean) + alpha * std) - TAU_MAX
    assert worst_fine <= BETWEEN_NODES_TAU_TOL, (
        f"between the NLP nodes mu +/- sigma exceeds the bound by {worst_fine:.3g} N m (tolerated: {BETWEEN_NODES_TAU_TOL})"
    )

    # tau affine in m: every draw within one sigma of the mean mass stays within the bounds at the nodes.
    q, v, a = states(res.plan, node_times(res))
    masses = payload_draws(500, seed=4)
    inside = np.abs(masses - M_MEAN) <= M_STD
    taus = torques_over_masses(model, "tip", masses[inside], q, v, a)
    assert np.max(np.abs(taus)) <= TAU_MAX + 1e-6


# --------------------------------------------------------------------------- end conditions, geometry
@pytest.mark.slow
@pytest.mark.parametrize("which", ["uncertain", "deterministic"])
def test_plan_json_meets_the_end_conditions(which, uncertain_run, deterministic_run, tmp_path) -> None:
    res = uncertain_run if which == "uncertain" else deterministic_run
    write_outputs(res, tmp_path, plots=False)
    plan = json.loads((tmp_path / "plan.json").read_text())
    spline = {k: plan[k] for k in ("degree", "knots", "control_points", "t_f")}
    t_f = plan["t_f"]
    ends = np.array([0.0, t_f])
    q = evaluate_plan_dict(spline, ends)
    np.testing.assert_allclose(q[0], Q0, atol=1e-12)
    np.testing.assert_allclose(q[1], QF, atol=1e-12)
    np.testing.assert_allclose(evaluate_plan_dict(spline, ends, 1), 0.0, atol=1e-9)
    # What a user without chaosplan writes.
    bs = BSpline(np.array(plan["knots"]), np.array(plan["control_points"]), plan["degree"])
    np.testing.assert_allclose(bs(ends), [Q0, QF], atol=1e-12)
    np.testing.assert_allclose(bs.derivative()(ends), 0.0, atol=1e-9)
    assert plan["knots"][0] == 0.0 and plan["knots"][-1] == pytest.approx(t_f, rel=1e-14)


@pytest.mark.slow
def test_plan_json_replays_directly_with_evaluate_plan_dict(deterministic_run, tmp_path) -> None:
    write_outputs(deterministic_run, tmp_path, plots=False)
    plan = json.loads((tmp_path / "plan.json").read_text())
    q = evaluate_plan_dict(plan, [0.0, plan["t_f"]])
    np.testing.assert_allclose(q, [Q0, QF], atol=1e-12)


@pytest.mark.slow
@pytest.mark.parametrize("which", ["uncertain", "deterministic"])
def test_wall_and_obstacle_clearance_hold(which, uncertain_run, deterministic_run, paper_config) -> None:
    """Elbow and tip keep x >= 0 (Eq. 54); the links stay clear of the post (coal)."""
    res = uncertain_run if which == "uncertain" else deterministic_run
    model, geom = arm_geometry()
    data = model.createData()
    t_nodes = node_times(res)
    t_fine = np.linspace(0.0, res.plan.t_f, 1001)
    for t, tol in ((t_nodes, 1e-6), (t_fine, 1e-3)):
        Q = res.plan.evaluate(t)
        # planar kinematics by hand: elbow at (cos q1, sin q1), tip one more link along q1 + q2
        elbow_x = np.cos(Q[:, 0])
        tip_x = elbow_x + np.cos(Q[:, 0] + Q[:, 1])
        pin_x = []
        for qk in Q:
            pin.framesForwardKinematics(model, data, qk)
            pin_x.append([data.oMf[model.getFrameId(n)].translation[0] for n in ("joint2", "tip")])
        np.testing.assert_allclose(np.array(pin_x), np.stack([elbow_x, tip_x], axis=1), atol=1e-12)
        assert min(elbow_x.min(), tip_x.min()) >= -tol, f"wall x >= 0 violated by {-min(elbow_x.min(), tip_x.min()):.3g} m"

        obstacle = paper_config(which == "uncertain")["constraints"]["obstacles"][0]
        d = coal_distances(model, geom, obstacle, Q)
        assert d.min() >= -tol, f"a link penetrates the post by {-d.min():.3g} m"
    assert res.result["margins"]["min_distance"] == pytest.approx(d.min(), abs=5e-3)


# --------------------------------------------------------------------------- reference optima (docs/design.md)
def _obstacle_free(d: dict) -> dict:
    d["constraints"]["obstacles"] = []
    d["trajectory"].update(n_ctrl=30, n_nodes=121)
    return d


@pytest.mark.slow
def test_effort_optimal_transfer_matches_the_reference(paper_config, solve) -> None:
    """Effort-optimal 1.5 s transfer without obstacle: 101.04-101.06 (N m)^2 s; a spline can only be worse."""
    d = _obstacle_free(paper_config(False))
    d["task"]["t_f"] = 1.5
    d["objective"] = {"terms": {"effort": 1.0}}
    res = solve(d)
    assert res.result["status"] in SUCCESS
    t = np.linspace(0.0, 1.5, 3001)
    q, v, a = states(res.plan, t)
    tau = rnea_along(with_payload(arm_model(), "tip", 1.0), q, v, a)
    effort = scipy.integrate.simpson(np.sum(tau**2, axis=1), x=t)
    assert 101.0 <= effort <= 102.5, effort
    assert res.result["objective"]["value"] == pytest.approx(effort, rel=1e-3)  # the NLP's Simpson rule
    np.testing.assert_allclose(q[[0, -1]], [Q0, QF], atol=1e-12)


@pytest.mark.slow
def test_time_optimal_transfer_matches_the_reference(paper_config, solve) -> None:
    """Time-optimal transfer without obstacle: t_f = 1.2431-1.2437 s (Drake, CasADi)."""
    res = solve(_obstacle_free(paper_config(False)))
    assert res.result["status"] in SUCCESS
    assert 1.2431 <= res.plan.t_f <= 1.27, res.plan.t_f
    q, v, a = states(res.plan, node_times(res))
    tau = rnea_along(with_payload(arm_model(), "tip", 1.0), q, v, a)
    assert np.max(np.abs(tau)) <= TAU_MAX + 1e-6
    # A time-optimal plan saturates a torque: the bound less the back-off that keeps it between the nodes
    backoff = max([b["amount"] for b in res.result["refinement"]["backoffs"] if b["constraint"].startswith("torque")], default=0.0)
    assert np.max(np.abs(tau)) >= TAU_MAX - backoff - 1e-4
    t_dense = np.linspace(0.0, res.plan.t_f, 2001)
    assert np.max(np.abs(rnea_along(with_payload(arm_model(), "tip", 1.0), *states(res.plan, t_dense)))) <= TAU_MAX + 1e-3


# --------------------------------------------------------------------------- formulation options
@pytest.mark.slow
def test_gpc_order_1_and_3_give_the_same_statistics(uncertain_run, paper_config, scenario) -> None:
    """Order 1 is exact for tau affine in the payload mass: orders 1 and 3 agree on one plan."""
    evals = []
    for order in (1, 3):
        d = paper_config(True)
        d["gpc"].update(order=order, n_points=None)
        evals.append(evaluate_plan(scenario(d), uncertain_run.plan).arrays)
    for key in ("tau_mean", "tau_std"):
        np.testing.assert_allclose(evals[0][key], evals[1][key], rtol=0, atol=1e-9)
        np.testing.assert_allclose(evals[0][key], uncertain_run.evaluation.arrays[key], rtol=0, atol=1e-9)


def _infeasible(d: dict) -> dict:
    """0.3 s with |tau| <= 10 N m: far below the 1.2431 s minimum time of the obstacle-free transfer."""
    d["mode"] = "deterministic"
    d["task"]["t_f"] = 0.3
    d["objective"] = {"terms": {"effort": 1.0}}
    d["constraints"]["obstacles"] = []
    d["trajectory"].update(n_ctrl=10, n_nodes=31)
    return d


@pytest.mark.slow
def test_infeasible_problem_raises_planning_error(paper_config, solve) -> None:
    with pytest.raises(PlanningError) as err:
        solve(_infeasible(paper_config(False)))
    exc = err.value
    assert isinstance(exc.status, str) and exc.status and exc.status not in SUCCESS
    assert isinstance(exc.iterations, int) and exc.iterations > 0
    assert isinstance(exc.max_violation, float) and math.isfinite(exc.max_violation) and exc.max_violation > 1e-3
    assert exc.status in str(exc)


@pytest.mark.slow
def test_collision_margin_is_respected(deterministic_run, paper_config, solve) -> None:
    """A 0.47 m margin binds (the margin-free optimum passes the post about 0.45 m clear).

    (0.5 m could not be met at all: as q1 passes 0 the rim of link 1's end cap comes
    to 1.00125 m from the base, 0.49875 m from the post's face at x = 1.5 m.)
    """
    margin = 0.47
    d = paper_config(False)
    d["constraints"]["collision"]["margin"] = margin
    res = solve(d)
    assert res.result["status"] in SUCCESS
    model, geom = arm_geometry()
    obstacle = d["constraints"]["obstacles"][0]
    d_nodes = coal_distances(model, geom, obstacle, res.plan.evaluate(node_times(res))).min(axis=1)
    assert d_nodes.min() >= margin - 1e-4, d_nodes.min()
    assert d_nodes.min() <= margin + 1e-3  # active
    assert coal_distances(model, geom, obstacle, deterministic_run.plan.evaluate(node_times(deterministic_run))).min() < margin
    assert res.plan.t_f > deterministic_run.plan.t_f  # the margin costs time
    d_fine = coal_distances(model, geom, obstacle, res.plan.evaluate(np.linspace(0, res.plan.t_f, 1001))).min()
    assert d_fine >= margin - 0.01, f"between the nodes the clearance falls {margin - d_fine:.3g} m below the margin"


# --------------------------------------------------------------------------- command line
RESULT_KEYS = {
    "format", "name", "status", "success", "formulation", "mode", "objective", "t_f", "iterations",
    "solve_time", "build_time", "start_time", "nlp", "gpc", "alpha", "margins_nlp", "margins", "margins_family",
    "max_torque_mean_plus_alpha_std",
}  # fmt: skip
PLAN_KEYS = {
    "format", "formulation", "mode", "quantity", "joint_names", "t_f", "degree", "knots",
    "control_points", "robot", "locked_joints", "uncertainty",
}  # fmt: skip
NPZ_KEYS = {
    "t", "q", "qdot", "qddot", "q_mean", "q_std", "qdot_mean", "qdot_std", "tau_nominal", "tau_mean",
    "tau_std", "tau_points", "theta_points", "parameter_names", "alpha", "tau_lower", "tau_upper",
    "joint_names", "mode",
}  # fmt: skip


@pytest.mark.slow
def test_cli_run_writes_the_documented_outputs(deterministic_run, tmp_path, capsys) -> None:
    out = tmp_path / "out"
    assert cli.main(["run", str(DETERMINISTIC_CONFIG), "--out", str(out), "--quiet", "--no-plots"]) == 0
    assert "Traceback" not in capsys.readouterr().err

    result = json.loads((out / "result.json").read_text())
    assert RESULT_KEYS <= set(result)
    assert result["format"] == "chaosplan.result/1"
    assert result["success"] is True and result["status"] in SUCCESS
    assert (result["mode"], result["formulation"], result["objective"]["name"]) == ("deterministic", "inverse", "time")
    assert result["objective"]["value"] == pytest.approx(result["t_f"], rel=1e-12)
    assert result["t_f"] == pytest.approx(deterministic_run.plan.t_f, rel=1e-6)
    assert result["nlp"]["n_nodes"] == 121
    assert (result["gpc"]["order"], result["gpc"]["n_b"], result["gpc"]["n_cp"]) == (2, 3, 9)
    assert result["alpha"] == 1.0

    plan = json.loads((out / "plan.json").read_text())
    assert PLAN_KEYS <= set(plan)
    assert plan["format"] == "chaosplan.plan/1" and plan["quantity"] == "q"
    assert plan["joint_names"] == ["joint1", "joint2"] and plan["robot"] == "planar_2link"
    assert plan["t_f"] == result["t_f"] and plan["degree"] == 5
    assert np.shape(plan["control_points"]) == (14, 2) and len(plan["knots"]) == 14 + 5 + 1
    dist = plan["uncertainty"]["parameters"][0]["distribution"]
    assert dist["type"] == "uniform"
    assert (dist["low"], dist["high"]) == (pytest.approx(M_LOW, abs=1e-12), pytest.approx(M_HIGH, abs=1e-12))

    with np.load(out / "trajectories.npz", allow_pickle=False) as npz:
        assert NPZ_KEYS <= set(npz.files)
        t = npz["t"]
        assert t[0] == 0.0 and t[-1] == pytest.approx(result["t_f"], rel=1e-14)
        for key in ("q", "qdot", "qddot", "tau_nominal", "tau_mean", "tau_std"):
            assert npz[key].shape == (t.size, 2), key
        assert npz["tau_points"].shape == (9, t.size, 2)
        assert list(npz["joint_names"]) == ["joint1", "joint2"]
        np.testing.assert_allclose(npz["q"], evaluate_plan_dict({k: plan[k] for k in ("degree", "knots", "control_points", "t_f")}, t), atol=1e-12)


@pytest.mark.slow
def test_cli_failed_run_exits_3_and_keeps_the_previous_result(paper_config, tmp_path, capsys) -> None:
    config = tmp_path / "infeasible.yaml"
    config.write_text(json.dumps(_infeasible(paper_config(False))))  # JSON is YAML

    fresh = tmp_path / "fresh"
    assert cli.main(["run", str(config), "--out", str(fresh), "--quiet", "--no-plots"]) == cli.EXIT_SOLVER
    err = capsys.readouterr().err
    assert "Traceback" not in err
    last = err.strip().splitlines()[-1]
    assert last.startswith("chaosplan: error: IPOPT failed: status ")
    status = re.search(r"status (\w+)", last).group(1)
    assert status not in SUCCESS
    assert not (fresh / "result.json").exists()

    previous = tmp_path / "previous"
    previous.mkdir()
    old = '{"previous": "run"}\n'
    (previous / "result.json").write_text(old)
    assert cli.main(["run", str(config), "--out", str(previous), "--quiet", "--no-plots"]) == cli.EXIT_SOLVER
    assert (previous / "result.json").read_text() == old
    assert sorted(p.name for p in previous.iterdir()) == ["result.json"]
    capsys.readouterr()


# --------------------------------------------------------------------------- beyond the paper: UR5
UR5_Q0 = [0.0, -1.2, 1.2, 0.0, 0.5, 0.0]
UR5_QF = [0.5, -1.0, 1.0, 0.3, 0.8, 0.2]
UR5_PAYLOAD_COM = [0.0, 0.0, 0.05]  # [m] in tool0


def _ur5_config() -> dict:
    return {
        "name": "ur5_payload",
        "robot": {"urdf": "erd:ur5"},
        "mode": "uncertain",
        "uncertainty": {"parameters": [{
            "name": "payload_mass", "kind": "payload", "frame": "tool0", "com": UR5_PAYLOAD_COM,
            "distribution": {"type": "uniform", "low": 0.5, "high": 1.5},
        }]},
        "gpc": {"order": 1},
        "task": {"q0": UR5_Q0, "qf": UR5_QF, "t_f": 2.0},
        "trajectory": {"degree": 5, "n_ctrl": 8, "n_nodes": 11},
        "objective": {"terms": {"effort": 1.0}},
    }  # fmt: skip


def _check_ur5(res) -> None:
    assert res.result["status"] in SUCCESS
    assert min(res.result["margins_nlp"].values()) >= -1e-6, res.result["margins_nlp"]
    scn, plan = res.scenario, res.plan
    np.testing.assert_allclose(plan.evaluate(np.array([0.0, 2.0])), [UR5_Q0, UR5_QF], atol=1e-12)
    model = pin.buildModelFromUrdf(str(erd_robots()["ur5"]))
    # Uniform [0.5, 1.5] kg: mean 1 kg, std 1/sqrt(12) kg.
    std_m = 1.0 / math.sqrt(12.0)
    arrays = res.evaluation.arrays
    mean, std, _ = affine_statistics(model, plan, arrays["t"], std=std_m, frame="tool0", com=UR5_PAYLOAD_COM)
    scale = np.max(np.abs(mean))
    np.testing.assert_allclose(arrays["tau_mean"], mean, rtol=0, atol=1e-9 * scale)
    np.testing.assert_allclose(arrays["tau_std"], std, rtol=0, atol=1e-9 * scale)
    # The torques the NLP planned with (CasADi regressor times the gPC coefficients of pi).
    t = node_times(res)
    mean_n, std_n, _ = affine_statistics(model, plan, t, std=std_m, frame="tool0", com=UR5_PAYLOAD_COM)
    coeffs = torque_coefficient_function(scn, scn.planning_pi_coeffs())
    q, v, a = states(plan, t)
    for k in range(len(t)):
        C = np.asarray(coeffs(q[k], v[k], a[k]))  # (nv, n_b)
        np.testing.assert_allclose(C[:, 0], mean_n[k], rtol=0, atol=1e-9 * scale)
        np.testing.assert_allclose(np.sqrt(np.sum(C[:, 1:] ** 2, axis=1)), std_n[k], rtol=0, atol=1e-9 * scale)
    assert np.all(mean_n + std_n <= scn.tau_upper + 1e-6) and np.all(mean_n - std_n >= scn.tau_lower - 1e-6)


@pytest.mark.parametrize("rows", ["payload", "dense"])
def test_torque_coefficients_are_pinocchios_rnea_of_each_coefficient_row(rows) -> None:
    """Each column of the torque coefficients is Pinocchio's RNEA with that row's parameters (the mean's), or the
    torque that row adds to the mean robot's (the others': RNEA is linear in the parameters), whether the rows are a payload's (sparse: RNEA by rows, fewer
    operations than the regressor's) or many dense ones (where the shared regressor may be the smaller)."""
    from chaosplan.dynamics.casadi_model import model_with_parameters

    scn = scenario_from_dict(_ur5_config())
    pi = scn.planning_pi_coeffs()
    n_pi = scn.dynamics.n_params
    if rows == "dense":
        pi = np.vstack([pi[:1], np.random.default_rng(5).normal(size=(12, n_pi))])
    fn = torque_coefficient_function(scn, pi)
    q, v, a = (ca.SX.sym(n, scn.nv) for n in "qva")
    regressor = ca.Function("r", [q, v, a], [ca.mtimes(scn.dynamics.regressor(q, v, a), ca.DM(pi[:, :n_pi].T))])
    assert fn.n_instructions() <= regressor.n_instructions()
    if rows == "payload":
        assert fn.n_instructions() < 0.7 * regressor.n_instructions()  # 811 against 1375
    model = scn.robot.model
    rng = np.random.default_rng(6)
    for _ in range(3):
        x = [rng.uniform(-1.5, 1.5, scn.nv) for _ in range(3)]
        C = np.asarray(fn(*x))
        def rnea(p: np.ndarray) -> np.ndarray:
            m = model_with_parameters(model, p)
            return pin.rnea(m, m.createData(), *x)

        for k, row in enumerate(pi):  # a row other than the mean: the difference it makes to the mean robot's
            ref = rnea(row) if k == 0 else rnea(pi[0] + row) - rnea(pi[0])
            np.testing.assert_allclose(C[:, k], ref, rtol=0, atol=1e-10 * max(1.0, np.max(np.abs(ref))))


@pytest.mark.slow
def test_ur5_with_an_uncertain_payload_solves_and_its_mean_torque_is_rnea(solve) -> None:
    d = _ur5_config()
    # Equal limits on every joint (and no joint/velocity limits), which side-steps the
    # bound-ordering bug of test_two_dimensional_bounds_line_up_with_the_expression.
    d["constraints"] = {"torque": {"lower": [-150.0] * 6, "upper": [150.0] * 6}, "joint_limits": False, "velocity_limits": False}
    _check_ur5(solve(d, n_grid=41))


@pytest.mark.slow
def test_ur5_with_its_urdf_limits_solves(solve) -> None:
    _check_ur5(solve(_ur5_config(), n_grid=41))


@pytest.mark.slow
def test_inverse_joint_and_velocity_limits_hold_between_the_nodes_on_ur5_and_panda() -> None:
    """Time-optimal plans ride their velocity limits; bounded on the control points of the position and
    velocity splines (convex hull), the plan on a 4001-point grid stays within the URDF's limits, which
    the same bounds at the nodes only did not achieve (0.27 rad/s over between these 21 nodes)."""
    from chaosplan.api import solve

    for urdf, q0, qf, locked in (
        ("erd:ur5", UR5_Q0, UR5_QF, None),
        ("erd:panda", [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785], [1.6, -0.3, 0.0, -1.9, 0.0, 1.6, 0.785],
         {"panda_finger_joint1": 0.0, "panda_finger_joint2": 0.0}),
    ):
        d = {"name": "vel", "robot": {"urdf": urdf, **({"locked_joints": locked} if locked else {})},
             "formulation": "inverse", "mode": "deterministic",
             "task": {"q0": q0, "qf": qf, "t_f": {"free": True, "initial": 2.0, "lower": 0.1, "upper": 5.0}},
             "trajectory": {"degree": 5, "n_ctrl": 10, "n_nodes": 21}, "objective": {"terms": {"time": 1.0}}}
        res = solve(d, n_grid=51)
        assert res.result["status"] in SUCCESS
        plan, scn = res.plan, res.scenario
        v = plan.evaluate(np.linspace(0.0, plan.t_f, 4001), derivative=1)
        v_max = scn.state_upper[scn.nv :]
        assert np.max(np.abs(v) - v_max) <= 1e-6, urdf
        q = plan.evaluate(np.linspace(0.0, plan.t_f, 4001))
        assert np.all(q >= scn.state_lower[: scn.nv] - 1e-9) and np.all(q <= scn.state_upper[: scn.nv] + 1e-9), urdf
        assert np.max(np.abs(v) / v_max) > 0.99, urdf  # the limits are what sets t_f


# --------------------------------------------------------------------------- the arm inverse NLP


def _ur5_inverse(**changes: Any) -> dict:
    d = {
        "name": "ur5_inverse",
        "robot": {"urdf": "erd:ur5"},
        "formulation": "inverse",
        "mode": "uncertain",
        "uncertainty": {"parameters": [{"name": "m", "kind": "payload", "frame": "tool0",
                                        "distribution": {"type": "uniform", "mean": 2.0, "std": 0.5}}]},
        "gpc": {"order": 1, "n_points": 3, "rule": "roots"},
        "task": {"q0": [0.0, "-pi/2", 0.0, "-pi/2", 0.0, 0.0], "qf": ["pi/2", "-pi/3", "-pi/6", "-pi/2", "pi/4", "pi/4"],
                 "t_f": {"free": True, "initial": 2.0, "lower": 0.3, "upper": 5.0}},
        "trajectory": {"degree": 5, "n_ctrl": 9, "n_nodes": 15},
        "objective": {"terms": {"time": 1.0, "effort": 1e-3}},
        "constraints": {"alpha": 1.0, "half_spaces": [{"normal": [0, 0, 1], "offset": 0.05, "frames": ["tool0"]}],
                        "obstacles": [{"name": "box", "shape": "box", "size": [0.2, 0.2, 0.2], "position": [0.5, 0.5, 0.2]}]},
    }
    d.update(changes)
    return d


def test_the_arm_inverse_hessian_holds_the_distances_curvature() -> None:
    """Around a sphere, the inverse NLP of an arm (per-node kernels, KernelProblem): its Hessian of the Lagrangian is the derivative of its exact gradient
    (coal's witness-point Jacobians through CasADi's), the distances' curvature included: central differences
    of the gradient along random directions. CasADi's own Hessian (the callbacks declare none) misses it."""
    from chaosplan.api import load_scenario
    from chaosplan.formulations import build_inverse

    d = _ur5_inverse()
    d["constraints"]["obstacles"] = [{"name": "ball", "shape": "sphere", "radius": 0.1, "position": [0.3, 0.3, 0.5]}]
    problem = build_inverse(load_scenario(d)).problem
    xm, pm = problem.nlp["x"], ca.MX.sym("p", 0)
    lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", problem.n_g)
    lagrangian = lam_f * problem.nlp["f"] + ca.dot(lam_g, problem.nlp["g"])
    gradient = ca.Function("grad_L", [xm, lam_f, lam_g], [ca.gradient(lagrangian, xm)])  # first derivatives only
    base = ca.Function("nlp", [xm, pm], [problem.nlp["f"], problem.nlp["g"]], ["x", "p"], ["f", "g"])
    casadi_own = base.factory("h", ["x", "p", "lam:f", "lam:g"], ["triu:hess:gamma:x:x"], {"gamma": ["f", "g"]})
    rng = np.random.default_rng(3)
    x = np.clip(problem.x0 + 0.02 * rng.standard_normal(problem.n_x), problem.lbx, problem.ubx)
    lam = rng.uniform(0.1, 1.0, problem.n_g)

    def full(H: Any) -> np.ndarray:
        U = np.asarray(ca.DM(H).full())
        return U + U.T - np.diag(np.diag(U))

    H = full(problem._options["hess_lag"](x, [], 1.0, lam))
    H_casadi = full(casadi_own(x, [], 1.0, lam))
    h = 1e-5
    misses = []
    for _ in range(3):
        v = rng.standard_normal(problem.n_x)
        Hv = (np.asarray(gradient(x + h * v, 1.0, lam)) - np.asarray(gradient(x - h * v, 1.0, lam))).ravel() / (2 * h)
        np.testing.assert_allclose(H @ v, Hv, rtol=1e-4, atol=1e-4 * np.abs(Hv).max())
        misses.append(np.abs(H_casadi @ v - Hv).max() / np.abs(Hv).max())
    assert max(misses) > 1e-3  # the curvature is not negligible here


def _p0_t(**solver: Any) -> dict[str, Any]:
    """The planar arm's time-optimal transfer (1 kg payload, |tau| <= 10) with 30 control points, no hand-set guess."""
    return {
        "name": "p0_t", "robot": {"urdf": "planar_2link", "payloads": [{"frame": "tip", "mass": 1.0}]},
        "formulation": "inverse", "mode": "deterministic",
        "task": {"q0": list(Q0), "qf": list(QF), "t_f": {"free": True, "initial": 2.5, "lower": 0.3, "upper": 5.0}},
        "trajectory": {"degree": 5, "n_ctrl": 30, "n_nodes": 121}, "objective": {"terms": {"time": 1.0}},
        "constraints": {"torque": {"lower": [-TAU_MAX] * 2, "upper": [TAU_MAX] * 2}},
        **({"solver": solver} if solver else {}),
    }


def test_an_inverse_multistart_keeps_the_best_start_and_says_so(tmp_path) -> None:
    """The 2-link time-optimal transfer from the straight line ends at a local optimum (t_f 1.70 s); with
    elbow-bent starts the run keeps the better one (1.2556 s with 30 control points) and result.json
    records every start, the kept one marked."""
    from chaosplan.api import solve

    d = _p0_t(effort_start="off")  # the straight line as the first start (the default start: test below)
    alone = solve(d, n_grid=51).result
    first = alone["refinement"]["history"][0]["t_f"]  # the first solve's (the torques then break between nodes: refined)
    assert "starts" not in alone and first == pytest.approx(1.70099, abs=1e-4) and alone["t_f"] >= first
    d["solver"]["multistart"] = [{"offset": [0.0, 1.0]}, {"offset": [0.0, -1.0]}]
    r = solve(d, n_grid=51).result
    assert [s["label"] for s in r["starts"]] == ["initial_guess", "multistart[0]", "multistart[1]"]
    assert r["starts"][0]["objective"] == pytest.approx(first, rel=1e-9)
    kept = [s for s in r["starts"] if s["kept"]]
    best = r["refinement"]["history"][0]["t_f"]
    assert len(kept) == 1 and kept[0]["objective"] == pytest.approx(best, rel=1e-12)
    assert best == pytest.approx(1.25560, abs=1e-4) and best == min(s["objective"] for s in r["starts"]) and r["t_f"] >= best


def test_multistart_is_refused_for_forward_plans() -> None:
    from chaosplan.config import load_config

    d = yaml.safe_load((Path(__file__).resolve().parents[1] / "configs" / "pick_place_forward_effort_deterministic.yaml").read_text())
    d["solver"] = {**d.get("solver", {}), "multistart": [{"offset": [0.0, 1.0]}]}
    with pytest.raises(ConfigError, match="solver.multistart"):
        load_config(d)


@pytest.mark.slow
def test_the_default_start_of_a_time_optimal_plan_is_the_effort_optimal_plan() -> None:
    """From a straight joint line the time-optimal NLP stops at t_f = 1.70 s; started from the
    effort-optimal plan (solver.effort_start, on by default without a hand-set initial_guess) it reaches
    1.2548 s at the nodes (1.2588 s once the torque bound holds between them), within 1 % of 1.2431 s, the best known of this problem (a hand-written multiple-shooting
    NLP; the spline's 30 control points cost the difference). The run's starts say which start won."""
    from chaosplan.api import solve

    line = solve(_p0_t(effort_start="off"), n_grid=51)
    assert line.result["status"] in SUCCESS and line.plan.t_f > 1.6
    assert line.result.get("starts", []) == []
    best = solve(_p0_t(), n_grid=51)
    assert best.result["status"] in SUCCESS
    assert 1.2431 <= best.result["refinement"]["history"][0]["t_f"] <= 1.2431 * 1.01
    # The node plan broke |tau| <= 10 by 0.06 N m between the nodes; backed off, it keeps it there (+0.3 % t_f)
    assert best.result["refinement"]["converged"] and 1.2431 <= best.plan.t_f <= 1.2431 * 1.015
    (start,) = best.result["starts"]
    assert start["label"] == "effort_start" and start["kept"] and start["effort_status"] in SUCCESS
    # The torque bound holds at the nodes: the effort start changed the path, not the constraints.
    assert best.result["margins_nlp"]["torque"] >= -1e-6
    # A hand-set initial_guess is used as given ('auto'), unless asked for.
    guessed = solve(_p0_t(initial_guess={"offset": [0.0, 0.0]}), n_grid=51)
    assert guessed.plan.t_f > 1.6 and guessed.result.get("starts", []) == []
    assert solve(_p0_t(initial_guess={"offset": [0.0, 0.0]}, effort_start="on"), n_grid=51).plan.t_f < 1.26


def test_effort_start_is_refused_where_it_means_nothing() -> None:
    d = _p0_t(effort_start="on")
    d["task"]["t_f"] = 2.0
    with pytest.raises(ConfigError, match="solver.effort_start.*free task.t_f"):
        parse_config(d)
    d = _p0_t(effort_start="off")
    d.update(formulation="forward", objective={"terms": {"effort": 1.0}})
    d["task"]["t_f"] = 1.5
    with pytest.raises(ConfigError, match="solver.effort_start.*only for formulation 'inverse'"):
        parse_config(d)
