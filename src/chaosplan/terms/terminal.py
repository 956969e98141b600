r"""Terminal conditions of the plans that integrate states: forward, hybrid and closed loop (Eq. 43-45, 55-56).

With :math:`e_k` the terminal error of collocation point :math:`k`'s trajectory
(``terminal.error``: the joints, the joints and velocities, or a frame's position):

* ``terminal.hard_mean``: :math:`E[x(t_f)] = x_f` (exactly :math:`x(t_f) = x_f` for one robot);
  ``hard_mean: error`` imposes :math:`E[e] = 0` instead: with ``error: frame`` the frame's mean
  position at its goal, three equalities however many joints (a closed loop whose family's
  mean lags the nominal robot meets them by shaping the reference);
* ``terminal_error``: :math:`J_{S1} = \|E[e]\|^2` (Eq. 44, squared so that it is smooth at zero);
* ``terminal_variance``: :math:`J_{S2} = \sum_i \mathrm{Var}[e_i]` (Eq. 45, from j = 1);
* ``terminal.variance_max``: :math:`\sum_i \mathrm{Var}[e_i] \le` the bound (Eq. 56).

A mean condition alone is weak: the family may end far from the target on both sides of it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

import casadi as ca
import numpy as np

from chaosplan.nlp import NLPBuilder
from chaosplan.pce.projection import mean_variance


def terminal_errors(
    error: str, x_end: Sequence[Any], q_goal: np.ndarray, v_goal: np.ndarray, joints: Sequence[int], fk: Any = None
) -> list[Any]:
    """Every point's terminal error :math:`e_k` (``terminal.error``) from its end state.

    Args:
        error: ``q`` (the joints' positions), ``q_qdot`` (positions and velocities) or
            ``frame`` (the position of the frame ``fk`` computes, against its position at the goal).
        x_end: Every point's end state ``(q_J, v_J)`` of the integrated ``joints``.
        q_goal: The goal configuration of every joint, ``(nq,)``; ``v_goal`` its velocities.
        joints: The joints the states hold (all of them for forward plans, the unactuated ones
            for hybrid plans: the others meet their end conditions exactly).
        fk: ``fk(q) -> (position, ...)`` of the frame, for ``frame``.
    """
    J = [int(j) for j in joints]
    n = len(J)
    if error == "q":
        return [x[:n] - ca.DM(q_goal[J]) for x in x_end]
    if error == "q_qdot":
        return [x - ca.DM(np.concatenate([q_goal[J], v_goal[J]])) for x in x_end]
    target = np.asarray(fk(q_goal)[0]).reshape(-1)
    out = []
    for x in x_end:
        q_end = type(x)(q_goal)
        q_end[J] = x[:n]
        out.append(fk(q_end)[0] - ca.DM(target))
    return out


@dataclass(frozen=True)
class TerminalConditions:
    """The terminal constraint and objective terms a config names.

    Attributes:
        hard_mean: True: impose the mean end state; ``"error"``: the mean terminal error zero.
        variance_max: Bound of the summed terminal-error variance (Eq. 56), or None.
        error_weight: Weight of J_S1 in the objective, or None when not an objective term.
        variance_weight: Weight of J_S2, or None.
    """

    hard_mean: bool | str
    variance_max: float | None
    error_weight: float | None
    variance_weight: float | None

    def apply(
        self,
        b: NLPBuilder,
        x_end: Sequence[Any],
        x_goal: np.ndarray,
        errors: Sequence[Any],
        projector: np.ndarray,
        bound_variance: bool = True,
    ) -> None:
        """Add the terms for per-point end states ``x_end[k]`` and terminal errors ``errors[k]``.

        ``bound_variance`` False leaves out Eq. 56 (a feasibility phase that minimises J_S2 instead).
        """
        e_mean, e_var = mean_variance(projector, errors)
        if self.hard_mean == "error":
            # A component no decision variable moves (a planar arm's frame height) is no condition
            # of the plan; as an equality of zero gradient it would only make the NLP degenerate.
            moved = [i for i in range(e_mean.numel()) if ca.symvar(e_mean[i])]
            b.constrain("terminal_mean", e_mean[moved], 0.0, 0.0)
        elif self.hard_mean:
            b.constrain("terminal_mean", mean_variance(projector, x_end)[0] - ca.DM(x_goal), 0.0, 0.0)
        if self.error_weight is not None:  # J_S1, Eq. (44), squared
            b.minimize("terminal_error", ca.sumsqr(e_mean), self.error_weight)
        if self.variance_weight is not None:  # J_S2, Eq. (45)
            b.minimize("terminal_variance", ca.sum1(e_var), self.variance_weight)
        if self.variance_max is not None and len(errors) > 1 and bound_variance:  # Eq. (56)
            b.constrain("terminal_variance", ca.sum1(e_var), ub=float(self.variance_max))
