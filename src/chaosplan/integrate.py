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
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import pairwise

import numpy as np
import pinocchio as pin
from scipy.integrate import solve_ivp
from scipy.interpolate import BSpline

from chaosplan.errors import ChaosplanError
from chaosplan.plan import Plan

__all__ = ["Replay", "replay_forward", "torque_spline"]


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


def torque_spline(plan: Plan) -> BSpline:
    """The plan's torques :math:`\\tau(t)` [N m] as a ``scipy.interpolate.BSpline`` on its knots in seconds.

    Raises:
        ChaosplanError: The plan does not parameterise torques.
    """
    if plan.quantity != "tau":
        raise ChaosplanError(f"replay_forward needs a torque plan (quantity 'tau'), got quantity {plan.quantity!r}")
    knots = plan.spline.knots_seconds(plan.t_f)
    return BSpline(knots, np.asarray(plan.control_points, dtype=float), plan.degree, extrapolate=False)


def replay_forward(
    model: pin.Model,
    tau_plan: Plan,
    q0: np.ndarray,
    v0: np.ndarray,
    t_eval: np.ndarray,
    rtol: float = 1e-10,
    atol: float = 1e-10,
) -> Replay:
    """Integrate the robot's forward dynamics under a torque plan.

    Args:
        model: The robot at one value of its uncertain parameters (e.g.
            ``UncertainInertia.model_at(theta)``); it is read, not modified.
        tau_plan: A plan with ``quantity == "tau"`` (one column per joint, in the
            model's joint order).
        q0: Initial joint positions, ``(nq,)``.
        v0: Initial joint velocities, ``(nv,)``.
        t_eval: Output times [s] in ``[0, t_f]``, non-decreasing.
        rtol: Relative tolerance of ``solve_ivp``.
        atol: Absolute tolerance of ``solve_ivp``.

    Returns:
        The states at ``t_eval``.

    Raises:
        ChaosplanError: Wrong sizes, times outside the plan, or an integration failure
            (the message carries the solver's).
    """
    nq, nv = int(model.nq), int(model.nv)
    if nq != nv:
        raise ChaosplanError(f"replay_forward supports nq == nv only (revolute/prismatic joints); model has nq={nq}, nv={nv}")
    q0 = np.asarray(q0, dtype=float).reshape(-1)
    v0 = np.asarray(v0, dtype=float).reshape(-1)
    if q0.size != nq or v0.size != nv:
        raise ChaosplanError(f"initial state has sizes ({q0.size}, {v0.size}); the model needs ({nq}, {nv})")
    if tau_plan.control_points.shape[1] != nv:
        raise ChaosplanError(f"the plan has {tau_plan.control_points.shape[1]} torque columns; the model has nv = {nv}")
    t_eval = np.asarray(t_eval, dtype=float).reshape(-1)
    t_f = float(tau_plan.t_f)
    if t_eval.size == 0:
        return Replay(t_eval, np.zeros((0, nq)), np.zeros((0, nv)), 0)
    if np.any(np.diff(t_eval) < 0) or t_eval[0] < -1e-12 or t_eval[-1] > t_f * (1 + 1e-12) + 1e-12:
        raise ChaosplanError(f"t_eval must be non-decreasing within [0, t_f = {t_f:g}] s")
    t_eval = np.clip(t_eval, 0.0, t_f)

    tau = torque_spline(tau_plan)
    data = model.createData()
    counter = [0]

    def rhs(t: float, x: np.ndarray) -> np.ndarray:
        counter[0] += 1
        tau_t = tau(min(max(t, 0.0), t_f))
        a = pin.aba(model, data, x[:nq], x[nq:], tau_t)
        return np.concatenate([x[nq:], a])

    # Integrate knot span by knot span; output times on a span boundary go to the span they end.
    breaks = np.unique(np.concatenate([[0.0], tau_plan.spline.knots_seconds(t_f), [t_f]]))
    out = np.empty((t_eval.size, nq + nv))
    x = np.concatenate([q0, v0])
    done = t_eval <= 0.0
    out[done] = x
    for a, b in pairwise(breaks):
        sel = (t_eval > a) & (t_eval <= b)
        ts, where = np.unique(np.concatenate([t_eval[sel], [b]]), return_inverse=True)  # strictly increasing, ends at b
        sol = solve_ivp(rhs, (a, b), x, method="DOP853", t_eval=ts, rtol=rtol, atol=atol)
        if sol.status != 0 or sol.y.shape[1] != ts.size:
            raise ChaosplanError(f"replay_forward: integration failed on [{a:g}, {b:g}] s: {sol.message}")
        out[sel] = sol.y[:, where[:-1]].T
        x = sol.y[:, -1]
    return Replay(t_eval, out[:, :nq].copy(), out[:, nq:].copy(), counter[0])
