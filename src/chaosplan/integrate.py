r"""Adaptive replay of a torque plan: the forward dynamics integrated independently of the NLP.

A forward-dynamics plan (``Plan.quantity == "tau"``) prescribes the joint torques
:math:`\tau(t)` as a B-spline. :func:`replay_forward` integrates

.. math::

    \dot q = \dot q, \qquad \ddot q = \mathrm{ABA}(q, \dot q, \tau(t); \theta)

with ``pin.aba`` on a given ``pin.Model`` (the robot at one value of its uncertain
parameters) and ``scipy.integrate.solve_ivp`` (DOP853, an explicit Runge-Kutta
method of order 8 with adaptive steps). Nothing here uses CasADi, the NLP's
transcription or chaosplan's dynamics: the torques are evaluated with
``scipy.interpolate.BSpline`` on the plan's knots, as any simulator replaying
``plan.json`` would.

The spline is a piecewise polynomial, smooth inside a knot span but only
:math:`C^{p-1}` at the knots, so the integration restarts at every interior knot
(step-size control never straddles a loss of smoothness).

This replay is the reference the NLP's states are measured against
(:func:`chaosplan.formulations.forward.transcription_error`) and what the Monte
Carlo validation runs for every sampled robot.

A hybrid plan (``Plan.quantity == "q"`` with ``Plan.driven_joints`` the actuated
joints, Eq. 15-16) prescribes the actuated joints' motion :math:`{}^a q(t)`;
:func:`replay_hybrid` integrates the unactuated joints only,

.. math::

    M_{uu}\,{}^u\ddot q = {}^u\tau - h_u(q, \dot q) - M_{ua}\,{}^a\ddot q(t),
    \qquad {}^u\tau = -k ({}^u q - q_{rest}) - d\,{}^u\dot q,

with ``pin.crba`` and ``pin.nonLinearEffects`` (the partitioned
:math:`M(q)\ddot q + h = S\tau`), and reports the torques ``pin.rnea`` needs for
the resulting motion (the actuated ones are the input the robot must supply).

A closed-loop plan (``Plan.formulation == "closed_loop"``) is the reference
:math:`q_{ref}(t)` of a tracking controller (``Plan.controller``,
:class:`chaosplan.controller.Controller`); :func:`replay_closed_loop` integrates
``pin.aba`` under the torque the controller applies to the robot's own state,
:math:`\tau(t, q, \dot q)`, with ``pin.rnea`` of the nominal model for
``computed_torque``, and :func:`closed_loop_transition` its state-transition matrix.

Every replay takes the robot's joint effects (``effects``,
:class:`chaosplan.uncertainty.effects.JointEffects`: friction, actuators, external wrenches and the
start's offsets; the armature is the model's): the plan's torques are then commands, and the robot
moves under :math:`k\odot\tau + \beta - f(\dot q) + J^T w`. The start is the caller's: a plan's moved by the
offsets is :meth:`~chaosplan.uncertainty.effects.JointEffects.start`.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from itertools import pairwise
from typing import Any

import numpy as np
import pinocchio as pin
from scipy.integrate import solve_ivp
from scipy.interpolate import BSpline

from chaosplan.bspline import ClampedBSpline
from chaosplan.errors import ChaosplanError
from chaosplan.plan import Plan
from chaosplan.uncertainty.effects import JointEffects

__all__ = [
    "ClosedLoopReplay",
    "HybridReplay",
    "Replay",
    "closed_loop_transition",
    "forward_transition",
    "hybrid_transition",
    "position_spline",
    "replay_closed_loop",
    "replay_forward",
    "replay_hybrid",
    "torque_spline",
]


@dataclass
class Replay:
    """A replayed trajectory.

    Attributes:
        t: Times [s], ``(n_t,)``.
        q: Joint positions, ``(n_t, nq)`` [rad] / [m].
        v: Joint velocities, ``(n_t, nv)``.
        n_rhs: Number of ``pin.aba`` evaluations the integrator used.
    """

    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    n_rhs: int


def _scipy_evaluate_spline() -> Callable[..., np.ndarray] | None:
    """scipy's routine that ``BSpline.__call__`` evaluates with (``_dierckx.evaluate_spline``, scipy >= 1.15), if it is
    there and gives ``__call__``'s values on a test spline; else None (then :class:`_TimeSpline` is a plain ``BSpline``)."""
    try:
        from scipy.interpolate._dierckx import evaluate_spline
    except ImportError:
        return None
    test = BSpline(np.array([0.0, 0.0, 0.0, 0.3, 1.0, 1.0, 1.0]), np.array([[1.0, -2.0], [0.5, 3.0], [2.0, 1.0], [-1.0, 0.25]]), 2,
                   extrapolate=False)
    try:
        ok = all(np.array_equal(evaluate_spline(test.t, test.c, 2, np.array([x]), 0, False)[0], test(x), equal_nan=True)
                 for x in (0.0, 0.1, 0.3, 0.77, 1.0, 1.5))
    except Exception:  # another signature: not the routine this was written for
        return None
    return evaluate_spline if ok else None


_EVALUATE_SPLINE = _scipy_evaluate_spline()


