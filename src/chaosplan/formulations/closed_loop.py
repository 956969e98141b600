r"""Closed-loop planning: the plan together with the robot's tracking controller.

On a real arm in gravity no single feed-forward torque serves a family of payloads
(the open-loop forward plan of a Panda has an open-loop gain of :math:`10^8`); real arms
track a reference with a controller, and the uncertainty that matters is that of the
closed loop. Here the plan is

* the reference :math:`q_{ref}(t) = B(t/t_f)\,P` of **every** joint (a clamped
  B-spline whose end control points impose the hard end conditions of ``task``, as
  the inverse formulation's);
* the feed-forward :math:`\tau_{ff}(t) = B(t/t_f)\,F` of the actuated joints (free
  control points; ``controller.feedforward: zero`` drops it);
* the gains :math:`K_p, K_d` (``controller``: fixed, or decision variables within
  bounds, constant or linear in time between ``controller.gain_points`` values),

and every collocation point's robot :math:`{}_k\mu` runs the same controller
(:mod:`chaosplan.controller`) on its own state:

.. math::  \dot x_k = \big(\dot q_k,\ \mathrm{ABA}(q_k, \dot q_k,\ S\,\tau_a(t, x_k) + \tau_{passive}(x_k);\ \pi_k)\big),
           \qquad x_k(0) = (q_0, \dot q_0),

with :math:`\tau_a = \tau_{ff} + K_p (q_{ref} - q_k) + K_d (\dot q_{ref} - \dot q_k)`
(``pd``) or the nominal model's computed torque (``computed_torque``); the joints the
``hybrid`` section declares unactuated get their passive torque (full-state feedback of
an underactuated robot: a gain matrix whose rows act on every joint's error).

**Transcription**: Hermite-Simpson in separated form, as the forward formulation
(:class:`chaosplan.transcription.HermiteSimpson`), with the reference, feed-forward and
gains at the nodes and midpoints. With zero gains and ``law: pd`` the NLP is the
open-loop forward formulation's, variable for variable, plus the reference (which then
enters nothing).

**Statistics that matter** (every one from the per-point values with the LSCM projector):

* the torque actually applied, feedback included: :math:`\mu \pm \alpha\sigma` of every
  actuated torque at every node and midpoint within ``constraints.torque`` (Eq. 48, 56),
  :math:`\sigma` an epigraph variable (a deterministic plan bounds the nominal robot's);
* the terminal mean and variance (``terminal``, Eq. 43-45, 56) of every joint, as forward plans;
* half-spaces and collision on the family's configurations (as forward plans);
* the tracking error :math:`q_k - q_{ref}`, reported (``result.json`` ``tracking``) and, with the
  ``tracking`` objective term, penalised: with a free feed-forward and fixed gains the
  reference is otherwise a second torque input (``K_p (q_{ref} - q)``) that may run far from the
  motion; ``controller.feedforward: nominal`` ties the reference to the motion instead.

**Objectives**: ``effort`` :math:`\int E[\sum_i z_i \tau_{a,i}^2]\,dt` of the applied
torque (Eq. 51); ``power`` :math:`\int E|z_i \tau_{a,i} \dot q_i|\,dt` (both factors
uncertain, the surrogate's expectation on a Gauss rule); ``tracking``
:math:`\int E\|q - q_{ref}\|^2\,dt`; ``time``; the terminal terms.
Time integrals use Simpson's rule on nodes and midpoints.

**Start**: the reference is the minimum-jerk line (plus ``solver.initial_guess.offset``),
the feed-forward the nominal robot's ``pin.rnea`` along it (zero for computed torque,
which has it built in), the gains the configured ones, and every point's states its
robot replayed under that controller (:func:`chaosplan.integrate.replay_closed_loop`):
a dynamically consistent start. ``solver.warm_start`` names a closed-loop config (for
example the deterministic twin, or an open-loop plan to track) whose plan starts this one;
``solver.continuation`` solves it first at fractions of the declared spread.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, TextIO

import casadi as ca
import numpy as np

from chaosplan.bspline import fit_free_control_points
from chaosplan.controller import ControllerSpec, gain_weights, torque_function
from chaosplan.dynamics.numeric import rnea_trajectory
from chaosplan.errors import ConfigError
from chaosplan.evaluation import ClosedLoopEvaluation, evaluate_closed_loop
from chaosplan.formulations.base import Formulation, PlanResult, Start, TranscribedNLP, final_time, lazy, solve_starts
from chaosplan.formulations.forward import guess_path, noise_commands, state_geometry
from chaosplan.formulations.hybrid import HybridStates
from chaosplan.integrate import replay_closed_loop
from chaosplan.nlp import NLPBuilder, symbolic
from chaosplan.pce.projection import mean_variance, symbolic_coefficients
from chaosplan.plan import Plan
from chaosplan.replay import closed_loop_replayer, controller_nominal, forward_replayer, hybrid_replayer, inverse_replayer
from chaosplan.scenario import Scenario
from chaosplan.terms import Quantities, TorqueBounds, apply_objective, terminal_errors
from chaosplan.terms.backoff import state_bounds, torque_bounds
from chaosplan.transcription import HermiteSimpson
from chaosplan.uncertainty.effects import start_of

__all__ = ["ClosedLoop", "ClosedLoopNLP", "actuated_dynamics", "build_closed_loop", "solve_closed_loop"]


def _spec(scn: Scenario) -> ControllerSpec:
    if scn.controller is None:
        raise ConfigError("controller", "formulation 'closed_loop' needs a controller section")
    return scn.controller


def _unactuated(scn: Scenario) -> np.ndarray:
    return np.array([i for i in range(scn.nv) if i not in set(_spec(scn).actuated.tolist())], dtype=int)


def actuated_dynamics(scn: Scenario) -> ca.Function:
    """``actuated_dynamics(x, tau_a, pi) -> xdot``: ABA of one robot under actuated torques ``tau_a``
    (``(n_a,)``), the unactuated joints with their passive torque. The NLP feeds it the controller's torque
    (:func:`chaosplan.controller.torque_function`), lifted in MX: a computed-torque law inside ABA has a
    second derivative 100 times the size of either."""
    spec, nv = _spec(scn), scn.nv
    act, una = [int(i) for i in spec.actuated], [int(i) for i in _unactuated(scn)]
    x, tau_a, pi = ca.SX.sym("x", 2 * nv), ca.SX.sym("tau_a", len(act)), ca.SX.sym("pi", scn.point_dynamics.n_params)
    tau = ca.SX.zeros(nv)
    tau[act] = tau_a
    if una:
        h = scn.hybrid
        assert h is not None
        tau[una] = h.passive_torque(x[una], x[[nv + j for j in una]])
    a = scn.point_dynamics.aba(x[:nv], x[nv:], tau, pi)
    return ca.Function("actuated_dynamics", [x, tau_a, pi], [ca.vertcat(x[nv:], a)], ["x", "tau_a", "pi"], ["xdot"])


def _delivered(scn: Scenario, T: Any, p: np.ndarray) -> Any:
    r"""A point's actuated commands ``T`` ``(n_a, m)`` as its motors deliver them, :math:`k\,\tau + \beta`
    (its gains and biases from its parameters ``p``, :attr:`Scenario.point_dynamics`); ``T`` without effects."""
    layout = scn.inertia.layout
    if layout is None:
        return T
    act = _spec(scn).actuated
    blocks = layout.blocks(np.asarray(p, dtype=float)[scn.dynamics.n_params :])
    gain, bias = blocks["gain"][act], blocks["bias"][act]
    return T if np.all(gain == 1.0) and not np.any(bias) else ca.mtimes(ca.diag(ca.DM(gain)), T) + ca.repmat(ca.DM(bias), 1, T.shape[1])


def _encoder_shifts(scn: Scenario, thetas: np.ndarray) -> list[Any]:
    """Every point's encoder offsets as a shift of its state ``(2 nv, 1)`` (``sensor_bias``; zeros without)."""
    offsets = scn.inertia.encoder_offsets_at(thetas)
    if offsets is None:
        return [0.0] * thetas.shape[0]
    return [ca.DM(np.concatenate([o, np.zeros(scn.nv)])) for o in offsets]


