"""Tests of chaosplan.pce against closed forms and independent computations (scipy)."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from scipy import special, stats

from chaosplan.errors import DistributionError, PolynomialChaosError
from chaosplan.pce import (
    RULES,
    Beta,
    Collocation,
    Gamma,
    Normal,
    PolynomialChaosBasis,
    Uniform,
    collocation_points,
    covariance,
    distribution_from_dict,
    expectation,
    gauss_quadrature,
    mean,
    mean_std_bounds,
    orthonormal_polynomials,
    probability,
    second_moment,
    std,
    surrogate,
    tensor_quadrature,
    total_order_indices,
    variance,
)

# Each distribution with the scipy.stats law of its *physical* variable.
CASES = [
    (Uniform(-2.0, 3.0), stats.uniform(loc=-2.0, scale=5.0)),
    (Normal(1.5, 0.3), stats.norm(loc=1.5, scale=0.3)),
    (Beta(2.5, 1.5, 0.0, 2.0), stats.beta(2.5, 1.5, loc=0.0, scale=2.0)),
    (Beta(0.5, 0.7, -1.0, 4.0), stats.beta(0.5, 0.7, loc=-1.0, scale=5.0)),
    (Gamma(2.5, 0.5, loc=1.0), stats.gamma(2.5, loc=1.0, scale=0.5)),
    (Gamma(0.7, 2.0), stats.gamma(0.7, scale=2.0)),
]
IDS = [repr(d) for d, _ in CASES]


# --------------------------------------------------------------------------- distributions
@pytest.mark.parametrize("dist, ref", CASES, ids=IDS)
def test_moments_and_support_match_scipy(dist, ref):
    assert dist.mean == pytest.approx(ref.mean(), rel=1e-12)
    assert dist.variance == pytest.approx(ref.var(), rel=1e-12)
    assert dist.std == pytest.approx(ref.std(), rel=1e-12)
    assert dist.support == pytest.approx(ref.support())


@pytest.mark.parametrize("dist, ref", CASES, ids=IDS)
def test_ppf_matches_scipy_and_maps_invert(dist, ref):
    u = np.linspace(0.01, 0.99, 13)
    np.testing.assert_allclose(dist.to_physical(dist.standard_ppf(u)), ref.ppf(u), rtol=1e-9, atol=1e-12)
    x = ref.ppf(u)
    np.testing.assert_allclose(dist.to_physical(dist.to_standard(x)), x, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("dist, ref", CASES, ids=IDS)
def test_samples_follow_the_scipy_law(dist, ref):
    x = dist.sample(4000, np.random.default_rng(1))
    assert x.shape == (4000,)
    assert stats.kstest(x, ref.cdf).pvalue > 1e-3


def test_uniform_from_mean_std_is_the_paper_payload():
    d = Uniform.from_mean_std(1.0, 0.5)
    assert d.low == pytest.approx(1.0 - 0.5 * math.sqrt(3.0))
    assert d.high == pytest.approx(1.0 + 0.5 * math.sqrt(3.0))
    assert (d.mean, d.std) == pytest.approx((1.0, 0.5))


@pytest.mark.parametrize(
    "make, word",
    [
        (lambda: Uniform(1.0, 1.0), "low < high"),
        (lambda: Uniform(2.0, 1.0), "low < high"),
        (lambda: Uniform(0.0, math.inf), "finite"),
        (lambda: Normal(0.0, 0.0), "std > 0"),
        (lambda: Normal(0.0, -1.0), "std > 0"),
        (lambda: Normal(float("nan"), 1.0), "mean"),
        (lambda: Normal("1", 1.0), "mean"),
        (lambda: Beta(0.0, 1.0), "alpha > 0"),
        (lambda: Beta(1.0, -2.0), "beta > 0"),
        (lambda: Beta(1.0, 1.0, 3.0, 2.0), "low < high"),
        (lambda: Gamma(0.0, 1.0), "shape > 0"),
        (lambda: Gamma(1.0, 0.0), "scale > 0"),
        (lambda: Uniform.from_mean_std(1.0, 0.0), "std > 0"),
        (lambda: Normal(True, 1.0), "mean"),
    ],
)
def test_invalid_distributions_raise(make, word):
    with pytest.raises(DistributionError, match=word):
        make()


@pytest.mark.parametrize("dist", [d for d, _ in CASES], ids=IDS)
def test_to_dict_round_trip(dist):
    d = dist.to_dict()
    assert isinstance(d["type"], str)
    again = distribution_from_dict(d)
    assert again == dist
    assert type(again) is type(dist)
    assert again.to_dict() == d


def test_from_dict_forms_and_errors():
    assert distribution_from_dict({"type": "uniform", "mean": 1.0, "std": 0.5}) == Uniform.from_mean_std(1.0, 0.5)
    assert distribution_from_dict({"type": "gamma", "shape": 2, "scale": 1}) == Gamma(2.0, 1.0, 0.0)
    assert distribution_from_dict({"type": "beta", "alpha": 2, "beta": 3}) == Beta(2.0, 3.0, 0.0, 1.0)
    with pytest.raises(DistributionError, match="'weibull'.*available: beta, gamma, normal, uniform"):
        distribution_from_dict({"type": "weibull", "k": 1.0})
    with pytest.raises(DistributionError, match="'type'"):
        distribution_from_dict({"mean": 1.0})
    with pytest.raises(DistributionError, match="missing.*'std'"):
        distribution_from_dict({"type": "normal", "mean": 1.0})
    with pytest.raises(DistributionError, match="unknown.*'sigma'"):
        distribution_from_dict({"type": "normal", "mean": 1.0, "std": 1.0, "sigma": 2.0})
    with pytest.raises(DistributionError, match="'high'"):
        distribution_from_dict({"type": "uniform", "low": 0.0, "high": "big"})
    with pytest.raises(DistributionError, match="unknown.*'low'"):
        distribution_from_dict({"type": "uniform", "mean": 1.0, "std": 0.5, "low": 0.0})
    with pytest.raises(DistributionError, match="std > 0"):
        distribution_from_dict({"type": "normal", "mean": 1.0, "std": -1.0})
    with pytest.raises(DistributionError, match="mapping"):
        distribution_from_dict([("type", "normal")])


# --------------------------------------------------------------------------- 1-D bases
@pytest.mark.parametrize("dist, ref", CASES, ids=IDS)
def test_orthonormal_by_gauss_quadrature(dist, ref):
    order = 10
    x, w = gauss_quadrature(dist, 40)  # exact to degree 79 >= 2 * order
    V = orthonormal_polynomials(dist, x, order)  # (40, order + 1)
    np.testing.assert_allclose(V.T @ (w[:, None] * V), np.eye(order + 1), atol=1e-9)
    np.testing.assert_array_equal(V[:, 0], 1.0)


@pytest.mark.parametrize("dist, ref", CASES, ids=IDS)
def test_orthonormal_by_monte_carlo_of_scipy_law(dist, ref):
    order = 3
    n = 200_000
    x = ref.rvs(size=n, random_state=np.random.default_rng(7))  # physical samples from scipy
    V = orthonormal_polynomials(dist, dist.to_standard(x), order)
    prods = V[:, :, None] * V[:, None, :]  # (n, 4, 4)
    G = prods.mean(axis=0)
    tol = 6.0 * prods.std(axis=0) / math.sqrt(n) + 1e-12  # 6 standard errors
    assert np.all(np.abs(G - np.eye(order + 1)) <= tol)


def _scipy_poly(dist, n, x):
    if dist.family == "legendre":
        return special.eval_legendre(n, x)
    if dist.family == "hermite":
        return special.eval_hermitenorm(n, x)
    if dist.family == "jacobi":
        return special.eval_jacobi(n, dist.beta - 1.0, dist.alpha - 1.0, x)
    return special.eval_genlaguerre(n, dist.shape - 1.0, x)


@pytest.mark.parametrize("dist, ref", CASES, ids=IDS)
def test_polynomials_are_scaled_scipy_polynomials(dist, ref):
    x = np.linspace(*(np.clip(dist.standard_support, -3.0, 6.0)), 9)[1:-1]
    V = orthonormal_polynomials(dist, x, 6)
    for n in range(7):
        ref_n = _scipy_poly(dist, n, x)
        k = np.dot(V[:, n], ref_n) / np.dot(ref_n, ref_n)  # the normalisation constant (sign may differ)
        np.testing.assert_allclose(V[:, n], k * ref_n, rtol=0, atol=1e-10 * np.abs(V[:, n]).max())


def test_beta_one_one_is_legendre():
    x = np.linspace(-1.0, 1.0, 11)
    np.testing.assert_allclose(
        orthonormal_polynomials(Beta(1.0, 1.0, 0.0, 1.0), x, 8),
        orthonormal_polynomials(Uniform(0.0, 1.0), x, 8),
        atol=1e-12,
    )


# --------------------------------------------------------------------------- quadrature
@pytest.mark.parametrize("dist, ref", CASES, ids=IDS)
@pytest.mark.parametrize("n", [1, 3, 12])
def test_gauss_weights_sum_to_one_and_integrate_moments(dist, ref, n):
    x, w = gauss_quadrature(dist, n)
    assert x.shape == w.shape == (n,)
    assert np.all(w > 0)
    assert w.sum() == pytest.approx(1.0, abs=1e-13)
    lo, hi = dist.standard_support
    assert np.all((x >= lo) & (x <= hi))
    # E[theta^k] of the physical variable, exact for k <= 2n - 1.
    for k in range(min(2 * n, 6)):
        assert np.dot(w, dist.to_physical(x) ** k) == pytest.approx(ref.moment(k), rel=1e-9)


def test_known_standard_moments():
    x, w = gauss_quadrature(Normal(0.0, 1.0), 3)
    assert np.dot(w, x**4) == pytest.approx(3.0, rel=1e-13)
    x, w = gauss_quadrature(Uniform(-1.0, 1.0), 2)
    assert np.dot(w, x**2) == pytest.approx(1.0 / 3.0, rel=1e-13)
    x, w = gauss_quadrature(Gamma(2.5, 1.0), 2)
    assert np.dot(w, x**2) == pytest.approx(2.5 * 3.5, rel=1e-13)


def test_tensor_quadrature_integrates_products():
    dists = [Normal(0.0, 1.0), Uniform(-1.0, 1.0), Gamma(2.0, 1.0)]
    xi, w = tensor_quadrature(dists, [3, 2, 4])
    assert xi.shape == (24, 3) and w.shape == (24,)
    assert w.sum() == pytest.approx(1.0)
    # E[x^4] E[u^2] E[g^3] = 3 * 1/3 * (2*3*4)
    assert np.dot(w, xi[:, 0] ** 4 * xi[:, 1] ** 2 * xi[:, 2] ** 3) == pytest.approx(24.0, rel=1e-12)
    with pytest.raises(PolynomialChaosError, match="2 entries but there are 3"):
        tensor_quadrature(dists, [3, 2])


# --------------------------------------------------------------------------- multivariate basis
@pytest.mark.parametrize("n_params, order", [(1, 0), (1, 5), (2, 3), (3, 4), (5, 2), (4, 0), (2, 8)])
def test_total_order_count_and_content(n_params, order):
    idx = total_order_indices(n_params, order)
    assert idx.shape == (math.factorial(n_params + order) // (math.factorial(n_params) * math.factorial(order)), n_params)
    np.testing.assert_array_equal(idx[0], 0)
    degrees = idx.sum(axis=1)
    assert np.all(np.diff(degrees) >= 0)  # graded
    brute = {t for t in itertools.product(range(order + 1), repeat=n_params) if sum(t) <= order}
    assert {tuple(r) for r in idx} == brute
    assert len({tuple(r) for r in idx}) == len(idx)


def test_multivariate_basis_is_orthonormal():
    dists = [Normal(0.0, 2.0), Beta(2.0, 3.0, 1.0, 2.0), Gamma(1.5, 1.0)]
    basis = PolynomialChaosBasis(dists, 3)
    assert basis.n_b == math.comb(3 + 3, 3)
    xi, w = tensor_quadrature(dists, 5)
    P = basis.evaluate(xi)
    assert P.shape == (125, basis.n_b)
    np.testing.assert_allclose(P.T @ (w[:, None] * P), np.eye(basis.n_b), atol=1e-10)


def test_basis_rejects_bad_points():
    basis = PolynomialChaosBasis([Normal(0.0, 1.0), Normal(0.0, 1.0)], 2)
    with pytest.raises(PolynomialChaosError, match=r"\(n_points, 2\)"):
        basis.evaluate(np.zeros((4, 3)))
    with pytest.raises(PolynomialChaosError):
        PolynomialChaosBasis([], 2)
    with pytest.raises(PolynomialChaosError, match="order"):
        PolynomialChaosBasis([Normal(0.0, 1.0)], -1)


# --------------------------------------------------------------------------- collocation points
MIXED = [Uniform(0.0, 2.0), Normal(0.0, 1.0), Gamma(0.8, 1.0), Beta(0.5, 2.0)]


@pytest.mark.parametrize("rule", RULES)
def test_rules_count_support_and_determinism(rule):
    n = 81 if rule == "roots" else 50
    xi = collocation_points(MIXED, n, rule, seed=3)
    assert xi.shape == (n, 4)
    assert np.all(np.isfinite(xi))
    for k, d in enumerate(MIXED):
        lo, hi = d.standard_support
        assert np.all((xi[:, k] >= lo) & (xi[:, k] <= hi))
    np.testing.assert_array_equal(xi, collocation_points(MIXED, n, rule, seed=3))
    if rule in ("halton", "sobol", "random"):
        assert not np.array_equal(xi, collocation_points(MIXED, n, rule, seed=4))
    # distinct points
    assert len(np.unique(xi, axis=0)) == n


def test_roots_rule_is_the_gauss_grid_and_rejects_other_counts():
    xi = collocation_points([Normal(0.0, 1.0), Uniform(0.0, 1.0)], 9, "roots")
    r, _ = special.roots_hermitenorm(3)
    np.testing.assert_allclose(np.unique(xi[:, 0]), np.sort(r), atol=1e-13)
    # roots of the degree-3 Legendre polynomial
    np.testing.assert_allclose(np.unique(xi[:, 1]), [-math.sqrt(0.6), 0.0, math.sqrt(0.6)], atol=1e-13)
    with pytest.raises(PolynomialChaosError, match="9 .*m=3.* 16 .*m=4"):
        collocation_points([Normal(0.0, 1.0), Uniform(0.0, 1.0)], 10, "roots")


def test_unknown_rule_lists_the_rules():
    with pytest.raises(PolynomialChaosError, match="'lhs' not found; available: .*sobol"):
        collocation_points([Normal(0.0, 1.0)], 10, "lhs")


def test_low_discrepancy_points_avoid_infinite_normal_points():
    for rule in ("hammersley", "halton", "sobol"):
        xi = collocation_points([Normal(0.0, 1.0)] * 3, 64, rule)
        assert np.all(np.isfinite(xi)) and np.abs(xi).max() < 9.0


# --------------------------------------------------------------------------- LSCM
@pytest.mark.parametrize("rule", RULES)
def test_polynomial_in_span_recovered_exactly(rule):
    dists = [Normal(1.0, 0.5), Uniform(-1.0, 2.0)]
    basis = PolynomialChaosBasis(dists, 3)

    def f(x):  # total degree 3 in the physical variables, so in the span
        return 1.0 + 2.0 * x[:, 0] - x[:, 0] ** 2 * x[:, 1] + 0.5 * x[:, 1] ** 3

    n = 16 if rule == "roots" else 2 * basis.n_b
    colloc = Collocation(basis, collocation_points(dists, n, rule, seed=5))
    c = colloc.coefficients(f(colloc.physical_points))
    xi_test = np.column_stack([d.sample_standard(200, np.random.default_rng(11)) for d in dists])
    np.testing.assert_allclose(surrogate(basis, c, xi_test), f(basis.to_physical(xi_test)), rtol=1e-10, atol=1e-10)
    # mean and variance against Gauss quadrature of f itself
    xq, wq = tensor_quadrature(dists, 6)
    fq = f(basis.to_physical(xq))
    assert mean(c) == pytest.approx(np.dot(wq, fq), rel=1e-10)
    assert variance(c) == pytest.approx(np.dot(wq, (fq - np.dot(wq, fq)) ** 2), rel=1e-10)


def test_collocation_shapes_and_trailing_axes():
    basis = PolynomialChaosBasis([Uniform(0.0, 1.0), Normal(0.0, 1.0)], 2)
    colloc = Collocation.from_rule(basis, "sobol")
    assert colloc.n_cp == 3 * basis.n_b
    assert colloc.matrix.shape == (colloc.n_cp, basis.n_b)
    assert colloc.projector.shape == (basis.n_b, colloc.n_cp)
    assert colloc.physical_points.shape == (colloc.n_cp, 2)
    np.testing.assert_allclose(colloc.projector @ colloc.matrix, np.eye(basis.n_b), atol=1e-12)
    vals = np.random.default_rng(0).normal(size=(colloc.n_cp, 4, 3))
    c = colloc.coefficients(vals)
    assert c.shape == (basis.n_b, 4, 3)
    assert colloc.values(c).shape == vals.shape
    assert Collocation.from_rule(basis, "roots").n_cp == 9


def test_uniform_square_exact_moments():
    a, b = 0.5, 2.0
    basis = PolynomialChaosBasis([Uniform(a, b)], 2)
    true_mean = (a * a + a * b + b * b) / 3.0
    true_var = (b**5 - a**5) / (5.0 * (b - a)) - true_mean**2
    for rule, n in [("roots", 3), ("hammersley", 9), ("random", 9)]:
        colloc = Collocation(basis, collocation_points(basis.distributions, n, rule))
        c = colloc.coefficients(colloc.physical_points[:, 0] ** 2)
        assert mean(c) == pytest.approx(true_mean, rel=1e-12)
        assert variance(c) == pytest.approx(true_var, rel=1e-12)


@pytest.mark.parametrize("rule, n", [("roots", 20), ("hammersley", 27), ("sobol", 32)])
def test_lognormal_moments_from_order_8(rule, n):
    m, s = 0.3, 0.25
    basis = PolynomialChaosBasis([Normal(m, s)], 8)
    colloc = Collocation(basis, collocation_points(basis.distributions, n, rule, seed=2))
    c = colloc.coefficients(np.exp(colloc.physical_points[:, 0]))
    assert mean(c) == pytest.approx(math.exp(m + s * s / 2.0), rel=1e-4)
    assert variance(c) == pytest.approx((math.exp(s * s) - 1.0) * math.exp(2.0 * m + s * s), rel=1e-4)
    assert std(c) == pytest.approx(stats.lognorm(s, scale=math.exp(m)).std(), rel=1e-4)


def test_two_parameter_product_moments():
    # X1 ~ Gamma(k, theta, loc), X2 ~ Beta(a, b, lo, hi) independent, f = X1 * X2 + X2.
    g, bt = Gamma(2.0, 0.5, loc=1.0), Beta(2.0, 3.0, -1.0, 1.0)
    basis = PolynomialChaosBasis([g, bt], 2)
    colloc = Collocation.from_rule(basis, "halton", seed=1)
    x = colloc.physical_points
    c = colloc.coefficients(x[:, 0] * x[:, 1] + x[:, 1])
    G, B = stats.gamma(2.0, loc=1.0, scale=0.5), stats.beta(2.0, 3.0, loc=-1.0, scale=2.0)
    # f = (X1 + 1) X2 with independent factors
    m1, m2 = G.mean() + 1.0, B.mean()
    s1, s2 = G.moment(2) + 2.0 * G.mean() + 1.0, B.moment(2)
    assert mean(c) == pytest.approx(m1 * m2, rel=1e-10)
    assert variance(c) == pytest.approx(s1 * s2 - (m1 * m2) ** 2, rel=1e-10)


def test_too_few_points_and_rank_deficiency_raise():
    basis = PolynomialChaosBasis([Normal(0.0, 1.0), Uniform(0.0, 1.0)], 3)  # n_b = 10
    with pytest.raises(PolynomialChaosError, match="9 collocation points < 10 basis terms"):
        Collocation(basis, collocation_points(basis.distributions, 9, "roots"))
    # 16 points but only 2 distinct values per parameter: cannot determine cubic terms
    xi = np.array(list(itertools.product([-0.5, 0.5], [-0.5, 0.5])) * 4)
    with pytest.raises(PolynomialChaosError, match=r"rank deficient: rank 4 < n_b = 10"):
        Collocation(basis, xi)
    with pytest.raises(PolynomialChaosError, match="finite"):
        Collocation(basis, np.full((12, 2), np.inf))
    colloc = Collocation.from_rule(basis, "hammersley")
    with pytest.raises(PolynomialChaosError, match="n_cp=30"):
        colloc.coefficients(np.zeros(29))


def test_casadi_symbolic_projection():
    ca = pytest.importorskip("casadi")
    basis = PolynomialChaosBasis([Uniform(0.0, 2.0)], 2)
    colloc = Collocation.from_rule(basis, "hammersley")
    X = ca.SX.sym("X", colloc.n_cp, 2)
    C = colloc.coefficients(X)
    assert C.shape == (basis.n_b, 2)
    C2 = ca.mtimes(colloc.projector, X)
    f = ca.Function("lscm", [X], [C, C2, mean(C), variance(C), std(C), second_moment(C), covariance(C, C)])
    vals = np.column_stack([colloc.physical_points[:, 0] ** 2, np.sin(colloc.physical_points[:, 0])])
    out = [np.array(o) for o in f(vals)]
    c_np = colloc.coefficients(vals)
    np.testing.assert_allclose(out[0], c_np, atol=1e-12)
    np.testing.assert_allclose(out[1], c_np, atol=1e-12)
    np.testing.assert_allclose(out[2].ravel(), mean(c_np), atol=1e-12)
    np.testing.assert_allclose(out[3].ravel(), variance(c_np), atol=1e-12)
    np.testing.assert_allclose(out[4].ravel(), std(c_np), atol=1e-12)
    np.testing.assert_allclose(out[5].ravel(), second_moment(c_np), atol=1e-12)
    np.testing.assert_allclose(out[6].ravel(), variance(c_np), atol=1e-12)
    V = ca.SX.sym("c", basis.n_b, 1)
    assert colloc.values(V).shape == (colloc.n_cp, 1)


# --------------------------------------------------------------------------- statistics
def test_moment_helpers_on_known_expansion():
    # Y = 2 + 3 psi1 + 4 psi2 in any orthonormal basis: mean 2, var 25.
    c = np.array([2.0, 3.0, 4.0])
    assert mean(c) == 2.0 and variance(c) == 25.0 and std(c) == 5.0 and second_moment(c) == 29.0
    lo, hi = mean_std_bounds(c, 1.5)
    assert (lo, hi) == (2.0 - 7.5, 2.0 + 7.5)
    d = np.array([0.0, 1.0, -1.0])
    assert covariance(c, d) == -1.0
    cm = np.stack([c, d], axis=1)  # (n_b, 2)
    np.testing.assert_allclose(variance(cm), [25.0, 2.0])


def test_expectation_of_nonlinear_functions():
    basis = PolynomialChaosBasis([Normal(0.0, 1.0)], 1)
    c = np.array([0.0, 1.0])  # Y = xi ~ N(0, 1)
    assert expectation(lambda v: v**4, basis, c) == pytest.approx(3.0, rel=1e-12)  # default rule exact
    assert expectation(np.abs, basis, c, n_quad=400) == pytest.approx(math.sqrt(2.0 / math.pi), rel=2e-3)
    # E|tau * qdot| with tau = 1 + xi1, qdot = xi2 (independent N(0,1)):
    # E|1 + xi1| * E|xi2|, while Eq. (52) as printed gives sum_j |tau^j qdot^j| = 0.
    b2 = PolynomialChaosBasis([Normal(0.0, 1.0), Normal(0.0, 1.0)], 1)
    coeffs = np.array([[1.0, 0.0], [1.0, 0.0], [0.0, 1.0]])  # columns: tau, qdot
    e_abs_1_plus = stats.norm(loc=1.0).expect(abs)
    got = expectation(lambda v: np.abs(v[:, 0] * v[:, 1]), b2, coeffs, n_quad=300)
    assert got == pytest.approx(e_abs_1_plus * math.sqrt(2.0 / math.pi), rel=5e-3)
    assert np.sum(np.abs(coeffs[:, 0] * coeffs[:, 1])) == 0.0
    with pytest.raises(PolynomialChaosError, match="nodes"):
        expectation(np.abs, PolynomialChaosBasis([Normal(0.0, 1.0)] * 4, 1), np.zeros(5), n_quad=100)


def test_probability_of_event():
    basis = PolynomialChaosBasis([Normal(0.0, 1.0)], 2)
    c = np.array([1.0, 2.0, 0.0])  # Y = 1 + 2 xi ~ N(1, 2)
    p = probability(lambda v: v > 3.0, basis, c, n_samples=100_000, seed=0)
    assert p == pytest.approx(stats.norm(1.0, 2.0).sf(3.0), abs=0.005)


@pytest.mark.parametrize("dist, ref", CASES, ids=IDS)
def test_parameter_itself_is_exact_at_order_one(dist, ref):
    # theta = loc + scale * xi is affine, so theta = mean * psi0 + std * psi1 (Eq. 24, 37).
    basis = PolynomialChaosBasis([dist], 3)
    colloc = Collocation.from_rule(basis, "random", seed=9)
    c = colloc.coefficients(colloc.physical_points[:, 0])
    np.testing.assert_allclose(c, [ref.mean(), ref.std(), 0.0, 0.0], atol=1e-9 * (1.0 + abs(ref.mean())))


# --------------------------------------------------------------------------- hyperbolic truncation
def test_the_hyperbolic_truncation_drops_interactions_first():
    """q = 1 is the total-order set; q < 1 with order 2 keeps 1 + 2 n_p terms (no interaction), and any q keeps
    every parameter's own powers; the LSCM on the smaller basis still recovers a function it spans exactly."""
    from chaosplan.pce import Collocation, PolynomialChaosBasis, Uniform
    from chaosplan.pce.basis import hyperbolic_indices, total_order_indices

    full = total_order_indices(13, 2)
    assert len(full) == 105 and np.array_equal(hyperbolic_indices(full, 2, 1.0), full)
    sparse = hyperbolic_indices(full, 2, 0.5)
    assert len(sparse) == 1 + 2 * 13 and np.all(np.count_nonzero(sparse, axis=1) <= 1)
    three = hyperbolic_indices(total_order_indices(4, 3), 3, 0.7)  # (1, 1) -> 2^(1/0.7) = 2.69 <= 3 kept, (2, 1) dropped
    assert any(np.count_nonzero(r) == 2 for r in three) and not any(sorted(r)[-2:] == [1, 2] for r in three.tolist())
    dists = [Uniform(0.0, 1.0)] * 6
    basis = PolynomialChaosBasis(dists, 2, q_norm=0.5)
    assert basis.n_b == 13 and basis.q_norm == 0.5
    coll = Collocation.from_rule(basis, "sobol", 3 * basis.n_b, 0)
    x = coll.physical_points
    f = 1.0 + 2.0 * x[:, 0] - 3.0 * x[:, 3] ** 2 + 0.5 * x[:, 5]  # no interaction: in the basis' span
    np.testing.assert_allclose(coll.values(coll.coefficients(f)), f, atol=1e-10)
    with pytest.raises(Exception, match="q_norm"):
        PolynomialChaosBasis(dists, 2, q_norm=0.0)
