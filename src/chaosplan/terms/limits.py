"""Joint position and velocity limits (the model's, as configured) on a joint trajectory.

At sampled times (:meth:`JointBox.apply`) or, for a quantity linear in a spline's control
points, on the control points themselves (:meth:`JointBox.apply_hull`): a B-spline lies in
the convex hull of its control points, so bounds on them hold at every instant.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from chaosplan.nlp import NLPBuilder


@dataclass(frozen=True)
class JointBox:
    """``lower <= expr <= upper`` on the joints whose limits are finite.

    Attributes:
        name: The constraint group (``joint_limits``, ``velocity_limits``, ...).
        lower: Per-joint lower limit, ``(n,)`` (``-inf``: none).
        upper: Per-joint upper limit, ``(n,)`` (``inf``: none).
    """

    name: str
    lower: np.ndarray
    upper: np.ndarray

    @property
    def limited(self) -> list[int]:
        """The joints with finite limits."""
        return [i for i in range(self.lower.size) if np.isfinite(self.lower[i]) and np.isfinite(self.upper[i])]

    def apply(self, b: NLPBuilder, expr: Any) -> None:
        """Bound ``expr`` ``(n_t, n)`` (times along rows, joints along columns) on the limited joints."""
        keep = self.limited
        if keep:
            n_t = int(expr.shape[0])
            b.constrain(self.name, expr[:, keep], lb=np.tile(self.lower[keep], (n_t, 1)), ub=np.tile(self.upper[keep], (n_t, 1)))

    def apply_hull(self, b: NLPBuilder, D: Any, t_f: Any) -> None:
        r"""Bound a derivative spline everywhere through its control points in normalised time.

        ``D`` ``(n_d, n)`` are the control points of :math:`dq/ds` (``BSpline.derivative_control_points(P, 1, 1.0)``),
        so the velocity's are :math:`D / t_f`; the bounds are imposed as
        :math:`t_f\,\mathrm{lower} \le D \le t_f\,\mathrm{upper}`, linear in the control points and
        :math:`t_f` (dividing by :math:`t_f` instead cost the Panda time-optimal plan 218 IPOPT
        iterations against 16).
        """
        keep = self.limited
        if keep:
            n_d = int(D.shape[0])
            lo, up = (ca.DM(np.tile(x[keep], (n_d, 1))) for x in (self.lower, self.upper))
            Dk = D[:, keep]
            b.constrain(self.name, ca.vertcat(ca.vec(Dk - t_f * up), ca.vec(t_f * lo - Dk)), ub=0.0)
