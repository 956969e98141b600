r"""Orthonormal polynomial-chaos bases (Sec. 4, Eq. 24-25, 28) and Gauss quadrature.

One-dimensional bases :math:`\psi^0, \dots, \psi^{p}` are orthonormal with
respect to the *probability* measure of the standard variable :math:`\xi`
(the "normalized basis" of Sec. 4):

.. math::  \langle \psi^i, \psi^j \rangle = \int \psi^i(\xi)\,\psi^j(\xi)\, w(\xi)\, d\xi = \delta_{ij},
           \qquad \psi^0 = 1,

with :math:`w` the density of :math:`\xi` (Eq. 25). Hence every
:math:`\langle \Psi^j, \Psi^j \rangle` in Eq. 44-53 equals 1.

The polynomials are evaluated by the three-term recurrence of the
*orthonormal* polynomials,

.. math::  \sqrt{b_{n+1}}\,\psi^{n+1}(\xi) = (\xi - a_n)\,\psi^n(\xi) - \sqrt{b_n}\,\psi^{n-1}(\xi),

with the monic recurrence coefficients :math:`(a_n, b_n)` of each family in
closed form (:func:`recurrence_coefficients`). We write this recurrence
ourselves rather than normalising ``scipy.special.eval_jacobi`` /
``eval_genlaguerre``: it needs no Gamma-function normalisation constants (which
overflow for high degree or large shape parameters), it is stable for all four
families, and it is one code path. The tests check it against scipy's
polynomials and quadrature rules.

Gauss quadrature rules come from ``scipy.special.roots_*`` with the weights
rescaled to sum to 1 (probability weights). Their nodes are the roots of the
degree-``n`` orthogonal polynomial, the "roots" collocation rule.

The multivariate basis (Eq. 28) is the total-order set
:math:`\Psi^j(\xi) = \prod_k \psi_k^{i_k}(\xi_k)`, :math:`\sum_k i_k \le p_o`, of
:math:`n_b = (n_p + p_o)! / (n_p!\, p_o!)` terms. The paper sums
:math:`j = 0, \dots, n_b`; with :math:`n_b` terms the indices run
:math:`j = 0, \dots, n_b - 1` here.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
from numpy.typing import ArrayLike
from scipy import special

from chaosplan.errors import PolynomialChaosError
from chaosplan.pce.distributions import Distribution

__all__ = [
    "PolynomialChaosBasis",
    "gauss_quadrature",
    "orthonormal_polynomials",
    "recurrence_coefficients",
    "tensor_quadrature",
    "hyperbolic_indices",
    "total_order_indices",
]


def _check_int(name: str, value: object, minimum: int) -> int:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise PolynomialChaosError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def _family_params(dist: Distribution) -> tuple[str, float, float]:
    """Family name and its polynomial parameters for ``dist``'s standard variable.

    Jacobi: ``(a, b)`` of the weight :math:`(1-\\xi)^a (1+\\xi)^b`, i.e. ``(beta-1, alpha-1)``.
    Laguerre: ``(alpha, 0)`` of the weight :math:`\\xi^\\alpha e^{-\\xi}`, i.e. ``shape - 1``.
    """
    if not isinstance(dist, Distribution):
        raise PolynomialChaosError(f"expected a chaosplan Distribution, got {type(dist).__name__}")
    fam = dist.family
    if fam in ("legendre", "hermite"):
        return fam, 0.0, 0.0
    if fam == "jacobi":
        return fam, dist.beta - 1.0, dist.alpha - 1.0  # type: ignore[attr-defined]
    if fam == "laguerre":
        return fam, dist.shape - 1.0, 0.0  # type: ignore[attr-defined]
    raise PolynomialChaosError(f"no polynomial family {fam!r}; known: hermite, jacobi, laguerre, legendre")


def recurrence_coefficients(dist: Distribution, n: int) -> tuple[np.ndarray, np.ndarray]:
    r"""Monic three-term recurrence coefficients of ``dist``'s orthogonal polynomials.

    The monic polynomials satisfy
    :math:`\pi_{k+1}(\xi) = (\xi - a_k)\pi_k(\xi) - b_k \pi_{k-1}(\xi)`, with
    :math:`b_0 = 1` (probability measure). Closed forms (Gautschi, *Orthogonal
    Polynomials*, Table 1.1):

    - Legendre on U[-1, 1]: :math:`a_k = 0`, :math:`b_k = k^2 / (4k^2 - 1)`;
    - Hermite (probabilists'): :math:`a_k = 0`, :math:`b_k = k`;
    - Laguerre :math:`L^{(\alpha)}`: :math:`a_k = 2k + \alpha + 1`, :math:`b_k = k(k + \alpha)`;
    - Jacobi :math:`P^{(a, b)}`: :math:`a_k = (b^2 - a^2) / ((2k+a+b)(2k+a+b+2))`,
      :math:`b_k = 4k(k+a)(k+b)(k+a+b) / ((2k+a+b)^2 (2k+a+b+1)(2k+a+b-1))`,
      with the limits at :math:`k = 0, 1` written out.

    Args:
        dist: The distribution (its standard variable defines the measure).
        n: Number of coefficients.

    Returns:
        ``(a, b)``, each of shape ``(n,)``, for ``k = 0 .. n-1``.
    """
    n = _check_int("n", n, 0)
    fam, pa, pb = _family_params(dist)
    k = np.arange(n, dtype=float)
    b = np.ones(n)
    if fam == "legendre":
        a = np.zeros(n)
        b[1:] = k[1:] ** 2 / (4.0 * k[1:] ** 2 - 1.0)
    elif fam == "hermite":
        a = np.zeros(n)
        b[1:] = k[1:]
    elif fam == "laguerre":
        a = 2.0 * k + pa + 1.0
        b[1:] = k[1:] * (k[1:] + pa)
    else:  # jacobi, weight (1-x)^pa (1+x)^pb
        s = pa + pb
        a = np.empty(n)
        if n > 0:
            a[0] = (pb - pa) / (s + 2.0)
        kk = k[1:]
        a[1:] = (pb**2 - pa**2) / ((2.0 * kk + s) * (2.0 * kk + s + 2.0))
        if n > 1:
            b[1] = 4.0 * (1.0 + pa) * (1.0 + pb) / ((2.0 + s) ** 2 * (3.0 + s))
        kk = k[2:]
        b[2:] = (
            4.0 * kk * (kk + pa) * (kk + pb) * (kk + s)
            / ((2.0 * kk + s) ** 2 * (2.0 * kk + s + 1.0) * (2.0 * kk + s - 1.0))
        )
    return a, b


def orthonormal_polynomials(dist: Distribution, xi: ArrayLike, order: int) -> np.ndarray:
    """Evaluate the orthonormal polynomials :math:`\\psi^0 .. \\psi^{p}` of ``dist`` (Eq. 24-25).

    Args:
        dist: The distribution whose family is used.
        xi: Standard values, any shape ``S``.
        order: Highest degree ``p``.

    Returns:
        Array of shape ``S + (order + 1,)``; ``[..., j]`` is :math:`\\psi^j(\\xi)`.
    """
    order = _check_int("order", order, 0)
    x = np.asarray(xi, dtype=float)
    a, b = recurrence_coefficients(dist, order + 1)
    sb = np.sqrt(b)
    out = np.empty(x.shape + (order + 1,))
    out[..., 0] = 1.0
    if order >= 1:
        out[..., 1] = (x - a[0]) / sb[1]
    for n in range(1, order):
        out[..., n + 1] = ((x - a[n]) * out[..., n] - sb[n] * out[..., n - 1]) / sb[n + 1]
    return out


def gauss_quadrature(dist: Distribution, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Gauss rule of ``n`` nodes for ``dist``'s standard variable.

    Exact for polynomials of degree ``<= 2n - 1`` under the probability measure
    of :math:`\\xi`. The nodes are the roots of the degree-``n`` orthogonal
    polynomial of the family.

    Args:
        dist: The distribution.
        n: Number of nodes, ``>= 1``.

    Returns:
        ``(nodes, weights)``, each of shape ``(n,)``; nodes ascending, weights
        positive and summing to 1.
    """
    n = _check_int("number of quadrature nodes", n, 1)
    fam, pa, pb = _family_params(dist)
    if fam == "legendre":
        x, w = special.roots_legendre(n)
    elif fam == "hermite":
        x, w = special.roots_hermitenorm(n)
    elif fam == "jacobi":
        x, w = special.roots_jacobi(n, pa, pb)
    else:
        x, w = special.roots_genlaguerre(n, pa)
    x = np.asarray(x, dtype=float)
    w = np.asarray(w, dtype=float)
    order = np.argsort(x)
    return x[order], w[order] / w.sum()


def tensor_quadrature(
    distributions: Sequence[Distribution], n_per_dim: int | Sequence[int]
) -> tuple[np.ndarray, np.ndarray]:
    """Tensor-product Gauss rule over independent standard variables.

    Exact for :math:`E[\\prod_k \\xi_k^{d_k}]` with every :math:`d_k \\le 2 n_k - 1`.
    The first dimension varies slowest.

    Args:
        distributions: One distribution per uncertain parameter (``n_params``).
        n_per_dim: Nodes per dimension, one integer for all or one per dimension.

    Returns:
        ``(xi, weights)``: standard nodes of shape ``(prod n_k, n_params)`` and
        probability weights of shape ``(prod n_k,)`` summing to 1.
    """
    dists = list(distributions)
    if not dists:
        raise PolynomialChaosError("need at least one distribution")
    if isinstance(n_per_dim, (int, np.integer)) and not isinstance(n_per_dim, bool):
        counts = [int(n_per_dim)] * len(dists)
    else:
        counts = list(n_per_dim)  # type: ignore[arg-type]
        if len(counts) != len(dists):
            raise PolynomialChaosError(
                f"n_per_dim has {len(counts)} entries but there are {len(dists)} distributions"
            )
    rules = [gauss_quadrature(d, n) for d, n in zip(dists, counts)]
    grids = np.meshgrid(*[r[0] for r in rules], indexing="ij")
    wgrids = np.meshgrid(*[r[1] for r in rules], indexing="ij")
    xi = np.stack([g.ravel() for g in grids], axis=1)  # (n_q, n_params)
    w = np.prod(np.stack([g.ravel() for g in wgrids], axis=1), axis=1)  # (n_q,)
    return xi, w


def total_order_indices(n_params: int, order: int) -> np.ndarray:
    """Multi-indices of the total-order basis (Eq. 28), in graded order.

    Rows are sorted by total degree, the zero index first; within one degree
    the index of the first parameter decreases (``(1, 0)`` before ``(0, 1)``).
    These are the index ranges of Sec. 4, :math:`i_1 = 0..p_o`,
    :math:`i_2 = 0..p_o - i_1`, ..., and there are
    :math:`n_b = (n_p + p_o)! / (n_p!\\, p_o!)` of them.

    Args:
        n_params: Number of uncertain parameters :math:`n_p \\ge 1`.
        order: Total order :math:`p_o \\ge 0`.

    Returns:
        Integer array of shape ``(n_b, n_params)``.
    """
    n_params = _check_int("n_params", n_params, 1)
    order = _check_int("order", order, 0)

    def with_sum(total: int, dims: int) -> list[tuple[int, ...]]:
        # All tuples of `dims` non-negative ints summing to `total`, first entry descending.
        if dims == 1:
            return [(total,)]
        return [(first, *rest) for first in range(total, -1, -1) for rest in with_sum(total - first, dims - 1)]

    rows = [idx for degree in range(order + 1) for idx in with_sum(degree, n_params)]
    return np.array(rows, dtype=int).reshape(len(rows), n_params)


def hyperbolic_indices(indices: np.ndarray, order: int, q_norm: float) -> np.ndarray:
    r"""The rows of ``indices`` inside the hyperbolic cross :math:`(\sum_k i_k^q)^{1/q} \le p_o` (Blatman and Sudret 2011).

    :math:`q = 1` keeps the total-order set; a smaller :math:`q` drops the high interaction terms first and keeps
    every parameter's own powers up to :math:`p_o`. With :math:`p_o = 2` any :math:`q < 1` keeps no interaction
    (:math:`(1 + 1)^{1/q} > 2`): :math:`n_b = 1 + 2 n_p` instead of :math:`(n_p + 1)(n_p + 2)/2`.
    """
    if q_norm >= 1.0:
        return indices
    norms = np.sum(np.asarray(indices, dtype=float) ** q_norm, axis=1) ** (1.0 / q_norm)
    return np.ascontiguousarray(indices[norms <= order + 1e-9])


class PolynomialChaosBasis:
    """Total-order orthonormal polynomial-chaos basis over independent parameters (Eq. 28).

    Args:
        distributions: One distribution per uncertain parameter; parameter ``k``
            uses its Wiener-Askey family in standard variable :math:`\\xi_k`.
        order: Total order :math:`p_o`.
        mixing: A linear map ``(n_params, n_params)`` of the independent standard germs before each parameter's own
            map to physical values (correlated normals, :mod:`chaosplan.uncertainty.correlation`); None: the identity.
        q_norm: The hyperbolic truncation's :math:`q \\in (0, 1]` (:func:`hyperbolic_indices`); 1: the total-order set.

    Attributes:
        distributions: The distributions, a tuple of length ``n_params``.
        order: Total order :math:`p_o`.
        multi_indices: ``(n_b, n_params)`` exponents; row ``j`` defines :math:`\\Psi^j`.

    Raises:
        PolynomialChaosError: No distributions, or an invalid order.
    """

    def __init__(self, distributions: Sequence[Distribution], order: int, q_norm: float = 1.0, mixing: np.ndarray | None = None) -> None:
        dists = tuple(distributions)
        if not dists:
            raise PolynomialChaosError("a polynomial-chaos basis needs at least one distribution")
        for d in dists:
            _family_params(d)
        self.distributions: tuple[Distribution, ...] = dists
        self.order: int = _check_int("order", order, 0)
        if not (isinstance(q_norm, (int, float)) and not isinstance(q_norm, bool) and 0.0 < q_norm <= 1.0):
            raise PolynomialChaosError(f"q_norm must be a number in (0, 1], got {q_norm!r}")
        self.q_norm: float = float(q_norm)
        self.multi_indices: np.ndarray = hyperbolic_indices(total_order_indices(len(dists), self.order), self.order, self.q_norm)
        self.multi_indices.setflags(write=False)
        self.mixing: np.ndarray | None = None if mixing is None else np.asarray(mixing, dtype=float)
        if self.mixing is not None and self.mixing.shape != (len(dists), len(dists)):
            raise PolynomialChaosError(f"mixing must be ({len(dists)}, {len(dists)}), got {self.mixing.shape}")

    @property
    def n_params(self) -> int:
        """Number of uncertain parameters :math:`n_p`."""
        return len(self.distributions)

    @property
    def n_b(self) -> int:
        """Number of basis terms :math:`n_b = (n_p + p_o)! / (n_p!\\, p_o!)`."""
        return int(self.multi_indices.shape[0])

    def as_points(self, xi: ArrayLike) -> np.ndarray:
        """Validate points and return them as a float array ``(n_points, n_params)``.

        A 1-D array is accepted as ``n_points`` points when ``n_params == 1``.

        Raises:
            PolynomialChaosError: The shape does not match ``n_params``.
        """
        x = np.asarray(xi, dtype=float)
        if x.ndim == 1 and self.n_params == 1:
            x = x[:, None]
        if x.ndim != 2 or x.shape[1] != self.n_params:
            raise PolynomialChaosError(
                f"points must have shape (n_points, {self.n_params}), got {np.shape(xi)}"
            )
        return x

    def evaluate(self, xi: ArrayLike) -> np.ndarray:
        """Evaluate every basis term at standard points.

        Args:
            xi: Standard points, ``(n_points, n_params)``; a 1-D array is accepted
                as ``n_points`` points when ``n_params == 1``.

        Returns:
            ``(n_points, n_b)`` with ``[k, j]`` = :math:`\\Psi^j({}_k\\mu)` (the
            collocation matrix of Eq. 40 when ``xi`` are the collocation points).
        """
        x = self.as_points(xi)
        out = np.ones((x.shape[0], self.n_b))
        for k, dist in enumerate(self.distributions):
            v = orthonormal_polynomials(dist, x[:, k], self.order)  # (n_points, order+1)
            out *= v[:, self.multi_indices[:, k]]
        return out

    def to_physical(self, xi: ArrayLike) -> np.ndarray:
        """Map standard points ``(n_points, n_params)`` (the independent germs) to physical parameter values."""
        x = self.as_points(xi)
        if self.mixing is not None:
            x = x @ self.mixing.T
        return np.stack([d.to_physical(x[:, k]) for k, d in enumerate(self.distributions)], axis=1)

    def to_standard(self, x: ArrayLike) -> np.ndarray:
        """Map physical points ``(n_points, n_params)`` to standard points."""
        p = self.as_points(x)
        xi = np.stack([d.to_standard(p[:, k]) for k, d in enumerate(self.distributions)], axis=1)
        return xi if self.mixing is None else np.linalg.solve(self.mixing, xi.T).T

    def __repr__(self) -> str:
        return f"PolynomialChaosBasis({list(self.distributions)!r}, order={self.order}) with n_b={self.n_b}"
