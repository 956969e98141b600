"""Tests of chaosplan.bspline against independent computations.

Truth comes from an in-test Cox-de Boor recursion (Eq. 5), central finite
differences, scipy's own BSpline.derivative(), closed-form polynomials and
closed-form quadrature integrals -- never from numbers the module printed.
"""

from __future__ import annotations

import json

import casadi as ca
import numpy as np
import pytest
from scipy.interpolate import BSpline

from chaosplan.bspline import ClampedBSpline, EndControlPoints, evaluate_plan_dict, quadrature_weights
from chaosplan.errors import ChaosplanError, ConfigError

SHAPES = [(1, 2), (2, 5), (3, 4), (3, 9), (4, 11), (5, 8)]  # (degree, n_ctrl)


def cox_de_boor(u: np.ndarray, p: int, s: float) -> np.ndarray:
    """All degree-p basis functions at s by Eq. (5); s = u[-1] counted in the last span."""
    n = len(u) - p - 1
    # degree 0: indicator of [u_i, u_{i+1}); the last non-empty span is closed on the right
    last = max(i for i in range(len(u) - 1) if u[i] < u[i + 1])
    N = np.array(
        [1.0 if (u[i] <= s < u[i + 1]) or (i == last and s == u[-1]) else 0.0 for i in range(len(u) - 1)]
    )
    for q in range(1, p + 1):
        M = np.zeros(len(u) - 1 - q)
        for i in range(len(M)):
            a = 0.0 if u[i + q] == u[i] else (s - u[i]) / (u[i + q] - u[i]) * N[i]
            b = 0.0 if u[i + q + 1] == u[i + 1] else (u[i + q + 1] - s) / (u[i + q + 1] - u[i + 1]) * N[i + 1]
            M[i] = a + b
        N = M
    assert len(N) == n
    return N


def away_from_knots(spline: ClampedBSpline, n: int, margin: float = 1e-3) -> np.ndarray:
    s = np.linspace(0.013, 0.987, n)
    d = np.min(np.abs(s[:, None] - spline.knots[None, :]), axis=1)
    return s[d > margin]


# ---------------------------------------------------------------------- construction


def test_knot_vector_clamped_uniform():
    sp = ClampedBSpline(3, 7)
    np.testing.assert_array_equal(sp.knots, [0, 0, 0, 0, 0.25, 0.5, 0.75, 1, 1, 1, 1])
    np.testing.assert_allclose(sp.knots_seconds(2.0), 2.0 * sp.knots)
    assert len(sp.knots) == sp.n_ctrl + sp.degree + 1  # m = n_sp + p + 1
    np.testing.assert_array_equal(sp.derivative_knots(1), sp.knots[1:-1])  # Eq. (7)


@pytest.mark.parametrize(
    "degree,n_ctrl,path",
    [
        (0, 3, "degree"),
        (-1, 3, "degree"),
        (3, 3, "n_ctrl"),
        (2, 1, "n_ctrl"),
        (2.0, 5, "degree"),
        (2, "5", "n_ctrl"),
    ],
)
def test_bad_degree_or_n_ctrl_raises(degree, n_ctrl, path):
    with pytest.raises(ConfigError) as err:
        ClampedBSpline(degree, n_ctrl)
    assert err.value.path == path


def test_s_outside_unit_interval_raises():
    sp = ClampedBSpline(3, 6)
    with pytest.raises(ChaosplanError):
        sp.basis([0.5, 1.1])
    with pytest.raises(ChaosplanError):
        sp.basis(-0.01)
    with pytest.raises(ChaosplanError):
        sp.evaluate(np.zeros(6), [2.5], t_f=2.0)
    # round-off just outside the ends is accepted and moved onto them
    np.testing.assert_allclose(sp.basis([1.0 + 1e-13]), sp.basis([1.0]))


# ---------------------------------------------------------------------- basis


