r"""Hermite-Simpson collocation of per-collocation-point state trajectories.

The forward and hybrid formulations integrate the uncertain states inside the NLP:
every collocation point :math:`{}_k\mu` of the LSCM has its own state trajectory
:math:`x_k`, all driven by the one deterministic plan, with
:math:`\dot x_k = f(x_k, t; \pi_k)`. :class:`HermiteSimpson` transcribes any such
per-point dynamics (as Crocoddyl's ``IntegratedActionModelRK`` wraps any
differential model): the states at the ``N`` uniform nodes :math:`t_n` (step
:math:`h = t_f / (N - 1)`) and at the interval midpoints are decision variables, and
on every interval (separated form)

.. math::
    x_{n+1/2} &= \tfrac12 (x_n + x_{n+1}) + \tfrac{h}{8} (f_n - f_{n+1}), \\
    x_{n+1} &= x_n + \tfrac{h}{6} (f_n + 4 f_{n+1/2} + f_{n+1}).

The separated form keeps every dynamics evaluation local to one node (a sparse,
block-banded Jacobian). Hermite-Simpson is a fourth-order method: the local
defect of an exact trajectory is :math:`O(h^5)` and the global state error
:math:`O(h^4)`. The error is measured, not assumed: :func:`compare_with_replays`
integrates the same plan adaptively for every point's robot.

Layout: point ``k``'s node states are columns ``k N .. k N + N - 1`` of ``x``
``(nx, n_cp N)``, its midpoint states columns ``k (N - 1) ..`` of ``x_mid``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

import casadi as ca
import numpy as np

from chaosplan.errors import ChaosplanError, ConfigError
from chaosplan.nlp import NLPBuilder

__all__ = ["STATE_VARIABLES", "HermiteSimpson", "TranscribedStates", "compare_with_replays"]

#: The NLP variables of :meth:`HermiteSimpson.states`: the nodes' and the midpoints' states, one row per state
#: component (a forward or closed-loop plan's ``(q, v)`` of every joint, a hybrid plan's of its unactuated joints).
STATE_VARIABLES = ("x", "x_mid")


@dataclass
class TranscribedStates:
    """The state variables of every collocation point in the NLP.

    Attributes:
        x: Node states, ``(nx, n_cp N)``.
        x_mid: Midpoint states, ``(nx, n_cp (N - 1))``.
        nodes: Point ``k``'s node states, ``(nx, N)`` each.
        mids: Point ``k``'s midpoint states, ``(nx, N - 1)`` each.
    """

    x: ca.SX
    x_mid: ca.SX
    nodes: list[ca.SX] = field(default_factory=list)
    mids: list[ca.SX] = field(default_factory=list)

    @property
    def ends(self) -> list[ca.SX]:
        """Every point's end state ``x_k(t_f)``, ``(nx, 1)`` each."""
        return [x[:, -1] for x in self.nodes]


