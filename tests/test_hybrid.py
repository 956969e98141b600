"""Hybrid-dynamics planning (Eq. 15-16, 19, 55-56): dynamics, replay, transcription, statistics, case study.

References are independent of the code under test: Pinocchio's own ``pin.rnea``
(the computed accelerations must give the computed actuated torques and zero or the
declared passive unactuated torques), energy balances of ``pin.computeKineticEnergy``
and ``pin.computePotentialEnergy`` for the adaptive replay, a plain
``scipy.integrate.solve_ivp`` of ``pin.aba`` on the whole robot driven by the
replayed torques, and Monte Carlo over the true distribution with fixed seeds.

Every test that solves an NLP is marked ``slow``.
"""

from __future__ import annotations

import copy
import math
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
import pytest
import yaml
from scipy.integrate import simpson, solve_ivp
from scipy.interpolate import CubicHermiteSpline

from chaosplan import cli
from chaosplan.config import parse_config
from chaosplan.errors import ChaosplanError, ConfigError
from chaosplan.formulations import (
    build_hybrid,
    hybrid_dynamics_function,
)
from chaosplan.formulations.hybrid import HybridStates
from chaosplan.integrate import replay_hybrid
from chaosplan.plan import Plan
from chaosplan.runner import run_scenario
from chaosplan.scenario import Scenario, build_scenario

REPO = Path(__file__).resolve().parents[1]
CONFIGS = REPO / "configs"
UNCERTAIN = "double_pendulum_hybrid_power.yaml"
DETERMINISTIC = "double_pendulum_hybrid_power_deterministic.yaml"


def _config(name: str) -> dict[str, Any]:
    return yaml.safe_load((CONFIGS / name).read_text())


def _scenario(d: dict[str, Any]) -> Scenario:
    return build_scenario(parse_config(d), CONFIGS)


def _ur5_config(**hybrid: Any) -> dict[str, Any]:
    """UR5 with the elbow and wrist 1 unactuated (two unactuated joints: the matrix solve)."""
    return {
        "robot": {"urdf": "erd:ur5"},
        "formulation": "hybrid",
        "mode": "deterministic",
        "hybrid": hybrid or {"unactuated": ["elbow_joint", "wrist_1_joint"], "passive": {"wrist_1_joint": {"stiffness": 3.0, "rest": 0.2, "damping": 0.5}}},
        "task": {"q0": [0, -1.2, 1.0, -0.5, 0.3, 0], "qf": [0.5, -1.0, 1.0, -0.5, 0.3, 0.2], "t_f": 1.0},
        "trajectory": {"n_ctrl": 8, "n_nodes": 11},
        "objective": {"terms": {"effort": 1.0, "terminal_error": 1.0}},
        "terminal": {"hard_mean": False},
    }


def _spline_plan(scn: Scenario, P: np.ndarray, t_f: float) -> Plan:
    assert scn.hybrid is not None
    return Plan.from_scenario(scn, "hybrid", "q", P, t_f, driven_joints=scn.hybrid.actuated_names)


# --------------------------------------------------------------------------- hybrid dynamics vs Pinocchio


def _check_against_rnea(scn: Scenario, theta: np.ndarray, rng: np.random.Generator, n: int = 5) -> None:
    """pin.rnea(q, v, a) with a_u from hybrid_dynamics gives tau_a and the passive (or zero) unactuated torque."""
    hs = scn.hybrid
    assert hs is not None
    fn = hybrid_dynamics_function(scn)
    model = scn.inertia.model_at(theta)
    data = model.createData()
    pi = scn.inertia.dynamic_parameters(theta)
    for _ in range(n):
        q = rng.uniform(-2, 2, scn.nv)
        v = rng.uniform(-3, 3, scn.nv)
        a_act = rng.uniform(-5, 5, hs.actuated.size)
        a_u, tau_a = (np.asarray(x).reshape(-1) for x in fn(q, v, a_act, pi))
        a = np.zeros(scn.nv)
        a[hs.actuated], a[hs.unactuated] = a_act, a_u
        tau = pin.rnea(model, data, q, v, a)
        passive = -hs.stiffness * (q[hs.unactuated] - hs.rest) - hs.damping * v[hs.unactuated]
        scale = 1.0 + np.abs(tau).max()
        np.testing.assert_allclose(tau[hs.actuated], tau_a, rtol=0, atol=1e-10 * scale)
        np.testing.assert_allclose(tau[hs.unactuated], passive, rtol=0, atol=1e-10 * scale)


