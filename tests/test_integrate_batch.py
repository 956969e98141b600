"""The batched replays of the Monte Carlo validation (:mod:`chaosplan.integrate_batch`) against the adaptive ones.

* every law's batched torque (:meth:`chaosplan.laws.Law.torque_batch`, ``torque_rows``) is its per-robot torque;
* a batch of robots integrated with DOP853's steps on the grid (closed loop: every law and feed-forward,
  piecewise-linear gains, joint effects; forward plans) lands within the validation's check tolerance of each
  robot's adaptive DOP853 replay (``solve_ivp``) at 1e-10 and of one at 1e-13, nearer the latter than the
  former is; its torques and accelerations are the adaptive replay's;
* a robot's batched trajectory does not depend on which robots share its batch beyond the integration's error;
* a step that fails DOP853's acceptance test is halved, and a robot whose steps still fail is replayed adaptively;
* ``validate_run``: the batched and the adaptive integrator give the same verdicts and statistics within
  the tolerance; a failed check falls back to the adaptive replay (the report is then the adaptive one, bit for bit);
  the forked processes give the serial report bit for bit.

No test here times anything.
"""

from __future__ import annotations

import os
import threading
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import chaosplan.integrate_batch as ib
import chaosplan.validation as validation
from chaosplan.compiled import compiler
from chaosplan.config import parse_config
from chaosplan.plan import Plan
from chaosplan.replay import closed_loop_replayer, forward_replayer
from chaosplan.run_writer import write_outputs
from chaosplan.runner import run_scenario
from chaosplan.scenario import build_scenario

REPO = Path(__file__).resolve().parents[1]
CONFIGS = REPO / "configs"
RTOL = ATOL = 1e-10
BATCH_CHECK_FACTOR = validation.BATCH_CHECK_FACTOR  # what validate_run accepts

from test_closed_loop import LAW_CASES, law_case, planar, ur5  # noqa: E402  (the closed-loop transfers of those tests)


def _scenario(d: dict[str, Any]) -> Any:
    return build_scenario(parse_config(d), CONFIGS)


def _guess_plan(scn: Any, seed: int = 1) -> Plan:
    """A closed-loop plan to replay, no NLP built: a reference from q0 to qf (control points evenly between them,
    three held at each end: it starts and stops at rest), the config's gains, a random spline feed-forward."""
    n_ctrl, nv = scn.spline.n_ctrl, scn.robot.model.nv
    w = np.clip((np.arange(n_ctrl) - 2) / max(n_ctrl - 5, 1), 0.0, 1.0)[:, None]
    P = (1 - w) * np.asarray(scn.q0)[None] + w * np.asarray(scn.qf)[None]
    spec = scn.controller
    ff = np.random.default_rng(seed).normal(size=(n_ctrl, spec.actuated.size)) if spec.feedforward else None
    ctrl = spec.controller(list(scn.robot.joint_names), feedforward=ff, degree=scn.spline.degree)
    return Plan("closed_loop", "uncertain", "q", list(scn.robot.joint_names), scn.spline.degree, P, scn.t_f_initial, "test",
                controller=ctrl, q0=np.asarray(scn.q0, dtype=float), v0=np.asarray(scn.v0, dtype=float))


def _robots(scn: Any, n: int, seed: int = 0) -> list[tuple[Any, Any]]:
    thetas = scn.inertia.draw(n, np.random.default_rng(seed))
    return [scn.inertia.robot_at(th) for th in thetas]


def _scaled(batched: np.ndarray, adaptive: np.ndarray) -> float:
    return float(np.max(np.abs(batched - adaptive) / (ATOL + RTOL * np.abs(adaptive))))


