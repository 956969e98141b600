"""Generalized polynomial chaos with the least-squares collocation method (Sec. 4).

- :mod:`~chaosplan.pce.distributions`: distributions and their Wiener-Askey families,
- :mod:`~chaosplan.pce.basis`: orthonormal 1-D and total-order bases, Gauss quadrature,
- :mod:`~chaosplan.pce.collocation`: collocation points and the LSCM projector (Eq. 40-42),
- :mod:`~chaosplan.pce.statistics`: moments and nonlinear statistics of expansions (Eq. 44-53).

Typical use::

    from chaosplan.pce import Collocation, PolynomialChaosBasis, Uniform, mean, std

    basis = PolynomialChaosBasis([Uniform.from_mean_std(1.0, 0.5)], order=3)
    colloc = Collocation.from_rule(basis, "hammersley", n_points=3 * basis.n_b)
    masses = colloc.physical_points[:, 0]          # (n_cp,) in [kg]
    values = f(masses)                              # (n_cp, ...) from the dynamics
    c = colloc.coefficients(values)                 # (n_b, ...), Eq. (41)
    mu, sigma = mean(c), std(c)
"""

from chaosplan.pce.basis import (
    PolynomialChaosBasis,
    gauss_quadrature,
    orthonormal_polynomials,
    recurrence_coefficients,
    tensor_quadrature,
    total_order_indices,
)
from chaosplan.pce.collocation import RULES, Collocation, collocation_points
from chaosplan.pce.distributions import (
    Beta,
    Distribution,
    Gamma,
    Normal,
    Uniform,
    distribution_from_dict,
)
from chaosplan.pce.statistics import (
    covariance,
    expectation,
    mean,
    mean_std_bounds,
    probability,
    second_moment,
    std,
    surrogate,
    variance,
)

__all__ = [
    "RULES",
    "Beta",
    "Collocation",
    "Distribution",
    "Gamma",
    "Normal",
    "PolynomialChaosBasis",
    "Uniform",
    "collocation_points",
    "covariance",
    "distribution_from_dict",
    "expectation",
    "gauss_quadrature",
    "mean",
    "mean_std_bounds",
    "orthonormal_polynomials",
    "probability",
    "recurrence_coefficients",
    "second_moment",
    "std",
    "surrogate",
    "tensor_quadrature",
    "total_order_indices",
    "variance",
]
