r"""Collocation points and the least-squares collocation method (LSCM), Sec. 4 Eq. 32-42.

The dynamics are solved at :math:`n_{cp}` points :math:`{}_k\mu` of the standard
variables (Eq. 34-36). Stacking the values :math:`V` of a quantity at these
points, :math:`V = A c` with the collocation matrix
:math:`A_{k,j} = \Psi^j({}_k\mu)` (Eq. 40), and the expansion coefficients are
the least-squares solution :math:`c = A^{\#} V` (Eq. 41-42), with
:math:`A^{\#} = (A^T A)^{-1} A^T` the pseudo-inverse. This needs
:math:`n_{cp} \ge n_b` and :math:`A` of full column rank; the paper recommends
:math:`3 n_b \le n_{cp} \le 4 n_b`.

Point rules (all in standard variables, shape ``(n_points, n_params)``):

- ``"roots"``: tensor grid of the roots of the degree-``m`` orthogonal polynomial
  of each parameter's family (the Gauss nodes). ``n_points`` must be exactly
  ``m ** n_params``; otherwise :class:`PolynomialChaosError` names the nearest
  valid counts. ``m >= order + 1`` gives a full-rank ``A``.
- ``"hammersley"``: the Hammersley set, first coordinate ``(k + 1/2) / n``, the
  others radical inverses of ``k + 1`` in the primes 2, 3, 5, ...; deterministic
  (``seed`` is not used).
- ``"halton"``: scrambled Halton sequence (``scipy.stats.qmc.Halton``), seeded.
- ``"sobol"``: scrambled Sobol' sequence (``scipy.stats.qmc.Sobol``), seeded; the
  first ``n_points`` of a power-of-two block (balanced when ``n_points`` is a
  power of two).
- ``"random"``: independent Monte-Carlo draws of each standard variable, seeded.

Low-discrepancy points :math:`u \in (0, 1)^{n_p}` are mapped through each
parameter's inverse standard CDF (:meth:`Distribution.standard_ppf`); they are
kept inside :math:`[\epsilon, 1 - \epsilon]` (machine epsilon) so that an
unbounded family never receives :math:`u = 0` or 1 (an infinite point).
"""

from __future__ import annotations

import math
from typing import Any, Sequence

import numpy as np
from numpy.typing import ArrayLike

from chaosplan.errors import PolynomialChaosError, not_found
from chaosplan.pce.basis import PolynomialChaosBasis, tensor_quadrature
from chaosplan.pce.distributions import Distribution

__all__ = ["RULES", "Collocation", "collocation_points", "is_casadi"]

#: Names of the collocation-point rules accepted by :func:`collocation_points`.
RULES: tuple[str, ...] = ("roots", "hammersley", "halton", "sobol", "random")

_PRIMES = (2, 3, 5, 7, 11, 13, 17, 19, 23, 29, 31, 37, 41, 43, 47, 53, 59, 61, 67, 71, 73, 79, 83, 89, 97)


def is_casadi(x: Any) -> bool:
    """True for CasADi matrices (SX, MX, DM), without importing CasADi."""
    return type(x).__module__.split(".")[0] == "casadi"


def _radical_inverse(k: np.ndarray, base: int) -> np.ndarray:
    """Van der Corput radical inverse of the integers ``k`` in ``base``."""
    k = k.astype(np.int64).copy()
    out = np.zeros(k.shape)
    f = 1.0 / base
    while np.any(k > 0):
        out += f * (k % base)
        k //= base
        f /= base
    return out


def _qmc_engine(cls: type, d: int, seed: int) -> Any:
    # scipy >= 1.15 names the argument `rng`; older releases call it `seed`.
    try:
        return cls(d, scramble=True, rng=seed)
    except TypeError:
        return cls(d, scramble=True, seed=seed)


def _unit_points(rule: str, n: int, d: int, seed: int) -> np.ndarray:
    """Points in (0, 1)^d for the low-discrepancy rules, shape ``(n, d)``."""
    if rule == "hammersley":
        k = np.arange(n)
        cols = [(k + 0.5) / n]
        if d - 1 > len(_PRIMES):
            raise PolynomialChaosError(f"hammersley rule supports at most {len(_PRIMES) + 1} parameters, got {d}")
        cols += [_radical_inverse(k + 1, p) for p in _PRIMES[: d - 1]]
        u = np.stack(cols, axis=1)
    elif rule == "halton":
        from scipy.stats import qmc  # scipy.stats takes 0.2-0.3 s to import, and only these two rules need it

        u = _qmc_engine(qmc.Halton, d, seed).random(n)
    else:  # sobol
        from scipy.stats import qmc

        m = max(0, math.ceil(math.log2(n)))
        u = _qmc_engine(qmc.Sobol, d, seed).random_base2(m)[:n]
    eps = np.finfo(float).eps
    return np.clip(u, eps, 1.0 - eps)


