"""Closed-loop planning: the plan together with the robot's tracking controller.

Checked by independent means:

* the NLP's symbolic law against :class:`chaosplan.controller.Controller`'s numeric one
  (``pin.rnea`` for computed torque and the nominal feed-forward), on the planar arm and the UR5;
* :func:`chaosplan.integrate.closed_loop_transition` against central differences of
  :func:`~chaosplan.integrate.replay_closed_loop`;
* zero gains: the closed-loop NLP's dynamics are the open-loop forward formulation's, and
  its optimum is the forward plan's;
* the transcription of a solved closed-loop plan against an adaptive replay of the same
  controller, for every collocation point;
* a linear system (a carriage of uncertain mass on a rail under PD) whose states have a
  closed form (the matrix exponential of the loop with its polynomial reference): the
  NLP's per-point states and its gPC variance of the end state against it.
"""

from __future__ import annotations

import copy
import json
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
import pytest
import scipy.linalg
from numpy.polynomial import legendre

from chaosplan.bspline import gram_matrix
from chaosplan.config import parse_config
from chaosplan.controller import Controller, gain_weights, torque_function
from chaosplan.errors import ConfigError
from chaosplan.formulations import build_closed_loop, get_formulation
from chaosplan.formulations.closed_loop import actuated_dynamics
from chaosplan.formulations.forward import state_derivative_function
from chaosplan.integrate import closed_loop_transition, replay_closed_loop
from chaosplan.plan import Plan
from chaosplan.export import export_run
from chaosplan.run_writer import write_outputs
from chaosplan.runner import run_scenario
from chaosplan.validation import validate_run
from chaosplan.scenario import build_scenario

REPO = Path(__file__).resolve().parents[1]
DATA = REPO / "tests" / "data"


def planar(**controller) -> dict:
    """A closed-loop 2-link transfer for an uncertain payload (small: 21 nodes)."""
    return {
        "name": "cl_planar",
        "robot": {"urdf": "planar_2link"},
        "formulation": "closed_loop",
        "mode": "uncertain",
        "uncertainty": {"parameters": [{"name": "m", "kind": "payload", "frame": "tip", "distribution": {"type": "uniform", "mean": 1.0, "std": 0.5}}]},
        "gpc": {"order": 2, "rule": "roots"},
        "task": {"q0": [0.5, 0.5], "qf": [-0.5, -0.5], "t_f": 1.5},
        "trajectory": {"degree": 5, "n_ctrl": 10, "n_nodes": 21},
        "objective": {"terms": {"effort": 1.0}},
        "terminal": {"hard_mean": True, "error": "q", "frame": "tip"},
        "controller": {"law": "pd", "kp": [60, 60], "kd": [10, 10], "feedforward": "nominal", **controller},
        "constraints": {"torque": {"lower": [-40, -40], "upper": [40, 40]}},
    }


def scenario(d: dict, base: Path = REPO / "configs"):
    return build_scenario(parse_config(d), base)


def ur5(**controller) -> dict:
    d = planar(**controller)
    d.update(robot={"urdf": "erd:ur5"}, task={"q0": [0.0, -1.2, 1.2, -1.5, -1.5, 0.0], "qf": [1.0, -1.4, 1.5, -1.6, -1.5, 0.5], "t_f": 2.0})
    d["uncertainty"]["parameters"][0]["frame"] = "tool0"
    d["constraints"] = {}
    d["terminal"]["frame"] = "tool0"
    return d


# --------------------------------------------------------------------------- the law
#: Every registered law with the feed-forwards it runs with (test_every_law_is_checked keeps it complete).
LAW_CASES = [("pd", "spline"), ("pd", "nominal"), ("computed_torque", "zero")]


def test_every_law_is_checked_and_the_schema_names_the_registered_laws() -> None:
    from typing import get_args

    from chaosplan.config import ControllerConfig
    from chaosplan.laws import LAWS, Law

    assert {law for law, _ in LAW_CASES} == set(LAWS)
    assert get_args(ControllerConfig.model_fields["law"].annotation) == tuple(LAWS)
    assert all(issubclass(cls, Law) and cls.name == name for name, cls in LAWS.items())
    with pytest.raises(ConfigError, match="unknown law 'lqr'; known: pd, computed_torque"):
        Controller.from_dict({"law": "lqr", "actuated_joints": [], "kp": [], "kd": []}, ["j"])


