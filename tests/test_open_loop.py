"""Open-loop sensitivity of a replay, and the two measures of a forward/hybrid plan's transcription.

:func:`chaosplan.integrate.forward_transition` and :func:`~chaosplan.integrate.hybrid_transition`
give :math:`\\Phi = \\partial x(t_f) / \\partial x(0)`. They are checked against closed forms
(a free rotor: :math:`\\Phi = [[1, t_f], [0, 1]]`; a pendulum about its upright and its
hanging equilibrium: cosh/sinh and cos/sin of :math:`\\lambda t_f`,
:math:`\\lambda^2 = m g l / I_{pivot}`) and against central differences of the replays
themselves on the double pendulum, the UR5 and the Panda.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from chaosplan.bspline import ClampedBSpline
from chaosplan.integrate import forward_transition, hybrid_transition, replay_forward, replay_hybrid
from chaosplan.plan import Plan
from chaosplan.robot import load_robot
from chaosplan.runner import run_checks

REPO = Path(__file__).resolve().parents[1]
G = 9.81


def _plan(P: np.ndarray, t_f: float, quantity: str = "tau", driven: list[str] | None = None, names: list[str] | None = None) -> Plan:
    names = names or [f"j{i}" for i in range(P.shape[1])]
    return Plan(formulation="forward" if quantity == "tau" else "hybrid", mode="deterministic", quantity=quantity,
                joint_names=names, degree=3, control_points=P, t_f=t_f, robot="test", driven_joints=driven)


def _pendulum(mass: float, length: float, upright: bool) -> pin.Model:
    """One revolute joint about y at the origin; a small ball of ``mass`` at ``z = +length`` (upright) or ``-length``."""
    model = pin.Model()
    jid = model.addJoint(0, pin.JointModelRY(), pin.SE3.Identity(), "hinge")
    com = np.array([0.0, 0.0, length if upright else -length])
    model.appendBodyToJoint(jid, pin.Inertia(mass, com, np.eye(3) * 1e-3), pin.SE3.Identity())
    return model


def _central_difference(end_state, x0: np.ndarray, step: float = 1e-6) -> np.ndarray:
    cols = []
    for i in range(x0.size):
        e = np.zeros(x0.size)
        e[i] = step
        cols.append((end_state(x0 + e) - end_state(x0 - e)) / (2 * step))
    return np.column_stack(cols)


def test_free_rotor_transition_is_the_free_flight_matrix() -> None:
    model = pin.Model()
    jid = model.addJoint(0, pin.JointModelRZ(), pin.SE3.Identity(), "rotor")
    model.appendBodyToJoint(jid, pin.Inertia(2.0, np.array([0.3, 0.0, 0.0]), np.diag([0.01, 0.02, 0.05])), pin.SE3.Identity())
    t_f = 1.7
    phi = forward_transition(model, _plan(np.linspace(-1, 2, 6)[:, None], t_f), np.array([0.3]), np.array([0.1]))
    np.testing.assert_allclose(phi, [[1.0, t_f], [0.0, 1.0]], atol=1e-9)


@pytest.mark.parametrize("upright", [True, False])
def test_pendulum_transition_at_its_equilibrium_matches_the_closed_form(upright: bool) -> None:
    m, l, t_f = 1.5, 0.4, 1.2
    model = _pendulum(m, l, upright)
    lam = math.sqrt(m * G * l / (1e-3 + m * l**2))
    phi = forward_transition(model, _plan(np.zeros((6, 1)), t_f), np.zeros(1), np.zeros(1), rtol=1e-11, atol=1e-11)
    c, s = (math.cosh(lam * t_f), math.sinh(lam * t_f)) if upright else (math.cos(lam * t_f), math.sin(lam * t_f))
    expected = [[c, s / lam], [lam * s, c]] if upright else [[c, s / lam], [-lam * s, c]]
    np.testing.assert_allclose(phi, expected, rtol=1e-7, atol=1e-8)
    if upright:  # the upright pendulum amplifies, by about e^(lambda t_f)
        assert np.linalg.norm(phi, 2) > 0.5 * math.exp(lam * t_f)


def _robot_case(name: str) -> tuple[pin.Model, np.ndarray, Plan]:
    """The robot, a start configuration and a torque plan near gravity compensation with a wobble (0.4 s)."""
    if name == "double_pendulum":
        robot = load_robot(str(REPO / "robots" / "double_pendulum.urdf"))
    else:
        robot = load_robot(f"erd:{name}", locked_joints={"panda_finger_joint1": 0.0, "panda_finger_joint2": 0.0} if name == "panda" else None)
    model = robot.model
    rng = np.random.default_rng(3)
    q0 = pin.neutral(model) + rng.uniform(-0.3, 0.3, model.nv)
    g = pin.computeGeneralizedGravity(model, model.createData(), q0)
    P = g[None, :] + rng.normal(scale=0.5, size=(6, model.nv)) * np.maximum(1.0, 0.05 * np.abs(g))
    return model, q0, _plan(P, 0.4, names=robot.joint_names)


@pytest.mark.parametrize("name", ["double_pendulum", "ur5", "panda"])
def test_forward_transition_matches_differences_of_the_replay(name: str) -> None:
    model, q0, plan = _robot_case(name)
    nv = model.nv
    x0 = np.concatenate([q0, 0.1 * np.ones(nv)])

    def end(x: np.ndarray) -> np.ndarray:
        r = replay_forward(model, plan, x[:nv], x[nv:], [plan.t_f], rtol=1e-12, atol=1e-12)
        return np.concatenate([r.q[-1], r.v[-1]])

    phi = forward_transition(model, plan, x0[:nv], x0[nv:], rtol=1e-11, atol=1e-11)
    np.testing.assert_allclose(phi, _central_difference(end, x0), rtol=1e-5, atol=1e-5 * np.abs(phi).max())


def test_hybrid_transition_matches_differences_of_the_replay() -> None:
    robot = load_robot(str(REPO / "robots" / "double_pendulum.urdf"))
    model = robot.model
    spline = ClampedBSpline(3, 6)
    P = (-math.pi + 0.4 * np.sin(np.linspace(0, 3, spline.n_ctrl)))[:, None]  # joint 1 driven, joint 2 swings
    plan = _plan(P, 1.0, quantity="q", driven=[robot.joint_names[0]], names=robot.joint_names)
    passive = {robot.joint_names[1]: {"stiffness": 0.5, "damping": 0.05}}
    q0, v0 = np.array([-math.pi, 0.3]), np.array([0.0, -0.2])

    def end(y: np.ndarray) -> np.ndarray:
        r = replay_hybrid(model, plan, np.array([q0[0], y[0]]), np.array([v0[0], y[1]]), [plan.t_f], passive, rtol=1e-12, atol=1e-12)
        return np.array([r.q[-1, 1], r.v[-1, 1]])

    phi = hybrid_transition(model, plan, q0, v0, passive, rtol=1e-11, atol=1e-11)
    assert phi.shape == (2, 2)
    np.testing.assert_allclose(phi, _central_difference(end, np.array([q0[1], v0[1]])), rtol=1e-5, atol=1e-7)


@pytest.mark.parametrize("name", ["double_pendulum", "ur5"])
def test_a_replay_from_a_later_start_continues_the_replay(name: str) -> None:
    model, q0, plan = _robot_case(name)
    t = np.linspace(0.0, plan.t_f, 9)
    full = replay_forward(model, plan, q0, np.zeros(model.nv), t, rtol=1e-12, atol=1e-12)
    later = replay_forward(model, plan, full.q[3], full.v[3], t[3:], rtol=1e-12, atol=1e-12, t_start=float(t[3]))
    np.testing.assert_allclose(later.q, full.q[3:], atol=1e-9)
    np.testing.assert_allclose(later.v, full.v[3:], atol=1e-8)


def test_a_replay_refuses_times_before_its_start() -> None:
    model, q0, plan = _robot_case("double_pendulum")
    from chaosplan.errors import ChaosplanError

    with pytest.raises(ChaosplanError, match="t_start"):
        replay_forward(model, plan, q0, np.zeros(2), [0.1, 0.3], t_start=0.2)
    with pytest.raises(ChaosplanError, match="outside"):
        replay_forward(model, plan, q0, np.zeros(2), [0.5], t_start=0.5 + plan.t_f)


def _transcription(replay_error: float, step_error: float, gain: float) -> dict:
    return {"transcription": {"max_abs_q_error": replay_error, "max_abs_q_step_error": step_error, "open_loop_gain": gain,
                              "tolerance": 1e-3, "within_tolerance": replay_error <= 1e-3}}


def test_the_failed_check_names_its_cause() -> None:
    unstable = run_checks(_transcription(7.1, 1.3e-4, 2.4e8))["transcription"]
    assert not unstable["passed"]
    assert "7.1 rad" in unstable["detail"] and "0.00013 rad (within the tolerance)" in unstable["detail"]
    assert "2.4e+08" in unstable["detail"] and "feedback" in unstable["detail"]
    coarse = run_checks(_transcription(0.05, 0.02, 3.0))["transcription"]
    assert not coarse["passed"] and "too coarse" in coarse["detail"] and "n_nodes" in coarse["detail"]
    ok = run_checks(_transcription(2e-4, 1e-4, 3.0))["transcription"]
    assert ok["passed"] and "feedback" not in ok["detail"]
