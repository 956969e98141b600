"""The joint effects (friction, armature, actuators, the start, external wrenches) checked by independent means.

* The CasADi dynamics with the effects (:mod:`chaosplan.dynamics.effects`, what the NLPs evaluate) against the
  numeric ones (:class:`chaosplan.uncertainty.effects.JointEffects` on Pinocchio: ``pin.aba``, ``pin.rnea``,
  ``pin.getFrameJacobian``).
* Both against MuJoCo, a different engine with its own models of the same effects (joint ``damping``,
  ``frictionloss``, ``armature``, affine actuators, ``mj_applyFT``, ``qpos``/``qvel``): inverse dynamics by
  ``mj_inverse``, replays of a torque plan by MuJoCo's RK4 beside :func:`chaosplan.integrate.replay_forward`.
* Closed forms: a carriage with viscous friction coasting to rest, a pendulum started off its rest.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from chaosplan.dynamics.casadi_model import CasadiDynamics
from chaosplan.dynamics.effects import EffectDynamics
from chaosplan.errors import ConfigError, DistributionError
from chaosplan.integrate import replay_forward
from chaosplan.plan import Plan
from chaosplan.robot import load_robot
from chaosplan.uncertainty import UncertainInertia, parameter_from_dict
from chaosplan.uncertainty.effects import JointEffects, Wrench

mujoco = pytest.importorskip("mujoco")
from mujoco_bridge import to_mujoco  # noqa: E402  (after the skip: it imports mujoco)

DATA = Path(__file__).parent / "data"


def U(lo: float, hi: float) -> dict:
    return {"type": "uniform", "low": lo, "high": hi}


@pytest.fixture(scope="module")
def ur5() -> pin.Model:
    return load_robot("erd:ur5").model


def _effects(model: pin.Model, rng: np.random.Generator, frame: str = "tool0") -> JointEffects:
    """Random effects of every kind: friction, armature, gains, biases, two wrenches (world and local axes)."""
    nv, fid = model.nv, model.getFrameId(frame)
    eff = JointEffects.neutral(nv, np.full(nv, 0.05), [Wrench(fid, True), Wrench(fid, False)])
    eff.viscous[:], eff.coulomb[:] = rng.uniform(0.2, 2.0, nv), rng.uniform(0.1, 1.0, nv)
    eff.armature_delta[:] = rng.uniform(0.01, 0.1, nv)
    eff.gain[:], eff.bias[:] = rng.uniform(0.9, 1.1, nv), rng.uniform(-0.5, 0.5, nv)
    for w in eff.wrenches.values():
        w[:] = rng.uniform(-3, 3, 6)
    return eff


def _with_armature(model: pin.Model, eff: JointEffects) -> pin.Model:
    out = model.copy()
    out.armature = np.asarray(model.armature) + eff.armature_delta
    return out


def _mujoco_external(mj, d, model: pin.Model, q: np.ndarray, eff: JointEffects, bodies: dict) -> np.ndarray:
    """The wrenches' generalized force by MuJoCo's own Jacobians (``mj_applyFT`` at the frame's origin)."""
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    out = np.zeros(model.nv)
    for slot, w in eff.wrenches.items():
        oMf = data.oMf[slot.frame_id]
        R = np.eye(3) if slot.world else oMf.rotation
        mujoco.mj_applyFT(mj, d, R @ w[:3], R @ w[3:], oMf.translation.copy(), bodies[model.frames[slot.frame_id].parentJoint], out)
    return out


# --------------------------------------------------------------------------- CasADi against Pinocchio
def test_the_nlps_dynamics_with_effects_equal_pinocchios(ur5) -> None:
    """ABA, RNEA, CRBA + NLE and the effect regressor with every effect, on the UR5 with a payload, to 1e-12."""
    ps = [parameter_from_dict(d, f"p[{i}]", "tool0") for i, d in enumerate([
        {"name": "m", "kind": "payload", "distribution": U(0.5, 1.5)},
        {"name": "b", "kind": "joint_friction", "joint": "shoulder_lift_joint", "component": "viscous", "distribution": U(0.5, 1.5)},
        {"name": "c", "kind": "joint_friction", "joint": "elbow_joint", "component": "coulomb", "smoothing": 0.1, "distribution": U(0.5, 1.5)},
        {"name": "a", "kind": "armature", "joint": "elbow_joint", "distribution": U(0.0, 0.2)},
        {"name": "k", "kind": "actuator", "joint": "wrist_1_joint", "component": "gain", "distribution": U(0.9, 1.1)},
        {"name": "beta", "kind": "actuator", "joint": "shoulder_pan_joint", "component": "bias", "distribution": U(-1, 1)},
        {"name": "f", "kind": "external_wrench", "component": "force", "axis": [1, 2, 3], "distribution": U(-2, 2)},
        {"name": "n", "kind": "external_wrench", "component": "torque", "axis": "y", "reference": "local", "distribution": U(-2, 2)},
        {"name": "f2", "kind": "external_wrench", "frame": "wrist_2_link", "component": "force", "axis": "x", "distribution": U(-2, 2)},
    ])]
    ui = UncertainInertia(ur5, ps)
    theta = np.array([1.2, 0.7, 1.3, 0.15, 1.05, 0.3, 1.5, -1.1, 0.9])
    model, eff = ui.robot_at(theta)
    assert eff is not None and ui.layout is not None
    data = model.createData()
    dyn = EffectDynamics(CasadiDynamics(ur5), ui.layout)
    p = ui.point_parameters_at(theta)[0]
    n_pi = dyn.base.n_params
    rng = np.random.default_rng(1)
    for _ in range(4):
        q, v, a, tau = pin.randomConfiguration(ur5), rng.normal(size=6), rng.normal(size=6), rng.normal(size=6)
        np.testing.assert_allclose(np.array(dyn.aba(q, v, tau, p)).ravel(), pin.aba(model, data, q, v, eff.applied(model, data, q, v, tau)), atol=1e-11)
        required = eff.required(model, data, q, v, a)
        np.testing.assert_allclose(np.array(dyn.rnea(q, v, a, p)).ravel(), required, atol=1e-11)
        M, h = np.array(dyn.crba(q, p)), np.array(dyn.nle(q, v, p)).ravel()
        np.testing.assert_allclose(M @ a + h, required, atol=1e-11)
        lin = np.array(dyn.base.regressor(q, v, a)) @ p[:n_pi] + ur5.armature * a + np.array(dyn.effect_regressor(q, v, a)) @ p[n_pi:]
        np.testing.assert_allclose(lin, required, atol=1e-11)


# --------------------------------------------------------------------------- against MuJoCo
def test_inverse_dynamics_with_friction_armature_and_wrenches_equal_mujocos(ur5) -> None:
    """``JointEffects.required`` (what the motors deliver) against ``mj_inverse`` minus MuJoCo's J^T w."""
    rng = np.random.default_rng(2)
    eff = _effects(ur5, rng)
    eff.coulomb[:] = 0.0  # MuJoCo's dry friction is a constraint, not an inverse-dynamics term: the replay test covers it
    model = _with_armature(ur5, eff)
    mj, bodies = to_mujoco(ur5, damping=eff.viscous, armature=eff.armature_delta)
    d = mujoco.MjData(mj)
    for _ in range(5):
        q, v, a = pin.randomConfiguration(ur5), rng.normal(size=6), rng.normal(size=6)
        d.qpos[:], d.qvel[:], d.qacc[:] = q, v, a
        mujoco.mj_inverse(mj, d)
        theirs = d.qfrc_inverse - _mujoco_external(mj, d, ur5, q, eff, bodies)
        np.testing.assert_allclose(eff.required(model, model.createData(), q, v, a), theirs, atol=1e-10)


def _torque_plan(model: pin.Model, t_f: float, rng: np.random.Generator) -> Plan:
    """A smooth torque plan: gravity at the start pose plus a random spline of a few N m."""
    nv = model.nv
    P = rng.uniform(-3, 3, (6, nv)) + pin.computeGeneralizedGravity(model, model.createData(), pin.neutral(model))
    return Plan("forward", "deterministic", "tau", [str(n) for n in list(model.names)[1:]], 3, P, t_f, "test")


def _mujoco_replay(mj, model: pin.Model, plan: Plan, q0, v0, eff: JointEffects, bodies: dict, t_end: float) -> tuple[np.ndarray, np.ndarray]:
    """MuJoCo's RK4 under the plan's commands (its affine actuators deliver k tau + beta) and the wrenches."""
    from chaosplan.integrate import torque_spline

    tau = torque_spline(plan)
    d = mujoco.MjData(mj)
    d.qpos[:], d.qvel[:] = q0, v0
    while d.time < t_end - 1e-12:
        d.ctrl[:] = tau(d.time + 0.5 * mj.opt.timestep)
        d.qfrc_applied[:] = _mujoco_external(mj, d, model, d.qpos.copy(), eff, bodies)
        mujoco.mj_step(mj, d)
    return d.qpos.copy(), d.qvel.copy()


def test_a_torque_plan_replayed_with_every_effect_follows_mujoco(ur5) -> None:
    """replay_forward (DOP853 of pin.aba) under viscous friction, armature, gains, biases, wrenches and an offset
    start, beside MuJoCo's RK4 (dt 0.1 ms) with the same effects: the same state after 0.4 s."""
    rng = np.random.default_rng(3)
    eff = _effects(ur5, rng)
    eff.coulomb[:] = 0.0
    eff.dq0, eff.dv0 = rng.uniform(-0.05, 0.05, 6), rng.uniform(-0.2, 0.2, 6)
    plan = _torque_plan(ur5, 0.4, rng)
    q_start = np.array([0.0, -1.2, 1.0, -1.0, 0.3, 0.0])
    q0, v0 = eff.start(q_start, np.zeros(6))
    ours = replay_forward(_with_armature(ur5, eff), plan, q0, v0, np.array([0.4]), effects=eff)
    mj, bodies = to_mujoco(ur5, damping=eff.viscous, armature=eff.armature_delta, gain=eff.gain, bias=eff.bias)
    q_mj, v_mj = _mujoco_replay(mj, ur5, plan, q0, v0, eff, bodies, 0.4)
    moved = np.abs(ours.q[-1] - q0).max()
    assert moved > 0.05  # the effects matter: the plan moves the arm
    np.testing.assert_allclose(ours.q[-1], q_mj, atol=2e-4)
    np.testing.assert_allclose(ours.v[-1], v_mj, atol=2e-3)
    # Without the effects the same plan ends elsewhere: the comparison sees them.
    bare = replay_forward(ur5, plan, q_start, np.zeros(6), np.array([0.4]))
    assert np.abs(bare.q[-1] - q_mj).max() > 50 * 2e-4


def test_coulomb_friction_smoothed_follows_mujocos_dry_friction_while_sliding(ur5) -> None:
    """f_c tanh(v / eps) with eps = 1e-3 rad/s against MuJoCo's frictionloss (a constraint, not a smoothed sign) on a
    motion that keeps sliding: the friction changes the end velocity by more than 0.3 rad/s, and the two engines
    agree within 2 % of that change."""
    rng = np.random.default_rng(4)
    nv = ur5.nv
    eff = JointEffects.neutral(nv, np.full(nv, 1e-3), [])
    eff.coulomb[:] = [4.0, 4.0, 2.0, 0.5, 0.5, 0.2]
    plan = _torque_plan(ur5, 0.2, rng)
    q0, v0 = np.array([0.0, -1.2, 1.0, -1.0, 0.3, 0.0]), np.array([1.5, -1.5, 1.5, 2.0, -2.0, 2.0])
    ours = replay_forward(ur5, plan, q0, v0, np.linspace(0, 0.2, 21), effects=eff, rtol=1e-9, atol=1e-9)
    assert np.all(np.abs(ours.v) > 0.05)  # sliding throughout: tanh(v / eps) = sign(v) to 1e-20
    mj, bodies = to_mujoco(ur5, frictionloss=eff.coulomb)
    mj.opt.noslip_iterations = 0
    q_mj, v_mj = _mujoco_replay(mj, ur5, plan, q0, v0, eff, bodies, 0.2)
    no_friction = replay_forward(ur5, plan, q0, v0, np.array([0.2]))
    err = np.abs(ours.v[-1] - v_mj).max()
    effect = np.abs(no_friction.v[-1] - ours.v[-1]).max()
    assert effect > 0.3 and err < 0.02 * effect, (err, effect)


# --------------------------------------------------------------------------- closed forms
def test_a_carriage_with_viscous_friction_coasts_as_the_closed_form() -> None:
    """m x'' = -b x': x(t) = v0 (m / b) (1 - exp(-b t / m)), from the uncertain parameter's value."""
    model = load_robot(str(DATA / "slider.urdf")).model
    b = 0.8
    ui = UncertainInertia(model, [parameter_from_dict({"name": "b", "kind": "joint_friction", "joint": "slide",
                                                       "component": "viscous", "distribution": U(0.5, 1.1)}, "p")])
    mod, eff = ui.robot_at([b])
    plan = Plan("forward", "deterministic", "tau", ["slide"], 3, np.zeros((4, 1)), 2.0, "slider")
    t = np.linspace(0, 2, 9)
    r = replay_forward(mod, plan, np.zeros(1), np.array([1.5]), t, effects=eff)
    m = 1.0
    np.testing.assert_allclose(r.q[:, 0], 1.5 * m / b * (1 - np.exp(-b * t / m)), atol=1e-9)


def test_a_pendulum_started_off_its_rest_swings_as_the_closed_form() -> None:
    """A point mass on a massless rod of length l, hanging, started 0.01 rad off its rest by an ``initial_state``
    parameter: theta(t) = theta0 cos(omega t), omega = sqrt(g / l) (1 - theta0^2 / 16) (the amplitude's first
    correction of the frequency; what is left is of order theta0^3 / 192, 5e-9 rad)."""
    model = pin.Model()
    l, g = 0.7, 9.81
    j = model.addJoint(0, pin.JointModelRY(), pin.SE3.Identity(), "pivot")
    model.appendBodyToJoint(j, pin.Inertia(1.3, np.array([0.0, 0.0, -l]), np.zeros((3, 3))), pin.SE3.Identity())
    model.addBodyFrame("bob", j, pin.SE3.Identity(), 0)
    ui = UncertainInertia(model, [parameter_from_dict({"name": "dq", "kind": "initial_state", "joint": "pivot", "component": "q",
                                                       "distribution": {"type": "normal", "mean": 0.0, "std": 0.01}}, "p")])
    mod, eff = ui.robot_at([0.01])
    plan = Plan("forward", "deterministic", "tau", ["pivot"], 3, np.zeros((4, 1)), 2.0, "pendulum")
    t = np.linspace(0, 2, 11)
    q0, v0 = eff.start(np.zeros(1), np.zeros(1))
    r = replay_forward(mod, plan, q0, v0, t, effects=eff)
    np.testing.assert_allclose(r.q[:, 0], 0.01 * np.cos(np.sqrt(g / l) * (1 - 0.01**2 / 16) * t), atol=2e-8)


# --------------------------------------------------------------------------- refusals
def test_bad_effect_parameters_are_refused_by_key(ur5) -> None:
    with pytest.raises(ConfigError, match=r"p\.component: must be one of viscous, coulomb"):
        parameter_from_dict({"name": "x", "kind": "joint_friction", "joint": "elbow_joint", "component": "dry", "distribution": U(0, 1)}, "p")
    with pytest.raises(ConfigError, match=r"p\.smoothing: only for component: coulomb"):
        parameter_from_dict({"name": "x", "kind": "joint_friction", "joint": "elbow_joint", "component": "viscous", "smoothing": 0.1,
                             "distribution": U(0, 1)}, "p")
    with pytest.raises(ConfigError, match=r"p\.smoothing: must be a finite number > 0"):
        parameter_from_dict({"name": "x", "kind": "joint_friction", "joint": "elbow_joint", "component": "coulomb", "smoothing": float("nan"),
                             "distribution": U(0, 1)}, "p")
    with pytest.raises(ConfigError, match=r"p\.joint: missing required key"):
        parameter_from_dict({"name": "x", "kind": "armature", "distribution": U(0, 1)}, "p")
    with pytest.raises(ConfigError, match=r"p\.reference: must be one of world, local"):
        parameter_from_dict({"name": "x", "kind": "external_wrench", "frame": "tool0", "component": "force", "reference": "base",
                             "distribution": U(0, 1)}, "p")
    negative = parameter_from_dict({"name": "x", "kind": "joint_friction", "joint": "elbow_joint", "component": "viscous",
                                    "distribution": {"type": "normal", "mean": 1.0, "std": 0.1}}, "p")
    with pytest.raises(DistributionError, match="'x'.*negative friction"):
        UncertainInertia(ur5, [negative])
    gain = parameter_from_dict({"name": "k", "kind": "actuator", "joint": "elbow_joint", "component": "gain", "distribution": U(0.0, 1.2)}, "p")
    with pytest.raises(DistributionError, match="'k'.*gain <= 0"):
        UncertainInertia(ur5, [gain])
    a = parameter_from_dict({"name": "c1", "kind": "joint_friction", "joint": "elbow_joint", "component": "coulomb", "smoothing": 0.1, "distribution": U(0, 1)}, "p")
    b = parameter_from_dict({"name": "c2", "kind": "joint_friction", "joint": "elbow_joint", "component": "coulomb", "smoothing": 0.2, "distribution": U(0, 1)}, "p")
    with pytest.raises(ConfigError, match="'c1' and 'c2' give joint 'elbow_joint' two Coulomb smoothings"):
        UncertainInertia(ur5, [a, b])
    with pytest.raises(Exception, match="nope"):
        UncertainInertia(ur5, [parameter_from_dict({"name": "x", "kind": "armature", "joint": "nope", "distribution": U(0, 1)}, "p")])


# --------------------------------------------------------------------------- in the NLPs
def _slider_closed_loop(parameters: list[dict]) -> dict:
    return {
        "name": "slider", "robot": {"urdf": str(DATA / "slider.urdf")}, "formulation": "closed_loop", "mode": "uncertain",
        "uncertainty": {"parameters": parameters},
        "gpc": {"order": 1, "rule": "sobol"},
        "task": {"q0": [0.0], "qf": [1.0], "t_f": 2.0},
        "trajectory": {"degree": 5, "n_ctrl": 8, "n_nodes": 81},
        "objective": {"terms": {"effort": 1.0}},
        "terminal": {"hard_mean": True, "error": "q"},
        "controller": {"law": "pd", "kp": [20.0], "kd": [6.0], "feedforward": "spline"},
        "constraints": {"joint_limits": False, "velocity_limits": False},
    }


@pytest.mark.slow
def test_a_closed_loop_under_a_start_offset_an_encoder_offset_and_noise_follows_its_linear_ode() -> None:
    """The carriage (m = 1 kg) under PD: m x'' = u(t) + kp (r - (x + delta)) + kd (r' - x') - b x' + d(t), from
    x(0) = dq0: the NLP's states of every collocation point (its delta, dq0, viscous b and noise modes) equal a
    1e-11 integration of this linear ODE (scipy, not chaosplan's replay), and its plan replays to them."""
    import scipy.integrate

    from chaosplan.config import parse_config
    from chaosplan.formulations import get_formulation
    from chaosplan.scenario import build_scenario

    params = [
        {"name": "dq0", "kind": "initial_state", "joint": "slide", "component": "q", "distribution": U(-0.05, 0.05)},
        {"name": "delta", "kind": "sensor_bias", "joint": "slide", "distribution": U(-0.02, 0.02)},
        {"name": "b", "kind": "joint_friction", "joint": "slide", "component": "viscous", "distribution": U(0.1, 0.5)},
        {"name": "noise", "kind": "actuator_noise", "joint": "slide", "std": 0.5, "correlation_time": 0.4, "modes": 2},
    ]
    scn = build_scenario(parse_config(_slider_closed_loop(params)))
    assert scn.inertia.n_params == 5 and scn.inertia.names[-2:] == ["noise[0]", "noise[1]"]
    res = get_formulation("closed_loop").run(scn)[1]
    plan, states = res.plan, res.states
    ctrl = plan.controller
    t_f, kp, kd = plan.t_f, 20.0, 6.0
    for k, theta in enumerate(states.thetas):
        model, eff = scn.inertia.robot_at(theta)
        dq0, delta, b = theta[0], theta[1], theta[2]

        def rhs(t: float, x: np.ndarray) -> np.ndarray:
            r, r1 = plan.evaluate(np.array([t]))[0, 0], plan.evaluate(np.array([t]), 1)[0, 0]
            u = ctrl.feedforward_at(np.array([t]), t_f)[0, 0] + kp * (r - (x[0] + delta)) + kd * (r1 - x[1])
            return np.array([x[1], u - b * x[1] + eff.disturbance(np.array([t]))[0, 0]])

        sol = scipy.integrate.solve_ivp(rhs, (0.0, t_f), [dq0, 0.0], t_eval=states.t, rtol=1e-11, atol=1e-12, method="DOP853")
        np.testing.assert_allclose(states.q[k, :, 0], sol.y[0], atol=2e-6)
    q_mean, _ = states.mean_std(states.q[:, -1, 0])
    assert float(q_mean) == pytest.approx(1.0, abs=1e-8)  # the hard mean, over the offsets' family
    # and chaosplan's own replay of every point (what validate runs) agrees with the NLP
    from chaosplan.replay import closed_loop_replayer

    replayer = closed_loop_replayer(scn, plan, states.t)
    for k, theta in enumerate(states.thetas):
        np.testing.assert_allclose(replayer.replay(*scn.inertia.robot_at(theta)).q[:, 0], states.q[k, :, 0], atol=2e-6)


def test_the_noise_modes_carry_the_processs_covariance() -> None:
    """Karhunen-Loeve: with every mode the variance is sigma^2 at every instant and the covariance the kernel's;
    the sample covariance of draws of the weights matches the truncated expansion's."""
    from chaosplan.uncertainty.effects import noise_modes

    full = noise_modes(2.0, 0.3, 60)
    t = np.linspace(0.0, 2.0, 9)
    Phi = full.modes(t)
    np.testing.assert_allclose(Phi @ Phi.T, np.exp(-((t[:, None] - t[None, :]) ** 2) / (2 * 0.3**2)), atol=1e-8)
    few = noise_modes(2.0, 0.3, 5)
    assert 0.85 < few.captured < 1.0
    xi = np.random.default_rng(0).standard_normal((20000, 5))
    samples = xi @ few.modes(t).T
    np.testing.assert_allclose(np.cov(samples.T), few.modes(t) @ few.modes(t).T, atol=0.03)


def test_the_hybrid_nlps_dynamics_with_effects_equal_the_replays() -> None:
    """The double pendulum (joint 1 driven): friction and armature on the passive joint, a wrench at the tip and an
    uncertain start of the passive joint. The NLP's partitioned dynamics (hybrid_dynamics_function: the passive
    joint's acceleration and the driven joint's torque) equal the replay's (pin.crba, pin.nonLinearEffects and
    JointEffects), and the NLP's start is each point's own; actuator kinds are refused by key with the reason."""
    import yaml
    from scipy.interpolate import BSpline

    from chaosplan.config import parse_config
    from chaosplan.formulations.hybrid import hybrid_dynamics_function
    from chaosplan.integrate import _HybridDynamics
    from chaosplan.scenario import build_scenario

    d = yaml.safe_load((Path(__file__).parent.parent / "configs" / "double_pendulum_hybrid_power.yaml").read_text())
    d["uncertainty"]["parameters"] += [
        {"name": "b2", "kind": "joint_friction", "joint": "joint2", "component": "viscous", "distribution": U(0.01, 0.05)},
        {"name": "c2", "kind": "joint_friction", "joint": "joint2", "component": "coulomb", "distribution": U(0.01, 0.05)},
        {"name": "a2", "kind": "armature", "joint": "joint2", "distribution": U(0.0, 0.02)},
        {"name": "f", "kind": "external_wrench", "frame": "tip", "component": "force", "axis": "x", "distribution": U(-1.0, 1.0)},
        {"name": "q20", "kind": "initial_state", "joint": "joint2", "component": "q", "distribution": U(-0.05, 0.05)},
    ]
    d["gpc"] = {"order": 1, "rule": "sobol"}
    scn = build_scenario(parse_config(d), Path(__file__).parent.parent / "configs")
    f = hybrid_dynamics_function(scn)
    thetas, pis, _ = scn.planning_points
    rng = np.random.default_rng(5)
    for theta, p in zip(thetas[:4], pis[:4]):
        model, eff = scn.inertia.robot_at(theta)
        still = BSpline(np.r_[np.zeros(4), np.ones(4)], np.zeros((4, 1)), 3)  # the driven joint's spline: not used by accel_u
        dyn = _HybridDynamics(model, still, [0], [1], (np.zeros(1), np.zeros(1), np.zeros(1)), 1.0, eff)
        q, v, a_act = rng.normal(size=2), rng.normal(size=2), rng.normal(size=1)
        a_u, tau_a = (np.array(x).ravel() for x in f(q, v, a_act, p))
        np.testing.assert_allclose(a_u, dyn.accel_u(q, v, a_act), atol=1e-11)
        np.testing.assert_allclose(tau_a, eff.required(model, model.createData(), q, v, np.r_[a_act, a_u])[[0]], atol=1e-11)
    starts = scn.planning_starts()
    np.testing.assert_allclose(starts[:, 1] - scn.q0[1], thetas[:, -1])
    d["uncertainty"]["parameters"].append({"name": "k", "kind": "actuator", "joint": "joint1", "component": "gain", "distribution": U(0.9, 1.1)})
    with pytest.raises(ConfigError, match=r"uncertainty\.parameters\[6\]\.kind: only for formulations 'forward' and 'closed_loop' "
                                          r"\(a hybrid plan's actuated torques are what each robot needs"):
        parse_config(d)


def test_a_forward_plans_command_bounds_keep_every_delivered_torque_in_bounds_and_its_noise_enters_as_a_command() -> None:
    """Gains U(0.9, 1.1) and biases U(-1, 1) N m on the planar arm's shoulder: the command bounds are the largest box
    whose k tau + beta stays in [-10, 10] at every corner of the support; the NLP's state derivative with the noise
    as a command (noise_commands) is the replay's right-hand side with the noise."""
    from chaosplan.config import parse_config
    from chaosplan.formulations.forward import noise_commands, state_derivative_function
    from chaosplan.scenario import build_scenario
    from chaosplan.terms.backoff import command_bounds

    d = {"name": "fwd", "robot": {"urdf": "planar_2link"}, "formulation": "forward", "mode": "uncertain",
         "uncertainty": {"parameters": [
             {"name": "k", "kind": "actuator", "joint": "joint1", "component": "gain", "distribution": U(0.9, 1.1)},
             {"name": "beta", "kind": "actuator", "joint": "joint1", "component": "bias", "distribution": U(-1.0, 1.0)},
             {"name": "n", "kind": "actuator_noise", "joint": "joint2", "std": 0.5, "correlation_time": 0.3, "modes": 2}]},
         "gpc": {"order": 1, "rule": "sobol"},
         "task": {"q0": [0.5, 0.5], "qf": [-0.5, -0.5], "t_f": 1.5},
         "objective": {"terms": {"effort": 1.0}},
         "constraints": {"torque": {"lower": [-10, -10], "upper": [10, 10]}}}
    scn = build_scenario(parse_config(d))
    lo, hi = command_bounds(scn)
    np.testing.assert_allclose(lo, [(-10 + 1) / 1.1, -10])
    np.testing.assert_allclose(hi, [(10 - 1) / 1.1, 10])
    for k in (0.9, 1.1):
        for b in (-1.0, 1.0):
            assert -10 - 1e-12 <= k * lo[0] + b and k * hi[0] + b <= 10 + 1e-12
    f = state_derivative_function(scn)
    thetas, pis, _ = scn.planning_points
    s = np.array([0.1, 0.4, 0.9])
    D = noise_commands(scn, thetas, pis, [s], np.arange(2))[0]
    rng = np.random.default_rng(6)
    for theta, p, Dk in zip(thetas[:3], pis[:3], D):
        model, eff = scn.inertia.robot_at(theta)
        data = model.createData()
        for j, sj in enumerate(s):
            x, tau = rng.normal(size=4), rng.normal(size=2)
            xdot = np.array(f(x, tau + np.array(Dk)[:, j], p)).ravel()
            want = pin.aba(model, data, x[:2], x[2:], eff.applied(model, data, x[:2], x[2:], tau, sj * 1.5))
            np.testing.assert_allclose(xdot[2:], want, atol=1e-11)


def test_the_17_dimension_case_states_its_points_before_the_build_and_refuses_a_tensor_rule_of_131072(capsys) -> None:
    """chaosplan check says n_b and n_cp before it builds anything; the tensor roots of 17 dimensions are refused by key."""
    import yaml

    from chaosplan.config import parse_config
    from chaosplan.scenario import build_scenario

    path = Path(__file__).parent.parent / "configs" / "ur5_pick_place_friction.yaml"
    d = yaml.safe_load(path.read_text())
    scn = build_scenario(parse_config(d))
    assert scn.inertia.n_params == 17 and scn.gpc is not None and (scn.gpc.n_b, scn.gpc.n_cp) == (18, 54)
    kinds = [p["kind"] for p in scn.inertia.to_dict()["parameters"]]
    assert kinds.count("joint_friction") == 12 and kinds.count("armature") == 3 and kinds.count("external_wrench") == 1
    assert scn.inertia.to_dict()["dimension"] == 17
    d["gpc"]["rule"] = "roots"
    with pytest.raises(ConfigError, match=r"gpc\.rule: the tensor roots of 17 random dimensions at order 1 are 2\^17 = 131072 points"):
        build_scenario(parse_config(d))
    from chaosplan import cli

    assert cli.main(["check", str(path)]) == 0
    assert "gPC: 17 random dimensions, order 1: n_b = 18 basis terms, n_cp = 54 collocation points (sobol)" in capsys.readouterr().err


def test_refusals_found_by_a_new_user_name_their_keys() -> None:
    """A negative friction support names its declaration; noise needs a fixed task.t_f (named); a noise mode in a
    correlation group is refused (its weights are independent by construction)."""
    from chaosplan.config import parse_config
    from chaosplan.errors import DistributionError
    from chaosplan.scenario import build_scenario

    def cfg(params: list[dict], t_f=1.5, **extra) -> dict:
        return {"name": "x", "robot": {"urdf": "planar_2link"}, "formulation": "forward", "mode": "uncertain",
                "uncertainty": {"parameters": params, **extra}, "gpc": {"order": 1, "rule": "sobol"},
                "task": {"q0": [0.5, 0.5], "qf": [-0.5, -0.5], "t_f": t_f}, "objective": {"terms": {"effort": 1.0}}}

    viscous = {"name": "b", "kind": "joint_friction", "joint": "joint1", "component": "viscous", "distribution": {"type": "normal", "mean": 1.0, "std": 0.2}}
    with pytest.raises(DistributionError, match=r"^uncertainty\.parameters\[0\]\.distribution: uncertain parameter 'b'.*negative friction"):
        build_scenario(parse_config(cfg([viscous])))
    noise = {"name": "d", "kind": "actuator_noise", "joint": "joint2", "std": 0.5, "correlation_time": 0.3, "modes": 2}
    with pytest.raises(ConfigError, match=r"task\.t_f: uncertain parameter 'd' \(actuator_noise\) needs a fixed final time"):
        build_scenario(parse_config(cfg([noise], t_f={"free": True, "initial": 1.5, "lower": 0.5, "upper": 3.0})))
    force = {"name": "f", "kind": "external_wrench", "frame": "tip", "component": "force", "axis": "x", "distribution": {"type": "normal", "mean": 0.0, "std": 1.0}}
    group = [{"parameters": ["f", "d[0]"], "matrix": [[1.0, 0.5], [0.5, 1.0]]}]
    with pytest.raises(ConfigError, match=r"uncertainty\.correlation\[0\]\.parameters: parameter 'd\[0\]' is a Karhunen-Loeve mode"):
        build_scenario(parse_config(cfg([force, noise], correlation=group)))