@pytest.mark.parametrize("robot", ["planar", "ur5"])
@pytest.mark.parametrize("law,feedforward", LAW_CASES)
def test_symbolic_law_is_the_numeric_one(robot: str, law: str, feedforward: str) -> None:
    """The NLP's torque law (CasADi) equals Controller.torque (pin.rnea of the nominal model) at random states."""
    nv = 2 if robot == "planar" else 6
    kp = np.arange(1, nv + 1) * 7.0
    d = (planar if robot == "planar" else ur5)(law=law, feedforward=feedforward, kp=kp.tolist(), kd=(kp / 5).tolist())
    scn = scenario(d)
    spec = scn.controller
    law_fn = torque_function(spec, scn.dynamics, scn.pi_nominal)
    nominal = scn.inertia.model_at(scn.inertia.nominal)
    rng = np.random.default_rng(3)
    ctrl = spec.controller(scn.robot.joint_names, feedforward=rng.normal(size=(scn.spline.n_ctrl, nv)))
    for _ in range(5):
        q, v, ref = rng.normal(size=nv), rng.normal(size=nv), tuple(rng.normal(size=nv) for _ in range(3))
        ff = rng.normal(size=nv)
        numeric = ctrl.torque(q, v, ref, ff, spec.kp, spec.kd, (nominal, nominal.createData()))
        symbolic = np.asarray(law_fn(np.r_[q, v], np.concatenate(ref), ff, spec.kp.reshape(-1, order="F"), spec.kd.reshape(-1, order="F"))).ravel()
        np.testing.assert_allclose(symbolic, numeric, rtol=1e-10, atol=1e-9)


def law_case(robot: str, law: str, feedforward: str) -> tuple[Any, pin.Model, tuple[pin.Model, pin.Data], Controller, int]:
    """``robot`` (``planar`` or ``ur5``) under ``law`` with diagonal gains: its scenario, the nominal model, that model
    with its data (what the law's torque takes) and the law's controller, and nv."""
    nv = 2 if robot == "planar" else 6
    scn = scenario((planar if robot == "planar" else ur5)(law=law, feedforward=feedforward, kp=[7.0] * nv, kd=[1.4] * nv))
    nominal = scn.inertia.model_at(scn.inertia.nominal)
    return scn, nominal, (nominal, nominal.createData()), scn.controller.controller(scn.robot.joint_names), nv


@pytest.mark.parametrize("robot", ["planar", "ur5"])
@pytest.mark.parametrize("law,feedforward", LAW_CASES)
def test_each_laws_derivatives_are_central_differences_of_its_torque(robot: str, law: str, feedforward: str) -> None:
    """Law.derivatives (the closed-loop replay's Jacobian) against central differences of Law.torque, full gain matrices."""
    _, _, nom, ctrl, nv = law_case(robot, law, feedforward)
    rng = np.random.default_rng(5)
    h = 1e-6
    for _ in range(3):
        q, v, ref = rng.normal(size=nv), rng.normal(size=nv), tuple(rng.normal(size=nv) for _ in range(3))
        ff, kp, kd = rng.normal(size=nv), 10 * rng.normal(size=(nv, nv)), rng.normal(size=(nv, nv))
        dq, dv = ctrl.torque_derivatives(q, v, ref, kp, kd, nom)
        assert dq.shape == dv.shape == (nv, nv)
        E = np.eye(nv)
        fd_q = np.stack([(ctrl.torque(q + h * E[j], v, ref, ff, kp, kd, nom) - ctrl.torque(q - h * E[j], v, ref, ff, kp, kd, nom)) / (2 * h)
                         for j in range(nv)], axis=1)
        fd_v = np.stack([(ctrl.torque(q, v + h * E[j], ref, ff, kp, kd, nom) - ctrl.torque(q, v - h * E[j], ref, ff, kp, kd, nom)) / (2 * h)
                         for j in range(nv)], axis=1)
        np.testing.assert_allclose(dq, fd_q, rtol=1e-6, atol=1e-6 * max(1.0, np.abs(fd_q).max()))
        np.testing.assert_allclose(dv, fd_v, rtol=1e-6, atol=1e-6 * max(1.0, np.abs(fd_v).max()))


def test_each_law_chooses_its_feed_forward_start() -> None:
    """pd starts the spline feed-forward on the nominal robot's torques; computed torque at zero (built in)."""
    from chaosplan.laws import LAWS

    fit = np.arange(6.0).reshape(3, 2)
    np.testing.assert_array_equal(LAWS["pd"].feedforward_guess(lambda: fit, (3, 2)), fit)
    np.testing.assert_array_equal(LAWS["computed_torque"].feedforward_guess(lambda: fit, (3, 2)), np.zeros((3, 2)))