def _compare(replayer: Any, robots: list[tuple[Any, Any]], loose: float = BATCH_CHECK_FACTOR, kernel: bool = False,
             dynamics: str = "pinocchio") -> Any:
    """The batch against each robot's adaptive replay at 1e-10 (within ``loose`` tolerances) and at 1e-13: the
    batched states are the nearer to the latter, and within ``BATCH_CHECK_FACTOR`` tolerances of it. ``kernel``: the
    batch asks for its compiled kernel (chaosplan.batch_kernel); ``dynamics``: what must have computed it."""
    out = replayer.replay_batch(robots, kernel=kernel)
    assert out.dynamics == dynamics
    assert out.adaptive == [] and len(out.draws) == len(robots)
    for (model, effects), b in zip(robots, out.draws):
        a = replayer.replay(model, effects)
        assert _scaled(b.q, a.q) < loose and _scaled(b.v, a.v) < loose
        tol = 1e-6 * loose / BATCH_CHECK_FACTOR  # the torques and accelerations of states that differ by that much
        np.testing.assert_allclose(b.tau, a.tau, rtol=tol, atol=tol)
        if a.a is not None:
            np.testing.assert_allclose(b.a, a.a, rtol=tol, atol=tol)
        assert b.n_rhs > 0
        tighter = replayer.tight(model, effects)
        assert _scaled(b.q, tighter.q) < BATCH_CHECK_FACTOR and _scaled(b.v, tighter.v) < BATCH_CHECK_FACTOR
        err_batch, err_adaptive = np.max(np.abs(b.v - tighter.v)), np.max(np.abs(a.v - tighter.v))
        assert err_batch <= max(err_adaptive, 1e-11), (err_batch, err_adaptive)
    return out


class _WithTight:
    """A replayer and its twin at a 1000 times tighter tolerance (``tight``)."""

    def __init__(self, factory: Any, scn: Any, plan: Plan, t: np.ndarray) -> None:
        self.base = factory(scn, plan, t, RTOL, ATOL)
        self.tight = factory(scn, plan, t, 1e-13, 1e-13).replay
        self.replay, self.replay_batch = self.base.replay, self.base.replay_batch


# --------------------------------------------------------------------------- the laws


@pytest.mark.parametrize("robot", ["planar", "ur5"])
@pytest.mark.parametrize("law,feedforward", LAW_CASES)
def test_batched_law_torque_is_the_per_robot_torque(robot: str, law: str, feedforward: str) -> None:
    _, nominal, nom, ctrl, nv = law_case(robot, law, feedforward)
    rng = np.random.default_rng(2)
    Q, V = rng.normal(size=(5, nv)), rng.normal(size=(5, nv))
    ref = tuple(rng.normal(size=nv) for _ in range(3))
    ff, kp, kd = rng.normal(size=nv), 10 * rng.normal(size=(nv, nv)), rng.normal(size=(nv, nv))
    each = np.stack([ctrl.torque(q, v, ref, ff, kp, kd, nom) for q, v in zip(Q, V)])
    np.testing.assert_allclose(ctrl.torque_batch(Q, V, ref, ff, kp, kd, nom), each, rtol=1e-12, atol=1e-10)
    whole = ff + (pin_rnea_rows(nominal, ref) if ctrl.nominal_feedforward else 0.0)
    rows = np.stack(list(ctrl.torque_rows(Q, V, ref, whole, kp, kd, nom)))
    np.testing.assert_allclose(rows, each, rtol=1e-12, atol=1e-10)
    zero = np.stack(list(ctrl.torque_rows(Q, V, ref, np.zeros(nv), kp, kd, nom)))  # the no-copy path of a zero feed-forward
    np.testing.assert_allclose(zero, each - whole, rtol=1e-12, atol=1e-10)


def pin_rnea_rows(nominal: Any, ref: tuple[np.ndarray, ...]) -> np.ndarray:
    import pinocchio as pin

    return pin.rnea(nominal, nominal.createData(), *ref)


# --------------------------------------------------------------------------- closed loop


#: The batch kernel where this machine compiles it (else CasADi's virtual machine runs it)
KERNEL = "casadi compiled" if compiler() is not None else "casadi virtual machine"


