r"""Statistics of a polynomial-chaos expansion (Sec. 5, Eq. 44-48, 51-53).

For an expansion :math:`Y(\xi) = \sum_{j=0}^{n_b-1} c_j \Psi^j(\xi)` in the
*orthonormal* basis of :mod:`chaosplan.pce.basis` (:math:`\langle\Psi^j,\Psi^j\rangle = 1`,
:math:`\Psi^0 = 1`):

.. math::  E[Y] = c_0, \qquad \mathrm{Var}[Y] = \sum_{j \ge 1} c_j^2, \qquad
           E[Y^2] = \sum_{j \ge 0} c_j^2, \qquad
           \mathrm{Cov}[Y, Z] = \sum_{j \ge 1} c_j d_j .

Where the paper's printed formulas differ from these:

- Eq. (45) sums :math:`(y^j)^2` from :math:`j = 0`; that is the second moment
  :math:`E[y^2]`, not the variance, which starts at :math:`j = 1`
  (:func:`variance`; with :math:`e = y_{ref} - y`, :math:`\mathrm{Var}[e] = \mathrm{Var}[y]`).
- Eq. (48) prints :math:`\sigma = \sqrt{\sum_{j\ge1} y^j \langle\Psi^j,\Psi^j\rangle}`;
  the standard deviation is :math:`\sqrt{\sum_{j\ge1} (y^j)^2 \langle\Psi^j,\Psi^j\rangle}` (:func:`std`).
- Eq. (51) and (53) are right as printed: :math:`E[\tau^2] = \sum_j (\tau^j)^2`
  (:func:`second_moment`).
- Eq. (52) prints :math:`\sum_j |\tau^j y^j|`, which in general equals neither the
  expected absolute power :math:`E|\tau y|` nor the expected power
  :math:`E[\tau y] = \sum_j \tau^j y^j` (the absolute value of a product of
  expansions does not act term by term). Compute :math:`E|\tau y|` with
  :func:`expectation` on a quadrature rule instead.

The moment functions accept numpy arrays of shape ``(n_b, ...)`` and CasADi
matrices of shape ``(n_b, m)`` (they then return CasADi expressions of shape
``(1, m)``), so they can appear directly in an NLP.

:func:`cantelli_alpha`, :func:`surrogate_alpha` and :func:`chance_alpha` turn a
probability (``constraints.chance``) into the :math:`\alpha` of :math:`\mu + \alpha\sigma \le b`;
they live here, below the scenario that applies them and the certifier that checks them.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, Callable

import numpy as np
from numpy.typing import ArrayLike

from chaosplan.errors import ConfigError, PolynomialChaosError
from chaosplan.pce.basis import PolynomialChaosBasis, tensor_quadrature
from chaosplan.pce.collocation import is_casadi

__all__ = [
    "cantelli_alpha",
    "chance_alpha",
    "covariance",
    "expectation",
    "mean",
    "mean_std_bounds",
    "probability",
    "second_moment",
    "std",
    "surrogate",
    "surrogate_alpha",
    "variance",
]

#: Largest tensor quadrature grid :func:`expectation` builds.
_MAX_QUAD_NODES = 5_000_000


def _numpy_coeffs(coeffs: ArrayLike) -> np.ndarray:
    c = np.asarray(coeffs, dtype=float)
    if c.ndim == 0 or c.shape[0] < 1:
        raise PolynomialChaosError(f"coefficients must have shape (n_b, ...), got {c.shape}")
    return c


def mean(coeffs: Any) -> Any:
    """Mean of an expansion, :math:`E[Y] = c_0` (Eq. 44, 46).

    Args:
        coeffs: ``(n_b, ...)`` coefficients (numpy) or ``(n_b, m)`` CasADi matrix.

    Returns:
        ``(...)`` array, or a ``(1, m)`` CasADi expression.
    """
    if is_casadi(coeffs):
        return coeffs[0, :]
    return _numpy_coeffs(coeffs)[0]


def variance(coeffs: Any) -> Any:
    """Variance of an expansion, :math:`\\sum_{j \\ge 1} c_j^2` (Eq. 45, with the sum from j = 1).

    Args:
        coeffs: ``(n_b, ...)`` coefficients (numpy) or ``(n_b, m)`` CasADi matrix.

    Returns:
        ``(...)`` array, or a ``(1, m)`` CasADi expression.
    """
    if is_casadi(coeffs):
        import casadi as ca

        if coeffs.shape[0] == 1:
            return ca.DM.zeros(1, coeffs.shape[1])
        return ca.sum1(coeffs[1:, :] ** 2)
    c = _numpy_coeffs(coeffs)
    return np.sum(c[1:] ** 2, axis=0)


def std(coeffs: Any) -> Any:
    """Standard deviation, :math:`\\sqrt{\\sum_{j \\ge 1} c_j^2}` (Eq. 48, with the square the paper omits).

    In an NLP, the square root has an infinite derivative where the variance is
    zero (a deterministic quantity); constrain :func:`variance` instead when that
    can happen.

    Args:
        coeffs: ``(n_b, ...)`` coefficients (numpy) or ``(n_b, m)`` CasADi matrix.

    Returns:
        ``(...)`` array, or a ``(1, m)`` CasADi expression.
    """
    v = variance(coeffs)
    if is_casadi(v):
        import casadi as ca

        return ca.sqrt(v)
    return np.sqrt(v)


def second_moment(coeffs: Any) -> Any:
    """Second moment :math:`E[Y^2] = \\sum_{j \\ge 0} c_j^2` (Eq. 51, 53; Eq. 45 as printed).

    Args:
        coeffs: ``(n_b, ...)`` coefficients (numpy) or ``(n_b, m)`` CasADi matrix.

    Returns:
        ``(...)`` array, or a ``(1, m)`` CasADi expression.
    """
    if is_casadi(coeffs):
        import casadi as ca

        return ca.sum1(coeffs**2)
    c = _numpy_coeffs(coeffs)
    return np.sum(c**2, axis=0)


def covariance(coeffs_a: Any, coeffs_b: Any) -> Any:
    """Covariance of two expansions in the same basis, :math:`\\sum_{j \\ge 1} a_j b_j`.

    Args:
        coeffs_a: ``(n_b, ...)`` coefficients (numpy) or ``(n_b, m)`` CasADi matrix.
        coeffs_b: Same shape as ``coeffs_a``.

    Returns:
        ``(...)`` array (elementwise over the trailing axes), or a ``(1, m)`` CasADi expression.
    """
    if is_casadi(coeffs_a) or is_casadi(coeffs_b):
        import casadi as ca

        if coeffs_a.shape[0] == 1:
            return ca.DM.zeros(1, coeffs_a.shape[1])
        return ca.sum1(coeffs_a[1:, :] * coeffs_b[1:, :])
    a = _numpy_coeffs(coeffs_a)
    b = _numpy_coeffs(coeffs_b)
    if a.shape != b.shape:
        raise PolynomialChaosError(f"coefficient shapes differ: {a.shape} vs {b.shape}")
    return np.sum(a[1:] * b[1:], axis=0)


def mean_std_bounds(coeffs: Any, alpha: float) -> tuple[Any, Any]:
    """The band :math:`\\mu - \\alpha\\sigma` and :math:`\\mu + \\alpha\\sigma` of Eq. (48).

    Args:
        coeffs: ``(n_b, ...)`` coefficients (numpy) or ``(n_b, m)`` CasADi matrix.
        alpha: The weighting factor :math:`\\alpha \\ge 0` (number of standard deviations).

    Returns:
        ``(lower, upper)``, each shaped like :func:`mean`.
    """
    if alpha < 0:
        raise PolynomialChaosError(f"alpha must be >= 0, got {alpha!r}")
    mu = mean(coeffs)
    sigma = std(coeffs)
    return mu - alpha * sigma, mu + alpha * sigma


def surrogate(basis: PolynomialChaosBasis, coeffs: ArrayLike, xi: ArrayLike) -> np.ndarray:
    """Evaluate the expansion :math:`Y(\\xi) = \\sum_j c_j \\Psi^j(\\xi)` (Eq. 26-27).

    Args:
        basis: The basis of the coefficients.
        coeffs: ``(n_b, ...)`` coefficients.
        xi: Standard points ``(n_points, n_params)``.

    Returns:
        ``(n_points, ...)`` values.
    """
    c = _numpy_coeffs(coeffs)
    if c.shape[0] != basis.n_b:
        raise PolynomialChaosError(f"coefficients have {c.shape[0]} rows, the basis has n_b = {basis.n_b}")
    return np.tensordot(basis.evaluate(xi), c, axes=(1, 0))


def expectation(
    func: Callable[[np.ndarray], ArrayLike],
    basis: PolynomialChaosBasis,
    coeffs: ArrayLike,
    n_quad: int | None = None,
) -> np.ndarray:
    """:math:`E[f(Y(\\xi))]` of a nonlinear function of the surrogate, by tensor Gauss quadrature.

    For example the expected absolute power of Eq. (52),
    :math:`E|z\\,\\tau\\,\\dot q|`, with ``coeffs`` the stacked ``(n_b, 2)``
    coefficients of :math:`\\tau` and :math:`\\dot q`::

        expectation(lambda v: np.abs(z * v[:, 0] * v[:, 1]), basis, coeffs)

    The rule is exact when :math:`f(Y)` is a polynomial of degree
    ``<= 2 * n_quad - 1`` in each :math:`\\xi_k`; for a non-smooth ``f`` (such
    as ``abs``) it converges, more slowly, as ``n_quad`` grows.

    Args:
        func: Maps surrogate values ``(n_q, ...)`` to ``(n_q, ...)``.
        basis: The basis of the coefficients.
        coeffs: ``(n_b, ...)`` coefficients.
        n_quad: Gauss nodes per parameter; default ``2 * (order + 1)``, exact
            for polynomials of degree up to 4 in the expansion (e.g. E[Y^4]).

    Returns:
        The expectation, shaped like ``func``'s output without its first axis.

    Raises:
        PolynomialChaosError: The quadrature grid would exceed 5e6 nodes, or
            ``func`` returns the wrong number of rows.
    """
    n = 2 * (basis.order + 1) if n_quad is None else n_quad
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise PolynomialChaosError(f"n_quad must be an integer >= 1, got {n_quad!r}")
    if float(n) ** basis.n_params > _MAX_QUAD_NODES:
        raise PolynomialChaosError(
            f"tensor quadrature with {n} nodes per parameter and {basis.n_params} parameters "
            f"has {n}**{basis.n_params} nodes (> {_MAX_QUAD_NODES}); lower n_quad or use Monte Carlo"
        )
    xi, w = tensor_quadrature(basis.distributions, int(n))
    values = surrogate(basis, coeffs, xi)  # (n_q, ...)
    f = np.asarray(func(values), dtype=float)
    if f.ndim == 0 or f.shape[0] != w.shape[0]:
        raise PolynomialChaosError(
            f"func must return one row per quadrature node ({w.shape[0]}), got shape {f.shape}"
        )
    return np.tensordot(w, f, axes=(0, 0))


def probability(
    event: Callable[[np.ndarray], ArrayLike],
    basis: PolynomialChaosBasis,
    coeffs: ArrayLike,
    n_samples: int = 100_000,
    seed: int = 0,
) -> np.ndarray:
    """Probability of an event of the surrogate, :math:`P[\\mathrm{event}(Y(\\xi))]`, by Monte Carlo.

    The surrogate is cheap, so it is sampled from the true distributions of
    :math:`\\xi`. (A Gauss rule is a poor fit here: the indicator of an event is
    discontinuous, and Gauss quadrature of it converges only like ``1/n``.) The
    standard error is :math:`\\sqrt{p(1-p)/n_{samples}}`.

    Args:
        event: Maps surrogate values ``(n_samples, ...)`` to booleans ``(n_samples, ...)``,
            e.g. ``lambda v: v[:, 0] > 10.0``.
        basis: The basis of the coefficients.
        coeffs: ``(n_b, ...)`` coefficients.
        n_samples: Number of Monte-Carlo samples.
        seed: Seed of the samples.

    Returns:
        The probability, shaped like ``event``'s output without its first axis.
    """
    if isinstance(n_samples, bool) or not isinstance(n_samples, (int, np.integer)) or n_samples < 1:
        raise PolynomialChaosError(f"n_samples must be an integer >= 1, got {n_samples!r}")
    rng = np.random.default_rng(seed)
    xi = np.stack([d.sample_standard(int(n_samples), rng) for d in basis.distributions], axis=1)
    hits = np.asarray(event(surrogate(basis, coeffs, xi)), dtype=bool)
    if hits.ndim == 0 or hits.shape[0] != n_samples:
        raise PolynomialChaosError(f"event must return one row per sample ({n_samples}), got shape {hits.shape}")
    return hits.mean(axis=0)


# --------------------------------------------------------------------------- #
# Chance constraints: alpha of mu + alpha sigma <= b from a probability
# --------------------------------------------------------------------------- #
def cantelli_alpha(probability: float) -> float:
    r"""Cantelli's :math:`\alpha = \sqrt{p / (1 - p)}`: :math:`\mu + \alpha\sigma \le b` gives :math:`P(X \le b) \ge p`."""
    p = float(probability)
    if not 0.0 < p < 1.0:
        raise ConfigError("constraints.chance.probability", f"must lie in (0, 1), got {probability!r}")
    return math.sqrt(p / (1.0 - p))


