"""Clamped B-splines in normalised time, for plans whose duration is a decision variable.

A plan quantity (joint positions ``q``, torques ``tau``, ...) on ``[0, t_f]`` [s] is
a clamped B-spline, Eq. (4), written on the normalised parameter
:math:`s = t / t_f \\in [0, 1]`:

.. math::

    q(s) = \\sum_{i=0}^{n-1} \\beta^{i,p}(s)\\, p^i = B_0(s)\\, P,

with ``n = n_ctrl`` control points ``P`` of shape ``(n_ctrl, n_dim)``, degree ``p``
and the clamped knot vector :math:`u^0 = \\dots = u^p = 0 < u^{p+1} < \\dots <
u^{n-1} < u^n = \\dots = u^{n+p} = 1` with uniform interior knots. The basis
matrices ``B_k(s)`` do not depend on ``t_f``, so ``t_f`` can be a CasADi decision
variable: time derivatives follow from the chain rule,

.. math::

    \\frac{d^k q}{dt^k}(t) = \\frac{1}{t_f^k}\\, \\frac{d^k q}{ds^k}(s = t / t_f)
                          = \\frac{1}{t_f^k}\\, B_k(s)\\, P.

Derivatives are built the paper's way: the control points of the derivative spline
come from the difference recursion of Eq. (6) (a matrix ``D_k``), on the knot vector
with the first and last knot removed, Eq. (7), and the derivative spline is evaluated
as a spline of degree ``p - k``, Eqs. (8)-(9):
``B_k(s) = design_matrix_{p-k}(s) @ D_k @ ... @ D_1``.

The right end ``s = 1`` is included: a row of ``B_k`` at ``s = 1`` is the left limit,
which for a clamped spline is the last control point of the ``k``-th derivative
spline (so ``B_0(1) @ P`` is exactly ``P[-1]``).
"""

from __future__ import annotations

from typing import Any, Mapping, NamedTuple

import casadi as ca
import numpy as np
from scipy.interpolate import BSpline

from chaosplan.errors import ChaosplanError, ConfigError

__all__ = [
    "ClampedBSpline",
    "EndControlPoints",
    "evaluate_plan_dict",
    "fit_free_control_points",
    "gram_matrix",
    "joint_line",
    "quadrature_weights",
]

# Points this close outside [0, 1] (round-off of t / t_f) are moved onto the end.
_S_TOL = 1e-10

_CASADI_TYPES = (ca.SX, ca.MX, ca.DM)
_PLAN_KEYS = ("degree", "knots", "control_points", "t_f")


class EndControlPoints(NamedTuple):
    """Control points fixed by hard initial and terminal conditions, Eq. (19).

    Attributes:
        head: First control points, rows ``p^0, p^1`` (and ``p^2`` if an initial
            acceleration is imposed); shape ``(n_head, n_dim)``.
        tail: Last control points in order, rows ``p^{n-2}, p^{n-1}`` (preceded by
            ``p^{n-3}`` if a terminal acceleration is imposed); shape
            ``(n_tail, n_dim)``.

    The full control-point matrix is ``vertcat(head, P_free, tail)`` with
    ``P_free`` of shape ``(n_ctrl - n_head - n_tail, n_dim)``. Both are numpy arrays
    for numeric input and CasADi matrices if any input is a CasADi type.
    """

    head: Any
    tail: Any