def test_free_gains_enter_the_nlp_in_the_order_they_are_read_back() -> None:
    """A full gain matrix of decision variables: the NLP's gains at the nodes are the matrix the plan records."""
    import casadi as ca

    from chaosplan.formulations.closed_loop import _free_gains, _gain_variables, _gains_at
    from chaosplan.nlp import NLPBuilder

    K = np.array([[1.0, 2.0], [3.0, 4.0]])
    scn = scenario(planar(kp=K.tolist(), kd=(2 * K).tolist(), optimize_gains=True, gain_points=2,
                          kp_bounds={"lower": -30, "upper": 30}, kd_bounds={"lower": -30, "upper": 30}, feedforward="spline"))
    spec = scn.controller
    b = NLPBuilder()
    G = _gain_variables(b, spec)
    s = np.array([0.0, 0.5, 1.0])
    kp = np.stack([K, 3 * K])  # two gain points
    free = _free_gains(spec, kp, 2 * kp)
    at = ca.Function("g", [G["kp"]], [_gains_at(spec, G, "kp", s)])(free["kp"])
    np.testing.assert_allclose(np.asarray(at)[:, 1].reshape(2, 2, order="F"), 2 * K)  # halfway: the mean of K and 3K
    np.testing.assert_allclose(np.asarray(at)[:, 0].reshape(2, 2, order="F"), K)
    nlp = build_closed_loop(scn)
    back, _ = nlp.gains({"kp": free["kp"], "kd": free["kd"]})
    np.testing.assert_array_equal(back, kp)


def test_gain_weights_interpolate_linearly() -> None:
    w = gain_weights(np.array([0.0, 0.25, 0.5, 1.0]), 3)
    np.testing.assert_allclose(w, [[1, 0, 0], [0.5, 0.5, 0], [0, 1, 0], [0, 0, 1]])
    np.testing.assert_allclose(gain_weights(np.linspace(0, 1, 7), 1), np.ones((7, 1)))


def test_controller_round_trips_through_plan_json(tmp_path: Path) -> None:
    kp = np.random.default_rng(0).normal(size=(3, 1, 2))
    ctrl = Controller("pd", ["joint1", "joint2"], np.array([0]), kp, 2 * kp, np.ones((10, 1)), 5)
    plan = Plan("closed_loop", "uncertain", "q", ["joint1", "joint2"], 5, np.zeros((10, 2)), 2.0, "double_pendulum", controller=ctrl)
    plan.save(tmp_path / "plan.json")
    back = Plan.load(tmp_path / "plan.json").controller
    assert back is not None and back.law == "pd" and back.actuated.tolist() == [0]
    np.testing.assert_array_equal(back.kp, kp)
    np.testing.assert_array_equal(back.feedforward, np.ones((10, 1)))
    d = json.loads((tmp_path / "plan.json").read_text())
    assert d["controller"]["gain_times"] == [0.0, 1.0, 2.0] and d["controller"]["actuated_joints"] == ["joint1"]
    d["controller"]["kp"] = [[[float("nan"), 0.0]]] * 3
    with pytest.raises(ConfigError, match="controller.kp"):
        Plan.from_dict(d)


# --------------------------------------------------------------------------- the loop's sensitivity


def test_closed_loop_transition_matches_central_differences() -> None:
    """Phi = dx(t_f)/dx(0) of the variational equation (ABA and RNEA derivatives) against replays."""
    scn = scenario(planar(law="computed_torque", feedforward="zero", kp=[30, 30], kd=[8, 8]))
    nlp = build_closed_loop(scn)
    from chaosplan.formulations.closed_loop import _guess_values

    plan = nlp.plan(_guess_values(nlp))
    model, nominal = scn.inertia.model_at(np.array([1.6])), scn.inertia.model_at(scn.inertia.nominal)
    x0 = np.r_[scn.q0, scn.v0]
    phi = closed_loop_transition(model, plan, scn.q0, scn.v0, nominal, rtol=1e-11, atol=1e-11)

    def end(x: np.ndarray) -> np.ndarray:
        r = replay_closed_loop(model, plan, x[:2], x[2:], np.array([plan.t_f]), nominal, rtol=1e-12, atol=1e-12)
        return np.r_[r.q[-1], r.v[-1]]

    fd = np.column_stack([(end(x0 + e) - end(x0 - e)) / 2e-6 for e in np.eye(4) * 1e-6])
    np.testing.assert_allclose(phi, fd, atol=2e-6 * max(1.0, np.abs(fd).max()))
    assert np.linalg.norm(phi, 2) < 1.0  # the loop contracts state errors