def test_hybrid_dynamics_of_the_pendulum_match_pinocchio_rnea() -> None:
    scn = _scenario(_config(UNCERTAIN))
    rng = np.random.default_rng(0)
    for m2 in (0.134, 1.0, 1.866):
        _check_against_rnea(scn, np.array([m2]), rng)


def test_hybrid_dynamics_with_a_spring_damper_match_pinocchio_rnea() -> None:
    d = _config(DETERMINISTIC)
    d["hybrid"] = {"actuated": ["joint1"], "passive": {"joint2": {"stiffness": 4.0, "rest": 0.3, "damping": 0.7}}}
    scn = _scenario(d)
    assert scn.hybrid is not None and scn.hybrid.stiffness[0] == 4.0
    _check_against_rnea(scn, np.array([1.3]), np.random.default_rng(1))


def test_hybrid_dynamics_of_a_ur5_with_two_unactuated_joints_match_pinocchio_rnea() -> None:
    scn = _scenario(_ur5_config())
    assert scn.hybrid is not None and list(scn.hybrid.unactuated) == [2, 3]
    _check_against_rnea(scn, scn.inertia.nominal, np.random.default_rng(2))


def test_the_ur5_hybrid_nlp_has_its_sizes_and_pinocchios_torques_at_the_start() -> None:
    """UR5 with two passive joints: the variable and constraint counts, and the NLP's actuated
    torques at every node of the start equal pin.rnea with the passive accelerations from pin.crba."""
    import pinocchio as pin

    scn = _scenario(_ur5_config())
    nlp = build_hybrid(scn)
    p, hs = nlp.problem, scn.hybrid
    N, n_a, n_u = len(scn.s_nodes), len(hs.actuated), len(hs.unactuated)
    assert nlp.n_cp == 1 and not scn.free_time
    assert [(v.name, v.size) for v in p.variables] == [("P", (scn.spline.n_ctrl - 4) * n_a), ("x", 2 * n_u * N), ("x_mid", 2 * n_u * (N - 1))]
    sizes = {k: s.stop - s.start for k, s in p.group_slices.items()}
    assert sizes == {"dynamics_midpoint": 2 * n_u * (N - 1), "dynamics_simpson": 2 * n_u * (N - 1), "torque": n_a * (2 * N - 1),
                     "actuated_joint_limits": n_a * N, "actuated_velocity_limits": n_a * N}
    values = p.unpack(nlp.start_from_guess(scn.config.solver.initial_guess)[0])
    st = nlp.states(values)
    P, t_f = nlp.control_points(values)
    a_act = scn.spline.basis(scn.s_nodes, 2) @ P / t_f**2  # (N, n_a)
    model = scn.inertia.model_at(scn.inertia.nominal)
    data = model.createData()
    act, una = hs.actuated, hs.unactuated
    for n in range(N):
        q, v = st.q[0, n], st.v[0, n]
        M, h = pin.crba(model, data, q).copy(), pin.nonLinearEffects(model, data, q, v).copy()
        M = np.triu(M) + np.triu(M, 1).T
        a = np.zeros(model.nv)
        a[act] = a_act[n]
        tau_u = -hs.stiffness * (q[una] - hs.rest) - hs.damping * v[una]  # the passive spring and damper
        a[una] = np.linalg.solve(M[np.ix_(una, una)], tau_u - h[una] - M[np.ix_(una, act)] @ a_act[n])
        np.testing.assert_allclose(st.tau[0, n, act], pin.rnea(model, data, q, v, a)[act], rtol=1e-9, atol=1e-9)


def test_the_feasibility_phase_minimises_the_terminal_variance_without_its_bound() -> None:
    """The continuation stages of a hard-mean, variance-bounded run (solve_hybrid's feasibility phase)."""
    d = _config(UNCERTAIN)
    d["trajectory"] = {"degree": 5, "n_ctrl": 10, "n_nodes": 21}
    d["gpc"] = {"order": 3, "n_points": 4, "rule": "roots", "quadrature_points": 4}
    d["terminal"] = {"hard_mean": True, "error": "frame", "frame": "tip", "variance_max": 0.3}
    d["objective"] = {"terms": {"power": 1.0}}
    scn = _scenario(d)
    full, feas = build_hybrid(scn), build_hybrid(scn, spread=0.5, feasibility=True)
    assert [n for n, _, _ in feas.problem.objective_terms] == ["terminal_variance"]
    assert "terminal_variance" in full.problem.group_slices and "terminal_variance" not in feas.problem.group_slices
    assert "terminal_mean" in feas.problem.group_slices and "torque_upper" in feas.problem.group_slices
    assert "power" in [n for n, _, _ in full.problem.objective_terms]