@pytest.mark.parametrize("kernel", [False, True])
@pytest.mark.parametrize("law,feedforward,gain_points", [("pd", "nominal", 1), ("pd", "spline", 3), ("computed_torque", "zero", 1)])
def test_closed_loop_batch_matches_the_adaptive_replay(law: str, feedforward: str, gain_points: int, kernel: bool) -> None:
    extra = {} if gain_points == 1 else {"optimize_gains": True, "gain_points": gain_points,
                                          "kp_bounds": {"lower": 0, "upper": 400}, "kd_bounds": {"lower": 0, "upper": 40}}
    scn = _scenario(planar(law=law, feedforward=feedforward, kp=[30, 30], kd=[8, 8], **extra))
    plan = _guess_plan(scn)
    ctrl = plan.controller
    if gain_points > 1:  # gains that change in time: piecewise linear, kinks at the gain points (steps end there)
        ctrl.kp = ctrl.kp * np.array([1.0, 2.0, 0.5])[:, None, None]
        ctrl.kd = ctrl.kd * np.array([1.0, 1.5, 0.7])[:, None, None]
    t = np.linspace(0.0, plan.t_f, 151)
    _compare(_WithTight(closed_loop_replayer, scn, plan, t), _robots(scn, 5), kernel=kernel,
             dynamics=KERNEL if kernel else "pinocchio")


@pytest.mark.parametrize("kernel", [False, True])
def test_ur5_computed_torque_batch_matches_the_adaptive_replay(kernel: bool) -> None:
    scn = _scenario(ur5(law="computed_torque", feedforward="zero", kp=[100] * 6, kd=[20] * 6))
    plan = _guess_plan(scn)
    t = np.linspace(0.0, plan.t_f, 201)
    _compare(_WithTight(closed_loop_replayer, scn, plan, t), _robots(scn, 4), kernel=kernel,
             dynamics=KERNEL if kernel else "pinocchio")


def test_closed_loop_batch_with_joint_effects_matches_the_adaptive_replay() -> None:
    """Friction, actuator gains, start offsets and encoder offsets: each robot's own, in the batch as alone."""
    d = planar(law="pd", feedforward="nominal", kp=[40, 40], kd=[8, 8])
    d["uncertainty"]["parameters"] += [
        {"name": "fv", "kind": "joint_friction", "joint": "joint1", "component": "viscous", "distribution": {"type": "uniform", "mean": 0.3, "std": 0.1}},
        {"name": "fc", "kind": "joint_friction", "joint": "joint2", "component": "coulomb", "distribution": {"type": "uniform", "mean": 0.5, "std": 0.2}},
        {"name": "s", "kind": "initial_state", "joint": "joint1", "component": "q", "distribution": {"type": "normal", "mean": 0.0, "std": 0.01}},
        {"name": "e", "kind": "sensor_bias", "joint": "joint2", "distribution": {"type": "normal", "mean": 0.0, "std": 0.01}},
    ]
    scn = _scenario(d)
    plan = _guess_plan(scn)
    t = np.linspace(0.0, plan.t_f, 121)
    robots = _robots(scn, 4, seed=3)
    assert all(e is not None for _, e in robots)
    # Coulomb friction's tanh (smoothing 0.05 rad/s) is stiff near rest: the adaptive replay at 1e-10 is 4e-8 off there,
    # the batched one (its grid steps halved where they fail the test) 3e-11; the loose comparison allows for that
    _compare(_WithTight(closed_loop_replayer, scn, plan, t), robots, loose=1e4)
    # the effects are not the batch kernel's: asked for it, the batch runs on Pinocchio all the same
    _compare(_WithTight(closed_loop_replayer, scn, plan, t), robots, loose=1e4, kernel=True, dynamics="pinocchio")


@pytest.mark.parametrize("robot,law,feedforward", [("ur5", "computed_torque", "zero"), ("planar", "pd", "nominal"),
                                                   ("planar", "computed_torque", "spline")])