class ClampedBSpline:
    """A clamped B-spline of given degree and number of control points on ``s in [0, 1]``.

    Args:
        degree: Polynomial degree ``p >= 1``.
        n_ctrl: Number of control points, ``n_ctrl >= degree + 1``. The knot vector
            has ``n_ctrl + degree + 1`` knots: ``degree + 1`` zeros,
            ``n_ctrl - degree - 1`` uniform interior knots, ``degree + 1`` ones.

    Raises:
        ConfigError: If ``degree`` or ``n_ctrl`` is not an integer or out of range.
    """

    def __init__(self, degree: int, n_ctrl: int) -> None:
        if isinstance(degree, bool) or not isinstance(degree, (int, np.integer)):
            raise ConfigError("degree", f"B-spline degree must be an integer, got {degree!r}")
        if isinstance(n_ctrl, bool) or not isinstance(n_ctrl, (int, np.integer)):
            raise ConfigError("n_ctrl", f"number of control points must be an integer, got {n_ctrl!r}")
        if degree < 1:
            raise ConfigError("degree", f"B-spline degree must be >= 1, got {degree}")
        if n_ctrl < degree + 1:
            raise ConfigError(
                "n_ctrl",
                f"a clamped B-spline of degree {degree} needs at least {degree + 1} "
                f"control points, got {n_ctrl}",
            )
        self._degree = int(degree)
        self._n_ctrl = int(n_ctrl)
        n_interior = self._n_ctrl - self._degree - 1
        interior = np.arange(1, n_interior + 1) / (n_interior + 1)
        self._knots = np.concatenate(
            [np.zeros(self._degree + 1), interior, np.ones(self._degree + 1)]
        )  # (n_ctrl + degree + 1,)
        self._knots.setflags(write=False)
        # D_k for k = 1..degree, Eq. (6); D_k has shape (n_ctrl - k, n_ctrl - k + 1).
        self._diff = [self._difference_matrix(k) for k in range(1, self._degree + 1)]

    def __repr__(self) -> str:
        return f"ClampedBSpline(degree={self._degree}, n_ctrl={self._n_ctrl})"

    # ------------------------------------------------------------------ knots

    @property
    def degree(self) -> int:
        """Polynomial degree ``p``."""
        return self._degree

    @property
    def n_ctrl(self) -> int:
        """Number of control points ``n_sp + 1``."""
        return self._n_ctrl

    @property
    def knots(self) -> np.ndarray:
        """Normalised clamped knot vector on ``[0, 1]``, shape ``(n_ctrl + degree + 1,)``."""
        return self._knots

    def knots_seconds(self, t_f: float) -> np.ndarray:
        """Knot vector in seconds, ``t_f * knots``.

        Args:
            t_f: Plan duration [s], a positive number.

        Returns:
            Knots on ``[0, t_f]`` [s], shape ``(n_ctrl + degree + 1,)``.
        """
        return _positive_duration(t_f) * self._knots

    def derivative_knots(self, order: int = 1) -> np.ndarray:
        """Normalised knot vector of the ``order``-th derivative spline, Eq. (7).

        Eq. (7) applied ``order`` times: the first and last ``order`` knots removed.

        Args:
            order: Derivative order, ``0 <= order <= degree``.

        Returns:
            Knots, shape ``(n_ctrl + degree + 1 - 2 * order,)``; the spline of degree
            ``degree - order`` on them has ``n_ctrl - order`` control points.
        """
        order = self._check_order(order, allow_above_degree=False)
        return self._knots[order : len(self._knots) - order]

    # ------------------------------------------------------------------ Eq. (6)

    def _difference_matrix(self, k: int) -> np.ndarray:
        """``D_k`` of Eq. (6): control points of derivative ``k`` from those of ``k - 1``.

        With the parent spline of degree ``p - k + 1`` on the knots ``u[k-1 : m-k+2]``,

        .. math::

            p^{(k), i} = \\frac{p - k + 1}{u^{i+p+1} - u^{i+k}}
                         \\left(p^{(k-1), i+1} - p^{(k-1), i}\\right),
            \\quad i = 0, \\dots, n - k - 1,

        indices referring to the original knot vector ``u``.
        """
        p, n, u = self._degree, self._n_ctrl, self._knots
        i = np.arange(n - k)
        c = (p - k + 1) / (u[i + p + 1] - u[i + k])  # (n - k,), denominators > 0 when clamped
        D = np.zeros((n - k, n - k + 1))
        D[i, i] = -c
        D[i, i + 1] = c
        return D

    def difference_matrix(self, order: int = 1) -> np.ndarray:
        """Product ``D_order @ ... @ D_1`` mapping ``P`` to the derivative control points in ``s``.

        Args:
            order: Derivative order, ``0 <= order <= degree`` (0 gives the identity).

        Returns:
            Matrix of shape ``(n_ctrl - order, n_ctrl)``.
        """
        order = self._check_order(order, allow_above_degree=False)
        M = np.eye(self._n_ctrl)
        for D in self._diff[:order]:
            M = D @ M
        return M

    def derivative_control_points(self, P: Any, order: int = 1, t_f: Any = 1.0) -> Any:
        """Control points of the ``order``-th time derivative spline, Eq. (6).

        .. math::

            P^{(k)}_t = \\frac{1}{t_f^k}\\, D_k \\cdots D_1\\, P,

        the control points of :math:`d^k q / dt^k` as a spline of degree ``p - k`` on
        :meth:`derivative_knots` (in ``s``; times ``t_f`` for seconds). With
        ``t_f = 1`` these are the derivative control points in ``s``. By the convex
        hull property, bounds on them bound the derivative everywhere.

        Args:
            P: Control points, shape ``(n_ctrl, n_dim)`` or ``(n_ctrl,)``; numpy or
                CasADi (SX/MX/DM).
            order: Derivative order, ``0 <= order <= degree``.
            t_f: Plan duration [s]; a number or a CasADi scalar.

        Returns:
            Shape ``(n_ctrl - order, n_dim)`` (or ``(n_ctrl - order,)`` for 1-D numpy
            input); CasADi if ``P`` or ``t_f`` is CasADi.
        """
        M = self.difference_matrix(order)
        if not isinstance(t_f, _CASADI_TYPES):
            t_f = _positive_duration(t_f)
        scale = t_f**order if order else 1.0
        if isinstance(P, _CASADI_TYPES) or isinstance(t_f, _CASADI_TYPES):
            P_ca = P if isinstance(P, _CASADI_TYPES) else ca.DM(np.asarray(P, dtype=float))
            if P_ca.shape[0] != self._n_ctrl:
                raise ChaosplanError(
                    f"control points have {P_ca.shape[0]} rows, the spline has {self._n_ctrl}"
                )
            return ca.mtimes(ca.sparsify(ca.DM(M)), P_ca) / scale
        P_np = self._check_points(P)
        return (M @ P_np) / scale

    # ------------------------------------------------------------------ basis

    def basis(self, s: Any, derivative: int = 0) -> np.ndarray:
        """Basis matrix ``B_k`` with :math:`d^k q / ds^k (s) = B_k P`, Eqs. (4), (8), (9).

        ``B_k = design_matrix_{p-k}(s) @ D_k @ ... @ D_1`` with the design matrix of
        the degree ``p - k`` spline on the knots of Eq. (7). For time derivatives
        divide by ``t_f**k``: :math:`d^k q/dt^k = B_k P / t_f^k`.

        Args:
            s: Normalised parameters in ``[0, 1]``, scalar or 1-D. ``s = 1`` is
                included (left limit: the last derivative control point). Values
                within 1e-10 outside the interval are moved onto its end.
            derivative: Order ``k >= 0``. For ``k > degree`` the derivative is
                identically zero and a zero matrix is returned.

        Returns:
            Dense matrix of shape ``(len(s), n_ctrl)``.

        Raises:
            ChaosplanError: If ``s`` lies outside ``[0, 1]`` or ``derivative < 0``.
        """
        s = _check_unit_interval(s, "s")
        k = self._check_order(derivative, allow_above_degree=True)
        if k > self._degree:
            return np.zeros((s.size, self._n_ctrl))
        q = self._degree - k
        knots_k = self._knots[k : len(self._knots) - k]
        n_k = self._n_ctrl - k
        Phi = np.zeros((s.size, n_k))  # (n_s, n_ctrl - k)
        inner = s < 1.0
        if np.any(inner):
            Phi[inner] = BSpline.design_matrix(s[inner], knots_k, q).toarray()
        # Right end of a clamped spline: the last basis function is 1 (left limit).
        Phi[~inner, -1] = 1.0
        return Phi @ self.difference_matrix(k)

    def basis_casadi(self, s: Any, derivative: int = 0) -> ca.DM:
        """:meth:`basis` as a sparse ``casadi.DM`` (zeros are not structural nonzeros).

        Args:
            s: Normalised parameters in ``[0, 1]``, scalar or 1-D.
            derivative: Order ``k >= 0``.

        Returns:
            ``casadi.DM`` of shape ``(len(s), n_ctrl)``, passed through ``casadi.sparsify``.
        """
        return ca.sparsify(ca.DM(self.basis(s, derivative)))

    # ------------------------------------------------------------------ numeric evaluation

    def evaluate(self, P: Any, t: Any, t_f: float, derivative: int = 0) -> np.ndarray:
        """Values of :math:`d^k q/dt^k` at times ``t`` [s] for numeric control points.

        Evaluated with ``scipy.interpolate.BSpline`` on the knots in seconds, a path
        independent of :meth:`basis`; equal to ``basis(t / t_f, k) @ P / t_f**k``.

        Args:
            P: Control points, shape ``(n_ctrl, n_dim)`` or ``(n_ctrl,)``.
            t: Times [s] in ``[0, t_f]``, scalar or 1-D.
            t_f: Plan duration [s], positive number.
            derivative: Order ``k >= 0`` (zero result for ``k > degree``).

        Returns:
            Shape ``(len(t), n_dim)`` (or ``(len(t),)`` for 1-D ``P``), in the units of
            ``P`` per second**k.
        """
        P_np = self._check_points(P)
        t_f = _positive_duration(t_f)
        k = self._check_order(derivative, allow_above_degree=True)
        t = _check_unit_interval(np.asarray(t, dtype=float) / t_f, "t / t_f") * t_f
        if k > self._degree:
            return np.zeros((t.size,) + P_np.shape[1:])
        spline = BSpline(self.knots_seconds(t_f), P_np, self._degree, extrapolate=True)
        if k:
            spline = spline.derivative(k)
        return spline(t)

    def to_dict(self, P: Any, t_f: float) -> dict[str, Any]:
        """Portable description of a plan, replayable with ``scipy.interpolate.BSpline``.

        ``BSpline(d["knots"], d["control_points"], d["degree"])(t)`` gives ``q(t)``
        for ``t`` [s] in ``[0, t_f]``; see :func:`evaluate_plan_dict`.

        Args:
            P: Numeric control points, shape ``(n_ctrl, n_dim)`` or ``(n_ctrl,)``
                (numpy or ``casadi.DM``).
            t_f: Plan duration [s].

        Returns:
            ``{"degree": int, "knots": list[float] (in seconds), "control_points":
            list[list[float]] (n_ctrl rows of n_dim), "t_f": float}``; JSON-ready.
        """
        P_np = self._check_points(P)
        if P_np.ndim == 1:
            P_np = P_np[:, None]
        t_f = _positive_duration(t_f)
        return {
            "degree": self._degree,
            "knots": [float(x) for x in self.knots_seconds(t_f)],
            "control_points": [[float(x) for x in row] for row in P_np],
            "t_f": t_f,
        }

    # ------------------------------------------------------------------ Eq. (19)

    def end_control_points(
        self,
        q0: Any,
        v0: Any,
        qf: Any,
        vf: Any,
        t_f: Any,
        a0: Any = None,
        af: Any = None,
    ) -> EndControlPoints:
        """Control points that impose hard initial and terminal conditions, Eq. (19).

        For a clamped spline ``q(0) = p^0``, ``q(t_f) = p^{n-1}``, and by Eq. (6) with
        :math:`\\dot q = q' / t_f`,

        .. math::

            p^1 = p^0 + \\dot q_0\\, t_f\\, \\frac{u^{p+1} - u^1}{p}, \\qquad
            p^{n-2} = p^{n-1} - \\dot q_f\\, t_f\\, \\frac{u^{n+p-1} - u^{n-1}}{p}.

        If ``a0`` is given, ``p^2`` is set so that :math:`\\ddot q(0) = a_0`
        (:math:`q''(0) = a_0 t_f^2` through the second level of Eq. (6)); ``af``
        likewise sets ``p^{n-3}``. Only arithmetic is used, so ``t_f`` (and the
        boundary values) may be CasADi symbols. A boundary value given as a scalar
        is broadcast to ``n_dim`` (e.g. ``v0=0``).

        Args:
            q0: Initial position, shape ``(n_dim,)`` or scalar.
            v0: Initial velocity [units/s], same shape.
            qf: Final position.
            vf: Final velocity [units/s].
            t_f: Plan duration [s]; a positive number or a CasADi scalar.
            a0: Initial acceleration [units/s^2] to impose (e.g. ``0``), or ``None``
                to leave it free.
            af: Terminal acceleration to impose, or ``None``.

        Returns:
            :class:`EndControlPoints` ``(head, tail)``; ``head`` has 2 (or 3) rows,
            ``tail`` 2 (or 3) rows, ``n_dim`` columns.

        Raises:
            ConfigError: If an acceleration is imposed with ``degree < 2``, or if
                ``n_ctrl`` is smaller than the number of fixed control points.
            ChaosplanError: If the boundary values have different lengths.
        """
        self._check_end_conditions_fit(a0 is not None, af is not None)
        use_ca = any(isinstance(x, _CASADI_TYPES) for x in (q0, v0, qf, vf, t_f, a0, af))
        vals = {"q0": q0, "v0": v0, "qf": qf, "vf": vf}
        if a0 is not None:
            vals["a0"] = a0
        if af is not None:
            vals["af"] = af
        vec = _end_condition_columns(vals, use_ca)
        if not use_ca:
            t_f = _positive_duration(t_f)

        n = self._n_ctrl
        c1 = [float(c) for c in np.diag(self._diff[0], 1)]  # (n - 1,): p / (u^{i+p+1} - u^{i+1})
        p0 = vec["q0"]
        d0 = vec["v0"] * t_f  # first derivative control point in s, P'^0
        p1 = p0 + d0 * (1.0 / c1[0])
        head = [p0, p1]
        pn1 = vec["qf"]
        dn = vec["vf"] * t_f  # P'^{n-2}
        pn2 = pn1 - dn * (1.0 / c1[n - 2])
        tail = [pn2, pn1]
        if a0 is not None or af is not None:
            c2 = [float(c) for c in np.diag(self._diff[1], 1)]  # (n - 2,): (p-1) / (u^{i+p+1} - u^{i+2})
        if a0 is not None:
            d1 = d0 + vec["a0"] * t_f**2 * (1.0 / c2[0])  # P'^1 from P''^0 = a0 t_f^2
            head.append(p1 + d1 * (1.0 / c1[1]))
        if af is not None:
            dn1 = dn - vec["af"] * t_f**2 * (1.0 / c2[n - 3])  # P'^{n-3}
            tail.insert(0, pn2 - dn1 * (1.0 / c1[n - 3]))
        if use_ca:
            return EndControlPoints(ca.horzcat(*head).T, ca.horzcat(*tail).T)
        return EndControlPoints(np.stack(head), np.stack(tail))

    def _check_end_conditions_fit(self, with_a0: bool, with_af: bool) -> None:
        """Refuse end accelerations below degree 2, and more fixed control points than the spline has."""
        n_head = 3 if with_a0 else 2
        n_tail = 3 if with_af else 2
        if (with_a0 or with_af) and self._degree < 2:
            raise ConfigError(
                "degree",
                f"imposing an end acceleration needs degree >= 2, got {self._degree}",
            )
        if self._n_ctrl < n_head + n_tail:
            raise ConfigError(
                "n_ctrl",
                f"the end conditions fix {n_head} + {n_tail} control points, "
                f"but the spline has only {self._n_ctrl}",
            )

    # ------------------------------------------------------------------ helpers

    def _check_order(self, order: int, allow_above_degree: bool) -> int:
        if isinstance(order, bool) or not isinstance(order, (int, np.integer)) or order < 0:
            raise ChaosplanError(f"derivative order must be a non-negative integer, got {order!r}")
        if not allow_above_degree and order > self._degree:
            raise ChaosplanError(
                f"derivative order {order} exceeds the spline degree {self._degree}"
            )
        return int(order)

    def _check_points(self, P: Any) -> np.ndarray:
        P_np = np.asarray(P, dtype=float)
        if P_np.ndim not in (1, 2) or P_np.shape[0] != self._n_ctrl:
            raise ChaosplanError(
                f"control points must have shape ({self._n_ctrl}, n_dim) or ({self._n_ctrl},), "
                f"got {P_np.shape}"
            )
        return P_np


