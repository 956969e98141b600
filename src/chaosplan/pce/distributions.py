r"""Probability distributions of the uncertain parameters and their Wiener-Askey families.

Each distribution of a physical parameter :math:`\theta` is paired with the
orthogonal-polynomial family whose weight is the density of a *standard*
variable :math:`\xi` (Sec. 4, Eq. 24-25):

=============  ===========  =====================================================
distribution   family       standard variable :math:`\xi`
=============  ===========  =====================================================
``Uniform``    Legendre     :math:`\mathcal U[-1, 1]`
``Normal``     Hermite      :math:`\mathcal N(0, 1)` (probabilists' Hermite)
``Beta``       Jacobi       on :math:`[-1, 1]`, density
                            :math:`\propto (1-\xi)^{\beta-1} (1+\xi)^{\alpha-1}`
``Gamma``      Laguerre     standard gamma, density
                            :math:`\propto \xi^{k-1} e^{-\xi}` on :math:`[0, \infty)`
=============  ===========  =====================================================

For every family the physical value is an *affine* function of the standard
variable, :math:`\theta = \mathrm{loc} + \mathrm{scale}\,\xi`, so the
expansion of the parameter itself (Eq. 24, Eq. 37) is exact at order 1:
:math:`\theta = \mu_\theta \psi^0 + \sigma_\theta \psi^1(\xi)` in the orthonormal basis.

Units: every parameter is in the unit of the physical quantity (e.g. [kg] for a
mass); shape parameters (``alpha``, ``beta``, ``shape``) are dimensionless.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from typing import Any, ClassVar, Mapping

import numpy as np
from numpy.typing import ArrayLike
from scipy import special

from chaosplan.errors import DistributionError, not_found

__all__ = [
    "Beta",
    "Distribution",
    "Gamma",
    "Normal",
    "Uniform",
    "distribution_from_dict",
]


def _check_number(name: str, value: Any, owner: str) -> float:
    """Return ``value`` as a finite float or raise DistributionError naming ``name``."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise DistributionError(f"{owner}: parameter {name!r} must be a real number, got {value!r}")
    out = float(value)
    if not math.isfinite(out):
        raise DistributionError(f"{owner}: parameter {name!r} must be finite, got {out!r}")
    return out


def _check_count(n: Any) -> int:
    if isinstance(n, (bool, np.bool_)) or not isinstance(n, (int, np.integer)) or n < 0:
        raise ValueError(f"number of samples must be a non-negative integer, got {n!r}")
    return int(n)