def test_batch_kernel_is_the_law_and_pin_aba(robot: str, law: str, feedforward: str) -> None:
    """The kernel's torques are the law's (Controller.torque, Pinocchio's pin.rnea for computed torque) and its
    accelerations pin.aba's, robot by robot, for a family differing in inertias and armature; compiled, it gives the
    virtual machine's numbers bit for bit."""
    import pinocchio as pin

    from chaosplan.batch_kernel import BatchKernel, closed_loop_function, kernel, parameters

    scn, nominal, nom, ctrl, nv = law_case(robot, law, feedforward)
    rng = np.random.default_rng(4)
    models = [m for m, _ in _robots(scn, 6, seed=2)]
    models[1].armature = rng.uniform(0.0, 0.5, nv)  # armature is each robot's too
    P, arm = parameters(models)
    X = rng.normal(size=(len(models), 2 * nv))
    q_r, v_r, a_r = (rng.normal(size=nv) for _ in range(3))
    ff, kp, kd = rng.normal(size=nv), 10 * rng.normal(size=(nv, nv)), rng.normal(size=(nv, nv))
    vm = BatchKernel(closed_loop_function(ctrl, scn.inertia.model, nominal))
    fn = kernel(closed_loop_function(ctrl, scn.inertia.model, nominal), build=True)
    dX, tau = fn(X, P, arm, np.concatenate([q_r, v_r, a_r]), ff, kp, kd)
    for i, m in enumerate(models):
        q, v = X[i, :nv], X[i, nv:]
        want = ctrl.law_class.torque(q, v, (q_r, v_r, a_r), ff, kp, kd, ctrl.actuated, nom)  # ff: the whole feed-forward
        np.testing.assert_allclose(tau[i], want, rtol=1e-12, atol=1e-10)
        np.testing.assert_allclose(dX[i, :nv], v, rtol=0, atol=0)
        np.testing.assert_allclose(dX[i, nv:], pin.aba(m, m.createData(), q, v, want), rtol=1e-11, atol=1e-9)
    dX_vm, tau_vm = vm(X, P, arm, np.concatenate([q_r, v_r, a_r]), ff, kp, kd)
    assert np.array_equal(dX, dX_vm) and np.array_equal(tau, tau_vm)


def test_a_batch_of_other_kinematics_falls_back_to_pinocchio() -> None:
    """A robot whose joint sits elsewhere is not the kernel's: the check at the start finds it, and the batch runs on
    Pinocchio, with the numbers of a batch that never asked for the kernel."""
    scn = _scenario(planar(law="pd", feedforward="nominal", kp=[30, 30], kd=[8, 8]))
    plan = _guess_plan(scn)
    rep = closed_loop_replayer(scn, plan, np.linspace(0.0, plan.t_f, 101), RTOL, ATOL)
    robots = _robots(scn, 3)
    moved = robots[1][0].copy()
    moved.jointPlacements[2].translation = moved.jointPlacements[2].translation + np.array([0.05, 0.0, 0.0])
    robots[1] = (moved, None)
    asked = rep.replay_batch(robots, kernel=True)
    plain = rep.replay_batch(robots)
    assert asked.dynamics == plain.dynamics == "pinocchio"
    for a, b in zip(asked.draws, plain.draws):
        assert np.array_equal(a.q, b.q) and np.array_equal(a.tau, b.tau)
    assert rep.replay_batch(robots[:1] + robots[2:], kernel=True).dynamics == KERNEL


def test_a_compiler_that_fails_leaves_the_batch_to_pinocchio(monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture,
                                                             tmp_path: Path) -> None:
    """The validation never asked for a compiled kernel: a compiler that fails (here: one that is not a compiler) is
    a note, and the batches run on Pinocchio with its numbers."""
    monkeypatch.setenv("CHAOSPLAN_CACHE", str(tmp_path / "kernels"))  # an empty cache: the kernel must be built
    monkeypatch.setenv("CC", "false")  # exits 1 for any input
    scn = _scenario(planar(law="pd", feedforward="nominal", kp=[30, 30], kd=[8, 8]))
    plan = _guess_plan(scn)
    rep = closed_loop_replayer(scn, plan, np.linspace(0.0, plan.t_f, 101), RTOL, ATOL)
    robots = _robots(scn, 3)
    asked = rep.replay_batch(robots, kernel=True)
    assert asked.dynamics == "pinocchio"
    assert "the batch kernel did not compile" in capsys.readouterr().err
    plain = rep.replay_batch(robots)
    for a, b in zip(asked.draws, plain.draws):
        assert np.array_equal(a.q, b.q) and np.array_equal(a.tau, b.tau)