@pytest.mark.parametrize("degree,n_ctrl", SHAPES)
def test_basis_partition_of_unity_and_clamping(degree, n_ctrl):
    sp = ClampedBSpline(degree, n_ctrl)
    s = np.linspace(0.0, 1.0, 101)
    B = sp.basis(s)
    assert B.shape == (101, n_ctrl)
    np.testing.assert_allclose(B.sum(axis=1), 1.0, atol=1e-14)
    assert np.all(B >= -1e-15)
    P = np.random.default_rng(0).normal(size=(n_ctrl, 3))
    np.testing.assert_array_equal(sp.basis(0.0) @ P, P[:1])
    np.testing.assert_array_equal(sp.basis(1.0) @ P, P[-1:])  # s = 1 exactly: last control point
    np.testing.assert_array_equal(sp.basis(1.0), np.eye(n_ctrl)[-1:])


@pytest.mark.parametrize("degree,n_ctrl", SHAPES)
def test_basis_matches_cox_de_boor(degree, n_ctrl):
    sp = ClampedBSpline(degree, n_ctrl)
    s = np.r_[np.linspace(0.0, 1.0, 37), sp.knots[degree + 1 : n_ctrl]]  # include interior knots
    expected = np.array([cox_de_boor(sp.knots, degree, x) for x in s])
    np.testing.assert_allclose(sp.basis(s), expected, atol=1e-14)


@pytest.mark.parametrize("degree,n_ctrl", SHAPES)
@pytest.mark.parametrize("k", [1, 2, 3])
def test_derivative_basis_vs_finite_differences(degree, n_ctrl, k):
    sp = ClampedBSpline(degree, n_ctrl)
    s = away_from_knots(sp, 41)
    h = 1e-6
    fd = (sp.basis(s + h, k - 1) - sp.basis(s - h, k - 1)) / (2 * h)
    Bk = sp.basis(s, k)
    scale = max(1.0, np.abs(Bk).max())
    np.testing.assert_allclose(Bk, fd, atol=1e-6 * scale)
    if k > degree:
        np.testing.assert_array_equal(Bk, 0.0)


@pytest.mark.parametrize("degree,n_ctrl", SHAPES)
@pytest.mark.parametrize("k", [0, 1, 2, 3])
def test_derivative_basis_vs_scipy_derivative(degree, n_ctrl, k):
    sp = ClampedBSpline(degree, n_ctrl)
    if k > degree:
        pytest.skip("scipy refuses derivatives above the degree")
    s = np.linspace(0.0, 1.0, 53)  # includes s = 1
    ref = BSpline(sp.knots, np.eye(n_ctrl), degree).derivative(k)
    expected = ref(s)  # right-continuous at interior knots, like design_matrix
    np.testing.assert_allclose(sp.basis(s, k), expected, atol=1e-10 * max(1.0, np.abs(expected).max()))


def test_derivative_basis_at_right_end_is_left_limit():
    sp = ClampedBSpline(3, 6)
    for k in range(4):
        np.testing.assert_allclose(sp.basis(1.0, k), sp.basis(1.0 - 1e-9, k), atol=1e-6)


@pytest.mark.parametrize("degree,n_ctrl", [(3, 6), (3, 10), (4, 9), (5, 12)])
def test_reproduces_cubic_polynomial_exactly(degree, n_ctrl):
    """Least-squares fit to q(t) = t^3 - 2 t on [0, t_f]; all time derivatives exact."""
    sp = ClampedBSpline(degree, n_ctrl)
    t_f = 1.7
    s_fit = np.linspace(0.0, 1.0, 4 * n_ctrl)
    t_fit = s_fit * t_f
    P, *_ = np.linalg.lstsq(sp.basis(s_fit), t_fit**3 - 2 * t_fit, rcond=None)
    s = np.linspace(0.0, 1.0, 29)
    t = s * t_f
    truth = [t**3 - 2 * t, 3 * t**2 - 2, 6 * t, 6 * np.ones_like(t), np.zeros_like(t)]
    for k, q_k in enumerate(truth):
        np.testing.assert_allclose(sp.basis(s, k) @ P / t_f**k, q_k, atol=1e-9)
        np.testing.assert_allclose(sp.evaluate(P, t, t_f, k), q_k, atol=1e-9)