# --------------------------------------------------------------------------- zero gains are the open loop


def test_zero_gains_reproduce_the_open_loop_forward_formulation() -> None:
    """kp = kd = 0 with a spline feed-forward: the dynamics are ABA under tau_ff, and the optimum is the forward plan's."""
    d = planar(kp=[0, 0], kd=[0, 0], feedforward="spline")
    d["mode"] = "deterministic"
    d["terminal"] = {"hard_mean": True, "error": "q"}
    scn = scenario(d)
    fwd = copy.deepcopy(d)
    fwd["formulation"] = "forward"
    del fwd["controller"]
    scn_f = scenario(fwd)
    law, aba, fw_f = torque_function(scn.controller, scn.dynamics, scn.pi_nominal), actuated_dynamics(scn), state_derivative_function(scn_f)
    rng = np.random.default_rng(1)
    for _ in range(5):
        x, tau, ref = rng.normal(size=4), rng.normal(size=2), rng.normal(size=6)
        tau_a = law(x, ref, tau, np.zeros(4), np.zeros(4))
        xdot = aba(x, tau_a, scn.pi_nominal)
        np.testing.assert_allclose(np.asarray(xdot).ravel(), np.asarray(fw_f(x, tau, scn.pi_nominal)).ravel(), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(np.asarray(tau_a).ravel(), tau, rtol=0, atol=0)
    # Solved: the same optimum. The forward formulation integrates the effort of its deterministic spline exactly
    # (Gram matrix), the closed loop by Simpson's rule on the applied torque: only that quadrature differs.
    cl = get_formulation("closed_loop").run(scn)[1]
    fw = get_formulation("forward").run(scn_f)[1]
    F = cl.plan.controller.feedforward
    exact = cl.plan.t_f * sum(F[:, i] @ gram_matrix(scn.spline, 0) @ F[:, i] for i in range(2))
    assert fw.solution.objective <= exact + 1e-9  # the forward optimum is optimal for the closed loop's plan too
    assert exact == pytest.approx(fw.solution.objective, rel=1e-5)
    assert cl.solution.objective == pytest.approx(exact, rel=1e-3)  # Simpson's error on 21 nodes
    np.testing.assert_allclose(F, fw.plan.control_points, atol=2e-2 * np.abs(fw.plan.control_points).max())


# --------------------------------------------------------------------------- solved plans


@pytest.mark.slow
def test_closed_loop_plan_transcription_and_statistics_hold(tmp_path: Path) -> None:
    """An uncertain closed-loop plan: every point's NLP states match the adaptive replay of its controller, the
    nominal robot tracks the reference exactly (nominal feed-forward), and the gains shrink the terminal spread.
    Its run folder validates by Monte Carlo and exports the reference, the feed-forward and the gains."""
    d = planar(optimize_gains=True, kp_bounds={"lower": 0, "upper": 400}, kd_bounds={"lower": 0, "upper": 40})
    d["terminal"]["variance_max"] = 1e-3
    res = run_scenario(scenario(d), n_grid=201)
    r = res.result
    assert r["success"], r["checks"]
    assert r["transcription"]["max_abs_q_error"] < 1e-3
    assert max(r["tracking"]["nominal_max_abs"]) < 1e-7
    assert r["terminal"]["family"]["error_variance"] == pytest.approx(1e-3, rel=0.02)  # the bound is active ...
    assert r["terminal"]["nlp"]["error_variance"] <= 1e-3 * (1 + 1e-4)  # IPOPT's constraint tolerance
    assert r["transcription"]["open_loop_gain"] < 0.1  # ... held by a contracting loop
    ctrl = res.plan.controller
    assert ctrl.kp.max() > 60  # the gains were raised from their start to meet the variance bound

    write_outputs(res, tmp_path, plots=False, html=False)
    report = validate_run(tmp_path, n_samples=200, seed=1, progress=None)
    term = report.data["quantities"]["scalars"]["terminal.error_variance"]
    # The plan sits on its bound, and so does the family by Monte Carlo (the order-2 surrogate on 3 roots says
    # 1.001e-3; 2000 draws 9.94e-4 [9.56e-4, 1.03e-3], 1000 draws of seeds 1-3: 9.6e-4 to 1.03e-3): the prediction
    # lies in the interval, which does not show the bound broken, and the claim passes or is inconclusive, never
    # fails. (Which of the two depends on the draws: a test that asked for the interval below the bound held for
    # one draw set only.)
    assert term["inside"] and term["ci"][0] <= 1e-3 and term["mc"] == pytest.approx(term["predicted"], rel=0.25), term
    claim = report.data["constraints"]["statistical"]["terminal_variance"]
    assert claim["verdict"] in ("pass", "inconclusive"), claim

    out = export_run(tmp_path, 125, "csv", tmp_path / "traj.csv")
    lines = [line for line in out.read_text().splitlines() if not line.startswith("#")]
    names = lines[0].split(",")
    table = np.array([[float(x) for x in line.split(",")] for line in lines[1:]])
    rows = {n: table[:, i] for i, n in enumerate(names)}
    t = rows["t"]
    np.testing.assert_allclose(np.c_[rows["q_joint1"], rows["q_joint2"]], res.plan.evaluate(t), atol=1e-12)
    nominal = res.scenario.inertia.model_at(res.scenario.inertia.nominal)
    data = nominal.createData()
    ff = np.stack([pin.rnea(nominal, data, *(res.plan.evaluate(np.array([tk]), k)[0] for k in range(3))) for tk in t])
    np.testing.assert_allclose(np.c_[rows["tau_ff_joint1"], rows["tau_ff_joint2"]], ff, atol=1e-9)
    np.testing.assert_allclose(rows["kp_joint1_joint1"], ctrl.kp[0, 0, 0])
    assert "kp_joint1_joint2" not in rows  # a diagonal gain: only its entries


@pytest.mark.slow
def test_linear_system_variance_matches_its_closed_form() -> None:
    """A carriage of mass 1 + m (m ~ U(0.5, 1.5) kg payload) on a rail under PD with a spline feed-forward:
    m q'' = ff(t) + kp (r - q) + kd (r' - q'). With one polynomial piece (n_ctrl = degree + 1) the loop's
    solution is exp(M t) of the loop augmented with the input's monomials (exact); the NLP's states and its
    gPC variance of q(t_f) match it."""
    d = {
        "name": "slider", "robot": {"urdf": str(DATA / "slider.urdf")}, "formulation": "closed_loop", "mode": "uncertain",
        "uncertainty": {"parameters": [{"name": "m", "kind": "payload", "frame": "carriage", "distribution": {"type": "uniform", "mean": 1.0, "std": 0.5 / np.sqrt(3)}}]},
        "gpc": {"order": 4, "rule": "roots"},
        "task": {"q0": [0.0], "qf": [1.0], "t_f": 2.0},
        "trajectory": {"degree": 5, "n_ctrl": 6, "n_nodes": 81},
        "objective": {"terms": {"effort": 1.0}},
        "terminal": {"hard_mean": True, "error": "q"},
        "controller": {"law": "pd", "kp": [20.0], "kd": [6.0], "feedforward": "spline"},
        "constraints": {"joint_limits": False, "velocity_limits": False},
    }
    scn = scenario(d)
    res = get_formulation("closed_loop").run(scn)[1]
    plan, states = res.plan, res.states
    kp, kd = 20.0, 6.0
    t_f = plan.t_f
    tt = np.linspace(0.0, t_f, 40)
    ctrl = plan.controller
    force = kp * plan.evaluate(tt)[:, 0] + kd * plan.evaluate(tt, 1)[:, 0] + ctrl.feedforward_at(tt, t_f)[:, 0]
    coef = np.polynomial.polynomial.polyfit(tt, force, 5)  # f(t) = sum c_k t^k, exact: a quintic

    def exact(mass: float, t: float) -> np.ndarray:
        """(q, v)(t) of m x'' + kd x' + kp x = f(t), x(0) = x'(0) = 0: expm of the loop with w_k = t^k / k!."""
        n = coef.size
        M = np.zeros((2 + n, 2 + n))
        M[0, 1] = 1.0
        M[1, 0], M[1, 1] = -kp / mass, -kd / mass
        import math

        M[1, 2:] = [coef[k] * math.factorial(k) / mass for k in range(n)]  # f = sum c_k k! w_k
        for k in range(1, n):
            M[2 + k, 2 + k - 1] = 1.0  # w_k' = w_{k-1}
        z0 = np.zeros(2 + n)
        z0[2] = 1.0  # w_0 = 1
        return (scipy.linalg.expm(M * t) @ z0)[:2]

    carriage = 1.0
    for k, theta in enumerate(states.thetas[:, 0]):  # every point's NLP states at the nodes
        want = np.array([exact(carriage + theta, t)[0] for t in states.t])
        np.testing.assert_allclose(states.q[k, :, 0], want, atol=1e-6)
    lo, hi = 1.0 - 0.5, 1.0 + 0.5
    x, w = legendre.leggauss(40)
    m = 0.5 * (hi - lo) * x + 0.5 * (hi + lo)
    q_end = np.array([exact(carriage + mi, t_f)[0] for mi in m])
    mean = 0.5 * np.sum(w * q_end)
    var = 0.5 * np.sum(w * (q_end - mean) ** 2)
    q_mean, q_std = states.mean_std(states.q[:, -1, 0])
    assert float(q_mean) == pytest.approx(1.0, abs=1e-9)  # the hard mean
    assert mean == pytest.approx(1.0, abs=1e-6)
    assert float(q_std) ** 2 == pytest.approx(var, rel=1e-4)


# --------------------------------------------------------------------------- bad input


@pytest.mark.parametrize("edit,key", [
    (lambda d: d.pop("controller"), "controller"),
    (lambda d: d["controller"].update(kp=[1.0]), "controller.kp"),
    (lambda d: d["controller"].update(kd=[[1.0, 2.0]]), "controller.kd"),
    (lambda d: d["controller"].update(kp=[1.0, [2.0]]), "controller.kp"),
    (lambda d: d["controller"].update(optimize_gains=True), "controller.kp_bounds"),
    (lambda d: d["controller"].update(gain_points=3), "controller.gain_points"),
    (lambda d: d["controller"].update(optimize_gains=True, kp_bounds={"lower": 0, "upper": 10}, kd_bounds={"lower": 0, "upper": 100}), "controller.kp"),
    (lambda d: d["controller"].update(law="computed_torque"), "controller.feedforward"),
    (lambda d: d["controller"].update(kp=[float("nan"), 1.0]), "controller.kp"),
    (lambda d: d.update(formulation="forward"), "controller"),
    (lambda d: (d.pop("controller"), d.update(formulation="forward"), d["objective"]["terms"].update(tracking=1.0)), "objective.terms.tracking"),
])
def test_bad_controller_configs_are_refused_by_key(edit, key: str) -> None:
    d = planar()
    edit(d)
    with pytest.raises(ConfigError) as exc:
        scenario(d)
    assert exc.value.path.startswith(key), (exc.value.path, str(exc.value))


def test_computed_torque_needs_every_joint_actuated() -> None:
    d = {
        "name": "dp", "robot": {"urdf": "double_pendulum"}, "formulation": "closed_loop", "mode": "deterministic",
        "hybrid": {"actuated": ["joint1"]}, "task": {"q0": [0, 0], "qf": [0.5, 0], "t_f": 2.0},
        "objective": {"terms": {"effort": 1.0}},
        "controller": {"law": "computed_torque", "kp": [[1.0, 0.0]], "kd": [[1.0, 0.0]], "feedforward": "zero"},
    }
    with pytest.raises(ConfigError, match="every joint actuated"):
        scenario(d)
    d["controller"] = {"law": "pd", "kp": [1.0], "kd": [1.0]}  # a diagonal gain on the actuated joint: fine
    assert scenario(d).controller.kp.shape == (1, 2)


@pytest.mark.slow
def test_continuation_in_the_spread_solves_the_declared_problem_from_a_narrower_one() -> None:
    """solver.continuation: the stage's robots sit at the fraction of the declared spread, and the declared
    problem is then solved from the stage's solution (a converged plan that meets the variance bound)."""
    import io

    d = planar(feedforward="nominal")
    d["terminal"]["variance_max"] = 2e-3
    d["solver"] = {"continuation": [0.5]}
    scn = scenario(d)
    half, full = build_closed_loop(scn, 0.5), build_closed_loop(scn)
    nominal = scn.inertia.nominal
    np.testing.assert_allclose(half.thetas, nominal + 0.5 * (full.thetas - nominal))
    log = io.StringIO()
    res = get_formulation("closed_loop").run(scn, progress=log)[1]
    assert log.getvalue().count("IPOPT: Solve_Succeeded") == 2 and "initial_guess (t_f0 = 1.500 s), spread 0.5" in log.getvalue()
    assert res.states.mean_std(res.states.q[:, -1])[1] @ res.states.mean_std(res.states.q[:, -1])[1] <= 2e-3 * (1 + 1e-4)