def test_a_robots_batched_trajectory_does_not_depend_on_its_batch() -> None:
    scn = _scenario(planar(law="pd", feedforward="nominal", kp=[30, 30], kd=[8, 8]))
    plan = _guess_plan(scn)
    rep = closed_loop_replayer(scn, plan, np.linspace(0.0, plan.t_f, 201), RTOL, ATOL)
    robots = _robots(scn, 6)
    batch = rep.replay_batch(robots)
    alone = rep.replay_batch(robots[2:3])
    others = rep.replay_batch(robots[2:5])
    # a step one robot fails is halved for its whole batch: the steps differ, each robot's accuracy does not
    assert batch.n_halved >= others.n_halved >= alone.n_halved
    np.testing.assert_allclose(batch.draws[2].q, alone.draws[0].q, rtol=0, atol=1e-11)
    np.testing.assert_allclose(batch.draws[2].v, others.draws[0].v, rtol=0, atol=1e-10)


def test_steps_failing_the_acceptance_test_are_halved_and_then_replayed_adaptively(monkeypatch: pytest.MonkeyPatch) -> None:
    """A coarse grid (11 times) and a tight tolerance: the grid steps fail DOP853's test and are halved until they
    pass; with no halving allowed the robots are replayed adaptively instead (their replays are then the adaptive ones)."""
    scn = _scenario(planar(law="pd", feedforward="nominal", kp=[30, 30], kd=[8, 8]))
    plan = _guess_plan(scn)
    t = np.linspace(0.0, plan.t_f, 11)
    robots = _robots(scn, 3)
    rep = closed_loop_replayer(scn, plan, t, 1e-12, 1e-12)
    out = rep.replay_batch(robots)
    assert out.n_halved > 0 and out.adaptive == []
    for (model, effects), b in zip(robots, out.draws):
        a = rep.replay(model, effects)
        assert np.max(np.abs(b.v - a.v)) < 1e-9
    monkeypatch.setattr(ib, "MAX_HALVINGS", 0)
    out = rep.replay_batch(robots)
    assert out.adaptive == [0, 1, 2]
    for (model, effects), b in zip(robots, out.draws):
        np.testing.assert_array_equal(b.v, rep.replay(model, effects).v)


# --------------------------------------------------------------------------- forward plans


@pytest.mark.parametrize("kernel", [False, True])
def test_forward_batch_matches_the_adaptive_replay(kernel: bool) -> None:
    d = yaml_config("pick_place_forward_effort.yaml")
    scn = _scenario(d)
    rng = np.random.default_rng(4)
    n_ctrl, nv = int(d["trajectory"]["n_ctrl"]), scn.robot.model.nv
    # a torque plan near gravity compensation at the start, with a smooth spread
    P = 2.0 * rng.normal(size=(n_ctrl, nv))
    plan = Plan(formulation="forward", mode="deterministic", quantity="tau", joint_names=list(scn.robot.joint_names),
                degree=int(d["trajectory"].get("degree", 5)), control_points=P, t_f=scn.t_f_initial, robot="test",
                q0=np.asarray(scn.q0), v0=np.asarray(scn.v0))
    t = np.linspace(0.0, plan.t_f, 121)
    _compare(_WithTight(forward_replayer, scn, plan, t), _robots(scn, 4), kernel=kernel, dynamics=KERNEL if kernel else "pinocchio")