def test_basis_casadi_is_sparse_and_equal():
    sp = ClampedBSpline(3, 12)
    s = np.linspace(0.0, 1.0, 40)
    for k in range(3):
        B = sp.basis(s, k)
        Bc = sp.basis_casadi(s, k)
        assert isinstance(Bc, ca.DM)
        assert Bc.shape == B.shape
        assert Bc.nnz() == np.count_nonzero(B) < B.size
        np.testing.assert_array_equal(np.array(Bc), B)


# ---------------------------------------------------------------------- Eq. (6) control points


@pytest.mark.parametrize("k", [0, 1, 2, 3])
def test_derivative_control_points_define_the_derivative_spline(k):
    sp = ClampedBSpline(3, 8)
    t_f = 2.5
    P = np.random.default_rng(1).normal(size=(8, 2))
    Pk = sp.derivative_control_points(P, order=k, t_f=t_f)
    assert Pk.shape == (8 - k, 2)
    t = np.linspace(0.0, t_f, 31)[:-1]  # piecewise constant at k = 3: stay off t_f
    spline_k = BSpline(t_f * sp.derivative_knots(k), Pk, 3 - k)  # Eqs. (7)-(9) in seconds
    np.testing.assert_allclose(spline_k(t), sp.evaluate(P, t, t_f, k), atol=1e-10)
    # CasADi P and symbolic t_f give the same numbers
    tf_sym = ca.SX.sym("t_f")
    P_sym = ca.SX.sym("P", 8, 2)
    f = ca.Function("dcp", [P_sym, tf_sym], [sp.derivative_control_points(P_sym, k, tf_sym)])
    np.testing.assert_allclose(np.array(f(P, t_f)), Pk, atol=1e-12)


def test_first_derivative_control_points_closed_form():
    """Eq. (6) by hand for a uniform cubic: p'^i = p / (u^{i+p+1} - u^{i+1}) (p^{i+1} - p^i)."""
    sp = ClampedBSpline(3, 5)  # knots 0,0,0,0,0.5,1,1,1,1
    P = np.array([0.0, 1.0, 3.0, 6.0, 10.0])
    expected = np.array([3 / 0.5 * 1, 3 / 1.0 * 2, 3 / 1.0 * 3, 3 / 0.5 * 4])
    np.testing.assert_allclose(sp.derivative_control_points(P, 1), expected)


# ---------------------------------------------------------------------- Eq. (19) end conditions


def _assemble(head, tail, n_ctrl, n_dim, rng):
    n_free = n_ctrl - head.shape[0] - tail.shape[0]
    return np.vstack([head, rng.normal(size=(n_free, n_dim)), tail])


@pytest.mark.parametrize("degree,n_ctrl", [(3, 4), (3, 7), (4, 10), (5, 9)])
def test_end_control_points_numeric(degree, n_ctrl):
    sp = ClampedBSpline(degree, n_ctrl)
    rng = np.random.default_rng(2)
    q0, v0, qf, vf = (rng.normal(size=3) for _ in range(4))
    t_f = 1.3
    head, tail = sp.end_control_points(q0, v0, qf, vf, t_f)
    assert head.shape == tail.shape == (2, 3)
    P = _assemble(head, tail, n_ctrl, 3, rng)
    ends = np.array([0.0, t_f])
    np.testing.assert_allclose(sp.evaluate(P, ends, t_f, 0), [q0, qf], atol=1e-12)
    np.testing.assert_allclose(sp.evaluate(P, ends, t_f, 1), [v0, vf], atol=1e-11)