def surrogate_alpha(probability: float, distributions: Sequence[Any]) -> float:
    r"""The standardized one-sided ``p``-quantile of the first-order surrogate, the largest over the parameters.

    For a quantity :math:`X = a + b\,\theta_j` (affine in one parameter, either sign of
    ``b``), :math:`P(X \le \mu_X + \alpha\sigma_X) = p` exactly with
    :math:`\alpha = \max\{(Q_p - \mu)/\sigma, (\mu - Q_{1-p})/\sigma\}` of :math:`\theta_j`.
    """
    p = float(probability)
    if not distributions:
        raise ConfigError("constraints.chance.method", "'surrogate' needs uncertainty.parameters (a distribution to take quantiles of)")
    out = 0.0
    for d in distributions:
        mu, sd = float(d.mean), float(d.std)
        hi, lo = (float(np.asarray(d.ppf(u))) for u in (p, 1.0 - p))
        out = max(out, (hi - mu) / sd, (mu - lo) / sd)
    return out


def chance_alpha(chance: Any, distributions: Sequence[Any]) -> float:
    """``constraints.chance``'s alpha: :func:`cantelli_alpha` or :func:`surrogate_alpha`."""
    if chance.method == "cantelli":
        return cantelli_alpha(chance.probability)
    return surrogate_alpha(chance.probability, distributions)