def _hybrid_case(friction: bool = False) -> tuple[Any, Plan]:
    """The double pendulum's hybrid config (joint 1 driven, link-2 mass uncertain) and a pumping plan, no NLP built;
    ``friction``: viscous friction on the passive joint 2, each robot's own (joint effects)."""
    d = yaml_config("double_pendulum_hybrid_power.yaml")
    d["solver"].pop("warm_start")
    if friction:
        d["uncertainty"]["parameters"].append({"name": "fv", "kind": "joint_friction", "joint": "joint2", "component": "viscous",
                                               "distribution": {"type": "uniform", "mean": 0.05, "std": 0.02}})
        d["gpc"].update(order=2, n_points=9, quadrature_points=9)  # a tensor grid of two parameters
    scn = _scenario(d)
    n_ctrl = scn.spline.n_ctrl
    s = np.linspace(0.0, 1.0, n_ctrl)[:, None]
    P = -np.pi * (1.0 - s) + 0.8 * np.sin(3 * np.pi * s) * np.sin(np.pi * s)  # joint 1 from -pi to 0, pumping
    plan = Plan("hybrid", "uncertain", "q", list(scn.robot.joint_names), scn.spline.degree, P, 4.0, "test",
                q0=np.asarray(scn.q0, dtype=float), v0=np.asarray(scn.v0, dtype=float), driven_joints=["joint1"])
    return scn, plan


@pytest.mark.parametrize("kernel", [False, True])
def test_hybrid_batch_matches_the_adaptive_replay(kernel: bool) -> None:
    from chaosplan.replay import hybrid_replayer

    scn, plan = _hybrid_case()
    t = np.linspace(0.0, plan.t_f, 161)
    _compare(_WithTight(hybrid_replayer, scn, plan, t), _robots(scn, 5), kernel=kernel, dynamics=KERNEL if kernel else "pinocchio")


def test_hybrid_batch_with_joint_effects_matches_the_adaptive_replay() -> None:
    """Friction on the passive joint is each robot's (its effects): not the kernel's, so Pinocchio even when asked."""
    from chaosplan.replay import hybrid_replayer

    scn, plan = _hybrid_case(friction=True)
    robots = _robots(scn, 4, seed=5)
    assert all(e is not None for _, e in robots)
    t = np.linspace(0.0, plan.t_f, 161)
    _compare(_WithTight(hybrid_replayer, scn, plan, t), robots, kernel=True, dynamics="pinocchio")


def test_hybrid_kernel_is_crba_and_nle() -> None:
    """The hybrid kernel's unactuated accelerations solve M_uu a_u = tau_u - h_u - M_ua a_a with pin.crba and
    pin.nonLinearEffects, its torques are pin.rnea's; compiled, the virtual machine's numbers bit for bit."""
    import pinocchio as pin

    from chaosplan.batch_kernel import BatchKernel, hybrid_function, kernel, parameters

    scn, _ = _hybrid_case()
    models = [m for m, _ in _robots(scn, 4, seed=7)]
    models[2].armature = np.array([0.1, 0.05])
    passive = (np.array([2.0]), np.array([0.3]), np.array([0.1]))  # a spring and a damper on joint 2
    fn = hybrid_function(scn.inertia.model, [0], [1], passive)
    rng = np.random.default_rng(9)
    Y, qa, va, aa = rng.normal(size=(4, 2)), rng.normal(size=1), rng.normal(size=1), rng.normal(size=1)
    P, arm = parameters(models)
    dY, out = kernel(fn, build=True)(Y, P, arm, qa, va, aa)
    dY_vm, out_vm = BatchKernel(fn)(Y, P, arm, qa, va, aa)
    assert np.array_equal(dY, dY_vm) and np.array_equal(out, out_vm)
    for i, m in enumerate(models):
        d = m.createData()
        q, v = np.array([qa[0], Y[i, 0]]), np.array([va[0], Y[i, 1]])
        M = pin.crba(m, d, q)
        M = np.triu(M) + np.triu(M, 1).T
        h = pin.nonLinearEffects(m, d, q, v)
        a_u = (-2.0 * (Y[i, 0] - 0.3) - 0.1 * Y[i, 1] - h[1] - M[1, 0] * aa[0]) / M[1, 1]
        np.testing.assert_allclose(dY[i], [Y[i, 1], a_u], rtol=1e-11, atol=1e-10)
        np.testing.assert_allclose(out[i, :2], pin.rnea(m, d, q, v, np.array([aa[0], a_u])), rtol=1e-11, atol=1e-10)
        np.testing.assert_allclose(out[i, 2], a_u, rtol=1e-11, atol=1e-10)


