r"""The jerk objective: :math:`\int_0^{t_f} \sum_i z_i E[\dot\tau_i^2]\,dt` (Eq. 23, 53).

* :func:`expected_jerk`: :math:`\dot\tau` by the chain rule through the torques'
  coefficient function (inverse plans: the torques depend on :math:`q, \dot q, \ddot q`);
* :func:`spline_jerk`: exactly, with the Gram matrix of the spline's derivative
  (a deterministic torque spline, forward plans).
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np

from chaosplan.bspline import gram_matrix
from chaosplan.nlp import NLPBuilder
from chaosplan.terms.effort import spline_quadratic


def expected_jerk(
    b: NLPBuilder,
    t_f: Any,
    coeff_fn: ca.Function,
    kinematics: tuple[Any, Any, Any, Any],
    z: np.ndarray,
    w_nodes: np.ndarray,
    weight: float,
    normalised: bool = False,
) -> None:
    """Add the jerk of torques ``coeff_fn(q, v, a) -> C (n, n_b)`` along ``kinematics = (Q, V, A, J)``, each ``(N, n)``.

    ``normalised``: the derivatives are in normalised time ``s = t / t_f``, and the per-node rate is one
    :meth:`NLPBuilder.call` that takes ``t_f`` and divides (a kernel's arguments must be affine in the variables).
    """
    nv = coeff_fn.size_in(0)[0]
    n_b = coeff_fn.size_out(0)[1]
    qs, vs, as_, js = (ca.SX.sym(n, nv) for n in ("q", "v", "a", "j"))
    Cn = coeff_fn(qs, vs, as_)
    Cdot = ca.reshape(ca.jtimes(ca.reshape(Cn, -1, 1), ca.vertcat(qs, vs, as_), ca.vertcat(vs, as_, js)), nv, n_b)
    rate = ca.Function("tau_coeffs_rate", [qs, vs, as_, js], [ca.sum1(z * ca.sum2(Cdot**2))])
    Q, V, A, J = kinematics
    if normalised:
        tf = ca.SX.sym("t_f")
        scaled = ca.Function("tau_coeffs_rate_normalised", [qs, vs, as_, js, tf], [rate(qs, vs / tf, as_ / tf**2, js / tf**3)])
        per_node = b.call(scaled, Q.T, V.T, A.T, J.T, t_f)
    else:
        per_node = rate.map(int(Q.shape[0]))(Q.T, V.T, A.T, J.T)
    b.minimize("jerk", t_f * ca.dot(ca.DM(w_nodes), ca.reshape(per_node, -1, 1)), weight)


def spline_jerk(b: NLPBuilder, t_f: Any, P: Any, gram_1: np.ndarray, z: np.ndarray, weight: float) -> None:
    """Add the exact jerk of a torque spline: ``sum_i z_i P_i^T G_1 P_i / t_f``."""
    b.minimize("jerk", spline_quadratic(P, gram_1, z) / t_f, weight)


class Jerk:
    """``objective.terms.jerk``: exact for a deterministic torque spline (:func:`spline_jerk`), else by the
    chain rule through the torques' coefficient function (:func:`expected_jerk`)."""

    name = "jerk"

    def apply(self, b: NLPBuilder, q: Any, weight: float) -> None:
        if q.torque_spline is not None:
            P, spline = q.torque_spline
            spline_jerk(b, q.t_f, P, gram_matrix(spline, 1), q.z, weight)
        else:
            j = q.jerk
            expected_jerk(b, q.t_f, j.coeff_fn, j.kinematics, q.z, q.w_time, weight, normalised=j.normalised)