@pytest.mark.parametrize("degree,n_ctrl", [(3, 6), (3, 9), (5, 10)])
def test_end_control_points_with_acceleration(degree, n_ctrl):
    sp = ClampedBSpline(degree, n_ctrl)
    rng = np.random.default_rng(3)
    q0, v0, qf, vf = (rng.normal(size=2) for _ in range(4))
    t_f = 0.8
    for a0, af in [(0.0, 0.0), (rng.normal(size=2), rng.normal(size=2)), (0.0, None), (None, 0.0)]:
        head, tail = sp.end_control_points(q0, v0, qf, vf, t_f, a0=a0, af=af)
        assert head.shape[0] == (2 if a0 is None else 3) and tail.shape[0] == (2 if af is None else 3)
        P = _assemble(head, tail, n_ctrl, 2, rng)
        ends = np.array([0.0, t_f])
        np.testing.assert_allclose(sp.evaluate(P, ends, t_f, 0), [q0, qf], atol=1e-12)
        np.testing.assert_allclose(sp.evaluate(P, ends, t_f, 1), [v0, vf], atol=1e-10)
        acc = sp.evaluate(P, ends, t_f, 2)
        if a0 is not None:
            np.testing.assert_allclose(acc[0], np.broadcast_to(a0, (2,)), atol=1e-9)
        if af is not None:
            np.testing.assert_allclose(acc[1], np.broadcast_to(af, (2,)), atol=1e-9)


def test_end_control_points_with_symbolic_t_f():
    sp = ClampedBSpline(4, 9)
    q0, v0, qf, vf = np.array([0.1, -0.2]), np.array([0.5, 0.0]), np.array([1.0, 2.0]), np.array([-0.3, 0.4])
    tf_sym = ca.SX.sym("t_f")
    head, tail = sp.end_control_points(q0, v0, qf, vf, tf_sym, a0=0.0, af=0.0)
    assert isinstance(head, ca.SX) and head.shape == (3, 2) and tail.shape == (3, 2)
    interior = ca.SX.sym("P_free", 3, 2)
    P_sym = ca.vertcat(head, interior, tail)
    f = ca.Function("P_of_tf", [tf_sym, interior], [P_sym], ["t_f", "P_free"], ["P"])
    t_f = 2.2
    P = np.array(f(t_f, np.random.default_rng(4).normal(size=(3, 2))))
    ends = np.array([0.0, t_f])
    np.testing.assert_allclose(sp.evaluate(P, ends, t_f, 0), [q0, qf], atol=1e-12)
    np.testing.assert_allclose(sp.evaluate(P, ends, t_f, 1), [v0, vf], atol=1e-10)
    np.testing.assert_allclose(sp.evaluate(P, ends, t_f, 2), np.zeros((2, 2)), atol=1e-9)


def test_end_control_points_scalar_broadcast_and_type():
    sp = ClampedBSpline(3, 6)
    out = sp.end_control_points([1.0, 2.0], 0.0, [3.0, 4.0], 0.0, 2.0)
    assert isinstance(out, EndControlPoints)
    np.testing.assert_allclose(out.head, [[1, 2], [1, 2]])  # zero velocity: p1 = p0
    np.testing.assert_allclose(out.tail, [[3, 4], [3, 4]])


def test_end_control_points_errors():
    with pytest.raises(ConfigError) as err:
        ClampedBSpline(3, 5).end_control_points(0, 0, 1, 0, 1.0, a0=0.0, af=0.0)
    assert err.value.path == "n_ctrl"
    with pytest.raises(ConfigError):
        ClampedBSpline(1, 3).end_control_points(0, 0, 1, 0, 1.0)  # 2 + 2 > 3
    with pytest.raises(ConfigError) as err:
        ClampedBSpline(1, 8).end_control_points(0, 0, 1, 0, 1.0, a0=0.0)
    assert err.value.path == "degree"
    with pytest.raises(ChaosplanError):
        ClampedBSpline(3, 6).end_control_points([0, 0], [0, 0, 0], [1, 1], [0, 0], 1.0)
    with pytest.raises(ChaosplanError):
        ClampedBSpline(3, 6).end_control_points(0, 0, 1, 0, -1.0)


# ---------------------------------------------------------------------- time scaling, plan dict