class _TimeSpline(BSpline):
    """A ``BSpline`` called at one time at a time, as the replays' right-hand sides call it (tens of thousands of times
    per replay): such a call goes to scipy's evaluation routine directly, past ``BSpline.__call__``'s array handling,
    which took four fifths of the call. The same routine on the same arrays, so the same numbers; any other call
    (arrays of times, derivatives) is ``BSpline.__call__``."""

    def __call__(self, x: Any, nu: int = 0, extrapolate: Any = None) -> np.ndarray:
        if (_EVALUATE_SPLINE is None or nu != 0 or extrapolate is not None or not isinstance(x, float) or self.axis != 0
                or not isinstance(self.extrapolate, bool)):
            return super().__call__(x, nu, extrapolate)
        flat = self.__dict__.get("_flat")
        if flat is None:
            c = np.ascontiguousarray(self.c, dtype=float)
            flat = self.__dict__["_flat"] = (np.ascontiguousarray(self.t, dtype=float), c.reshape(c.shape[0], -1), c.shape[1:])
        t, c, shape = flat
        return _EVALUATE_SPLINE(t, c, self.k, np.array([x], dtype=float), 0, self.extrapolate).reshape(shape)


def _spline_in_seconds(plan: Plan) -> BSpline:
    """The plan's spline as a ``scipy.interpolate.BSpline`` on its knots in seconds (no extrapolation)."""
    knots = plan.spline.knots_seconds(plan.t_f)
    return _TimeSpline(knots, np.asarray(plan.control_points, dtype=float), plan.degree, extrapolate=False)


def torque_spline(plan: Plan) -> BSpline:
    """The plan's torques :math:`\\tau(t)` [N m] as a ``scipy.interpolate.BSpline`` on its knots in seconds.

    Raises:
        ChaosplanError: The plan does not parameterise torques.
    """
    if plan.quantity != "tau":
        raise ChaosplanError(f"replay_forward needs a torque plan (quantity 'tau'), got quantity {plan.quantity!r}")
    return _spline_in_seconds(plan)


# --------------------------------------------------------------------------- #
# Shared by both replays: checks and the knot-span-wise integration
# --------------------------------------------------------------------------- #
def _check_nq_equals_nv(model: pin.Model, who: str) -> tuple[int, int]:
    """``(nq, nv)`` of the model, refused unless equal (revolute/prismatic joints only)."""
    nq, nv = int(model.nq), int(model.nv)
    if nq != nv:
        raise ChaosplanError(f"{who} supports nq == nv only (revolute/prismatic joints); model has nq={nq}, nv={nv}")
    return nq, nv


def _initial_state(q0: np.ndarray, v0: np.ndarray, nq: int, nv: int) -> tuple[np.ndarray, np.ndarray]:
    """``q0`` ``(nq,)`` and ``v0`` ``(nv,)`` as flat float arrays, their sizes checked."""
    q0 = np.asarray(q0, dtype=float).reshape(-1)
    v0 = np.asarray(v0, dtype=float).reshape(-1)
    if q0.size != nq or v0.size != nv:
        raise ChaosplanError(f"initial state has sizes ({q0.size}, {v0.size}); the model needs ({nq}, {nv})")
    return q0, v0


def _applied(model: pin.Model, data: pin.Data, effects: JointEffects | None) -> Callable[..., np.ndarray]:
    """``applied(q, v, tau, t) ->`` the generalized force ``pin.aba`` takes at time ``t``: ``tau`` itself without effects."""
    if effects is None:
        return lambda q, v, tau, t=None: tau
    return lambda q, v, tau, t=None: effects.applied(model, data, q, v, tau, t)


def _differenced(rhs: Callable[[float, np.ndarray], np.ndarray]) -> Callable[[float, np.ndarray], np.ndarray]:
    """``jac(t, x)``: central differences of ``rhs`` in ``x`` (step ``1e-6 (1 + |x_i|)``, relative error about ``1e-10``)."""
    def jac(t: float, x: np.ndarray) -> np.ndarray:
        cols = []
        for i in range(x.size):
            e = np.zeros(x.size)
            e[i] = 1e-6 * (1.0 + abs(x[i]))
            cols.append((rhs(t, x + e) - rhs(t, x - e)) / (2 * e[i]))
        return np.column_stack(cols)
    return jac


def _checked_times(t_eval: np.ndarray, t_f: float, t_start: float = 0.0) -> np.ndarray:
    """Non-empty output times, checked non-decreasing within ``[t_start, t_f]`` (round-off allowed) and clipped onto it."""
    if not 0.0 <= t_start <= t_f:
        raise ChaosplanError(f"t_start = {t_start:g} s is outside [0, t_f = {t_f:g}] s")
    tol = 1e-12 * (1 + t_f)
    if np.any(np.diff(t_eval) < 0) or t_eval[0] < t_start - tol or t_eval[-1] > t_f + tol:
        raise ChaosplanError(f"t_eval must be non-decreasing within [t_start = {t_start:g}, t_f = {t_f:g}] s")
    return np.clip(t_eval, t_start, t_f)