def _scaled_law(law: ca.Function) -> ca.Function:
    """``law(x, r0, r1, r2, t_f, ff, kp, kd) -> tau_a``: the controller's law on the reference spline's
    derivatives in normalised time (``r_k`` = d^k q_ref / ds^k), scaled by ``t_f`` inside, so that a kernel's
    arguments stay affine in the variables when ``t_f`` is free."""
    x, ff, kp, kd = (ca.SX.sym(n, *law.size_in(n)) for n in ("x", "ff", "kp", "kd"))
    nv = int(law.size_in("ref")[0]) // 3
    r = [ca.SX.sym(f"r{k}", nv) for k in range(3)]
    t_f = ca.SX.sym("t_f")
    tau = law(x, ca.vertcat(r[0], r[1] / t_f, r[2] / t_f**2), ff, kp, kd)
    return ca.Function("controller_torque_s", [x, *r, t_f, ff, kp, kd], [tau], ["x", "r0", "r1", "r2", "t_f", "ff", "kp", "kd"], ["tau_a"])


# --------------------------------------------------------------------------- the NLP's read-out


@dataclass
class ClosedLoopNLP(TranscribedNLP):
    """The built closed-loop NLP and how to read its solution (fields: :class:`TranscribedNLP`, and
    ``spread``: the fraction of the declared spread its collocation points have, ``solver.continuation``)."""

    spread: float = 1.0

    @property
    def spec(self) -> ControllerSpec:
        return _spec(self.scenario)

    def _t_f(self, values: dict[str, np.ndarray]) -> float:
        return float(values["t_f"].reshape(-1)[0]) if "t_f" in values else self.scenario.t_f_initial

    def gains(self, values: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        """``K_p``, ``K_d`` at the gain points, ``(n_g, n_a, nv)`` each, of a solution (the fixed ones if not free)."""
        spec, nv = self.spec, self.scenario.nv
        if not spec.optimize:
            return spec.given_gains()
        out = []
        for key, mask in (("kp", spec.kp_mask), ("kd", spec.kd_mask)):
            free = np.asarray(values[key], dtype=float).reshape(int(mask.sum()), spec.gain_points)
            G = np.zeros((spec.gain_points, spec.actuated.size, nv))
            for j in range(spec.gain_points):
                G[j][mask] = free[:, j]
            out.append(G)
        return out[0], out[1]

    def feedforward(self, values: dict[str, np.ndarray]) -> np.ndarray | None:
        return np.asarray(values["F"], dtype=float) if self.spec.feedforward else None

    def plan(self, values: dict[str, np.ndarray]) -> Plan:
        """The portable plan of a solution: the reference (every joint) and the controller."""
        scn = self.scenario
        t_f = self._t_f(values)
        head, tail = scn.end_control_points(t_f)
        P = np.vstack([head, np.asarray(values["P"], dtype=float), tail])
        kp, kd = self.gains(values)
        ctrl = self.spec.controller(scn.robot.joint_names, kp, kd, self.feedforward(values), scn.spline.degree)
        return Plan.from_scenario(scn, "closed_loop", "q", P, t_f, controller=ctrl)

    def states(self, values: dict[str, np.ndarray]) -> HybridStates:
        """Every point's trajectories and applied torques (``tau``: actuated columns the controller's, the others passive)."""
        scn, nv, n_cp = self.scenario, self.scenario.nv, self.n_cp
        N = len(scn.s_nodes)
        t_f = self._t_f(values)
        X, Xm = self.transcription.unpack(values["x"], values["x_mid"], n_cp)
        act, una = self.spec.actuated, _unactuated(scn)
        # The applied torques at the nodes: the controller's law on every point's NLP states.
        plan, t = self.plan(values), scn.s_nodes * t_f
        ctrl = plan.controller
        assert ctrl is not None
        ref = np.hstack([plan.evaluate(t, k) for k in range(3)]).T  # (3 nv, N)
        kp, kd = (K.reshape(N, -1, order="C") for K in (np.swapaxes(G, 1, 2) for G in ctrl.gains_at(t, t_f)))  # column-major per node
        law = torque_function(self.spec, scn.dynamics, scn.pi_nominal).map(N)
        ff = ctrl.spline_feedforward_at(t, t_f).T
        tau = np.zeros((n_cp, N, nv))
        for k in range(n_cp):
            tau[k][:, act] = np.asarray(law(X[k].T, ref, ff, kp.T, kd.T)).T
        if una.size:
            h = scn.hybrid
            assert h is not None
            tau[:, :, una] = h.passive_torque(X[:, :, una], X[:, :, nv + una])
        return HybridStates(t=scn.s_nodes * t_f, t_mid=self.s_mid * t_f, thetas=self.thetas, q=X[:, :, :nv], v=X[:, :, nv:],
                            q_mid=Xm[:, :, :nv], v_mid=Xm[:, :, nv:], projector=self.projector, tau=tau)

    def start(self, warm_start: Plan | None = None) -> np.ndarray:
        """IPOPT's start: a warm-start plan's reference, feed-forward and gains, else the guess of the module
        docstring; every point's states its robot replayed under that controller (on the reference when
        the warm start is an open-loop plan to be tracked)."""
        scn = self.scenario
        if warm_start is not None:
            values = _values_of_plan(self, warm_start)
        else:
            values = _guess_values(self)
        t_f = float(values["t_f"][0, 0])
        plan = self.plan(values)
        nominal = controller_nominal(scn, plan)
        passive = plan.passive_torques(scn)

        def replay(theta: np.ndarray) -> Any:
            model, effects = scn.inertia.robot_at(theta)
            q0, v0 = start_of(effects, scn.q0, scn.v0)

            def states(t: np.ndarray) -> np.ndarray:
                r = replay_closed_loop(model, plan, q0, v0, t, nominal, passive, rtol=1e-8, atol=1e-8, effects=effects)
                return np.clip(np.hstack([r.q, r.v]), scn.state_lower, scn.state_upper)

            return states

        def on_reference(t: np.ndarray) -> np.ndarray:
            return np.clip(np.hstack([plan.evaluate(t), plan.evaluate(t, 1)]), scn.state_lower, scn.state_upper)

        # A plan the controller is to track (an open-loop warm start) starts every point on its motion: under
        # gains not yet found, an unstable motion's replay (a swing-up) departs from it and starts far off.
        tracks = warm_start is not None and warm_start.controller is None
        values["x"], values["x_mid"] = self.transcription.guess([on_reference if tracks else replay(th) for th in self.thetas], t_f, on_reference)
        return self.problem.start_vector(values)


def _free_gains(spec: ControllerSpec, kp: np.ndarray, kd: np.ndarray) -> dict[str, np.ndarray]:
    """The gain variables ``(n_free, n_g)`` of gains ``(n_g, n_a, nv)``, clipped into their bounds."""
    if not spec.optimize:
        return {}
    assert spec.kp_bounds is not None and spec.kd_bounds is not None
    return {
        "kp": np.clip(np.stack([K[spec.kp_mask] for K in kp], axis=1), *spec.kp_bounds),
        "kd": np.clip(np.stack([K[spec.kd_mask] for K in kd], axis=1), *spec.kd_bounds),
    }


def _guess_values(nlp: ClosedLoopNLP) -> dict[str, np.ndarray]:
    """The primary variables of the default start (reference, feed-forward, gains; no states)."""
    scn, spec = nlp.scenario, nlp.spec
    t_f = scn.t_f_initial
    s = np.linspace(0.0, 1.0, max(201, 10 * scn.spline.n_ctrl))
    q, v, a = guess_path(scn, s, t_f)
    head, tail = scn.end_control_points(t_f)
    values: dict[str, np.ndarray] = {"t_f": np.array([[t_f]]), "P": fit_free_control_points(scn.spline, s, q, head, tail)}
    if spec.feedforward:
        def nominal_fit() -> np.ndarray:  # the nominal robot's torques along the reference (the law's choice)
            tau = rnea_trajectory(scn.inertia.model_at(scn.inertia.nominal), q, v, a)[:, spec.actuated]
            return np.clip(np.linalg.lstsq(scn.spline.basis(s), tau, rcond=None)[0], scn.tau_lower[spec.actuated], scn.tau_upper[spec.actuated])
        values["F"] = spec.law_class.feedforward_guess(nominal_fit, (scn.spline.n_ctrl, spec.actuated.size))
    values.update(_free_gains(spec, *spec.given_gains()))
    return values


def _values_of_plan(nlp: ClosedLoopNLP, plan: Plan) -> dict[str, np.ndarray]:
    """The primary variables of a closed-loop plan of the same robot, spline and controller structure.

    Raises:
        ConfigError: The plan does not fit this NLP.
    """
    scn, spec = nlp.scenario, nlp.spec
    ctrl = plan.controller
    if plan.joint_names != scn.robot.joint_names:
        raise ConfigError("solver.warm_start", f"a plan of {plan.joint_names} cannot start a closed-loop plan of {scn.robot.joint_names}")
    t_f = float(plan.t_f)
    if scn.t_f_bounds is not None:
        t_f = float(np.clip(t_f, *scn.t_f_bounds))
    elif abs(t_f - scn.t_f_initial) > 1e-12:
        raise ConfigError("solver.warm_start", f"the plan lasts {plan.t_f:g} s; this run's t_f is fixed at {scn.t_f_initial:g} s")
    if plan.formulation != "closed_loop" or ctrl is None:
        return _values_of_open_loop(nlp, plan, t_f)
    if plan.control_points.shape != (scn.spline.n_ctrl, scn.nv) or plan.degree != scn.spline.degree:
        raise ConfigError("solver.warm_start", "the plan's reference spline (degree, n_ctrl) differs from trajectory.degree/n_ctrl")
    if ctrl.law != spec.law or not np.array_equal(ctrl.actuated, spec.actuated):
        raise ConfigError("solver.warm_start", f"the plan's controller ({ctrl.law}, actuated {ctrl.actuated.tolist()}) differs from this run's")
    n = scn.n_fixed_end
    values: dict[str, np.ndarray] = {"t_f": np.array([[t_f]]), "P": np.asarray(plan.control_points, dtype=float)[n:-n]}
    if spec.feedforward:
        F = ctrl.feedforward
        values["F"] = F if F is not None and F.shape == (scn.spline.n_ctrl, spec.actuated.size) else np.zeros((scn.spline.n_ctrl, spec.actuated.size))
    if spec.optimize:
        kp, kd = ctrl.kp, ctrl.kd
        if kp.shape[0] != spec.gain_points:  # resample the plan's gains onto this run's gain points
            w = gain_weights(np.linspace(0.0, 1.0, spec.gain_points), kp.shape[0])
            kp, kd = np.einsum("tg,gij->tij", w, kp), np.einsum("tg,gij->tij", w, kd)
        values.update(_free_gains(spec, kp, kd))
    return values


def _values_of_open_loop(nlp: ClosedLoopNLP, plan: Plan, t_f: float) -> dict[str, np.ndarray]:
    """The primary variables that track an open-loop plan (inverse, forward or hybrid) of the same robot.

    The nominal robot's replay of ``plan`` (:mod:`chaosplan.replay`) gives the motion and
    torques; the reference is fitted to the motion (end control points fixed by ``task``), the
    feed-forward spline to the actuated torques; the gains are the configured ones.
    """
    scn, spec = nlp.scenario, nlp.spec
    replayers = {"inverse": inverse_replayer, "forward": forward_replayer, "hybrid": hybrid_replayer}
    if plan.formulation not in replayers:
        raise ConfigError("solver.warm_start", f"a {plan.formulation!r} plan cannot start a closed-loop plan")
    s = np.linspace(0.0, 1.0, max(201, 10 * scn.spline.n_ctrl))
    r = replayers[plan.formulation](scn, plan, s * float(plan.t_f), 1e-8, 1e-8).replay(*scn.inertia.robot_at(scn.inertia.nominal))
    head, tail = scn.end_control_points(t_f)
    values: dict[str, np.ndarray] = {"t_f": np.array([[t_f]]), "P": fit_free_control_points(scn.spline, s, r.q, head, tail)}
    if spec.feedforward:
        values["F"] = np.linalg.lstsq(scn.spline.basis(s), r.tau[:, spec.actuated], rcond=None)[0]
    values.update(_free_gains(spec, *spec.given_gains()))
    return values


# --------------------------------------------------------------------------- building


def _gain_variables(b: NLPBuilder, spec: ControllerSpec) -> dict[str, Any]:
    """The free gains ``kp``, ``kd`` ``(n_free, n_g)`` as decision variables within their bounds (none when fixed)."""
    if not spec.optimize:
        return {}
    out = {}
    for key, mask, bounds in (("kp", spec.kp_mask, spec.kp_bounds), ("kd", spec.kd_mask, spec.kd_bounds)):
        assert bounds is not None
        out[key] = b.variable(key, (int(mask.sum()), spec.gain_points), lb=bounds[0], ub=bounds[1])
    return out


def _gains_at(spec: ControllerSpec, G: dict[str, Any], key: str, s: np.ndarray) -> Any:
    """The gains at normalised times ``s``, column-major flattened ``(n_a nv, len(s))``: constants, or
    linear in the decision variables ``G[key]`` ``(n_free, n_g)``."""
    K, mask = (spec.kp, spec.kp_mask) if key == "kp" else (spec.kd, spec.kd_mask)
    if key not in G:
        return ca.DM(np.repeat(K.reshape(-1, order="F")[:, None], s.size, axis=1))
    rows, cols = np.nonzero(mask)  # the free entries in the order of K[mask] (row-major), as ClosedLoopNLP.gains reads them
    scatter = np.zeros((mask.size, rows.size))
    scatter[cols * mask.shape[0] + rows, np.arange(rows.size)] = 1.0  # into the column-major flattened gain
    return ca.mtimes(ca.mtimes(ca.DM(scatter), G[key]), ca.DM(gain_weights(s, spec.gain_points).T))


def build_closed_loop(scn: Scenario, spread: float = 1.0, kernels: bool | None = None) -> ClosedLoopNLP:
    r"""Build the closed-loop NLP (deterministic: the nominal robot; uncertain: every collocation point).

    Decision variables: ``t_f`` when free; the reference's free control points ``P``
    ``(n_ctrl - 2 n_fixed, nv)``; the feed-forward's control points ``F`` ``(n_ctrl, n_a)``
    (``controller.feedforward: spline``); the free gains ``kp``, ``kd`` ``(n_free, n_g)``
    (``controller.optimize_gains``); every point's states at the nodes ``x`` and midpoints
    ``x_mid`` (:class:`~chaosplan.transcription.HermiteSimpson`); the epigraph variables of
    the torques' standard deviations and the power slacks. No start is computed here
    (:meth:`ClosedLoopNLP.start`). ``spread`` < 1 moves the collocation points to that fraction of
    the declared spread (``solver.continuation``). ``kernels`` overrides the formulation's choice of
    per-node kernels (:meth:`Formulation.kernels`; tests).
    """
    spec, nv, nx, sp = _spec(scn), scn.nv, 2 * scn.nv, scn.spline
    act = spec.actuated
    n_a = act.size
    hs = HermiteSimpson(scn.s_nodes)
    thetas, pis, proj = scn.spread_points(spread)
    n_cp = pis.shape[0]

    b = ClosedLoop.builder(scn, kernels)
    t_f = final_time(b, scn)
    n_fix = scn.n_fixed_end
    Pf = b.variable("P", (sp.n_ctrl - 2 * n_fix, nv))
    head, tail = scn.end_control_points(t_f)
    P = ca.vertcat(symbolic(head), Pf, symbolic(tail))
    F = b.variable("F", (sp.n_ctrl, n_a)) if spec.feedforward else None
    G = _gain_variables(b, spec)
    st = hs.states(b, nx, n_cp, *state_bounds(scn), scn.planning_starts(spread))

    def inputs(name: str, s: np.ndarray) -> tuple[list[Any], Any, Any, Any]:
        """The reference spline's values and derivatives in normalised time ``(nv, m)`` each, feed-forward
        ``(n_a, m)``, gains ``(n_a nv, m)`` at ``s``."""
        R = [b.lift(f"ref{k}_{name}", ca.mtimes(sp.basis_casadi(s, k), P)).T for k in range(3)]
        ff = b.lift(f"ff_{name}", ca.mtimes(sp.basis_casadi(s, 0), F)).T if F is not None else ca.DM.zeros(n_a, s.size)
        return R, ff, _gains_at(spec, G, "kp", s), _gains_at(spec, G, "kd", s)

    law, f = _scaled_law(torque_function(spec, scn.dynamics, scn.pi_nominal)), actuated_dynamics(scn)
    RN, ffN, kpN, kdN = inputs("nodes", hs.s)
    RM, ffM, kpM, kdM = inputs("mid", hs.s_mid)
    rN, rM = RN[0], RM[0]  # q_ref (nv, m)
    # Every point's applied torques (lifted with kernels: the law and ABA are differentiated apart),
    # then its dynamics.
    t_f_arg = ca.reshape(t_f, 1, 1)
    read = _encoder_shifts(scn, thetas)  # what each point's controller reads of its state: x + its encoder offsets
    Tn = [b.lift(f"tau_nodes_{k}", b.call(law, X + sh, *RN, t_f_arg, ffN, kpN, kdN)) for k, (X, sh) in enumerate(zip(st.nodes, read))]
    Tm = [b.lift(f"tau_mid_{k}", b.call(law, Xm + sh, *RM, t_f_arg, ffM, kpM, kdM)) for k, (Xm, sh) in enumerate(zip(st.mids, read))]
    Dn, Dm = noise_commands(scn, thetas, pis, [hs.s, hs.s_mid], act)  # (n_a, m) per point: the noise as a command
    hs.defects(b, t_f, st, [b.call(f, X, T + D, ca.DM(pk)) for X, T, D, pk in zip(st.nodes, Tn, Dn, pis)],
               [b.call(f, Xm, T + D, ca.DM(pk)) for Xm, T, D, pk in zip(st.mids, Tm, Dm, pis)])

    # The applied torque, feedback included: mu +/- alpha sigma at the nodes and midpoints (Eq. 48, 56).
    T_all = [_delivered(scn, ca.horzcat(a, m), pk) for a, m, pk in zip(Tn, Tm, pis)]  # (n_a, 2N - 1) per point
    mu, var = mean_variance(proj, T_all)
    TorqueBounds(*(x[act] for x in torque_bounds(scn)), scn.alpha).apply(b, mu, var if n_cp > 1 else None)

    term = scn.terminal_error
    fk = scn.dynamics.frame_placement(str(term.frame)) if term.kind == "frame" else None
    errors = terminal_errors(term.kind, st.ends, scn.qf, scn.vf, range(nv), fk)
    scn.terminal.apply(b, st.ends, np.concatenate([scn.qf, scn.vf]), errors, proj)
    state_geometry(scn, b, st, proj)

    # At the nodes and midpoints (Simpson): the applied torques, the actuated joints' velocities, the tracking error
    def coeffs(per_point: Any) -> list[Any]:
        return symbolic_coefficients(proj, [ca.horzcat(per_point(X), per_point(Xm)) for X, Xm in zip(st.nodes, st.mids)])

    V = coeffs(lambda X: X[nv + act, :])
    E = symbolic_coefficients(proj, [ca.horzcat(X[:nv, :] - rN[:nv, :], Xm[:nv, :] - rM[:nv, :]) for X, Xm in zip(st.nodes, st.mids)])
    q = Quantities(t_f, scn.joint_weights[act], hs.simpson_weights, symbolic_coefficients(proj, T_all), V, scn.planning_quadrature,
                   tracking_error=E)
    apply_objective(b, q, scn.objective_terms)

    return ClosedLoopNLP(scn, b.build(assemble_derivatives=True), thetas, pis, proj, hs, spread)


def solve_closed_loop(nlp: ClosedLoopNLP, progress: TextIO | None = None, warm_start: Plan | None = None) -> PlanResult:
    """Solve with IPOPT (exact Hessian) through the continuation's stages (:func:`solve_starts`): the
    closed-loop plan, the solution and the NLP's states.

    ``solver.continuation``: the same NLP at fractions of the declared spread first, each stage from the
    last (the variables are the same at every spread, so a stage's solution is the next one's start).

    Raises:
        PlanningError: IPOPT failed (status, iterations, worst violation).
        ConfigError: A warm start that does not fit.
    """
    scn = nlp.scenario
    # A refinement round starts from the last round's solution (Problem.warm): the continuation's stages, built and
    # solved anew, would be thrown away for it
    again = nlp.problem.warm_fits
    stages = [build_closed_loop(scn, f) for f in (scn.continuation if nlp.n_cp > 1 and not again else [])] + [nlp]
    label = "initial_guess" if warm_start is None else scn.warm_start_label
    t_f0 = scn.t_f_initial if warm_start is None else float(warm_start.t_f)

    def describe(stage: ClosedLoopNLP) -> str:
        return f", spread {stage.spread:g}"

    sol, _ = solve_starts([Start(label, t_f0, lazy(lambda: nlp.start(warm_start)))], stages, ClosedLoop.solver_options(scn), progress,
                          describe=describe)
    return PlanResult(nlp.plan(sol.values), sol, nlp.states(sol.values))


class ClosedLoop(Formulation):
    """The closed loop: a reference, feed-forward and gains; every collocation point's robot under the
    controller, per-node kernels (the law and ABA, each one Function differentiated once)."""

    name = "closed_loop"

    @classmethod
    def pivot_order(cls, scn: Any) -> int:
        """AMD: the Panda shelf closed loop's IPOPT time 249 s -> 69 s (docs/benchmarks_arms.md "MUMPS's ordering")."""
        return 0

    build = staticmethod(build_closed_loop)
    solve = staticmethod(solve_closed_loop)
    replayer = staticmethod(closed_loop_replayer)

    def evaluate(self, scenario: Scenario, result: PlanResult, n_grid: int = 401, transcription: bool = True) -> ClosedLoopEvaluation:
        return evaluate_closed_loop(scenario, result.plan, result.states, n_grid, transcription)