@pytest.mark.parametrize("k", [0, 1, 2, 3])
def test_time_scaling(k):
    sp = ClampedBSpline(3, 9)
    P = np.random.default_rng(5).normal(size=(9, 4))
    t_f = 3.7
    t = np.linspace(0.0, t_f, 23)[:-1]
    np.testing.assert_allclose(sp.evaluate(P, t, t_f, k), sp.basis(t / t_f, k) @ P / t_f**k, atol=1e-10)
    if k < 3:  # at t_f too (continuous derivatives)
        np.testing.assert_allclose(sp.evaluate(P, [t_f], t_f, k), sp.basis(1.0, k) @ P / t_f**k, atol=1e-9)


def test_plan_dict_round_trip():
    sp = ClampedBSpline(5, 10)
    P = np.random.default_rng(6).normal(size=(10, 3))
    t_f = 1.9
    d = json.loads(json.dumps(sp.to_dict(P, t_f)))  # portable: survives JSON
    assert set(d) == {"degree", "knots", "control_points", "t_f"}
    assert d["degree"] == 5 and d["t_f"] == t_f
    np.testing.assert_allclose(d["knots"], t_f * sp.knots)
    s = np.linspace(0.0, 1.0, 41)
    for k in range(3):
        np.testing.assert_allclose(evaluate_plan_dict(d, s * t_f, k), sp.basis(s, k) @ P / t_f**k, atol=1e-9)
    # what a user without chaosplan writes
    plain = BSpline(np.array(d["knots"]), np.array(d["control_points"]), d["degree"])(s * t_f)
    np.testing.assert_allclose(plain, sp.basis(s) @ P, atol=1e-12)


def test_plan_dict_validation():
    sp = ClampedBSpline(3, 5)
    d = sp.to_dict(np.arange(5.0), 1.0)
    assert np.array(d["control_points"]).shape == (5, 1)
    with pytest.raises(ConfigError) as err:
        evaluate_plan_dict({k: v for k, v in d.items() if k != "knots"}, [0.5])
    assert err.value.path == "knots"
    # Other keys are metadata (plan.json carries the formulation, joint names, robot, ...).
    np.testing.assert_allclose(evaluate_plan_dict({**d, "color": "red"}, [0.5]), evaluate_plan_dict(d, [0.5]))
    with pytest.raises(ConfigError):
        evaluate_plan_dict({**d, "knots": d["knots"][:-1]}, [0.5])


# ---------------------------------------------------------------------- quadrature


@pytest.mark.parametrize("n_nodes", [3, 5, 11, 21])
def test_simpson_exact_for_cubics(n_nodes):
    s, w = quadrature_weights(n_nodes)
    np.testing.assert_allclose(s, np.linspace(0, 1, n_nodes))
    for j in range(4):
        assert w @ s**j == pytest.approx(1.0 / (j + 1), abs=1e-14)


@pytest.mark.parametrize("n_nodes", [2, 4, 10])
def test_trapezoid_exact_for_linear(n_nodes):
    s, w = quadrature_weights(n_nodes)  # even -> trapezoid
    assert s[0] == 0.0 and s[-1] == 1.0
    assert w.sum() == pytest.approx(1.0, abs=1e-14)
    assert w @ (3 * s - 1) == pytest.approx(0.5, abs=1e-14)
    s, w = quadrature_weights(7, rule="trapezoid")
    assert w @ s == pytest.approx(0.5, abs=1e-14)


def test_quadrature_integrates_spline_objective():
    """Integral of q^2 over [0, t_f] for q = t (degree-2 integrand): Simpson exact."""
    sp = ClampedBSpline(3, 6)
    t_f = 2.0
    P = np.linalg.lstsq(sp.basis(np.linspace(0, 1, 30)), np.linspace(0, 1, 30) * t_f, rcond=None)[0]
    s, w = quadrature_weights(9)
    q = sp.basis(s) @ P
    assert t_f * w @ q**2 == pytest.approx(t_f**3 / 3, rel=1e-12)


def test_quadrature_errors():
    with pytest.raises(ConfigError):
        quadrature_weights(1)
    with pytest.raises(ConfigError):
        quadrature_weights(4, rule="simpson")
    with pytest.raises(ConfigError):
        quadrature_weights(5, rule="gauss")