def _integrate_by_knot_span(
    rhs: Callable[[float, np.ndarray], np.ndarray],
    x0: np.ndarray,
    plan: Plan,
    t_eval: np.ndarray,
    rtol: float,
    atol: float,
    who: str,
    t_start: float = 0.0,
    extra_breaks: np.ndarray | None = None,
) -> np.ndarray:
    """The states ``(len(t_eval), len(x0))`` at ``t_eval`` from DOP853, restarted at every knot of the plan
    (and at ``extra_breaks`` [s], e.g. the kinks of piecewise-linear gains).

    ``x0`` is the state at ``t_start``; the integration stops at the end of the span
    that holds the last output time. Output times on a span boundary go to the span they end.
    """
    t_f = float(plan.t_f)
    knots = plan.spline.knots_seconds(t_f)
    if extra_breaks is not None:
        knots = np.concatenate([knots, np.asarray(extra_breaks, dtype=float)])
    breaks = np.unique(np.concatenate([[t_start], knots[(knots > t_start) & (knots < t_f)], [t_f]]))
    out = np.empty((t_eval.size, x0.size))
    x = x0
    done = t_eval <= t_start
    out[done] = x
    for a, b in pairwise(breaks):
        if a >= t_eval[-1]:
            break
        sel = (t_eval > a) & (t_eval <= b)
        ts, where = np.unique(np.concatenate([t_eval[sel], [b]]), return_inverse=True)  # strictly increasing, ends at b
        sol = solve_ivp(rhs, (a, b), x, method="DOP853", t_eval=ts, rtol=rtol, atol=atol)
        if sol.status != 0 or sol.y.shape[1] != ts.size:
            raise ChaosplanError(f"{who}: integration failed on [{a:g}, {b:g}] s: {sol.message}")
        out[sel] = sol.y[:, where[:-1]].T
        x = sol.y[:, -1]
    return out


# --------------------------------------------------------------------------- #
# Forward replay
# --------------------------------------------------------------------------- #
def replay_forward(
    model: pin.Model,
    tau_plan: Plan,
    q0: np.ndarray,
    v0: np.ndarray,
    t_eval: np.ndarray,
    rtol: float = 1e-10,
    atol: float = 1e-10,
    t_start: float = 0.0,
    effects: JointEffects | None = None,
) -> Replay:
    """Integrate the robot's forward dynamics under a torque plan.

    Args:
        model: The robot at one value of its uncertain parameters (e.g.
            ``UncertainInertia.model_at(theta)``); it is read, not modified.
        tau_plan: A plan with ``quantity == "tau"`` (one column per joint, in the
            model's joint order).
        q0: Joint positions at ``t_start``, ``(nq,)``.
        v0: Joint velocities at ``t_start``, ``(nv,)``.
        t_eval: Output times [s] in ``[t_start, t_f]``, non-decreasing.
        rtol: Relative tolerance of ``solve_ivp``.
        atol: Absolute tolerance of ``solve_ivp``.
        t_start: The time [s] of the initial state (0: the plan's start; a later time
            replays one stretch from a given state, e.g. one NLP interval).
        effects: The robot's joint effects (the torques are then commands); its start is ``q0``, ``v0`` as given
            (:meth:`JointEffects.start` moves a plan's by the offsets).

    Returns:
        The states at ``t_eval``.

    Raises:
        ChaosplanError: Wrong sizes, times outside the plan, or an integration failure
            (the message carries the solver's).
    """
    nq, nv = _check_nq_equals_nv(model, "replay_forward")
    q0, v0 = _initial_state(q0, v0, nq, nv)
    if tau_plan.control_points.shape[1] != nv:
        raise ChaosplanError(f"the plan has {tau_plan.control_points.shape[1]} torque columns; the model has nv = {nv}")
    t_eval = np.asarray(t_eval, dtype=float).reshape(-1)
    t_f = float(tau_plan.t_f)
    if t_eval.size == 0:
        return Replay(t_eval, np.zeros((0, nq)), np.zeros((0, nv)), 0)
    t_eval = _checked_times(t_eval, t_f, t_start)

    tau = torque_spline(tau_plan)
    data = model.createData()
    applied = _applied(model, data, effects)
    counter = [0]

    def rhs(t: float, x: np.ndarray) -> np.ndarray:
        counter[0] += 1
        tau_t = tau(min(max(t, 0.0), t_f))
        a = pin.aba(model, data, x[:nq], x[nq:], applied(x[:nq], x[nq:], tau_t, t))
        return np.concatenate([x[nq:], a])

    out = _integrate_by_knot_span(rhs, np.concatenate([q0, v0]), tau_plan, t_eval, rtol, atol, "replay_forward", t_start)
    return Replay(t_eval, out[:, :nq].copy(), out[:, nq:].copy(), counter[0])