# ---------------------------------------------------------------------- module helpers


def _positive_duration(t_f: Any) -> float:
    try:
        value = float(t_f)
    except (TypeError, RuntimeError) as exc:
        raise ChaosplanError(f"t_f must be a number here, got {t_f!r}") from exc
    if not np.isfinite(value) or value <= 0.0:
        raise ChaosplanError(f"t_f must be a positive duration [s], got {value}")
    return value


def _check_unit_interval(x: Any, name: str) -> np.ndarray:
    x = np.atleast_1d(np.asarray(x, dtype=float))
    if x.ndim != 1:
        raise ChaosplanError(f"{name} must be a scalar or 1-D, got shape {x.shape}")
    if np.any(~np.isfinite(x)) or np.any(x < -_S_TOL) or np.any(x > 1.0 + _S_TOL):
        bad = x[~((x >= -_S_TOL) & (x <= 1.0 + _S_TOL))]
        raise ChaosplanError(f"{name} must lie in [0, 1]; got {bad[:5]}")
    return np.clip(x, 0.0, 1.0)


def _length(x: Any) -> int:
    if isinstance(x, _CASADI_TYPES):
        return int(x.numel())
    return int(np.asarray(x).size)


def _as_column(x: Any, n_dim: int, use_ca: bool) -> Any:
    """``x`` as an ``(n_dim, 1)`` CasADi column or an ``(n_dim,)`` array, broadcasting scalars."""
    if use_ca:
        col = ca.reshape(x, x.numel(), 1) if isinstance(x, _CASADI_TYPES) else ca.DM(
            np.asarray(x, dtype=float).reshape(-1, 1)
        )
        return ca.repmat(col, n_dim, 1) if col.shape[0] == 1 and n_dim > 1 else col
    arr = np.asarray(x, dtype=float).reshape(-1)
    return np.broadcast_to(arr, (n_dim,)).copy()