class Distribution(ABC):
    """A one-dimensional distribution paired with its Wiener-Askey polynomial family.

    Subclasses hold their parameters (physical units) as read-only properties;
    two distributions compare equal when their :meth:`to_dict` are equal.
    """

    #: Name used in :meth:`to_dict` and :func:`distribution_from_dict`.
    type_name: ClassVar[str] = ""
    #: Wiener-Askey family: ``"legendre"``, ``"hermite"``, ``"jacobi"`` or ``"laguerre"``.
    family: ClassVar[str] = ""
    #: Parameter names, in constructor order.
    _params: ClassVar[tuple[str, ...]] = ()

    # ----------------------------------------------------------------- moments
    @property
    @abstractmethod
    def mean(self) -> float:
        """Mean of the physical variable (closed form)."""

    @property
    @abstractmethod
    def variance(self) -> float:
        """Variance of the physical variable (closed form)."""

    @property
    def std(self) -> float:
        """Standard deviation of the physical variable."""
        return math.sqrt(self.variance)

    @property
    @abstractmethod
    def support(self) -> tuple[float, float]:
        """``(lo, hi)`` of the physical variable; either may be infinite."""

    @property
    @abstractmethod
    def standard_support(self) -> tuple[float, float]:
        """``(lo, hi)`` of the standard variable :math:`\\xi`."""

    # ------------------------------------------------- affine standard map
    @property
    @abstractmethod
    def loc(self) -> float:
        """Offset of the affine map :math:`\\theta = \\mathrm{loc} + \\mathrm{scale}\\,\\xi`."""

    @property
    @abstractmethod
    def scale(self) -> float:
        """Factor (``> 0``) of the affine map :math:`\\theta = \\mathrm{loc} + \\mathrm{scale}\\,\\xi`."""

    def to_physical(self, xi: ArrayLike) -> np.ndarray:
        """Map standard values :math:`\\xi` to physical values :math:`\\theta = \\mathrm{loc} + \\mathrm{scale}\\,\\xi`.

        Args:
            xi: Standard values, any shape.

        Returns:
            Physical values, same shape as ``xi``.
        """
        return self.loc + self.scale * np.asarray(xi, dtype=float)

    def to_standard(self, x: ArrayLike) -> np.ndarray:
        """Inverse of :meth:`to_physical`: :math:`\\xi = (\\theta - \\mathrm{loc}) / \\mathrm{scale}`.

        Args:
            x: Physical values, any shape.

        Returns:
            Standard values, same shape as ``x``.
        """
        return (np.asarray(x, dtype=float) - self.loc) / self.scale

    # ----------------------------------------------------------- sampling
    @abstractmethod
    def _sample_standard(self, n: int, rng: np.random.Generator) -> np.ndarray: ...

    def sample_standard(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """Draw ``n`` independent values of the standard variable :math:`\\xi`.

        Args:
            n: Number of samples.
            rng: Random generator (``np.random.default_rng(seed)``).

        Returns:
            Array of shape ``(n,)``.
        """
        n = _check_count(n)
        if not isinstance(rng, np.random.Generator):
            raise TypeError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
        return self._sample_standard(n, rng)

    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """Draw ``n`` independent physical values.

        Args:
            n: Number of samples.
            rng: Random generator (``np.random.default_rng(seed)``).

        Returns:
            Array of shape ``(n,)`` in the parameter's units.
        """
        return self.to_physical(self.sample_standard(n, rng))

    @abstractmethod
    def standard_ppf(self, u: ArrayLike) -> np.ndarray:
        """Inverse CDF of the standard variable :math:`\\xi`.

        Used to map low-discrepancy points in :math:`(0, 1)^{n_p}` to
        :math:`\\xi`. ``u = 0`` or ``1`` maps to an infinite value for
        unbounded families.

        Args:
            u: Probabilities in ``[0, 1]``, any shape.

        Returns:
            Standard values, same shape as ``u``.
        """

    def ppf(self, u: ArrayLike) -> np.ndarray:
        """Inverse CDF of the physical variable, ``to_physical(standard_ppf(u))``."""
        return self.to_physical(self.standard_ppf(u))

    # ---------------------------------------------------------------- I/O
    def to_dict(self) -> dict[str, Any]:
        """Parameters as a plain dict, ``{"type": ..., <parameter>: <value>, ...}``.

        The values are in the user's units; :func:`distribution_from_dict`
        inverts this exactly.
        """
        out: dict[str, Any] = {"type": self.type_name}
        for name in self._params:
            out[name] = float(getattr(self, name))
        return out

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Distribution):
            return NotImplemented
        return self.to_dict() == other.to_dict()

    def __hash__(self) -> int:
        return hash(tuple(self.to_dict().items()))

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={getattr(self, k)!r}" for k in self._params)
        return f"{type(self).__name__}({args})"


class _Interval(Distribution):
    """A law on a bounded interval [low, high], standardised affinely onto [-1, 1]."""

    _low: float
    _high: float

    @property
    def support(self) -> tuple[float, float]:
        return (self._low, self._high)

    @property
    def standard_support(self) -> tuple[float, float]:
        return (-1.0, 1.0)

    @property
    def loc(self) -> float:
        return 0.5 * (self._low + self._high)

    @property
    def scale(self) -> float:
        return 0.5 * (self._high - self._low)