# --------------------------------------------------------------------------- #
# Hybrid replay
# --------------------------------------------------------------------------- #
@dataclass
class HybridReplay:
    """A replayed hybrid plan: the actuated joints follow the spline, the unactuated ones are integrated.

    Attributes:
        t: Times [s], ``(n_t,)``.
        q: Joint positions of every joint, ``(n_t, nq)`` [rad] / [m].
        v: Joint velocities, ``(n_t, nv)``.
        a: Joint accelerations, ``(n_t, nv)`` (actuated: the spline's; unactuated: the dynamics').
        tau: ``pin.rnea(q, v, a)``, ``(n_t, nv)`` [N m]: the actuated joints' input torques,
            and the unactuated joints' passive torque (zero without one) up to round-off.
        n_rhs: Number of right-hand-side evaluations (``pin.crba`` + ``pin.nonLinearEffects``) of the integrator.
    """

    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    a: np.ndarray
    tau: np.ndarray
    n_rhs: int


def position_spline(plan: Plan) -> BSpline:
    """The plan's driven joint positions :math:`{}^a q(t)` as a ``scipy.interpolate.BSpline`` on its knots in seconds.

    Raises:
        ChaosplanError: The plan does not parameterise joint positions.
    """
    if plan.quantity != "q":
        raise ChaosplanError(f"replay_hybrid needs a joint-position plan (quantity 'q'), got quantity {plan.quantity!r}")
    return _spline_in_seconds(plan)


def _passive_torque(k: np.ndarray, rest: np.ndarray, d: np.ndarray, q_u: np.ndarray, v_u: np.ndarray) -> np.ndarray:
    """The unactuated joints' spring/damper torque ``-k (q_u - rest) - d v_u`` (the replays' copy of
    ``HybridSplit.passive_torque``: a plan file carries these arrays, not a scenario)."""
    return -k * (q_u - rest) - d * v_u


def _passive_arrays(names: list[str], unactuated: list[int], passive: Mapping[str, Mapping[str, float]] | None) -> tuple[np.ndarray, ...]:
    """Stiffness, rest and damping of the unactuated joints from ``{joint: {stiffness, rest, damping}}``."""
    k, r, d = (np.zeros(len(unactuated)) for _ in range(3))
    una_names = [names[j] for j in unactuated]
    for name, spec in (passive or {}).items():
        if name not in una_names:
            raise ChaosplanError(f"passive torque on {name!r}, which is not an unactuated joint of the plan; unactuated: {una_names}")
        unknown = set(spec) - {"stiffness", "rest", "damping"}
        if unknown:
            raise ChaosplanError(f"passive torque of {name!r}: unknown keys {sorted(unknown)} (stiffness, rest, damping)")
        i = una_names.index(name)
        k[i], r[i], d[i] = float(spec.get("stiffness", 0.0)), float(spec.get("rest", 0.0)), float(spec.get("damping", 0.0))
    return k, r, d


def _joint_partition(model: pin.Model, plan: Plan) -> tuple[list[str], list[int], list[int]]:
    """The model's joint names and the indices of the plan's driven (actuated) and of the other joints.

    Raises:
        ChaosplanError: The plan drives a joint the model lacks, every joint, or has a
            spline column count other than its driven joints'.
    """
    names = [str(n) for n in list(model.names)[1:]]
    act = []
    for name in plan.driven:
        if name not in names:
            raise ChaosplanError(f"the plan drives joint {name!r}, which the model does not have; its joints: {names}")
        act.append(names.index(name))
    una = [i for i in range(int(model.nv)) if i not in act]
    if not una:
        raise ChaosplanError("replay_hybrid: the plan drives every joint (nothing to integrate); replay it kinematically")
    if plan.control_points.shape[1] != len(act):
        raise ChaosplanError(f"the plan has {plan.control_points.shape[1]} spline columns for {len(act)} driven joints")
    return names, act, una