def _end_condition_columns(vals: Mapping[str, Any], use_ca: bool) -> dict[str, Any]:
    """Boundary values by name as columns of the common length ``n_dim`` (scalars broadcast).

    Raises:
        ChaosplanError: A value is neither a scalar nor of the longest one's length.
    """
    n_dim = max(_length(x) for x in vals.values())
    vec = {}
    for name, x in vals.items():
        length = _length(x)
        if length not in (1, n_dim):
            raise ChaosplanError(
                f"end condition {name} has length {length}, expected {n_dim}"
            )
        vec[name] = _as_column(x, n_dim, use_ca)
    return vec


def evaluate_plan_dict(d: Mapping[str, Any], t: Any, derivative: int = 0) -> np.ndarray:
    """Replay a plan from :meth:`ClampedBSpline.to_dict` with ``scipy.interpolate.BSpline`` only.

    Equivalent to ``BSpline(knots, control_points, degree).derivative(k)(t)``; it
    needs nothing from chaosplan, so a user can copy these lines.

    Args:
        d: Plan dictionary with keys ``degree``, ``knots`` [s], ``control_points``
            (``n_ctrl`` rows of ``n_dim``), ``t_f`` [s]; ``plan.json`` as it is.
        t: Times [s] in ``[0, t_f]``, scalar or 1-D.
        derivative: Order ``k >= 0`` of the time derivative.

    Returns:
        Shape ``(len(t), n_dim)``.

    Raises:
        ConfigError: If a key is missing or the sizes do not match (other keys,
            such as the metadata of ``plan.json``, are ignored).
        ChaosplanError: If ``t`` lies outside ``[0, t_f]``.
    """
    missing = [k for k in _PLAN_KEYS if k not in d]
    if missing:
        raise ConfigError(missing[0], f"plan dictionary is missing key(s) {missing}")
    # Other keys (plan.json's formulation, joint names, robot, ...) are metadata.
    degree = int(d["degree"])
    knots = np.asarray(d["knots"], dtype=float)
    coeffs = np.asarray(d["control_points"], dtype=float)
    if coeffs.ndim != 2 or len(knots) != coeffs.shape[0] + degree + 1:
        raise ConfigError(
            "knots",
            f"{len(knots)} knots do not fit {coeffs.shape[0]} control points of degree {degree}",
        )
    t_f = float(d["t_f"])
    t = _check_unit_interval(np.asarray(t, dtype=float) / t_f, "t / t_f") * t_f
    if isinstance(derivative, bool) or not isinstance(derivative, (int, np.integer)) or derivative < 0:
        raise ChaosplanError(f"derivative order must be a non-negative integer, got {derivative!r}")
    if derivative > degree:
        return np.zeros((t.size, coeffs.shape[1]))
    spline = BSpline(knots, coeffs, degree)
    if derivative:
        spline = spline.derivative(int(derivative))
    return spline(t)


