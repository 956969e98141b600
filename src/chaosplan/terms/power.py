r"""The power objective: :math:`\int_0^{t_f} \sum_i z_i E|\tau_i \dot q_i|\,dt` (Eq. 22, 52, J_S4).

The expectation is the true one of the surrogate, by quadrature in :math:`\xi`
(Eq. 52 as printed, :math:`\sum_j |\tau^j y^j|`, is not the expected absolute
power). Either factor may be uncertain: the torque (inverse and hybrid plans) or the
velocity (forward plans); a deterministic factor is one coefficient.

:math:`|p|` is an exact epigraph: slacks :math:`s \ge p,\ s \ge -p`. A smoothed
:math:`\sqrt{p^2 + \epsilon^2}` has curvature :math:`1/\epsilon` where the power
changes sign, and IPOPT crawled at the iteration limit with it on the swing-up.
"""

from __future__ import annotations

from typing import Any, Sequence

import casadi as ca
import numpy as np

from chaosplan.nlp import NLPBuilder, symbolic


def _at_quadrature(factor: Any, psi_row: np.ndarray) -> Any:
    """A factor at one quadrature point: ``sum_j psi_j c_j`` of its coefficients, or a deterministic expression as it is."""
    if isinstance(factor, (list, tuple)):
        return sum(float(psi_row[j]) * factor[j] for j in range(len(factor)))
    return factor


def expected_power(
    b: NLPBuilder,
    t_f: Any,
    tau: Sequence[Any] | Any,
    qdot: Sequence[Any] | Any,
    psi: np.ndarray,
    w_xi: np.ndarray,
    z: np.ndarray,
    w_time: np.ndarray,
    weight: float,
) -> None:
    """Add the power of ``tau`` and ``qdot`` at ``m`` times: each a list of its gPC coefficients
    (``(n, m)`` each), or one ``(n, m)`` expression when it is deterministic.

    Args:
        psi: The basis at the quadrature points, ``(n_q, n_b)`` (``[[1]]`` for one robot).
        w_xi: The quadrature weights, ``(n_q,)``.
        z: Joint weights, ``(n,)``.
        w_time: Weights of the ``m`` times on [0, 1].
    """
    n, m = symbolic(tau[0] if isinstance(tau, (list, tuple)) else tau).shape
    n_q = psi.shape[0]
    prod = ca.vertcat(*[_at_quadrature(tau, psi[i]) * _at_quadrature(qdot, psi[i]) for i in range(n_q)])  # (n_q n, m)
    slack = b.variable("power_slack", (n_q * n, m), lb=0.0, start=ca.fabs(prod) + 1e-3)
    b.constrain("power_slack:upper", slack - prod, lb=0.0)
    b.constrain("power_slack:lower", slack + prod, lb=0.0)
    wz = np.kron(np.asarray(w_xi, dtype=float), np.asarray(z, dtype=float))  # quadrature weight times joint weight
    b.minimize("power", t_f * ca.mtimes(ca.mtimes(ca.DM(wz[None, :]), slack), ca.DM(w_time)), weight)


class Power:
    """``objective.terms.power``: :func:`expected_power` of the torques and velocities (J_S4)."""

    name = "power"

    def apply(self, b: NLPBuilder, q: Any, weight: float) -> None:
        psi, w_xi = q.quadrature
        expected_power(b, q.t_f, q.torque, q.velocity, psi, w_xi, q.z, q.w_time, weight)