class _HybridDynamics:
    r"""The right-hand side of the unactuated joints' equation (Eq. 15-16) under a driven motion.

    :math:`M_{uu}\,{}^u\ddot q = {}^u\tau - h_u - M_{ua}\,{}^a\ddot q(t)` with the passive torque
    :math:`{}^u\tau = -k ({}^u q - q_{rest}) - d\,{}^u\dot q`; the state ``y`` is
    :math:`({}^u q, {}^u\dot q)`. ``n_rhs`` counts the calls of :meth:`rhs`.
    """

    def __init__(self, model: pin.Model, qa_spl: BSpline, act: list[int], una: list[int],
                 passive: tuple[np.ndarray, ...], t_f: float, effects: JointEffects | None = None) -> None:
        self.model, self.data, self.effects = model, model.createData(), effects
        self.qa_spl, self.va_spl, self.aa_spl = qa_spl, qa_spl.derivative(1), qa_spl.derivative(2)
        self.act, self.una, self.n_u = act, una, len(una)
        self.k, self.r, self.d = passive
        self.nq, self.nv = int(model.nq), int(model.nv)
        self.t_f = t_f
        self.n_rhs = 0

    def full_state(self, t: float, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Every joint's q, v and the driven joints' acceleration (the others' 0) at time ``t``."""
        act, una, n_u = self.act, self.una, self.n_u
        tc = min(max(t, 0.0), self.t_f)
        q, v, a = np.empty(self.nq), np.empty(self.nv), np.zeros(self.nv)
        q[act], v[act], a[act] = self.qa_spl(tc), self.va_spl(tc), self.aa_spl(tc)
        q[una], v[una] = y[:n_u], y[n_u:]
        return q, v, a

    def accel_u(self, q: np.ndarray, v: np.ndarray, a_act: np.ndarray) -> np.ndarray:
        """The unactuated joints' acceleration, from ``pin.crba`` (symmetrised) and ``pin.nonLinearEffects``."""
        model, data, act, una = self.model, self.data, self.act, self.una
        M = pin.crba(model, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        h = pin.nonLinearEffects(model, data, q, v)
        if self.effects is not None:  # friction and wrenches: M a + h = the motors' (and springs') torque
            h = h + self.effects.friction(v) - self.effects.external(model, data, q)
        tau_u = _passive_torque(self.k, self.r, self.d, q[una], v[una])
        force = tau_u - h[una] - M[np.ix_(una, act)] @ a_act
        return np.linalg.solve(M[np.ix_(una, una)], force)

    def rhs(self, t: float, y: np.ndarray) -> np.ndarray:
        self.n_rhs += 1
        q, v, a = self.full_state(t, y)
        return np.concatenate([y[self.n_u:], self.accel_u(q, v, a[self.act])])

    def torque(self, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
        """Every joint's torque at the whole acceleration ``a``: ``pin.rnea``, with the effects what the motors deliver."""
        return pin.rnea(self.model, self.data, q, v, a) if self.effects is None else self.effects.required(self.model, self.data, q, v, a)

    def along(self, t_eval: np.ndarray, states: np.ndarray) -> tuple[np.ndarray, ...]:
        """Every joint's q, v, a and the ``pin.rnea`` torques, ``(n_t, nv)`` each, at the integrated ``states``."""
        Q, V, A, T = (np.empty((t_eval.size, self.nv)) for _ in range(4))
        for i, (ti, yi) in enumerate(zip(t_eval, states)):
            q, v, a = self.full_state(float(ti), yi)
            a[self.una] = self.accel_u(q, v, a[self.act])
            Q[i], V[i], A[i] = q, v, a
            T[i] = self.torque(q, v, a)
        return Q, V, A, T


def replay_hybrid(
    model: pin.Model,
    plan: Plan,
    q0: np.ndarray,
    v0: np.ndarray,
    t_eval: np.ndarray,
    passive: Mapping[str, Mapping[str, float]] | None = None,
    rtol: float = 1e-10,
    atol: float = 1e-10,
    t_start: float = 0.0,
    effects: JointEffects | None = None,
) -> HybridReplay:
    r"""Replay a hybrid plan: the driven joints follow its spline, the others are integrated (Eq. 15-16).

    The state :math:`({}^u q, {}^u\dot q)` of the joints the plan does not drive is
    integrated with ``solve_ivp`` (DOP853) under
    :math:`M_{uu}\,{}^u\ddot q = {}^u\tau - h_u - M_{ua}\,{}^a\ddot q(t)`, with
    ``pin.crba`` (upper triangle, symmetrised) and ``pin.nonLinearEffects``; the
    driven joints' :math:`q, \dot q, \ddot q` come from ``scipy.interpolate.BSpline``
    on the plan's knots. The integration restarts at every interior knot.

    Args:
        model: The robot at one value of its uncertain parameters (e.g.
            ``UncertainInertia.model_at(theta)``); it is read, not modified. Its joint
            names must contain the plan's ``driven`` joints.
        plan: A plan with ``quantity == "q"``; ``plan.driven`` names the actuated joints
            (one spline column each).
        q0: Joint positions of every joint at ``t_start``, ``(nq,)`` (the driven joints'
            entries are not used: their motion is the spline's).
        v0: Joint velocities at ``t_start``, ``(nv,)`` (likewise).
        t_eval: Output times [s] in ``[t_start, t_f]``, non-decreasing.
        passive: Passive torques of unactuated joints, ``{joint: {"stiffness": k [N m/rad],
            "rest": q_rest [rad], "damping": d [N m s/rad]}}``,
            :math:`\tau = -k (q - q_{rest}) - d \dot q`; None: zero torque.
        rtol: Relative tolerance of ``solve_ivp``.
        atol: Absolute tolerance of ``solve_ivp``.
        t_start: The time [s] of the initial state (as in :func:`replay_forward`).
        effects: The robot's joint effects (friction and wrenches in the equation).

    Returns:
        Positions, velocities, accelerations and ``pin.rnea`` torques at ``t_eval`` (with the effects: the
        torques the motors deliver, ``JointEffects.required``).

    Raises:
        ChaosplanError: Wrong sizes or names, times outside the plan, a plan that drives
            every joint or none, or an integration failure (the message carries the solver's).
    """
    nq, nv = _check_nq_equals_nv(model, "replay_hybrid")
    qa_spl = position_spline(plan)  # refuses a torque plan
    names, act, una = _joint_partition(model, plan)
    q0, v0 = _initial_state(q0, v0, nq, nv)
    t_eval = np.asarray(t_eval, dtype=float).reshape(-1)
    t_f = float(plan.t_f)
    empty = np.zeros((0, nv))
    if t_eval.size == 0:
        return HybridReplay(t_eval, empty, empty, empty, empty, 0)
    t_eval = _checked_times(t_eval, t_f, t_start)
    dyn = _HybridDynamics(model, qa_spl, act, una, _passive_arrays(names, una, passive), t_f, effects)
    states = _integrate_by_knot_span(dyn.rhs, np.concatenate([q0[una], v0[una]]), plan, t_eval, rtol, atol, "replay_hybrid", t_start)
    Q, V, A, T = dyn.along(t_eval, states)
    return HybridReplay(t_eval, Q, V, A, T, dyn.n_rhs)


# --------------------------------------------------------------------------- #
# Open-loop sensitivity: the state-transition matrix of a replay
# --------------------------------------------------------------------------- #
def _transition(
    rhs: Callable[[float, np.ndarray], np.ndarray],
    jac: Callable[[float, np.ndarray], np.ndarray],
    x0: np.ndarray,
    plan: Plan,
    rtol: float,
    atol: float,
    who: str,
    extra_breaks: np.ndarray | None = None,
) -> np.ndarray:
    r""":math:`\Phi(t_f, 0) = \partial x(t_f) / \partial x(0)` from the variational equation
    :math:`\dot\Phi = A(t)\,\Phi`, :math:`A = \partial f / \partial x` along the trajectory, :math:`\Phi(0) = I`."""
    n = x0.size

    def augmented(t: float, z: np.ndarray) -> np.ndarray:
        x, phi = z[:n], z[n:].reshape(n, n)
        return np.concatenate([rhs(t, x), (jac(t, x) @ phi).reshape(-1)])

    z0 = np.concatenate([x0, np.eye(n).reshape(-1)])
    z = _integrate_by_knot_span(augmented, z0, plan, np.array([float(plan.t_f)]), rtol, atol, who, extra_breaks=extra_breaks)[0]
    return z[n:].reshape(n, n)


def forward_transition(
    model: pin.Model, tau_plan: Plan, q0: np.ndarray, v0: np.ndarray, rtol: float = 1e-8, atol: float = 1e-8,
    effects: JointEffects | None = None,
) -> np.ndarray:
    r"""How a torque plan's open-loop replay amplifies a change of the state: :math:`\Phi = \partial x(t_f) / \partial x(0)`.

    :math:`x = (q, \dot q)`; the variational equation is integrated beside
    :func:`replay_forward`'s trajectory, with Pinocchio's analytic ABA derivatives
    (``pin.computeABADerivatives``): :math:`A = \begin{pmatrix} 0 & I \\ \partial\ddot q/\partial q & \partial\ddot q/\partial\dot q \end{pmatrix}`.
    Its largest singular value bounds, to first order, how much a state error anywhere
    early in the motion (an integration or transcription error, or a disturbance) grows by
    :math:`t_f`: a plan whose :math:`\|\Phi\|_2` is :math:`10^8` cannot be replayed open loop. With joint
    ``effects`` (friction, wrenches: no analytic derivatives of theirs here) :math:`A` is a central difference.

    Returns:
        :math:`\Phi`, ``(2 nv, 2 nv)`` (rows and columns: ``q`` [rad] then ``v`` [rad/s]).

    Raises:
        ChaosplanError: As :func:`replay_forward`.
    """
    nq, nv = _check_nq_equals_nv(model, "forward_transition")
    q0, v0 = _initial_state(q0, v0, nq, nv)
    if tau_plan.control_points.shape[1] != nv:
        raise ChaosplanError(f"the plan has {tau_plan.control_points.shape[1]} torque columns; the model has nv = {nv}")
    tau, t_f = torque_spline(tau_plan), float(tau_plan.t_f)
    data = model.createData()
    applied = _applied(model, data, effects)
    top = np.hstack([np.zeros((nv, nv)), np.eye(nv)])

    def rhs(t: float, x: np.ndarray) -> np.ndarray:
        return np.concatenate([x[nq:], pin.aba(model, data, x[:nq], x[nq:], applied(x[:nq], x[nq:], tau(min(max(t, 0.0), t_f)), t))])

    if effects is not None:
        return _transition(rhs, _differenced(rhs), np.concatenate([q0, v0]), tau_plan, rtol, atol, "forward_transition")

    def jac(t: float, x: np.ndarray) -> np.ndarray:
        da_dq, da_dv, _ = pin.computeABADerivatives(model, data, x[:nq], x[nq:], tau(min(max(t, 0.0), t_f)))
        return np.vstack([top, np.hstack([da_dq, da_dv])])

    return _transition(rhs, jac, np.concatenate([q0, v0]), tau_plan, rtol, atol, "forward_transition")


def hybrid_transition(
    model: pin.Model,
    plan: Plan,
    q0: np.ndarray,
    v0: np.ndarray,
    passive: Mapping[str, Mapping[str, float]] | None = None,
    rtol: float = 1e-8,
    atol: float = 1e-8,
    effects: JointEffects | None = None,
) -> np.ndarray:
    r""":math:`\Phi = \partial y(t_f) / \partial y(0)` of a hybrid plan's unactuated state :math:`y = ({}^u q, {}^u\dot q)`.

    As :func:`forward_transition`, for :func:`replay_hybrid`'s equation. Pinocchio has
    no derivatives of the partitioned equation :math:`M_{uu}\,{}^u\ddot q = \dots`, so
    :math:`A = \partial f / \partial y` is a central difference of the right-hand side
    (step :math:`10^{-6} (1 + |y_i|)`, relative error about :math:`10^{-10}`; ``2 n_u``
    evaluations, with :math:`n_u` the few unactuated joints).

    Returns:
        :math:`\Phi`, ``(2 n_u, 2 n_u)``.
    """
    nq, nv = _check_nq_equals_nv(model, "hybrid_transition")
    qa_spl = position_spline(plan)
    names, act, una = _joint_partition(model, plan)
    q0, v0 = _initial_state(q0, v0, nq, nv)
    dyn = _HybridDynamics(model, qa_spl, act, una, _passive_arrays(names, una, passive), float(plan.t_f), effects)
    return _transition(dyn.rhs, _differenced(dyn.rhs), np.concatenate([q0[una], v0[una]]), plan, rtol, atol, "hybrid_transition")


# --------------------------------------------------------------------------- #
# Closed-loop replay: the robot under its tracking controller
# --------------------------------------------------------------------------- #
@dataclass
class ClosedLoopReplay(HybridReplay):
    """A replayed closed-loop plan: the fields of :class:`HybridReplay`, with ``a`` from ``pin.aba`` and
    ``tau`` the torque applied to every joint (the controller's on the actuated joints, the
    passive one on the others); ``n_rhs`` counts the right-hand-side evaluations."""


class _ClosedLoop:
    r"""The closed loop :math:`\ddot q = \mathrm{ABA}(q, \dot q, \tau(t, q, \dot q))` of a plan and one robot.

    The reference and feed-forward are ``scipy.interpolate.BSpline`` on the plan's knots;
    the controller law is :meth:`chaosplan.controller.Controller.torque`.
    """

    def __init__(self, model: pin.Model, plan: Plan, nominal: pin.Model | None, passive: Mapping[str, Mapping[str, float]] | None,
                 effects: JointEffects | None = None) -> None:
        if plan.controller is None:
            raise ChaosplanError("replay_closed_loop needs a closed-loop plan (plan.controller is missing)")
        self.nq, self.nv = _check_nq_equals_nv(model, "replay_closed_loop")
        ctrl = plan.controller
        names = [str(n) for n in list(model.names)[1:]]
        if list(ctrl.joint_names) != names or plan.control_points.shape[1] != self.nv:
            raise ChaosplanError(f"the plan's controller is for joints {ctrl.joint_names}; the model has {names}")
        if ctrl.needs_nominal and nominal is None:
            raise ChaosplanError(f"replay_closed_loop: the plan's controller ({ctrl.law}{', nominal feed-forward' if ctrl.nominal_feedforward else ''}) needs the nominal model")
        self.model, self.data, self.ctrl, self.t_f = model, model.createData(), ctrl, float(plan.t_f)
        self.effects = effects
        self.applied = _applied(model, self.data, effects)
        self.nominal = None if nominal is None else (nominal, nominal.createData())
        ref = position_spline(plan)
        self.ref = (ref, ref.derivative(1), ref.derivative(2))
        self.ff = None
        if ctrl.feedforward is not None:
            spl = ClampedBSpline(ctrl.degree, ctrl.feedforward.shape[0])
            self.ff = BSpline(spl.knots_seconds(self.t_f), ctrl.feedforward, ctrl.degree, extrapolate=False)
        self.act = ctrl.actuated
        self.una = np.array([i for i in range(self.nv) if i not in set(ctrl.actuated.tolist())], dtype=int)
        self.k, self.rest, self.d = _passive_arrays(names, self.una.tolist(), passive)
        self.breaks = np.linspace(0.0, self.t_f, ctrl.n_g)[1:-1] if ctrl.n_g > 1 else None
        self.n_rhs = 0

    def _at(self, t: float) -> tuple[tuple[np.ndarray, ...], np.ndarray, np.ndarray, np.ndarray]:
        tc = min(max(t, 0.0), self.t_f)
        ref = tuple(np.asarray(r(tc), dtype=float) for r in self.ref)
        ff = np.zeros(self.act.size) if self.ff is None else np.asarray(self.ff(tc), dtype=float)
        if self.ctrl.n_g == 1:
            kp, kd = self.ctrl.kp[0], self.ctrl.kd[0]
        else:
            kp, kd = (K[0] for K in self.ctrl.gains_at(np.array([tc]), self.t_f))
        return ref, ff, kp, kd

    def torque(self, t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """The controller's command on the actuated joints and the passive torque on the others."""
        ref, ff, kp, kd = self._at(t)
        tau = np.zeros(self.nv)
        read = q if self.effects is None or self.effects.encoder is None else q + self.effects.encoder  # what the encoders report
        tau[self.act] = self.ctrl.torque(read, v, ref, ff, kp, kd, self.nominal)
        tau[self.una] = _passive_torque(self.k, self.rest, self.d, q[self.una], v[self.una])
        return tau

    def rhs(self, t: float, x: np.ndarray) -> np.ndarray:
        self.n_rhs += 1
        q, v = x[: self.nq], x[self.nq :]
        return np.concatenate([v, pin.aba(self.model, self.data, q, v, self.applied(q, v, self.torque(t, q, v), t))])

    def jac(self, t: float, x: np.ndarray) -> np.ndarray:
        r"""``d(q̇, q̈)/d(q, v)``: ABA's derivatives (``pin.computeABADerivatives``) and the law's,
        :math:`\partial\ddot q/\partial x + M^{-1}\,\partial\tau/\partial x` (``pin.computeRNEADerivatives``
        of the nominal model for ``computed_torque``)."""
        q, v = x[: self.nq], x[self.nq :]
        nv = self.nv
        da_dq, da_dv, minv = (np.array(m) for m in pin.computeABADerivatives(self.model, self.data, q, v, self.torque(t, q, v)))
        minv = np.triu(minv) + np.triu(minv, 1).T  # Pinocchio fills the upper triangle of M^-1
        ref, _, kp, kd = self._at(t)
        dtau_dq, dtau_dv = np.zeros((nv, nv)), np.zeros((nv, nv))
        dtau_dq[self.act], dtau_dv[self.act] = self.ctrl.torque_derivatives(q, v, ref, kp, kd, self.nominal)
        dtau_dq[self.una, self.una] = -self.k
        dtau_dv[self.una, self.una] = -self.d
        top = np.hstack([np.zeros((nv, nv)), np.eye(nv)])
        return np.vstack([top, np.hstack([da_dq + minv @ dtau_dq, da_dv + minv @ dtau_dv])])


def replay_closed_loop(
    model: pin.Model,
    plan: Plan,
    q0: np.ndarray,
    v0: np.ndarray,
    t_eval: np.ndarray,
    nominal: pin.Model | None = None,
    passive: Mapping[str, Mapping[str, float]] | None = None,
    rtol: float = 1e-10,
    atol: float = 1e-10,
    t_start: float = 0.0,
    effects: JointEffects | None = None,
) -> ClosedLoopReplay:
    """Integrate the robot under the plan's tracking controller (DOP853, restarted at every knot).

    Args:
        model: The robot at one value of its uncertain parameters (read, not modified).
        plan: A closed-loop plan (``plan.controller`` set; its spline is the reference of every joint).
        q0, v0: The state at ``t_start``.
        t_eval: Output times [s] in ``[t_start, t_f]``, non-decreasing.
        nominal: The nominal robot (the model a ``computed_torque`` controller knows).
        passive: Passive torques of the unactuated joints (``plan.passive``).
        effects: The robot's joint effects (friction, actuators, wrenches).

    Returns:
        States, accelerations and the applied torques at ``t_eval`` (with actuator effects: as the motors deliver them).

    Raises:
        ChaosplanError: Not a closed-loop plan, wrong sizes, or an integration failure.
    """
    loop = _ClosedLoop(model, plan, nominal, passive, effects)
    q0, v0 = _initial_state(q0, v0, loop.nq, loop.nv)
    t_eval = np.asarray(t_eval, dtype=float).reshape(-1)
    if t_eval.size == 0:
        z = np.zeros((0, loop.nv))
        return ClosedLoopReplay(t_eval, z, z, z, z, 0)
    t_eval = _checked_times(t_eval, loop.t_f, t_start)
    out = _integrate_by_knot_span(loop.rhs, np.concatenate([q0, v0]), plan, t_eval, rtol, atol, "replay_closed_loop", t_start, loop.breaks)
    n_rhs = loop.n_rhs
    Q, V = out[:, : loop.nq].copy(), out[:, loop.nq :].copy()
    T = np.stack([loop.torque(float(t), q, v) for t, q, v in zip(t_eval, Q, V)])
    A = np.stack([pin.aba(model, loop.data, q, v, loop.applied(q, v, tau, float(t))) for t, q, v, tau in zip(t_eval, Q, V, T)])
    if effects is not None:
        T = np.stack([effects.delivered(tau) for tau in T])
    return ClosedLoopReplay(t_eval, Q, V, A, T, n_rhs)


def closed_loop_transition(
    model: pin.Model,
    plan: Plan,
    q0: np.ndarray,
    v0: np.ndarray,
    nominal: pin.Model | None = None,
    passive: Mapping[str, Mapping[str, float]] | None = None,
    rtol: float = 1e-8,
    atol: float = 1e-8,
    effects: JointEffects | None = None,
) -> np.ndarray:
    r""":math:`\Phi = \partial x(t_f) / \partial x(0)` of the closed loop (as :func:`forward_transition`).

    The feedback enters :math:`A = \partial f/\partial x` through the law's derivatives
    (:meth:`_ClosedLoop.jac`): gains that stabilise the motion make :math:`\|\Phi\|_2` small
    where the open-loop plan's is large.
    """
    loop = _ClosedLoop(model, plan, nominal, passive, effects)
    q0, v0 = _initial_state(q0, v0, loop.nq, loop.nv)
    return _transition(loop.rhs, loop.jac if effects is None else _differenced(loop.rhs), np.concatenate([q0, v0]), plan, rtol, atol, "closed_loop_transition", loop.breaks)
