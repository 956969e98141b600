r"""Collision avoidance: signed distances (coal) at least a margin (Eq. 49, 54).

For one robot the distances of its configurations are bounded directly. For the
family, two forms (``constraints.collision.form``):

* ``configuration`` (the paper's): the distances of the two configurations
  :math:`\mu_q \pm \alpha\sigma_q` (every joint shifted together, componentwise std);
* ``distance``: :math:`\mu_d - \alpha\sigma_d \ge` margin for every (robot shape,
  obstacle) pair, the distance's statistics from its values at every collocation
  point's configuration.

coal's distances are numeric callbacks; every callback here takes decision
variables only (auxiliary variables tied to expressions by equality constraints), so
:class:`~chaosplan.nlp.AssembledProblem` can place their curvature in the Hessian.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

import casadi as ca
import numpy as np

from chaosplan.collision import SignedDistance
from chaosplan.nlp import NLPBuilder
from chaosplan.pce.projection import mean_variance

#: Smoothing of sigma = sqrt(var + eps^2) in the ``configuration`` form [rad]: the form is
#: not monotone in sigma, so no epigraph can stand in for the square root there.
SIGMA_EPS = 1e-6


def distance_residual(distance: SignedDistance, nq: int, n_cols: int) -> tuple[ca.Function, ca.Function]:
    """MX functions of ``z = (vec Q, vec D)``: the residual ``vec(d(Q) - D)`` and its curvature.

    The residual ties distance variables ``D`` ``(n_pairs, n_cols)`` to the
    configurations ``Q`` ``(nq, n_cols)`` (one per column). It is linear in ``D``, so
    its multiplier-weighted Hessian over ``z`` is the distances' one in the ``Q``
    block (:meth:`~chaosplan.collision.SignedDistance.lagrangian_hessian_function`)
    and zero elsewhere.
    """
    n_pairs = distance.n_pairs
    fn, hess = distance.casadi_function(n_cols), distance.lagrangian_hessian_function(n_cols)
    n_q, n_d = nq * n_cols, n_pairs * n_cols
    z = ca.MX.sym("z", n_q + n_d)
    lam = ca.MX.sym("lam", n_d)
    Q = ca.reshape(z[:n_q], nq, n_cols)
    r = fn(Q) - ca.reshape(z[n_q:], n_pairs, n_cols)
    H = ca.diagcat(hess(Q, ca.reshape(lam, n_pairs, n_cols)), ca.MX(n_d, n_d))
    return (
        ca.Function("distance_residual", [z], [ca.reshape(r, -1, 1)], ["z"], ["r"]),
        ca.Function("distance_residual_hess", [z, lam], [H], ["z", "lam"], ["hess_lam_r_z"]),
    )


@dataclass(frozen=True)
class Collision:
    """Signed distances of the robot's shapes to the obstacles at least ``margin``.

    Attributes:
        distance: The coal distance evaluator of the scenario.
        margin: The least distance [m].
        form: ``configuration`` or ``distance`` (the family only).
        alpha: The number of standard deviations.
        pair_backoff: Extra margin of every pair [m], ``(n_pairs,)`` (the dense-grid refinement's,
            :mod:`chaosplan.terms.backoff`); None: none.
    """

    distance: SignedDistance
    margin: float
    form: str
    alpha: float
    pair_backoff: np.ndarray | None = None

    def lower(self, n_cols: int) -> Any:
        """The least distance of every pair at ``n_cols`` columns: the margin, or ``(n_pairs, n_cols)`` with back-offs."""
        if self.pair_backoff is None:
            return self.margin
        return np.tile((self.margin + self.pair_backoff)[:, None], (1, n_cols))

    def apply_one(self, b: NLPBuilder, Q: Any, curvature: bool = True) -> None:
        """One robot's configurations ``Q`` ``(nq, m)``; ``curvature`` gives IPOPT the distances' Hessian."""
        m = int(Q.shape[1])
        hessian = self.distance.lagrangian_hessian_function(m) if curvature else None
        b.constrain_external("collision", self.distance.casadi_function(m), Q, lb=self.lower(m), hessian=hessian)

    def apply_family(self, b: NLPBuilder, Q_points: Sequence[Any], projector: np.ndarray) -> None:
        """The family's configurations: ``Q_points[k]`` ``(nq, m)`` of collocation point ``k``."""
        if self.form == "configuration" or self.alpha == 0.0:
            mu_q, var_q = mean_variance(projector, Q_points)
            sig_q = ca.sqrt(var_q + SIGMA_EPS**2)
            a = self.alpha
            Q_pm = ca.horzcat(mu_q + a * sig_q, mu_q - a * sig_q) if a > 0 else mu_q  # (nq, 2m): plus, then minus
            Y = b.variable("q_collision", Q_pm.shape, start=Q_pm)
            b.constrain("q_collision:definition", Y - Q_pm, 0.0, 0.0)
            self.apply_one(b, Y)
            return
        m = int(Q_points[0].shape[1])
        Q_all = ca.horzcat(*Q_points)  # (nq, n_cp m)
        dist = self.distance
        D = b.variable("distance", (dist.n_pairs, Q_all.shape[1]),
                       start=lambda evaluate: np.stack([dist.distances(q) for q in evaluate(Q_all).T]).T)
        residual, residual_hessian = distance_residual(dist, int(Q_all.shape[0]), int(Q_all.shape[1]))
        z = ca.vertcat(ca.reshape(Q_all, -1, 1), ca.reshape(D, -1, 1))
        b.constrain_external("distance:definition", residual, z, 0.0, 0.0, hessian=residual_hessian)
        mu_d, var_d = mean_variance(projector, [D[:, k * m : (k + 1) * m] for k in range(len(Q_points))])  # (n_pairs, m)
        b.constrain("collision", mu_d - self.alpha * b.epigraph_sigma("sigma_distance", var_d), lb=self.lower(m))