def quadrature_weights(n_nodes: int, rule: str = "auto") -> tuple[np.ndarray, np.ndarray]:
    """Uniform nodes on ``[0, 1]`` (both ends included) and composite quadrature weights.

    :math:`\\int_0^1 f(s)\\, ds \\approx \\sum_i w_i f(s_i)`, and for an objective in
    time :math:`\\int_0^{t_f} f\\, dt \\approx t_f \\sum_i w_i f(s_i)`.

    Rules: composite Simpson (``h/3 [1, 4, 2, 4, ..., 2, 4, 1]``, exact for cubics)
    needs an odd ``n_nodes >= 3``; composite trapezoid (``h [1/2, 1, ..., 1, 1/2]``,
    exact for linear functions) works for any ``n_nodes >= 2``. ``"auto"`` uses
    Simpson for odd ``n_nodes >= 3`` and the trapezoid rule otherwise.

    Args:
        n_nodes: Number of nodes ``>= 2``.
        rule: ``"auto"``, ``"simpson"`` or ``"trapezoid"``.

    Returns:
        ``(s, w)``, each of shape ``(n_nodes,)``; ``w`` sums to 1.

    Raises:
        ConfigError: If ``n_nodes`` is too small, or ``rule`` is unknown or not
            applicable (Simpson with an even ``n_nodes``).
    """
    if isinstance(n_nodes, bool) or not isinstance(n_nodes, (int, np.integer)) or n_nodes < 2:
        raise ConfigError("n_nodes", f"need an integer number of nodes >= 2, got {n_nodes!r}")
    rules = ("auto", "simpson", "trapezoid")
    if rule not in rules:
        raise ConfigError("rule", f"unknown quadrature rule {rule!r}; available: {', '.join(rules)}")
    if rule == "auto":
        rule = "simpson" if n_nodes % 2 == 1 else "trapezoid"
    s = np.linspace(0.0, 1.0, n_nodes)
    h = 1.0 / (n_nodes - 1)
    if rule == "simpson":
        if n_nodes % 2 == 0:
            raise ConfigError("n_nodes", f"composite Simpson needs an odd number of nodes, got {n_nodes}")
        w = np.full(n_nodes, 2.0)
        w[1::2] = 4.0
        w[0] = w[-1] = 1.0
        w *= h / 3.0
    else:
        w = np.full(n_nodes, h)
        w[0] = w[-1] = h / 2.0
    return s, w