class Uniform(_Interval):
    """Uniform distribution on ``[low, high]``; Legendre chaos, :math:`\\xi \\sim \\mathcal U[-1, 1]`.

    Args:
        low: Lower bound (physical units).
        high: Upper bound (physical units), ``high > low``.

    Raises:
        DistributionError: A bound is not a finite number, or ``low >= high``.
    """

    type_name: ClassVar[str] = "uniform"
    family: ClassVar[str] = "legendre"
    _params: ClassVar[tuple[str, ...]] = ("low", "high")

    def __init__(self, low: float, high: float) -> None:
        low = _check_number("low", low, "Uniform")
        high = _check_number("high", high, "Uniform")
        if not low < high:
            raise DistributionError(f"Uniform: need low < high, got low={low!r}, high={high!r}")
        self._low = low
        self._high = high

    @classmethod
    def from_mean_std(cls, mean: float, std: float) -> "Uniform":
        """Uniform law with the given mean and standard deviation.

        :math:`[\\mu - \\sqrt 3 \\sigma, \\mu + \\sqrt 3 \\sigma]`, since a
        uniform law of width :math:`w` has :math:`\\sigma = w / \\sqrt{12}`.
        (The paper's payload, mean 1 kg and std 0.5 kg, is U[0.134, 1.866] kg.)

        Args:
            mean: Mean (physical units).
            std: Standard deviation (physical units), ``> 0``.

        Raises:
            DistributionError: ``std <= 0`` or a value is not a finite number.
        """
        mean = _check_number("mean", mean, "Uniform.from_mean_std")
        std = _check_number("std", std, "Uniform.from_mean_std")
        if not std > 0.0:
            raise DistributionError(f"Uniform.from_mean_std: need std > 0, got std={std!r}")
        half = math.sqrt(3.0) * std
        return cls(mean - half, mean + half)

    @property
    def low(self) -> float:
        """Lower bound (physical units)."""
        return self._low

    @property
    def high(self) -> float:
        """Upper bound (physical units)."""
        return self._high

    @property
    def mean(self) -> float:
        return 0.5 * (self._low + self._high)

    @property
    def variance(self) -> float:
        return (self._high - self._low) ** 2 / 12.0

    def _sample_standard(self, n: int, rng: np.random.Generator) -> np.ndarray:
        return rng.uniform(-1.0, 1.0, size=n)

    def standard_ppf(self, u: ArrayLike) -> np.ndarray:
        return 2.0 * np.asarray(u, dtype=float) - 1.0


class Normal(Distribution):
    """Normal distribution; Hermite chaos, :math:`\\xi \\sim \\mathcal N(0, 1)`.

    Args:
        mean: Mean (physical units).
        std: Standard deviation (physical units), ``> 0``.

    Raises:
        DistributionError: A value is not a finite number, or ``std <= 0``.
    """

    type_name: ClassVar[str] = "normal"
    family: ClassVar[str] = "hermite"
    _params: ClassVar[tuple[str, ...]] = ("mean", "std")

    def __init__(self, mean: float, std: float) -> None:
        mean = _check_number("mean", mean, "Normal")
        std = _check_number("std", std, "Normal")
        if not std > 0.0:
            raise DistributionError(f"Normal: need std > 0, got std={std!r}")
        self._mean = mean
        self._std = std

    @property
    def mean(self) -> float:
        return self._mean

    @property
    def variance(self) -> float:
        return self._std**2

    @property
    def std(self) -> float:
        return self._std

    @property
    def support(self) -> tuple[float, float]:
        return (-math.inf, math.inf)

    @property
    def standard_support(self) -> tuple[float, float]:
        return (-math.inf, math.inf)

    @property
    def loc(self) -> float:
        return self._mean

    @property
    def scale(self) -> float:
        return self._std

    def _sample_standard(self, n: int, rng: np.random.Generator) -> np.ndarray:
        return rng.standard_normal(size=n)

    def standard_ppf(self, u: ArrayLike) -> np.ndarray:
        return special.ndtri(np.asarray(u, dtype=float))