class HermiteSimpson:
    """Hermite-Simpson collocation (separated form) on uniform nodes.

    Args:
        s_nodes: Normalised node times on [0, 1], uniform, ``(N,)``.

    Raises:
        ConfigError: The nodes are not uniform (``trajectory.n_nodes``).
    """

    def __init__(self, s_nodes: np.ndarray) -> None:
        s = np.asarray(s_nodes, dtype=float)
        if s.size < 2 or not np.allclose(np.diff(s), 1.0 / (s.size - 1), rtol=0, atol=1e-12):
            raise ConfigError("trajectory.n_nodes", "Hermite-Simpson here needs uniform nodes")
        self.s = s
        self.s_mid = 0.5 * (s[:-1] + s[1:])
        self.N = int(s.size)
        self.M = self.N - 1

    @property
    def simpson_weights(self) -> np.ndarray:
        """Weights on [0, 1] of Simpson's rule on every interval, nodes then midpoints, ``(2N - 1,)``.

        The time quadrature that matches the transcription.
        """
        N, M = self.N, self.M
        return np.concatenate([np.r_[1.0, np.full(N - 2, 2.0), 1.0], np.full(M, 4.0)]) / (6.0 * M)

    def states(self, b: NLPBuilder, nx: int, n_cp: int, lower: np.ndarray, upper: np.ndarray, x_start: np.ndarray) -> TranscribedStates:
        """Add the state variables of ``n_cp`` points, bounded by ``lower``/``upper`` ``(nx,)``, starting at ``x_start``
        (``(nx,)``, every point's; or ``(n_cp, nx)``, one per point: an uncertain start)."""
        N, M = self.N, self.M
        lbX, ubX = np.tile(lower[:, None], (1, n_cp * N)), np.tile(upper[:, None], (1, n_cp * N))
        starts = np.broadcast_to(np.asarray(x_start, dtype=float), (n_cp, nx))
        lbX[:, 0::N] = ubX[:, 0::N] = starts.T  # x_k(0) = its start for every point
        X = b.variable(STATE_VARIABLES[0], (nx, n_cp * N), lb=lbX, ub=ubX)
        Xm = b.variable(STATE_VARIABLES[1], (nx, n_cp * M), lb=np.tile(lower[:, None], (1, n_cp * M)), ub=np.tile(upper[:, None], (1, n_cp * M)))
        return TranscribedStates(X, Xm, [X[:, k * N : (k + 1) * N] for k in range(n_cp)], [Xm[:, k * M : (k + 1) * M] for k in range(n_cp)])

    def defects(self, b: NLPBuilder, t_f: Any, states: TranscribedStates, f_nodes: Sequence[Any], f_mids: Sequence[Any]) -> None:
        """Add the midpoint and Simpson defects of every point, given its state derivatives at the nodes and midpoints."""
        h = t_f / self.M
        mid, simpson = [], []
        for X, Xm, F, Fm in zip(states.nodes, states.mids, f_nodes, f_mids):
            mid.append(Xm - 0.5 * (X[:, :-1] + X[:, 1:]) - h / 8 * (F[:, :-1] - F[:, 1:]))
            simpson.append(X[:, 1:] - X[:, :-1] - h / 6 * (F[:, :-1] + 4 * Fm + F[:, 1:]))
        b.constrain("dynamics_midpoint", ca.horzcat(*mid), 0.0, 0.0)
        b.constrain("dynamics_simpson", ca.horzcat(*simpson), 0.0, 0.0)

    def guess(self, replays: Sequence[Callable[[np.ndarray], np.ndarray]], t_f: float, fallback: Callable[[np.ndarray], np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        """Start values of ``x`` and ``x_mid`` from one replay per point.

        Args:
            replays: ``replay(t) -> states (len(t), nx)`` of every point's robot under the start plan.
            t_f: The start's final time [s].
            fallback: ``fallback(t) -> states`` for a point whose replay fails or is not finite.

        Returns:
            ``x`` ``(nx, n_cp N)`` and ``x_mid`` ``(nx, n_cp (N - 1))`` in the NLP's layout.
        """
        t_fine = np.linspace(0.0, t_f, 2 * self.N - 1)  # nodes (even indices) and midpoints (odd)
        out = []
        for replay in replays:
            try:
                x = replay(t_fine)
                if not np.all(np.isfinite(x)):
                    raise ChaosplanError("non-finite state")
            except ChaosplanError:
                x = fallback(t_fine)
            out.append(x)
        X = np.stack(out)  # (n_cp, 2N - 1, nx)
        n_cp, _, nx = X.shape
        return X[:, 0::2].transpose(2, 0, 1).reshape(nx, n_cp * self.N), X[:, 1::2].transpose(2, 0, 1).reshape(nx, n_cp * self.M)

    def unpack(self, x: np.ndarray, x_mid: np.ndarray, n_cp: int) -> tuple[np.ndarray, np.ndarray]:
        """Solution values of ``x``, ``x_mid`` as ``(n_cp, N, nx)`` and ``(n_cp, N - 1, nx)``."""
        nx = int(np.asarray(x).shape[0])
        X = np.asarray(x).reshape(nx, n_cp, self.N).transpose(1, 2, 0)
        Xm = np.asarray(x_mid).reshape(nx, n_cp, self.M).transpose(1, 2, 0)
        return X, Xm


def compare_with_replays(
    thetas: np.ndarray,
    t: np.ndarray,
    t_mid: np.ndarray,
    q_nlp: tuple[np.ndarray, np.ndarray],
    v_nlp: tuple[np.ndarray, np.ndarray],
    replay: Callable[..., Any],
    tolerance: float,
    gain: Callable[[np.ndarray], float] | None = None,
) -> dict[str, Any]:
    r"""The NLP's states against adaptive integrations of the same plan for every collocation point's robot.

    Two measures, because an open-loop plan can be transcribed accurately and still not
    be replayable:

    * the **replay error**: one integration from the start state over the whole motion,
      :math:`\max |q_{NLP} - q_{replay}|` at the nodes and midpoints. What a simulator (or a
      robot without feedback) would do with the plan; ``within_tolerance`` judges it.
    * the **one-interval error**: every interval integrated from the NLP's own state at its
      first node, compared at the midpoint and the next node. The transcription's local
      accuracy, which node refinement or a higher-order scheme would reduce.

    Where the first is large and the second small, the dynamics amplify small errors
    (``open_loop_gain``): the plan is right for the model but needs feedback to be followed.
    The one-interval error and the gain are measured on the point whose replay departs most
    (``diagnosed_point``): an interval-by-interval replay costs about as much as N - 1
    whole ones, too much to repeat for every point of a family on every run (P0-U: 2.5 s).

    Args:
        thetas: The points' parameter values, ``(n_cp, n_params)``.
        t: Node times [s], ``(N,)``; ``t_mid`` midpoint times, ``(N - 1,)``.
        q_nlp: The NLP's positions at the nodes ``(n_cp, N, nv)`` and midpoints ``(n_cp, N - 1, nv)``.
        v_nlp: Its velocities, likewise.
        replay: ``replay(theta, t_eval, start=None) -> (.q, .v)``, an adaptive integration of
            the plan for the robot of one point, from the plan's start state, or from
            ``start = (t_a, q_a, v_a)``.
        tolerance: ``transcription.tolerance`` [rad].
        gain: ``gain(theta)``, the point's open-loop gain :math:`\|\partial x(t_f)/\partial x(0)\|_2`
            (:func:`chaosplan.integrate.forward_transition`); None: not reported.

    Returns:
        ``max_abs_q_error`` [rad], ``max_abs_qdot_error`` [rad/s] (replay) and the same per point
        (``per_point_*``); ``diagnosed_point`` and its ``max_abs_q_step_error`` [rad],
        ``max_abs_qdot_step_error`` [rad/s] (one interval) and ``open_loop_gain`` (with ``gain``);
        the ``tolerance``, ``within_tolerance``, ``n_nodes`` and ``n_trajectories``.
    """
    tt = np.concatenate([t, t_mid])
    order = np.argsort(tt, kind="stable")
    q = np.concatenate(q_nlp, axis=1)[:, order]
    v = np.concatenate(v_nlp, axis=1)[:, order]
    eq, ev = [], []
    for k, theta in enumerate(thetas):
        r = replay(theta, tt[order])
        eq.append(float(np.max(np.abs(r.q - q[k]))))
        ev.append(float(np.max(np.abs(r.v - v[k]))))
    k = int(np.argmax(eq))
    step_q, step_v = 0.0, 0.0
    for n in range(t.size - 1):
        s = replay(thetas[k], np.array([t_mid[n], t[n + 1]]), start=(float(t[n]), q_nlp[0][k, n], v_nlp[0][k, n]))
        step_q = max(step_q, float(np.max(np.abs(s.q - np.stack([q_nlp[1][k, n], q_nlp[0][k, n + 1]])))))
        step_v = max(step_v, float(np.max(np.abs(s.v - np.stack([v_nlp[1][k, n], v_nlp[0][k, n + 1]])))))
    out: dict[str, Any] = {
        "n_nodes": int(t.size),
        "n_trajectories": int(len(thetas)),
        "max_abs_q_error": max(eq),
        "max_abs_qdot_error": max(ev),
        "per_point_max_abs_q_error": eq,
        "per_point_max_abs_qdot_error": ev,
        "diagnosed_point": k,
        "max_abs_q_step_error": step_q,
        "max_abs_qdot_step_error": step_v,
        "tolerance": float(tolerance),
        "within_tolerance": bool(max(eq) <= tolerance),
    }
    if gain is not None:
        out["open_loop_gain"] = float(gain(thetas[k]))
    return out