def gram_matrix(spline: ClampedBSpline, derivative: int = 0) -> np.ndarray:
    r""":math:`G_k = \int_0^1 B^{(k)}(s)^T B^{(k)}(s)\, ds`, exactly (Gauss-Legendre on every knot span).

    For a spline :math:`\tau(t) = B(t/t_f) P` on :math:`[0, t_f]`,
    :math:`\int_0^{t_f} \|d^k\tau/dt^k\|^2 dt = t_f^{1 - 2k} \sum_i P_{:,i}^T G_k P_{:,i}`:
    the effort (Eq. 21) and jerk (Eq. 23) of a deterministic torque spline with no
    quadrature error.
    """
    from numpy.polynomial.legendre import leggauss

    knots = np.unique(spline.knots)
    x, w = leggauss(spline.degree + 1)  # exact for the degree 2p products
    s = np.concatenate([0.5 * (b - a) * x + 0.5 * (a + b) for a, b in zip(knots[:-1], knots[1:])])
    ws = np.concatenate([0.5 * (b - a) * w for a, b in zip(knots[:-1], knots[1:])])
    B = spline.basis(s, derivative)
    return B.T @ (ws[:, None] * B)


# --------------------------------------------------------------------------- #
# Joint paths and the splines fitted to them (the formulations' starts, the broad phase's sweep)
# --------------------------------------------------------------------------- #
def joint_line(scn: Any, s: np.ndarray, offset: Any = None) -> np.ndarray:
    """The minimum-jerk joint-space line ``q0 -> qf`` at ``s`` plus ``offset * sin(pi s)^2``, ``(len(s), nv)``.

    Zero end velocity and acceleration, so a start along it asks for moderate torques; the
    offset (``solver.initial_guess.offset``) keeps a 2-link elbow off its singularity.
    """
    s = np.asarray(s, dtype=float)
    q = scn.q0 + np.outer(10 * s**3 - 15 * s**4 + 6 * s**5, scn.qf - scn.q0)
    if offset is not None:
        q = q + np.outer(np.sin(np.pi * s) ** 2, np.asarray(offset, dtype=float))
    return q


def fit_free_control_points(spline: Any, s: np.ndarray, path: np.ndarray, head: np.ndarray, tail: np.ndarray) -> np.ndarray:
    """The free control points of a joint spline fitted to ``path`` ``(len(s), n)`` by least squares,
    with the end control points ``head`` and ``tail`` fixed (the hard end conditions, Eq. 19)."""
    B = spline.basis(s)
    n_head, n_tail = head.shape[0], tail.shape[0]
    n_free = spline.n_ctrl - n_head - n_tail
    rhs = path - B[:, :n_head] @ head - B[:, n_head + n_free :] @ tail
    return np.linalg.lstsq(B[:, n_head : n_head + n_free], rhs, rcond=None)[0]