class Beta(_Interval):
    """Beta distribution on ``[low, high]``; Jacobi chaos.

    The physical density is
    :math:`\\propto (\\theta - \\mathrm{low})^{\\alpha-1} (\\mathrm{high} - \\theta)^{\\beta-1}`
    (scipy's ``beta(alpha, beta, loc=low, scale=high-low)``). The standard
    variable :math:`\\xi = 2 B - 1 \\in [-1, 1]` with :math:`B \\sim \\mathrm{Beta}(\\alpha, \\beta)`
    has density :math:`\\propto (1-\\xi)^{\\beta-1}(1+\\xi)^{\\alpha-1}`, the
    weight of the Jacobi polynomials :math:`P_n^{(\\beta-1, \\alpha-1)}`.
    ``Beta(1, 1, low, high)`` is ``Uniform(low, high)``.

    Args:
        alpha: First shape parameter, ``> 0`` (exponent at ``low``).
        beta: Second shape parameter, ``> 0`` (exponent at ``high``).
        low: Lower bound (physical units).
        high: Upper bound (physical units), ``high > low``.

    Raises:
        DistributionError: A value is not a finite number, a shape is ``<= 0``,
            or ``low >= high``.
    """

    type_name: ClassVar[str] = "beta"
    family: ClassVar[str] = "jacobi"
    _params: ClassVar[tuple[str, ...]] = ("alpha", "beta", "low", "high")

    def __init__(self, alpha: float, beta: float, low: float = 0.0, high: float = 1.0) -> None:
        alpha = _check_number("alpha", alpha, "Beta")
        beta = _check_number("beta", beta, "Beta")
        low = _check_number("low", low, "Beta")
        high = _check_number("high", high, "Beta")
        for name, v in (("alpha", alpha), ("beta", beta)):
            if not v > 0.0:
                raise DistributionError(f"Beta: need {name} > 0, got {name}={v!r}")
        if not low < high:
            raise DistributionError(f"Beta: need low < high, got low={low!r}, high={high!r}")
        self._alpha, self._beta, self._low, self._high = alpha, beta, low, high

    @property
    def alpha(self) -> float:
        """First shape parameter (exponent at ``low``)."""
        return self._alpha

    @property
    def beta(self) -> float:
        """Second shape parameter (exponent at ``high``)."""
        return self._beta

    @property
    def low(self) -> float:
        """Lower bound (physical units)."""
        return self._low

    @property
    def high(self) -> float:
        """Upper bound (physical units)."""
        return self._high

    @property
    def mean(self) -> float:
        return self._low + (self._high - self._low) * self._alpha / (self._alpha + self._beta)

    @property
    def variance(self) -> float:
        s = self._alpha + self._beta
        return (self._high - self._low) ** 2 * self._alpha * self._beta / (s * s * (s + 1.0))

    def _sample_standard(self, n: int, rng: np.random.Generator) -> np.ndarray:
        return 2.0 * rng.beta(self._alpha, self._beta, size=n) - 1.0

    def standard_ppf(self, u: ArrayLike) -> np.ndarray:
        return 2.0 * special.betaincinv(self._alpha, self._beta, np.asarray(u, dtype=float)) - 1.0


class Gamma(Distribution):
    """Gamma distribution shifted by ``loc``; Laguerre chaos.

    Physical value :math:`\\theta = \\mathrm{loc} + \\mathrm{scale}\\,\\xi` with
    :math:`\\xi` standard gamma of shape :math:`k` (density
    :math:`\\xi^{k-1} e^{-\\xi} / \\Gamma(k)` on :math:`[0, \\infty)`, the weight
    of the generalized Laguerre polynomials :math:`L_n^{(k-1)}`); scipy's
    ``gamma(shape, loc=loc, scale=scale)``.

    Args:
        shape: Shape :math:`k > 0` (dimensionless).
        scale: Scale ``> 0`` (physical units).
        loc: Lower end of the support (physical units).

    Raises:
        DistributionError: A value is not a finite number, or ``shape``/``scale`` is ``<= 0``.
    """

    type_name: ClassVar[str] = "gamma"
    family: ClassVar[str] = "laguerre"
    _params: ClassVar[tuple[str, ...]] = ("shape", "scale", "loc")

    def __init__(self, shape: float, scale: float, loc: float = 0.0) -> None:
        shape = _check_number("shape", shape, "Gamma")
        scale = _check_number("scale", scale, "Gamma")
        loc = _check_number("loc", loc, "Gamma")
        if not shape > 0.0:
            raise DistributionError(f"Gamma: need shape > 0, got shape={shape!r}")
        if not scale > 0.0:
            raise DistributionError(f"Gamma: need scale > 0, got scale={scale!r}")
        self._shape, self._scale, self._loc = shape, scale, loc

    @property
    def shape(self) -> float:
        """Shape :math:`k` (dimensionless)."""
        return self._shape

    @property
    def scale(self) -> float:
        return self._scale

    @property
    def loc(self) -> float:
        return self._loc

    @property
    def mean(self) -> float:
        return self._loc + self._shape * self._scale

    @property
    def variance(self) -> float:
        return self._shape * self._scale**2

    @property
    def support(self) -> tuple[float, float]:
        return (self._loc, math.inf)

    @property
    def standard_support(self) -> tuple[float, float]:
        return (0.0, math.inf)

    def _sample_standard(self, n: int, rng: np.random.Generator) -> np.ndarray:
        return rng.standard_gamma(self._shape, size=n)

    def standard_ppf(self, u: ArrayLike) -> np.ndarray:
        return special.gammaincinv(self._shape, np.asarray(u, dtype=float))


