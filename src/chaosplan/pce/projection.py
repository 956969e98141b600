r"""Statistics of a quantity from its values at the collocation points (Eq. 41-42, 48).

Every formulation has some quantity per collocation point :math:`{}_k\mu` (a torque,
a state, a frame position, a distance). Its gPC coefficients are the LSCM projection
:math:`c = A^\# V` (Eq. 41), and with the orthonormal basis its mean is :math:`c_0`
and its variance :math:`\sum_{j \ge 1} c_j^2` (:mod:`chaosplan.pce.statistics`; Eq. 48
as printed omits the square).

This module is the one place that goes from per-point values to those moments, for
numpy arrays (evaluation, validation: values of shape ``(n_cp, ...)``) and for CasADi
expressions (the NLP: a list of ``n_cp`` matrices of equal shape, one per point).
The projector is ``(n_b, n_cp)``; a deterministic robot is the projector ``[[1]]``.
"""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from chaosplan.pce import statistics

__all__ = ["coefficients", "mean_std", "mean_variance", "symbolic_coefficients"]


def coefficients(projector: np.ndarray, values: np.ndarray) -> np.ndarray:
    """gPC coefficients ``(n_b, ...)`` of per-point values ``(n_cp, ...)``: :math:`A^\\# V` (Eq. 41)."""
    return np.tensordot(np.asarray(projector, dtype=float), np.asarray(values, dtype=float), axes=(1, 0))


def mean_std(projector: np.ndarray, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """gPC mean and standard deviation (Eq. 48) of per-point values ``(n_cp, ...)``, each ``(...)``."""
    c = coefficients(projector, values)
    return statistics.mean(c), statistics.std(c)


def symbolic_coefficients(projector: np.ndarray, values: Sequence[Any]) -> list[Any]:
    """gPC coefficients of per-point CasADi expressions: ``n_b`` expressions shaped like ``values[k]``.

    Written as sums of scaled expressions (not a matrix product) so that a point's
    expression enters only where its projector weight is non-zero.
    """
    P = np.asarray(projector, dtype=float)
    n_b, n_cp = P.shape
    if len(values) != n_cp:
        raise ValueError(f"{len(values)} per-point expressions for a projector of {n_cp} points")
    return [sum(float(P[j, k]) * values[k] for k in range(n_cp)) for j in range(n_b)]


def mean_variance(projector: np.ndarray, values: Sequence[Any]) -> tuple[Any, Any]:
    """gPC mean :math:`c_0` and variance :math:`\\sum_{j \\ge 1} c_j^2` of per-point CasADi expressions."""
    import casadi as ca  # only the NLP side needs it

    C = symbolic_coefficients(projector, values)
    first = values[0] if isinstance(values[0], (ca.SX, ca.MX)) else ca.SX(values[0])
    return C[0], sum((c**2 for c in C[1:]), (ca.MX if isinstance(first, ca.MX) else ca.SX).zeros(*first.shape))
