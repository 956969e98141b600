r"""The effort objective: :math:`\int_0^{t_f} \sum_i z_i E[\tau_i^2]\,dt` (Eq. 21, 51).

Two forms of one integral:

* :func:`expected_effort`: the second moment :math:`E[\tau^2] = \sum_j c_j^2` (Eq. 51)
  from the torques' gPC coefficients at quadrature times (uncertain torques: inverse
  and hybrid plans);
* :func:`spline_effort`: exactly, as quadratic forms with the spline's Gram matrix
  (:func:`chaosplan.bspline.gram_matrix`), for a deterministic torque spline (forward
  plans: there Eq. 51 equals Eq. 21 and no quadrature error is made).
"""

from __future__ import annotations

from typing import Any, Sequence

import casadi as ca
import numpy as np

from chaosplan.bspline import gram_matrix
from chaosplan.nlp import NLPBuilder, symbolic, zeros_like
from chaosplan.terms.quantities import coefficients


def expected_effort(b: NLPBuilder, t_f: Any, coeffs: Sequence[Any], z: np.ndarray, w_time: np.ndarray, weight: float, name: str = "effort") -> None:
    r"""Add the effort from ``coeffs``: ``n_b`` torque coefficients ``(n, m)`` at ``m`` times of weights ``w_time`` on [0, 1].

    The same integral of another uncertain quantity's second moment is added under ``name``
    (the closed-loop ``tracking`` term: :math:`\int E\|q - q_{ref}\|^2 dt`).
    """
    e2 = sum((c**2 for c in coeffs), zeros_like(symbolic(coeffs[0])))  # E[tau^2], (n, m)
    b.minimize(name, t_f * ca.mtimes(ca.mtimes(ca.DM(np.asarray(z, dtype=float)[None, :]), e2), ca.DM(w_time)), weight)


def spline_quadratic(P: Any, gram: np.ndarray, z: np.ndarray) -> Any:
    """``sum_i z_i P_i^T G P_i`` over the columns of the control points ``P`` ``(n_ctrl, n)``: a Gram matrix's quadratic form
    (the integral over normalised time of the spline's squared derivative; effort and jerk scale it by ``t_f``)."""
    G = ca.DM(gram)
    return sum(float(z[i]) * ca.bilin(G, P[:, i], P[:, i]) for i in range(P.shape[1]))


def spline_effort(b: NLPBuilder, t_f: Any, P: Any, gram: np.ndarray, z: np.ndarray, weight: float) -> None:
    """Add the exact effort of a torque spline with control points ``P`` ``(n_ctrl, n)`` [N m]."""
    b.minimize("effort", t_f * spline_quadratic(P, gram, z), weight)


class Effort:
    """``objective.terms.effort``: exact for a deterministic torque spline (:func:`spline_effort`), else
    the second moment of the torques' coefficients (:func:`expected_effort`)."""

    name = "effort"

    def apply(self, b: NLPBuilder, q: Any, weight: float) -> None:
        if q.torque_spline is not None:
            P, spline = q.torque_spline
            spline_effort(b, q.t_f, P, gram_matrix(spline, 0), q.z, weight)
        else:
            expected_effort(b, q.t_f, coefficients(q.torque), q.z, q.w_time, weight)