# --------------------------------------------------------------------------- the adaptive replay


def _pendulum_with_joint1_held(stiffness: float = 0.0, damping: float = 0.0) -> tuple[Scenario, Plan]:
    d = _config(DETERMINISTIC)
    d["task"] = {"q0": [-math.pi, 0.8], "qf": [-math.pi, 0.0], "t_f": 3.0}
    if stiffness or damping:
        d["hybrid"] = {"actuated": ["joint1"], "passive": {"joint2": {"stiffness": stiffness, "damping": damping}}}
    scn = _scenario(d)
    P = np.full((scn.spline.n_ctrl, 1), -math.pi)  # joint 1 held hanging: link 2 is a physical pendulum
    return scn, _spline_plan(scn, P, 3.0)


def _energy(model: pin.Model, q: np.ndarray, v: np.ndarray) -> np.ndarray:
    data = model.createData()
    return np.array([pin.computeKineticEnergy(model, data, qi, vi) + pin.computePotentialEnergy(model, data, qi) for qi, vi in zip(q, v)])


def test_replay_hybrid_conserves_energy_with_the_actuated_joint_held() -> None:
    scn, plan = _pendulum_with_joint1_held()
    model = scn.inertia.model_at(scn.inertia.nominal)
    t = np.linspace(0, 3.0, 301)
    r = replay_hybrid(model, plan, scn.q0, scn.v0, t)
    assert r.q.shape == (301, 2) and r.tau.shape == (301, 2)
    np.testing.assert_allclose(r.q[:, 0], -math.pi, atol=1e-12)
    assert np.ptp(r.q[:, 1]) > 1.0  # it swings
    E = _energy(model, r.q, r.v)
    assert np.max(np.abs(E - E[0])) < 1e-8
    np.testing.assert_allclose(r.tau[:, 1], 0.0, atol=1e-9)  # unactuated: no input torque


def test_replay_hybrid_with_spring_and_damper_loses_the_dissipated_energy() -> None:
    k, dmp = 2.0, 0.3
    scn, plan = _pendulum_with_joint1_held(stiffness=k, damping=dmp)
    assert scn.hybrid is not None
    model = scn.inertia.model_at(scn.inertia.nominal)
    t = np.linspace(0, 3.0, 3001)
    r = replay_hybrid(model, plan, scn.q0, scn.v0, t, passive=scn.hybrid.passive_dict())
    E = _energy(model, r.q, r.v) + 0.5 * k * r.q[:, 1] ** 2  # mechanical energy plus the spring's
    dissipated = np.concatenate([[0.0], [simpson(dmp * r.v[: i + 1, 1] ** 2, x=t[: i + 1]) for i in range(1, t.size)]])
    np.testing.assert_allclose(E[0] - E, dissipated, atol=1e-6)
    np.testing.assert_allclose(r.tau[:, 1], -k * r.q[:, 1] - dmp * r.v[:, 1], atol=1e-9)