def test_forward_kernel_is_pin_aba() -> None:
    """The forward plan's kernel: pin.aba of each robot under the instant's torques; compiled, the virtual machine's
    numbers bit for bit."""
    import pinocchio as pin

    from chaosplan.batch_kernel import BatchKernel, forward_function, kernel, parameters

    scn = _scenario(yaml_config("pick_place_forward_effort.yaml"))
    models = [m for m, _ in _robots(scn, 5, seed=6)]
    nv = scn.robot.model.nv
    rng = np.random.default_rng(8)
    X, tau = rng.normal(size=(len(models), 2 * nv)), rng.normal(size=nv)
    P, arm = parameters(models)
    dX, out = kernel(forward_function(scn.inertia.model), build=True)(X, P, arm, tau)
    dX_vm, _ = BatchKernel(forward_function(scn.inertia.model))(X, P, arm, tau)
    assert np.array_equal(dX, dX_vm) and np.array_equal(out, np.broadcast_to(tau, out.shape))
    for i, m in enumerate(models):
        np.testing.assert_array_equal(dX[i, :nv], X[i, nv:])
        np.testing.assert_allclose(dX[i, nv:], pin.aba(m, m.createData(), X[i, :nv], X[i, nv:], tau), rtol=1e-11, atol=1e-9)


def yaml_config(name: str) -> dict[str, Any]:
    import yaml

    return yaml.safe_load((CONFIGS / name).read_text())


# --------------------------------------------------------------------------- validate_run


@pytest.fixture(scope="module")
def closed_loop_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A small closed-loop plan (planar arm, PD with the nominal feed-forward, 21 nodes), solved and written as a run folder."""
    d = planar()
    folder = tmp_path_factory.mktemp("closed_loop")
    write_outputs(run_scenario(_scenario(d)), folder, plots=False, html=False)
    return folder


def _verdicts(rep: Any) -> dict[str, str]:
    c = rep.data["constraints"]
    return {k: e["verdict"] for k, e in {**c["per_draw"], **c["statistical"]}.items()}


def test_validation_batched_and_adaptive_agree(closed_loop_dir: Path) -> None:
    """The same draws, the same seed: verdicts, rates and statistics alike within the replay's tolerance."""
    b = validation.validate_run(closed_loop_dir, 24, seed=5)
    a = validation.validate_run(closed_loop_dir, 24, seed=5, integrator="adaptive")
    assert b.data["replay"]["integrator"] == "batch" and a.data["replay"]["integrator"] == "adaptive"
    rec = b.data["replay"]["batch"]
    assert rec["fell_back"] is None and rec["checked_draws"] and rec["max_scaled_diff"] < validation.BATCH_CHECK_FACTOR
    assert a.data["replay"]["batch"] is None
    assert _verdicts(b) == _verdicts(a)
    assert b.data["summary"] == a.data["summary"]
    np.testing.assert_array_equal(b.arrays["thetas"], a.arrays["thetas"])
    for key in ("mc_q_mean", "mc_q_std", "mc_qdot_mean", "mc_qdot_std", "terminal_error"):
        np.testing.assert_allclose(b.arrays[key], a.arrays[key], rtol=1e-7, atol=1e-8)
    for key in (k for k in a.arrays if k.startswith("margin:")):
        np.testing.assert_allclose(b.arrays[key], a.arrays[key], rtol=1e-7, atol=1e-7)