def _integer_root(n: int, d: int) -> int | None:
    m = max(1, round(n ** (1.0 / d)))
    for cand in (m - 1, m, m + 1):
        if cand >= 1 and cand**d == n:
            return cand
    return None


def collocation_points(
    distributions: Sequence[Distribution], n_points: int, rule: str = "hammersley", seed: int = 0
) -> np.ndarray:
    """Collocation points :math:`{}_k\\mu` in standard variables (Sec. 4, Eq. 32-36).

    Args:
        distributions: One distribution per uncertain parameter (``n_params``).
        n_points: Number of points :math:`n_{cp}`. For ``"roots"`` it must be
            ``m ** n_params`` (``m`` roots per dimension).
        rule: One of :data:`RULES` (see the module docstring).
        seed: Seed of the scrambled/random rules; ``"roots"`` and
            ``"hammersley"`` are deterministic and ignore it.

    Returns:
        Standard points of shape ``(n_points, n_params)``; map them with
        :meth:`PolynomialChaosBasis.to_physical` (or
        :attr:`Collocation.physical_points`) to parameter values.

    Raises:
        PolynomialChaosError: Unknown rule, ``n_points < 1``, or a ``"roots"``
            count that is not a perfect ``n_params``-th power.
    """
    dists = list(distributions)
    if not dists:
        raise PolynomialChaosError("need at least one distribution")
    for dist in dists:
        if not isinstance(dist, Distribution):
            raise PolynomialChaosError(f"expected a chaosplan Distribution, got {type(dist).__name__}")
    if isinstance(n_points, (bool, np.bool_)) or not isinstance(n_points, (int, np.integer)) or n_points < 1:
        raise PolynomialChaosError(f"n_points must be an integer >= 1, got {n_points!r}")
    n = int(n_points)
    d = len(dists)
    if rule not in RULES:
        raise PolynomialChaosError(not_found("collocation rule", str(rule), RULES))

    if rule == "roots":
        m = _integer_root(n, d)
        if m is None:
            lo = math.floor(n ** (1.0 / d) + 1e-9)
            hi = lo + 1
            raise PolynomialChaosError(
                f"rule 'roots' needs n_points = m**{d} (a tensor grid of m roots per parameter); "
                f"{n} is not; nearest valid counts are {lo**d} (m={lo}) and {hi**d} (m={hi})"
            )
        xi, _ = tensor_quadrature(dists, m)
        return xi
    if rule == "random":
        rng = np.random.default_rng(seed)
        return np.stack([dist.sample_standard(n, rng) for dist in dists], axis=1)
    u = _unit_points(rule, n, d, seed)
    return np.stack([dist.standard_ppf(u[:, k]) for k, dist in enumerate(dists)], axis=1)