def test_replay_hybrid_agrees_with_forward_dynamics_driven_by_its_torques() -> None:
    """The whole robot under pin.aba with the replayed actuated torque (Hermite-interpolated) follows the same motion."""
    scn = _scenario(_config(DETERMINISTIC))
    t_f = 2.0
    nlp = build_hybrid(scn)
    P = nlp.control_points(nlp.problem.unpack(nlp.start_from_guess(scn.config.solver.initial_guess)[0]))[0]
    plan = _spline_plan(scn, P, t_f)
    model = scn.inertia.model_at(np.array([1.4]))
    t = np.linspace(0, t_f, 4001)
    r = replay_hybrid(model, plan, scn.q0, scn.v0, t)
    dtau = np.gradient(r.tau[:, 0], t)
    tau1 = CubicHermiteSpline(t, r.tau[:, 0], dtau)
    data = model.createData()

    def rhs(ti: float, x: np.ndarray) -> np.ndarray:
        return np.concatenate([x[2:], pin.aba(model, data, x[:2], x[2:], np.array([tau1(ti), 0.0]))])

    sol = solve_ivp(rhs, (0, t_f), np.concatenate([scn.q0, scn.v0]), method="DOP853", t_eval=t[::100], rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(sol.y[:2].T, r.q[::100], atol=2e-4)


def test_replay_hybrid_refuses_wrong_plans() -> None:
    scn, plan = _pendulum_with_joint1_held()
    model = scn.robot.model
    tau_plan = Plan("forward", "deterministic", "tau", ["joint1", "joint2"], 5, np.zeros((16, 2)), 1.0, "x")
    with pytest.raises(ChaosplanError, match="quantity 'q'"):
        replay_hybrid(model, tau_plan, scn.q0, scn.v0, [0.0, 0.5])
    all_joints = Plan("inverse", "deterministic", "q", ["joint1", "joint2"], 5, np.zeros((16, 2)), 1.0, "x")
    with pytest.raises(ChaosplanError, match="drives every joint"):
        replay_hybrid(model, all_joints, scn.q0, scn.v0, [0.0, 0.5])
    with pytest.raises(ChaosplanError, match="not an unactuated joint"):
        replay_hybrid(model, plan, scn.q0, scn.v0, [0.0, 0.5], passive={"joint1": {"stiffness": 1.0}})
    with pytest.raises(ChaosplanError, match="within"):
        replay_hybrid(model, plan, scn.q0, scn.v0, [0.0, 5.0])


def test_plan_json_says_which_joints_the_spline_drives(tmp_path: Path) -> None:
    _, plan = _pendulum_with_joint1_held()
    plan.save(tmp_path / "plan.json")
    again = Plan.load(tmp_path / "plan.json")
    assert again.driven == ["joint1"] and again.joint_names == ["joint1", "joint2"] and again.driven_indices == [0]
    d = again.to_dict()
    del d["driven_joints"]  # a plan written before the field existed drives every joint
    assert Plan.from_dict(d).driven == ["joint1", "joint2"]


# --------------------------------------------------------------------------- config errors


@pytest.mark.parametrize(
    "hybrid, key",
    [
        ({"actuated": ["joint3"]}, "hybrid.actuated[0]"),
        ({"unactuated": ["joint1", "joint2"]}, "hybrid.unactuated"),
        ({"actuated": ["joint1", "joint2"]}, "hybrid.actuated"),
        ({"actuated": ["joint1"], "passive": {"joint1": {"stiffness": 1.0}}}, "hybrid.passive.joint1"),
        ({"actuated": ["joint1"], "unactuated": ["joint1"]}, "hybrid"),
        ({"passive": {}}, "hybrid"),
        ({"actuated": ["joint1"], "passive": {"joint2": {"stiffness": -1.0}}}, "hybrid.passive.joint2.stiffness"),
    ],
)
def test_bad_hybrid_section_is_refused_with_its_key(hybrid: dict[str, Any], key: str) -> None:
    d = _config(DETERMINISTIC)
    d["hybrid"] = hybrid
    with pytest.raises(ConfigError) as exc:
        _scenario(d)
    assert exc.value.path == key


def test_unknown_joint_message_lists_the_joints() -> None:
    d = _config(DETERMINISTIC)
    d["hybrid"] = {"actuated": ["elbow"]}
    with pytest.raises(ConfigError, match="joint1, joint2"):
        _scenario(d)


def test_hybrid_keys_are_refused_elsewhere_and_required_here() -> None:
    d = _config(DETERMINISTIC)
    del d["hybrid"]
    with pytest.raises(ConfigError, match="^hybrid: formulation 'hybrid' needs"):
        parse_config(d)
    inv = yaml.safe_load((CONFIGS / "pick_place_inverse_time.yaml").read_text())
    for key, value in (("hybrid", {"actuated": ["joint1"]}),):
        bad = copy.deepcopy(inv)
        bad[key] = value
        with pytest.raises(ConfigError, match=f"^{key}: only for formulations 'hybrid' and 'closed_loop'"):
            parse_config(bad)
    bad = copy.deepcopy(inv)
    bad.setdefault("solver", {})["multistart"] = [{"amplitude": [1, 0]}]
    with pytest.raises(ConfigError, match="^solver.multistart"):
        parse_config(bad)
    d = _config(DETERMINISTIC)
    d["objective"] = {"terms": {"jerk": 1.0, "terminal_error": 1.0}}
    with pytest.raises(ConfigError, match="objective.terms.jerk"):
        build_hybrid(_scenario(d))
    d = _config(DETERMINISTIC)
    d["solver"]["initial_guess"]["amplitude"] = [1.0]
    with pytest.raises(ConfigError, match="solver.initial_guess.amplitude"):
        _scenario(d)


def test_cli_check_accepts_the_hybrid_configs(capsys) -> None:
    assert cli.main(["check", str(CONFIGS / UNCERTAIN), str(CONFIGS / DETERMINISTIC)]) == 0
    assert capsys.readouterr().out.count(": ok (hybrid") == 2


# --------------------------------------------------------------------------- solved plans


def _small_uncertain() -> dict[str, Any]:
    """A gentle uncertain hybrid problem (joint 1 lifts by 1 rad in 2 s): a smooth map from mass to end state."""
    d = _config(UNCERTAIN)
    d["task"] = {"q0": [-math.pi, 0.0], "qf": [-math.pi + 1.0, 0.0], "t_f": 2.0}
    d["trajectory"] = {"degree": 5, "n_ctrl": 10, "n_nodes": 41}
    d["gpc"] = {"order": 4, "n_points": 10, "rule": "roots", "quadrature_points": 8}
    d["objective"] = {"terms": {"effort": 1.0, "terminal_error": 100.0}}
    d["terminal"] = {"hard_mean": False, "error": "q_qdot"}
    d["solver"] = {"max_iter": 500}
    return d


@pytest.fixture(scope="module")
def small_uncertain() -> Any:
    return run_scenario(_scenario(_small_uncertain()), n_grid=201)


@pytest.fixture(scope="module")
def deterministic_run() -> Any:
    return run_scenario(_scenario(_config(DETERMINISTIC)), n_grid=401)


def _mc_terminal(scn: Scenario, plan: Plan, n: int, seed: int) -> np.ndarray:
    """Terminal errors e = (q2 - q2f, qdot2 - qdot2f) of n robots drawn from the declared distribution."""
    assert scn.hybrid is not None
    rng = np.random.default_rng(seed)
    dist = scn.inertia.distributions[0]
    draws = np.asarray(dist.sample(n, rng)).reshape(n, -1)
    una = scn.hybrid.unactuated
    out = []
    for theta in draws:
        r = replay_hybrid(scn.inertia.model_at(theta), plan, scn.q0, scn.v0, [0.0, plan.t_f], scn.hybrid.passive_dict(), rtol=1e-9, atol=1e-9)
        out.append(np.concatenate([r.q[-1, una] - scn.qf[una], r.v[-1, una] - scn.vf[una]]))
    return np.stack(out)


@pytest.mark.slow
def test_transcription_matches_the_adaptive_replay(small_uncertain: Any) -> None:
    res = small_uncertain
    scn, plan = res.scenario, res.plan
    states: HybridStates = res.nlp.states(res.solution.values)
    assert scn.hybrid is not None and plan.driven == ["joint1"]
    tol = float(scn.config.transcription.tolerance)
    for k, theta in enumerate(states.thetas):  # independent of transcription_error: replay here
        r = replay_hybrid(scn.inertia.model_at(theta), plan, scn.q0, scn.v0, states.t, scn.hybrid.passive_dict())
        assert np.max(np.abs(r.q - states.q[k])) < tol
    tr = res.result["transcription"]
    assert tr["within_tolerance"] and tr["max_abs_q_error"] < tol


@pytest.mark.slow
def test_nlp_torques_agree_with_pinocchio_on_the_replay(small_uncertain: Any) -> None:
    res = small_uncertain
    scn, plan = res.scenario, res.plan
    states: HybridStates = res.nlp.states(res.solution.values)
    theta = states.thetas[3]
    r = replay_hybrid(scn.inertia.model_at(theta), plan, scn.q0, scn.v0, states.t)
    np.testing.assert_allclose(states.tau[3, :, 0], r.tau[:, 0], atol=2e-2)


def _variance_and_its_error(e: np.ndarray) -> tuple[float, float]:
    """Sample estimate of sum_i Var[e_i] and its standard error (from the spread of the squared deviations)."""
    dev2 = np.sum((e - e.mean(axis=0)) ** 2, axis=1)  # (n,)
    n = e.shape[0]
    return float(dev2.sum() / (n - 1)), float(dev2.std(ddof=1) / np.sqrt(n))


@pytest.mark.slow
def test_predicted_terminal_statistics_match_monte_carlo(small_uncertain: Any) -> None:
    res = small_uncertain
    scn, plan = res.scenario, res.plan
    e = _mc_terminal(scn, plan, 300, seed=7)
    mc_mean = e.mean(axis=0)
    mc_var, se_var = _variance_and_its_error(e)
    for who in ("nlp", "family"):
        pred = res.result["terminal"][who]
        pred_mean = np.asarray(pred["error_mean"])[[1, 3]]  # (q1, q2, qdot1, qdot2): the unactuated entries
        np.testing.assert_allclose(np.asarray(pred["error_mean"])[[0, 2]], 0.0, atol=1e-9)  # actuated: exact
        assert mc_var > 1e-3  # the mass matters
        # Monte Carlo standard error of the mean is sqrt(var / 300); allow 4 of them plus the surrogate's error.
        assert np.all(np.abs(pred_mean - mc_mean) < 4 * np.sqrt(e.var(axis=0) / 300) + 0.02 * np.sqrt(mc_var))
        assert abs(pred["error_variance"] - mc_var) < 3 * se_var + 0.02 * mc_var


@pytest.mark.slow
def test_uncertain_plan_meets_its_terminal_variance_bound_over_the_family() -> None:
    """Eq. (56) on the gentle problem: the bound (a sixth of the unbounded plan's variance) holds in replay and Monte Carlo."""
    d = _small_uncertain()
    d["terminal"]["variance_max"] = 0.1
    res = run_scenario(_scenario(d), n_grid=201)
    r = res.result
    assert r["margins"]["terminal_variance"] >= -1e-4  # gPC of the adaptive replays at the collocation points
    assert r["margins"]["torque_upper"] >= -0.01 and r["margins"]["torque_lower"] >= -0.01  # mu +/- sigma on the replay grid
    e = _mc_terminal(res.scenario, res.plan, 200, seed=5)
    mc_var, se_var = _variance_and_its_error(e)
    assert mc_var <= 0.1 + 3 * se_var


@pytest.mark.slow
def test_deterministic_plan_breaks_the_variance_or_torque_bound_over_the_family(deterministic_run: Any) -> None:
    res = deterministic_run
    scn, plan = res.scenario, res.plan
    r = res.result
    assert r["formulation"] == "hybrid" and r["terminal"]["nominal"]["error_mean_norm"] < 0.05  # the nominal robot swings up
    fam = r["margins_family"]
    assert fam["terminal_variance"] < 0 or min(fam["torque_upper"], fam["torque_lower"]) < 0
    # Independently: Monte Carlo over the true distribution.
    e = _mc_terminal(scn, plan, 60, seed=3)
    assert float(np.sum(e.var(axis=0, ddof=1))) > float(scn.config.terminal.variance_max)
    # The actuated torques of drawn robots leave the +/-10 N m limits.
    rng = np.random.default_rng(4)
    worst = 0.0
    for theta in np.asarray(scn.inertia.distributions[0].sample(20, rng)).reshape(20, -1):
        rep = replay_hybrid(scn.inertia.model_at(theta), plan, scn.q0, scn.v0, np.linspace(0, plan.t_f, 401))
        worst = max(worst, float(np.abs(rep.tau[:, 0]).max()))
    assert worst > 10.0


@pytest.mark.slow
def test_deterministic_run_writes_the_standard_arrays(deterministic_run: Any) -> None:
    a = deterministic_run.evaluation.arrays
    n_t = a["t"].size
    for key, shape in (("tau_mean", (n_t, 2)), ("tau_std", (n_t, 2)), ("q_points", (None, n_t, 2)), ("tip_points", (None, n_t, 3)), ("nlp_q_points", (1, None, 2))):
        assert a[key].ndim == len(shape) and all(s is None or s == n for s, n in zip(shape, a[key].shape))
    assert str(a["formulation"]) == "hybrid" and list(a["actuated"]) == ["joint1"]
    assert deterministic_run.plan.to_dict()["driven_joints"] == ["joint1"]
    # The NLP's nominal torque at the nodes is within the bound; Pinocchio on the replay agrees.
    assert np.abs(a["nlp_tau_points"][0, :, 0]).max() <= 10.0 + 1e-6