# Accepted keys per type: (required, optional-with-default).
_SCHEMAS: dict[str, tuple[tuple[str, ...], dict[str, float]]] = {
    "normal": (("mean", "std"), {}),
    "beta": (("alpha", "beta"), {"low": 0.0, "high": 1.0}),
    "gamma": (("shape", "scale"), {"loc": 0.0}),
}


def _read_fields(d: Mapping[str, Any], kind: str, required: tuple[str, ...], optional: dict[str, float]) -> dict[str, float]:
    given = set(d) - {"type"}
    allowed = set(required) | set(optional)
    unknown = sorted(given - allowed)
    if unknown:
        raise DistributionError(
            f"{kind} distribution: unknown field(s) {', '.join(map(repr, unknown))}; "
            f"allowed: {', '.join(sorted(allowed))}"
        )
    missing = [k for k in required if k not in d]
    if missing:
        raise DistributionError(f"{kind} distribution: missing field(s) {', '.join(map(repr, missing))}")
    out = dict(optional)
    for k in given:
        out[k] = _check_number(k, d[k], f"{kind} distribution")
    return out


def distribution_from_dict(d: Mapping[str, Any]) -> Distribution:
    """Build a distribution from a dict as written by :meth:`Distribution.to_dict`.

    Accepted forms (values in the user's units):

    - ``{"type": "uniform", "low": a, "high": b}`` or
      ``{"type": "uniform", "mean": m, "std": s}`` (see :meth:`Uniform.from_mean_std`),
    - ``{"type": "normal", "mean": m, "std": s}``,
    - ``{"type": "beta", "alpha": a, "beta": b, "low": lo, "high": hi}`` (``low``/``high``
      default to 0 and 1),
    - ``{"type": "gamma", "shape": k, "scale": s, "loc": l}`` (``loc`` defaults to 0).

    Args:
        d: The mapping.

    Returns:
        The distribution.

    Raises:
        DistributionError: ``d`` is not a mapping, has no or an unknown ``type``,
            misses a field, has an unknown field, a non-numeric value, or
            parameters that do not define a distribution. The message names the field.
    """
    if not isinstance(d, Mapping):
        raise DistributionError(f"a distribution must be a mapping with a 'type' field, got {type(d).__name__}")
    if "type" not in d:
        raise DistributionError("distribution: missing field 'type'")
    kind = d["type"]
    types = ["uniform", *_SCHEMAS]
    if not isinstance(kind, str) or kind.lower() not in types:
        raise DistributionError(not_found("distribution type", str(kind), types))
    kind = kind.lower()
    if kind == "uniform":
        keys = set(d) - {"type"}
        if keys & {"mean", "std"}:
            v = _read_fields(d, kind, ("mean", "std"), {})
            return Uniform.from_mean_std(v["mean"], v["std"])
        v = _read_fields(d, kind, ("low", "high"), {})
        return Uniform(v["low"], v["high"])
    required, optional = _SCHEMAS[kind]
    v = _read_fields(d, kind, required, optional)
    if kind == "normal":
        return Normal(v["mean"], v["std"])
    if kind == "beta":
        return Beta(v["alpha"], v["beta"], v["low"], v["high"])
    return Gamma(v["shape"], v["scale"], v["loc"])