class Collocation:
    """Least-squares collocation (LSCM) for one basis and one set of points (Eq. 40-42).

    The projector :attr:`projector` is a plain ``numpy`` array of shape
    ``(n_b, n_cp)``; with CasADi, stack a quantity's values at the collocation
    points as an ``(n_cp, m)`` ``SX``/``MX`` matrix ``X`` and write
    ``ca.mtimes(colloc.projector, X)`` (or :meth:`coefficients`, which does the
    same for CasADi input) to get its ``(n_b, m)`` coefficients.

    Args:
        basis: The polynomial-chaos basis.
        xi: Standard collocation points ``(n_cp, n_params)``, e.g. from
            :func:`collocation_points`.

    Raises:
        PolynomialChaosError: ``n_cp < n_b``, points of the wrong shape or not
            finite, or a rank-deficient collocation matrix.
    """

    def __init__(self, basis: PolynomialChaosBasis, xi: ArrayLike) -> None:
        if not isinstance(basis, PolynomialChaosBasis):
            raise PolynomialChaosError(f"expected a PolynomialChaosBasis, got {type(basis).__name__}")
        pts = np.array(basis.as_points(xi), dtype=float)  # (n_cp, n_params)
        if not np.all(np.isfinite(pts)):
            raise PolynomialChaosError("collocation points must be finite")
        n_cp, n_b = pts.shape[0], basis.n_b
        if n_cp < n_b:
            raise PolynomialChaosError(
                f"LSCM needs n_cp >= n_b: {n_cp} collocation points < {n_b} basis terms "
                f"(n_params={basis.n_params}, order={basis.order}); the paper recommends "
                f"{3 * n_b} <= n_cp <= {4 * n_b}"
            )
        A = basis.evaluate(pts)  # (n_cp, n_b), Eq. (40)
        rank = int(np.linalg.matrix_rank(A))
        if rank < n_b:
            raise PolynomialChaosError(
                f"collocation matrix A ({n_cp} x {n_b}) is rank deficient: rank {rank} < n_b = {n_b}; "
                "the points do not determine the expansion (repeated points, or fewer than "
                f"order + 1 = {basis.order + 1} distinct values in some parameter)"
            )
        self.basis: PolynomialChaosBasis = basis
        self._xi = pts
        self._A = A
        self._P = np.linalg.pinv(A)  # (n_b, n_cp), Eq. (41)-(42)
        for arr in (self._xi, self._A, self._P):
            arr.setflags(write=False)

    @classmethod
    def from_rule(
        cls, basis: PolynomialChaosBasis, rule: str = "hammersley", n_points: int | None = None, seed: int = 0
    ) -> "Collocation":
        """LSCM with points from :func:`collocation_points`.

        Args:
            basis: The basis.
            rule: One of :data:`RULES`.
            n_points: Number of points. Default: ``(order + 1) ** n_params`` for
                ``"roots"`` (the smallest full-rank tensor grid), ``3 * n_b``
                otherwise (the lower end of the paper's recommended range).
            seed: Seed of the scrambled/random rules.
        """
        if n_points is None:
            n_points = (basis.order + 1) ** basis.n_params if rule == "roots" else 3 * basis.n_b
        return cls(basis, collocation_points(basis.distributions, n_points, rule, seed))

    @property
    def n_cp(self) -> int:
        """Number of collocation points :math:`n_{cp}`."""
        return int(self._xi.shape[0])

    @property
    def n_b(self) -> int:
        """Number of basis terms :math:`n_b`."""
        return self.basis.n_b

    @property
    def standard_points(self) -> np.ndarray:
        """Standard collocation points :math:`{}_k\\mu`, ``(n_cp, n_params)``."""
        return self._xi

    @property
    def physical_points(self) -> np.ndarray:
        """Parameter values at the collocation points, ``(n_cp, n_params)``, in the users' units (Eq. 37)."""
        return self.basis.to_physical(self._xi)

    @property
    def matrix(self) -> np.ndarray:
        """Collocation matrix :math:`A_{k,j} = \\Psi^j({}_k\\mu)` (Eq. 40), ``(n_cp, n_b)``."""
        return self._A

    @property
    def projector(self) -> np.ndarray:
        """Least-squares projector :math:`A^{\\#}` (Eq. 41-42), ``(n_b, n_cp)``, a numpy array.

        Usable with CasADi as ``ca.mtimes(projector, X)`` for an ``(n_cp, m)`` ``SX``/``MX`` ``X``.
        """
        return self._P

    @property
    def condition_number(self) -> float:
        """2-norm condition number of :math:`A`."""
        return float(np.linalg.cond(self._A))

    def coefficients(self, values: Any) -> Any:
        """Expansion coefficients from values at the collocation points, :math:`c = A^{\\#} V` (Eq. 41-42).

        Args:
            values: ``(n_cp, ...)`` numpy array (row ``k`` at point :math:`{}_k\\mu`),
                or an ``(n_cp, m)`` CasADi matrix.

        Returns:
            ``(n_b, ...)`` numpy array, or an ``(n_b, m)`` CasADi matrix of the same kind.
        """
        if is_casadi(values):
            import casadi as ca  # only when the caller already uses CasADi

            if values.shape[0] != self.n_cp:
                raise PolynomialChaosError(f"values have {values.shape[0]} rows, expected n_cp = {self.n_cp}")
            return ca.mtimes(self._P, values)
        v = np.asarray(values, dtype=float)
        if v.ndim == 0 or v.shape[0] != self.n_cp:
            raise PolynomialChaosError(f"values must have shape (n_cp={self.n_cp}, ...), got {v.shape}")
        return np.tensordot(self._P, v, axes=(1, 0))

    def values(self, coeffs: Any) -> Any:
        """Values of an expansion at the collocation points, :math:`V = A c` (Eq. 38-39).

        Args:
            coeffs: ``(n_b, ...)`` numpy array or ``(n_b, m)`` CasADi matrix.

        Returns:
            ``(n_cp, ...)`` numpy array, or an ``(n_cp, m)`` CasADi matrix.
        """
        if is_casadi(coeffs):
            import casadi as ca

            if coeffs.shape[0] != self.n_b:
                raise PolynomialChaosError(f"coefficients have {coeffs.shape[0]} rows, expected n_b = {self.n_b}")
            return ca.mtimes(self._A, coeffs)
        c = np.asarray(coeffs, dtype=float)
        if c.ndim == 0 or c.shape[0] != self.n_b:
            raise PolynomialChaosError(f"coefficients must have shape (n_b={self.n_b}, ...), got {c.shape}")
        return np.tensordot(self._A, c, axes=(1, 0))

    def __repr__(self) -> str:
        return f"Collocation(n_cp={self.n_cp}, n_b={self.n_b}, cond(A)={self.condition_number:.3g})"