def test_a_batched_chunk_moves_the_progress_bar_once(closed_loop_dir: Path) -> None:
    """Its draws end together: the bar's first line counts the first chunk (32 of 40 draws), not one draw at the
    chunk's time (which gave a first ETA of minutes for a validation of seconds)."""
    import io

    out = io.StringIO()
    validation.validate_run(closed_loop_dir, 40, seed=2, progress=out)
    lines = [line for line in out.getvalue().splitlines() if "ms/draw" in line]
    assert lines and " 32/40 " in lines[0], lines


def test_validation_falls_back_to_the_adaptive_replay_when_a_check_fails(closed_loop_dir: Path,
                                                                          monkeypatch: pytest.MonkeyPatch) -> None:
    a = validation.validate_run(closed_loop_dir, 16, seed=6, integrator="adaptive")
    monkeypatch.setattr(validation, "BATCH_CHECK_FACTOR", 0.0)  # no difference at all accepted: the check fails
    b = validation.validate_run(closed_loop_dir, 16, seed=6)
    assert b.data["replay"]["integrator"] == "adaptive"
    assert "differs from its adaptive replay" in b.data["replay"]["batch"]["fell_back"]
    for key in a.arrays:
        np.testing.assert_array_equal(a.arrays[key], b.arrays[key])


@pytest.mark.parametrize("thread", [False, True], ids=["as_it_is", "with_a_thread"])
def test_forked_processes_give_the_serial_report(closed_loop_dir: Path, thread: bool) -> None:
    """The processes give the serial report bit for bit: forked where this process has no other thread, from a fork
    server where it has one (here one waiting on an event, as an idle Dask offload thread does)."""
    serial = validation.validate_run(closed_loop_dir, 16, seed=7, chunk_size=4)  # 4 chunks (the default: one of 16)
    stop = threading.Event()
    waiter = threading.Thread(target=stop.wait, daemon=True)
    if thread:
        waiter.start()
    try:
        alone = threading.active_count() == 1
        forked = validation.validate_run(closed_loop_dir, 16, seed=7, jobs=2, chunk_size=4)
    finally:
        stop.set()
    assert forked.data["engine"]["kind"] == "processes" and forked.data["engine"]["n_workers"] == 2
    assert forked.data["engine"]["description"].endswith("forked" if alone else "from a fork server")
    for key in serial.arrays:
        np.testing.assert_array_equal(serial.arrays[key], forked.arrays[key])
    assert serial.data["replay"]["batch"]["checks"] == forked.data["replay"]["batch"]["checks"]
    # the kernel where this process compiles it; without a compiler the validation keeps to Pinocchio
    expected = ["casadi compiled" if compiler() is not None else "pinocchio"]
    assert serial.data["replay"]["batch"]["dynamics"] == forked.data["replay"]["batch"]["dynamics"] == expected


def _exit_on_two(shared: object, item: int) -> int:
    if item == 2:
        os._exit(3)  # a process that dies (a crash, the kernel's OOM killer)
    return item


def test_a_process_that_dies_fails_the_validation_instead_of_hanging() -> None:
    """multiprocessing.Pool waited for a dead process's chunk forever; the engine raises, naming what to do."""
    from chaosplan.errors import ChaosplanError

    with pytest.raises(ChaosplanError, match="a validation process ended before its chunk was done.*--jobs 1"):
        list(validation.ProcessEngine(2).map(_exit_on_two, list(range(6))))


def test_bad_integrator_and_jobs_are_refused(closed_loop_dir: Path) -> None:
    from chaosplan.errors import ChaosplanError

    with pytest.raises(ChaosplanError, match="integrator must be one of batch, adaptive"):
        validation.validate_run(closed_loop_dir, 12, integrator="rk4")
    with pytest.raises(ChaosplanError, match="jobs must be an integer >= 1"):
        validation.validate_run(closed_loop_dir, 12, jobs=0)
    assert validation.auto_jobs(1, True) == 1 and validation.auto_jobs(10, False) == 1
    assert validation.check_every(63, 8) == 8 and validation.check_every(5, 8) == 1 and validation.check_every(5, 0) == 0
