r"""Forward-dynamics planning: deterministic (Eq. 17) and uncertain (Eq. 43).

The input torques are a clamped B-spline :math:`\tau(t) = B(t/t_f)\,P` (Eq. 4); its
control points ``P`` are the decision variables, every one free (no hard torque end
conditions). Every collocation point :math:`{}_k\mu` of the LSCM (Sec. 4) has its own
state trajectory :math:`x_k = (q_k, \dot q_k)`, driven by the same torques through
ABA with that point's dynamic parameters :math:`\pi_k` (Eq. 34):

.. math::  \dot x_k = f(x_k, \tau, \pi_k) = \big(\dot q_k,\ \mathrm{ABA}(q_k, \dot q_k, \tau; \pi_k)\big),
           \qquad x_k(0) = (q_0, \dot q_0).

A deterministic plan has one trajectory, the nominal robot's.

**Transcription.** Hermite-Simpson collocation in separated form on the
``trajectory.n_nodes`` uniform nodes :math:`t_n` (step :math:`h = t_f / (N - 1)`):
the states at the nodes and at the interval midpoints are decision variables, and
on every interval

.. math::
    x_{n+1/2} &= \tfrac12 (x_n + x_{n+1}) + \tfrac{h}{8} (f_n - f_{n+1}), \\
    x_{n+1} &= x_n + \tfrac{h}{6} (f_n + 4 f_{n+1/2} + f_{n+1}),

with the torques of the spline at the nodes and midpoints. The separated form keeps
every dynamics evaluation local to one node (a sparse, block-banded Jacobian); its
local error is :math:`O(h^5)`. The error is measured, not assumed:
:func:`transcription_error` integrates the same torques adaptively
(:func:`chaosplan.integrate.replay_forward`) for every collocation point's robot and
reports :math:`\max |q_{NLP} - q_{adaptive}|` against ``transcription.tolerance``.

**Statistics** at a node come from the per-point values with the LSCM projector
(Eq. 41): coefficients :math:`c = A^\# V`, mean :math:`c_0`, variance
:math:`\sum_{j \ge 1} c_j^2` (orthonormal basis; Eq. 48 as printed omits the square).

**Terminal conditions** (``terminal``): ``hard_mean`` imposes
:math:`E[q(t_f)] = q_f`, :math:`E[\dot q(t_f)] = \dot q_f` (exactly :math:`x(t_f) = x_f`
when deterministic). With :math:`e_k = y_k(t_f) - y_f` (``terminal.error``: ``q``,
``q_qdot`` or the position of ``terminal.frame``), the objective terms are
``terminal_error`` :math:`J_{S1} = \|E[e]\|^2` (Eq. 44, squared so that it is smooth
at zero) and ``terminal_variance`` :math:`J_{S2} = \sum_i \mathrm{Var}[e_i]`
(Eq. 45), and ``terminal.variance_max`` bounds that sum (Eq. 56). A mean condition
alone is weak: the family may end far from the target on both sides of it.

**Constraints**: torque bounds on the (deterministic) spline's control points, so
that by the B-spline's convex-hull property they hold at every instant, not only at
the nodes (bounds at the nodes and midpoints let the spline exceed them by up to
0.03 N m in between; the control-point bounds cost 0.2 % effort deterministic,
1.8 % uncertain); joint position and velocity limits on every collocation point's states
(variable bounds: the sampled family, stronger than :math:`\mu \pm \alpha\sigma`);
half-spaces on :math:`\mu_y - \alpha\sigma_y` of :math:`y = n \cdot p_{frame} - o`
(Eq. 46, 48); collision (Eq. 49) in one of two forms (``constraints.collision.form``):

* ``configuration`` (the paper's): the signed distance of the two configurations
  :math:`\mu_q + \alpha\sigma_q` and :math:`\mu_q - \alpha\sigma_q` (every joint
  shifted together, componentwise std) at every node is at least the margin;
* ``distance``: :math:`\mu_d - \alpha\sigma_d \ge` margin for every (robot shape,
  obstacle) pair, with the distance's statistics from its values at every
  collocation point's configuration.

Both are imposed at nodes 1..N-1 (node 0 is the fixed, deterministic start state).
Where a :math:`\sigma` enters a constraint monotonically (half-spaces, ``distance``)
it is an epigraph variable :math:`s \ge 0,\ s^2 \ge \mathrm{var}` as in the inverse
formulation (the square root has unbounded curvature at :math:`\mathrm{var} = 0`);
``configuration`` is not monotone in :math:`\sigma`, so there
:math:`\sigma = \sqrt{\mathrm{var} + \epsilon^2}` with :math:`\epsilon` =
:data:`SIGMA_EPS`.

**Objectives**: ``effort`` :math:`\int_0^{t_f} \sum_i z_i \tau_i^2\,dt` and ``jerk``
:math:`\int_0^{t_f} \sum_i z_i \dot\tau_i^2\,dt` exactly, as quadratic forms with
the spline's Gram matrices (no quadrature error: the torques are deterministic, so
Eq. 51 equals Eq. 21); ``power`` :math:`\int E|\tau_i \dot q_i|` with the expectation
of the surrogate on a Gauss rule and the node quadrature in time; ``time`` for a free
:math:`t_f`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from itertools import pairwise
from typing import Any, TextIO

import casadi as ca
import numpy as np
import pinocchio as pin
from numpy.polynomial.legendre import leggauss

from chaosplan.bspline import ClampedBSpline
from chaosplan.errors import ChaosplanError, ConfigError
from chaosplan.evaluation import Evaluation, frame_path, label_arrays, rnea_trajectory
from chaosplan.integrate import replay_forward
from chaosplan.nlp import NLPBuilder, Problem, Solution
from chaosplan.pce import tensor_quadrature
from chaosplan.plan import Plan
from chaosplan.scenario import Scenario

__all__ = [
    "ForwardEvaluation",
    "ForwardNLP",
    "ForwardStates",
    "build_forward",
    "evaluate_forward",
    "guess_torques",
    "report_frame",
    "solve_forward",
    "compare_with_replays",
    "transcription_error",
]

#: Smoothing of sigma = sqrt(var + eps^2) in the ``configuration`` collision form [rad].
SIGMA_EPS = 1e-6
#: Smoothing of |x| as sqrt(x^2 + eps^2) - eps in the power objective [W].
ABS_EPS = 1e-3
#: Tolerances of the adaptive replay used as the reference (DOP853).
REPLAY_RTOL = 1e-10
REPLAY_ATOL = 1e-10


# --------------------------------------------------------------------------- results


@dataclass
class ForwardStates:
    """The state trajectories the NLP believes in, one per collocation point.

    Attributes:
        t: Node times [s], ``(N,)``.
        t_mid: Interval midpoints [s], ``(N - 1,)``.
        thetas: Uncertain-parameter values of every trajectory's robot, ``(n_cp, n_params)``
            (one row, the nominal values, for a deterministic plan).
        q: Joint positions at the nodes, ``(n_cp, N, nv)``.
        v: Joint velocities at the nodes, ``(n_cp, N, nv)``.
        q_mid: Positions at the midpoints, ``(n_cp, N - 1, nv)``.
        v_mid: Velocities at the midpoints, ``(n_cp, N - 1, nv)``.
        projector: LSCM projector :math:`A^\\#` (Eq. 41), ``(n_b, n_cp)``; ``[[1]]`` when deterministic.
    """

    t: np.ndarray
    t_mid: np.ndarray
    thetas: np.ndarray
    q: np.ndarray
    v: np.ndarray
    q_mid: np.ndarray
    v_mid: np.ndarray
    projector: np.ndarray

    def mean_std(self, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """gPC mean and std of per-point values ``(n_cp, ...)``."""
        c = np.tensordot(self.projector, values, axes=(1, 0))
        return c[0], np.sqrt(np.sum(c[1:] ** 2, axis=0))

    def arrays(self) -> dict[str, np.ndarray]:
        """NLP states and their statistics at the nodes, for ``trajectories.npz`` (``nlp_*`` keys)."""
        q_mean, q_std = self.mean_std(self.q)
        v_mean, v_std = self.mean_std(self.v)
        return {
            "nlp_t": self.t,
            "nlp_q_points": self.q,
            "nlp_qdot_points": self.v,
            "nlp_q_mean": q_mean,
            "nlp_q_std": q_std,
            "nlp_qdot_mean": v_mean,
            "nlp_qdot_std": v_std,
        }


@dataclass
class ForwardNLP:
    """The built forward-dynamics NLP and how to read its solution.

    Attributes:
        scenario: The validated run.
        problem: The NLP (inspect ``problem.n_x``, ``problem.n_g``, ``problem.group_slices``).
        thetas: Parameter values of the state trajectories, ``(n_cp, n_params)``.
        pi_points: Their dynamic parameters, ``(n_cp, n_pi)``.
        projector: LSCM projector, ``(n_b, n_cp)`` (``[[1]]`` when deterministic).
        s_mid: Normalised midpoint times, ``(N - 1,)``.
    """

    scenario: Scenario
    problem: Problem
    thetas: np.ndarray
    pi_points: np.ndarray
    projector: np.ndarray
    s_mid: np.ndarray

    @property
    def n_cp(self) -> int:
        return int(self.pi_points.shape[0])

    def control_points(self, values: dict[str, np.ndarray]) -> tuple[np.ndarray, float]:
        """The torque spline's control points ``(n_ctrl, nv)`` [N m] and t_f [s] of a solution."""
        t_f = float(values["t_f"].reshape(-1)[0]) if "t_f" in values else self.scenario.t_f_initial
        return np.asarray(values["P"], dtype=float), t_f

    def states(self, values: dict[str, np.ndarray]) -> ForwardStates:
        """The per-point state trajectories of a solution (or of the initial guess)."""
        scn = self.scenario
        nv, N, n_cp = scn.nv, len(scn.s_nodes), self.n_cp
        _, t_f = self.control_points(values)
        X = np.asarray(values["x"]).reshape(2 * nv, n_cp, N).transpose(1, 2, 0)  # (n_cp, N, nx)
        Xm = np.asarray(values["x_mid"]).reshape(2 * nv, n_cp, N - 1).transpose(1, 2, 0)
        return ForwardStates(
            t=scn.s_nodes * t_f,
            t_mid=self.s_mid * t_f,
            thetas=self.thetas,
            q=X[:, :, :nv],
            v=X[:, :, nv:],
            q_mid=Xm[:, :, :nv],
            v_mid=Xm[:, :, nv:],
            projector=self.projector,
        )


# --------------------------------------------------------------------------- pieces


def _fortran(a: np.ndarray) -> np.ndarray:
    """A matrix flattened column-major, the order CasADi flattens an expression in."""
    return np.asarray(a, dtype=float).reshape(-1, order="F")


def gram_matrix(spline: ClampedBSpline, derivative: int = 0) -> np.ndarray:
    r""":math:`G_k = \int_0^1 B_k(s)^T B_k(s)\, ds`, exactly (Gauss-Legendre on every knot span).

    :math:`\int_0^{t_f} \|d^k\tau/dt^k\|^2 dt = t_f^{1 - 2k} \sum_i P_{:,i}^T G_k P_{:,i}`.
    """
    knots = np.unique(spline.knots)
    x, w = leggauss(spline.degree + 1)  # exact for the degree 2p products
    s = np.concatenate([0.5 * (b - a) * x + 0.5 * (a + b) for a, b in pairwise(knots)])
    ws = np.concatenate([0.5 * (b - a) * w for a, b in pairwise(knots)])
    B = spline.basis(s, derivative)
    return B.T @ (ws[:, None] * B)


def _state_derivative(scn: Scenario) -> ca.Function:
    """``state_derivative(x, tau, pi) -> xdot`` with ``x = (q, v)`` and ABA (Eq. 13, 34)."""
    nv = scn.nv
    x = ca.SX.sym("x", 2 * nv)
    tau = ca.SX.sym("tau", nv)
    pi = ca.SX.sym("pi", scn.dynamics.n_params)
    a = scn.dynamics.aba(x[:nv], x[nv:], tau, pi)
    return ca.Function("state_derivative", [x, tau, pi], [ca.vertcat(x[nv:], a)], ["x", "tau", "pi"], ["xdot"])


def _state_bounds(scn: Scenario) -> tuple[np.ndarray, np.ndarray]:
    """Bounds on ``x = (q, v)`` from the model's joint and velocity limits (as configured), ``(2 nv,)`` each."""
    model = scn.robot.model
    nv = scn.nv
    lo, hi = np.full(2 * nv, -np.inf), np.full(2 * nv, np.inf)
    if scn.config.constraints.joint_limits:
        ql, qu = np.asarray(model.lowerPositionLimit, dtype=float), np.asarray(model.upperPositionLimit, dtype=float)
        keep = np.isfinite(ql) & np.isfinite(qu) & (ql < qu)
        lo[:nv][keep], hi[:nv][keep] = ql[keep], qu[keep]
    if scn.config.constraints.velocity_limits:
        vmax = np.asarray(model.velocityLimit, dtype=float)
        keep = np.isfinite(vmax) & (vmax > 0)
        lo[nv:][keep], hi[nv:][keep] = -vmax[keep], vmax[keep]
    return lo, hi


def _trajectory_points(scn: Scenario) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Parameter values, dynamic parameters and projector of the NLP's state trajectories."""
    if scn.uncertain:
        assert scn.gpc is not None
        coll = scn.gpc.collocation
        return np.asarray(coll.physical_points, dtype=float), np.asarray(scn.gpc.pi_points, dtype=float), np.asarray(coll.projector)
    return scn.inertia.nominal[None, :], scn.pi_nominal[None, :], np.ones((1, 1))


def _guess_path(scn: Scenario, s: np.ndarray, t_f: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Minimum-jerk joint-space line plus ``offset * sin(pi s)^2``: q, v, a at ``s`` (as the inverse guess)."""
    dq = scn.qf - scn.q0
    off = np.asarray(scn.config.solver.initial_guess.offset or np.zeros(scn.nv), dtype=float)
    q = scn.q0 + np.outer(10 * s**3 - 15 * s**4 + 6 * s**5, dq) + np.outer(np.sin(np.pi * s) ** 2, off)
    v = (np.outer(30 * s**2 - 60 * s**3 + 30 * s**4, dq) + np.outer(np.pi * np.sin(2 * np.pi * s), off)) / t_f
    a = (np.outer(60 * s - 180 * s**2 + 120 * s**3, dq) + np.outer(2 * np.pi**2 * np.cos(2 * np.pi * s), off)) / t_f**2
    return q, v, a


def guess_torques(scn: Scenario, t_f: float) -> np.ndarray:
    """Control points ``(n_ctrl, nv)`` of the initial torque guess.

    The nominal robot's inverse-dynamics torques (``pin.rnea``) along the minimum-jerk
    path of the inverse formulation's guess (with ``solver.initial_guess.offset``),
    fitted by least squares and clipped to the torque bounds: with the states
    integrated from these torques the start is dynamically consistent and within
    the bounds, and only the terminal conditions (and geometry) are violated.
    """
    s = np.linspace(0.0, 1.0, max(201, 10 * scn.spline.n_ctrl))
    q, v, a = _guess_path(scn, s, t_f)
    tau = rnea_trajectory(scn.inertia.model_at(scn.inertia.nominal), q, v, a)
    P = np.linalg.lstsq(scn.spline.basis(s), tau, rcond=None)[0]
    # Control points within the torque bounds keep the whole spline within them (convex hull).
    return np.clip(P, scn.tau_lower, scn.tau_upper)


def _guess_states(scn: Scenario, plan: Plan, thetas: np.ndarray, t_fine: np.ndarray) -> np.ndarray:
    """States ``(n_cp, 2N - 1, nx)`` at nodes and midpoints: every point's robot driven by the guess torques.

    A dynamically consistent start (only the terminal conditions are violated). If a
    replay fails, that point starts on the guess path instead.
    """
    out = []
    for theta in thetas:
        try:
            r = replay_forward(scn.inertia.model_at(theta), plan, scn.q0, scn.v0, t_fine, rtol=1e-8, atol=1e-8)
            x = np.hstack([r.q, r.v])
            if not np.all(np.isfinite(x)):
                raise ChaosplanError("non-finite state")
        except ChaosplanError:
            q, v, _ = _guess_path(scn, t_fine / plan.t_f, plan.t_f)
            x = np.hstack([q, v])
        out.append(x)
    return np.stack(out)


def _distance_residual(scn: Scenario, n_cols: int) -> tuple[ca.Function, ca.Function]:
    """MX functions of ``z = (vec Q, vec D)``: the residual ``vec(d(Q) - D)`` and its curvature.

    The residual ties distance variables ``D`` ``(n_pairs, n_cols)`` to the
    configurations ``Q`` ``(nq, n_cols)`` (one per column). It is linear in ``D``, so
    its multiplier-weighted Hessian over ``z`` is the distances' one in the ``Q``
    block (:meth:`~chaosplan.collision.SignedDistance.lagrangian_hessian_function`)
    and zero elsewhere.
    """
    dist = scn.distance
    assert dist is not None
    nq, n_pairs = scn.robot.model.nq, dist.n_pairs
    fn, hess = dist.casadi_function(n_cols), dist.lagrangian_hessian_function(n_cols)
    n_q, n_d = nq * n_cols, n_pairs * n_cols
    z = ca.MX.sym("z", n_q + n_d)
    lam = ca.MX.sym("lam", n_d)
    Q = ca.reshape(z[:n_q], nq, n_cols)
    r = fn(Q) - ca.reshape(z[n_q:], n_pairs, n_cols)
    H = ca.diagcat(hess(Q, ca.reshape(lam, n_pairs, n_cols)), ca.MX(n_d, n_d))
    return (
        ca.Function("distance_residual", [z], [ca.reshape(r, -1, 1)], ["z"], ["r"]),
        ca.Function("distance_residual_hess", [z, lam], [H], ["z", "lam"], ["hess_lam_r_z"]),
    )


def _selection(arg: ca.SX, x: ca.SX) -> list[int] | None:
    """Indices ``idx`` with ``arg == x[idx]`` if ``arg`` is a plain selection of decision variables, else None."""
    J = ca.Function("selection", [x], [ca.jacobian(arg, x)])(np.zeros(x.numel()))
    rows, cols = J.sparsity().get_triplet()
    vals = np.asarray(J.nonzeros(), dtype=float)
    n = int(arg.numel())
    if len(rows) != n or sorted(rows) != list(range(n)) or not np.all(vals == 1.0):
        return None
    idx = [c for _, c in sorted(zip(rows, cols))]
    probe = np.random.default_rng(0).standard_normal(x.numel())
    if not np.array_equal(np.asarray(ca.Function("arg", [x], [arg])(probe)).reshape(-1, order="F"), probe[idx]):
        return None
    return idx


class _SXDerivativesProblem(Problem):
    """A :class:`~chaosplan.nlp.Problem` whose derivatives are assembled in SX before IPOPT sees them.

    With numeric callbacks (coal distances) the base class wraps the SX part into one
    function called from an MX graph, and CasADi then derives the exact Hessian
    through that graph: for the forward NLP (thousands of states) building the solver
    took 40 s and more. Here every callback takes a plain selection of decision
    variables (auxiliary variables tied to expressions by SX equality constraints),
    so the Hessian of the Lagrangian is the SX Hessian of the SX part plus, for every
    callback that has one (:attr:`~chaosplan.nlp.ExternalConstraint.hessian`), its
    multiplier-weighted curvature placed at its variables: ``hess_lag``, ``grad_f`` and
    ``jac_g`` are built directly (the callbacks' Jacobians by MX, placed at their
    variables' columns). Without the distances' curvature (coal gives gradients only)
    IPOPT's Newton steps ignored how the distance bends, and the forward problems with
    an obstacle near the family's motion ended in restoration failures.
    """

    def __init__(self, builder: NLPBuilder) -> None:
        super().__init__(builder)
        self._options: dict[str, Any] = {}
        if not builder.external:
            return
        x = self._x_sx
        n_x = int(x.numel())
        f = sum((w * e for _, w, e in self.objective_terms), ca.SX(0))
        g_sx = ca.vertcat(*[c.expr for c in builder.constraints]) if builder.constraints else ca.SX(0, 1)
        n_sx = int(g_sx.numel())
        p = ca.SX.sym("p", 0)
        lam_f, lam_g = ca.SX.sym("lam_f"), ca.SX.sym("lam_g", self.n_g)
        lagrangian = lam_f * f + ca.dot(lam_g[:n_sx], g_sx)
        hess = ca.triu(ca.hessian(lagrangian, x)[0])
        hess_sx = ca.Function("nlp_hess_sx", [x, lam_f, lam_g], [hess])
        self._options["grad_f"] = ca.Function("nlp_grad_f", [x, p], [f, ca.gradient(f, x)], ["x", "p"], ["f", "grad_f_x"])
        core = ca.Function("nlp_sx", [x], [f, g_sx, ca.jacobian(g_sx, x)], ["x"], ["f", "g", "jac_g_x"])
        xm, pm = ca.MX.sym("x", n_x), ca.MX.sym("p", 0)
        lam_fm, lam_gm = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", self.n_g)
        f_m, g_m, J_m = core(xm)
        hess_m = hess_sx(xm, lam_fm, lam_gm)
        g_ext, J_ext = [], []
        row = n_sx
        for c in builder.external:
            idx = _selection(c.arg, x)
            if idx is None:  # pragma: no cover - build_forward only passes variables
                raise ChaosplanError(f"external constraint {c.name!r}: its argument must be a selection of decision variables")
            shape = c.arg.shape
            e = ca.reshape(c.fn(ca.reshape(xm[idx], shape[0], shape[1])), -1, 1)
            g_ext.append(e)
            J_ext.append(ca.jacobian(e, xm))
            if c.hessian is not None:
                out = c.fn.size_out(0)
                lam_c = ca.reshape(lam_gm[row : row + c.size], out[0], out[1])
                H_c = c.hessian(ca.reshape(xm[idx], shape[0], shape[1]), lam_c)  # over vec(arg)
                S = ca.DM(ca.Sparsity.triplet(len(idx), n_x, list(range(len(idx))), list(idx)), 1.0)  # x[idx] = S x
                hess_m = hess_m + ca.triu(ca.mtimes([S.T, H_c, S]))
            row += c.size
        self._options["hess_lag"] = ca.Function(
            "nlp_hess_l", [xm, pm, lam_fm, lam_gm], [hess_m], ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"]
        )
        g_all = ca.vertcat(g_m, *g_ext)
        self._options["jac_g"] = ca.Function("nlp_jac_g", [xm, pm], [g_all, ca.vertcat(J_m, *J_ext)], ["x", "p"], ["g", "jac_g_x"])
        self.nlp = {"x": xm, "f": f_m, "g": g_all}

    def solve(self, **kwargs: Any) -> Solution:  # type: ignore[override]
        extra = {**self._options, **(kwargs.pop("extra_options", None) or {})}
        return super().solve(extra_options=extra, **kwargs)


# --------------------------------------------------------------------------- the NLP


def build_forward(scn: Scenario, tau_guess: np.ndarray | None = None) -> ForwardNLP:
    r"""Build the NLP of Eq. (17) (``mode: deterministic``) or Eq. (43) (``mode: uncertain``).

    Decision variables: the torque control points ``P`` ``(n_ctrl, nv)``, every
    point's states at the nodes ``x`` ``(2 nv, n_cp N)`` and midpoints ``x_mid``
    ``(2 nv, n_cp (N - 1))`` (point ``k`` in columns ``k N .. k N + N - 1``), the
    epigraph variables of the standard deviations in constraints, and ``t_f`` when free.

    Args:
        scn: The validated run (``formulation: forward``).
        tau_guess: Control points ``(n_ctrl, nv)`` [N m] of the initial torque guess
            (e.g. the plan of an easier problem); default :func:`guess_torques`. The
            states start as every point's robot driven by these torques.

    Raises:
        ConfigError: An objective term or option that does not fit the run.
    """
    cfg = scn.config
    if cfg.formulation != "forward":
        raise ConfigError("formulation", f"build_forward needs formulation 'forward', got {cfg.formulation!r}")
    nv, nx = scn.nv, 2 * scn.nv
    s = np.asarray(scn.s_nodes, dtype=float)
    N = len(s)
    if not np.allclose(np.diff(s), 1.0 / (N - 1), rtol=0, atol=1e-12):
        raise ConfigError("trajectory.n_nodes", "Hermite-Simpson here needs uniform nodes")
    s_mid = 0.5 * (s[:-1] + s[1:])
    M = N - 1  # constrained nodes 1 .. N-1
    sp = scn.spline
    terms = cfg.objective.terms
    if "time" in terms and not scn.free_time:
        raise ConfigError("objective.terms.time", "a time objective needs a free final time (task.t_f: {free: true, ...})")
    thetas, pis, proj = _trajectory_points(scn)
    n_cp, n_b = pis.shape[0], proj.shape[0]
    alpha = float(cfg.constraints.alpha)
    term = cfg.terminal
    uncertain = n_cp > 1

    b = NLPBuilder()
    guesses: dict[str, np.ndarray] = {}
    t_f0 = scn.t_f_initial
    if scn.free_time:
        tf_cfg = cfg.task.t_f
        t_f = b.variable("t_f", (1, 1), lb=tf_cfg.lower, ub=tf_cfg.upper, x0=tf_cfg.initial)
        guesses["t_f"] = np.array([[t_f0]])
    else:
        t_f = ca.SX(t_f0)

    # Initial guess: inverse-dynamics torques of the guess path, integrated for every point.
    P0 = guess_torques(scn, t_f0) if tau_guess is None else np.asarray(tau_guess, dtype=float).reshape(sp.n_ctrl, nv)
    t_fine = np.linspace(0.0, t_f0, 2 * N - 1)  # nodes (even indices) and midpoints (odd)
    X_fine = _guess_states(scn, Plan.from_scenario(scn, "forward", "tau", P0, t_f0), thetas, t_fine)  # (n_cp, 2N-1, nx)
    X_fine = np.clip(X_fine, *_state_bounds(scn))
    X0 = X_fine[:, 0::2].transpose(2, 0, 1).reshape(nx, n_cp * N)
    Xm0 = X_fine[:, 1::2].transpose(2, 0, 1).reshape(nx, n_cp * M)

    P = b.variable("P", (sp.n_ctrl, nv), x0=P0)
    lo_x, hi_x = _state_bounds(scn)
    x_start = np.concatenate([scn.q0, scn.v0])
    lbX, ubX = np.tile(lo_x[:, None], (1, n_cp * N)), np.tile(hi_x[:, None], (1, n_cp * N))
    lbX[:, 0::N] = ubX[:, 0::N] = x_start[:, None]  # x_k(0) = (q0, v0) for every point
    X0[:, 0::N] = x_start[:, None]
    X = b.variable("x", (nx, n_cp * N), lb=lbX, ub=ubX, x0=X0)
    Xm = b.variable("x_mid", (nx, n_cp * M), lb=np.tile(lo_x[:, None], (1, n_cp * M)), ub=np.tile(hi_x[:, None], (1, n_cp * M)), x0=Xm0)
    guesses.update(P=P0, x=X0, x_mid=Xm0)

    def at_guess(expr: ca.SX) -> np.ndarray:
        syms = [v.sym for v in b.variables if v.name in guesses]
        vals = [guesses[v.name] for v in b.variables if v.name in guesses]
        return np.asarray(ca.Function("at_guess", syms, [expr])(*vals))

    def sigma_variable(name: str, var: ca.SX) -> ca.SX:
        """Epigraph variable s >= 0, s^2 >= var, started at sqrt(var) of the guess."""
        start = np.sqrt(np.maximum(at_guess(var), 0.0)) + 1e-3
        sym = b.variable(name, var.shape, lb=0.0, x0=start)
        guesses[name] = start
        b.constrain(f"{name}:epigraph", sym**2 - var, lb=0.0)
        return sym

    # Torques at the nodes and midpoints.
    Tn = ca.mtimes(sp.basis_casadi(s, 0), P)  # (N, nv) [N m]
    Tm = ca.mtimes(sp.basis_casadi(s_mid, 0), P)  # (N-1, nv)

    # Hermite-Simpson, separated form, for every collocation point.
    h = t_f / (N - 1)
    f = _state_derivative(scn)
    fN, fM = f.map(N), f.map(M)
    Xk = [X[:, k * N : (k + 1) * N] for k in range(n_cp)]  # (nx, N) each
    Xmk = [Xm[:, k * M : (k + 1) * M] for k in range(n_cp)]  # (nx, N-1) each
    mid_def, simpson_def = [], []
    for k in range(n_cp):
        pk = ca.DM(pis[k])
        F = fN(Xk[k], Tn.T, pk)  # (nx, N)
        Fm = fM(Xmk[k], Tm.T, pk)  # (nx, N-1)
        mid_def.append(Xmk[k] - 0.5 * (Xk[k][:, :-1] + Xk[k][:, 1:]) - h / 8 * (F[:, :-1] - F[:, 1:]))
        simpson_def.append(Xk[k][:, 1:] - Xk[k][:, :-1] - h / 6 * (F[:, :-1] + 4 * Fm + F[:, 1:]))
    b.constrain("dynamics_midpoint", ca.horzcat(*mid_def), 0.0, 0.0)
    b.constrain("dynamics_simpson", ca.horzcat(*simpson_def), 0.0, 0.0)

    def mean_var(mats: list[ca.SX]) -> tuple[ca.SX, ca.SX]:
        """gPC mean and variance (Eq. 41) of per-point values of equal shape."""
        C = [sum(float(proj[j, k]) * mats[k] for k in range(n_cp)) for j in range(n_b)]
        var = sum((c**2 for c in C[1:]), ca.SX.zeros(*mats[0].shape))
        return C[0], var

    # Torque bounds on the deterministic input: on the control points, hence everywhere (convex hull).
    b.constrain(
        "torque",
        P,
        lb=_fortran(np.tile(scn.tau_lower, (sp.n_ctrl, 1))),
        ub=_fortran(np.tile(scn.tau_upper, (sp.n_ctrl, 1))),
    )

    # Terminal conditions (Eq. 43-45, 56).
    xT = [Xk[k][:, N - 1] for k in range(n_cp)]
    x_goal = np.concatenate([scn.qf, scn.vf])
    if term.hard_mean:
        b.constrain("terminal_mean", mean_var(xT)[0] - ca.DM(x_goal), 0.0, 0.0)
    if term.error == "q":
        err = [x[:nv] - ca.DM(scn.qf) for x in xT]
    elif term.error == "q_qdot":
        err = [x - ca.DM(x_goal) for x in xT]
    else:
        fk = scn.dynamics.frame_placement(str(term.frame))
        target = np.asarray(fk(scn.qf)[0]).reshape(-1)
        err = [fk(x[:nv])[0] - ca.DM(target) for x in xT]
    e_mean, e_var = mean_var(err)
    if "terminal_error" in terms:  # J_S1, Eq. (44), squared
        b.minimize("terminal_error", ca.sumsqr(e_mean), terms["terminal_error"])
    if "terminal_variance" in terms:  # J_S2, Eq. (45)
        b.minimize("terminal_variance", ca.sum1(e_var), terms["terminal_variance"])
    if term.variance_max is not None and uncertain:  # Eq. (56)
        b.constrain("terminal_variance", ca.sum1(e_var), ub=float(term.variance_max))

    # Half-spaces on mu - alpha sigma of n . p (Eq. 46, 48, 54), nodes 1 .. N-1.
    Qk = [Xk[k][:nv, 1:] for k in range(n_cp)]  # (nv, M) each
    Q_all = ca.horzcat(*Qk)  # (nv, n_cp M)
    for i, hs in enumerate(cfg.constraints.half_spaces):
        normal = np.asarray(hs.normal, dtype=float) / np.linalg.norm(hs.normal)
        for frame in hs.frames:
            p = scn.dynamics.frame_placement(frame).map(n_cp * M)(Q_all)[0]  # (3, n_cp M)
            y = ca.mtimes(ca.DM(normal[None, :]), p) - float(hs.offset)  # (1, n_cp M)
            mu, var = mean_var([y[:, k * M : (k + 1) * M] for k in range(n_cp)])
            name = f"half_space[{i}]:{frame}"
            if uncertain and alpha > 0:
                mu = mu - alpha * sigma_variable(f"sigma_half_space_{i}_{frame}", var)
            b.constrain(name, mu, lb=0.0)

    # Collision (Eq. 49). Every coal callback takes decision variables only (see _SXDerivativesProblem).
    if scn.distance is not None:
        margin = float(cfg.constraints.collision.margin)
        form = cfg.constraints.collision.form
        if not uncertain:
            b.constrain_external("collision", scn.distance.casadi_function(M), Qk[0], lb=margin, hessian=scn.distance.lagrangian_hessian_function(M))
        elif form == "configuration" or alpha == 0.0:
            mu_q, var_q = mean_var(Qk)
            sig_q = ca.sqrt(var_q + SIGMA_EPS**2)
            Q_pm = ca.horzcat(mu_q + alpha * sig_q, mu_q - alpha * sig_q) if alpha > 0 else mu_q  # (nv, 2M): plus, then minus
            start = at_guess(Q_pm)
            Y = b.variable("q_collision", Q_pm.shape, x0=start)
            guesses["q_collision"] = start
            b.constrain("q_collision:definition", Y - Q_pm, 0.0, 0.0)
            n_cols = int(Y.shape[1])
            b.constrain_external(
                "collision", scn.distance.casadi_function(n_cols), Y, lb=margin, hessian=scn.distance.lagrangian_hessian_function(n_cols)
            )
        else:
            n_pairs = scn.distance.n_pairs
            D0 = np.stack([scn.distance.distances(X0[:nv, k * N + 1 + m]) for k in range(n_cp) for m in range(M)]).T  # (n_pairs, n_cp M)
            D = b.variable("distance", (n_pairs, n_cp * M), x0=D0)
            guesses["distance"] = D0
            z = ca.vertcat(ca.reshape(Q_all, -1, 1), ca.reshape(D, -1, 1))
            residual, residual_hessian = _distance_residual(scn, n_cp * M)
            b.constrain_external("distance:definition", residual, z, 0.0, 0.0, hessian=residual_hessian)
            mu_d, var_d = mean_var([D[:, k * M : (k + 1) * M] for k in range(n_cp)])  # (n_pairs, M)
            b.constrain("collision", mu_d - alpha * sigma_variable("sigma_distance", var_d), lb=margin)

    # Objectives.
    z_w = np.asarray(cfg.objective.joint_weights if cfg.objective.joint_weights is not None else np.ones(nv), dtype=float)
    if "time" in terms:
        b.minimize("time", t_f, terms["time"])
    if "effort" in terms:  # Eq. (21) = Eq. (51): the input is deterministic
        G = ca.DM(gram_matrix(sp, 0))
        b.minimize("effort", t_f * sum(z_w[i] * ca.bilin(G, P[:, i], P[:, i]) for i in range(nv)), terms["effort"])
    if "jerk" in terms:  # Eq. (23)
        G1 = ca.DM(gram_matrix(sp, 1))
        b.minimize("jerk", sum(z_w[i] * ca.bilin(G1, P[:, i], P[:, i]) for i in range(nv)) / t_f, terms["jerk"])
    if "power" in terms:  # Eq. (22) / (52): E|tau_i qdot_i| of the surrogate on a Gauss rule
        if uncertain:
            assert scn.gpc is not None
            basis = scn.gpc.collocation.basis
            xi_q, w_q = tensor_quadrature(basis.distributions, cfg.gpc.quadrature_points)
            Psi = basis.evaluate(xi_q)  # (n_q, n_b)
        else:
            Psi, w_q = np.ones((1, 1)), np.ones(1)
        CV = [sum(float(proj[j, k]) * Xk[k][nv:, :] for k in range(n_cp)) for j in range(n_b)]  # (nv, N) each
        e_abs = ca.SX.zeros(nv, N)
        for q_i in range(Psi.shape[0]):
            v_q = sum(float(Psi[q_i, j]) * CV[j] for j in range(n_b))  # qdot at this quadrature point
            prod = Tn.T * v_q
            e_abs += float(w_q[q_i]) * (ca.sqrt(prod**2 + ABS_EPS**2) - ABS_EPS)
        per_node = ca.mtimes(ca.DM(z_w[None, :]), e_abs)  # (1, N)
        b.minimize("power", t_f * ca.dot(ca.DM(scn.w_nodes), per_node.T), terms["power"])

    return ForwardNLP(scn, _SXDerivativesProblem(b), thetas, pis, proj, s_mid)


def solve_forward(nlp: ForwardNLP, progress: TextIO | None = None) -> tuple[Plan, Solution, ForwardStates]:
    """Solve with IPOPT (exact Hessian) and return the torque plan, the solution and the NLP's states.

    Raises:
        PlanningError: IPOPT failed (status, iterations, worst violation).
    """
    s = nlp.scenario.config.solver
    sol = nlp.problem.solve(
        max_iter=s.max_iter,
        tol=s.tol,
        acceptable_tol=s.acceptable_tol,
        print_level=s.print_level,
        linear_solver=s.linear_solver,
        progress=progress,
        extra_options={"ipopt.mu_strategy": s.mu_strategy},
    )
    P, t_f = nlp.control_points(sol.values)
    return Plan.from_scenario(nlp.scenario, "forward", "tau", P, t_f), sol, nlp.states(sol.values)


# --------------------------------------------------------------------------- evaluation


@dataclass
class ForwardEvaluation(Evaluation):
    """A forward plan replayed adaptively (:func:`evaluate_forward`).

    Besides :class:`~chaosplan.evaluation.Evaluation`'s ``arrays``, ``margins`` and
    ``margins_family``:

    Attributes:
        transcription: The measured transcription error (:func:`transcription_error`);
            None when no NLP states were given.
        terminal: Terminal statistics: ``nominal`` (the nominal robot), ``family``
            (gPC over the declared distribution, from the replays; None without one),
            ``nlp`` (what the NLP's own states predict; None without states).
    """

    transcription: dict[str, Any] | None = None
    terminal: dict[str, Any] = field(default_factory=dict)

    def result_fields(self) -> dict[str, Any]:
        """What ``result.json`` should add for a forward plan: ``transcription`` and ``terminal``."""
        return {"transcription": self.transcription, "terminal": self.terminal}


def transcription_error(
    scn: Scenario, plan: Plan, states: ForwardStates, rtol: float = REPLAY_RTOL, atol: float = REPLAY_ATOL
) -> dict[str, Any]:
    """How far the NLP's states are from an adaptive integration of the same torques.

    Every state trajectory of the NLP (one per collocation point) is replayed with
    :func:`chaosplan.integrate.replay_forward` on ``UncertainInertia.model_at(theta)``
    and compared at the nodes and midpoints (:func:`compare_with_replays`).
    """

    def replay(model: pin.Model, t: np.ndarray) -> Any:
        return replay_forward(model, plan, scn.q0, scn.v0, t, rtol=rtol, atol=atol)

    return compare_with_replays(scn, states, replay, {"method": "DOP853", "rtol": rtol, "atol": atol})


def compare_with_replays(
    scn: Scenario, states: ForwardStates, replay: Any, replay_info: dict[str, Any]
) -> dict[str, Any]:
    """The NLP's states against ``replay(model, t) -> (q, v)`` of every collocation point's robot.

    Args:
        scn: The run.
        states: The NLP's states (nodes and midpoints, one trajectory per point).
        replay: An adaptive integration of the plan for one robot (``.q``, ``.v`` at ``t``).
        replay_info: How it integrates, for the report.

    Returns:
        ``max_abs_q_error`` [rad], ``max_abs_qdot_error`` [rad/s], the same per point
        (``per_point_*``), the ``tolerance`` of ``transcription.tolerance``,
        ``within_tolerance``, and the method and replay settings.
    """
    t = np.concatenate([states.t, states.t_mid])
    order = np.argsort(t, kind="stable")
    q_nlp = np.concatenate([states.q, states.q_mid], axis=1)[:, order]
    v_nlp = np.concatenate([states.v, states.v_mid], axis=1)[:, order]
    eq, ev = [], []
    for k, theta in enumerate(states.thetas):
        r = replay(scn.inertia.model_at(theta), t[order])
        eq.append(float(np.max(np.abs(r.q - q_nlp[k]))))
        ev.append(float(np.max(np.abs(r.v - v_nlp[k]))))
    tol = float(scn.config.transcription.tolerance)
    return {
        "method": scn.config.transcription.method,
        "n_nodes": int(states.t.size),
        "n_trajectories": int(states.thetas.shape[0]),
        "max_abs_q_error": max(eq),
        "max_abs_qdot_error": max(ev),
        "per_point_max_abs_q_error": eq,
        "per_point_max_abs_qdot_error": ev,
        "tolerance": tol,
        "within_tolerance": bool(max(eq) <= tol),
        "replay": replay_info,
    }


def report_frame(scn: Scenario) -> str:
    """The frame whose path and terminal std are reported: ``terminal.frame`` or the model's last frame."""
    return scn.config.terminal.frame or scn.robot.model.frames[len(scn.robot.model.frames) - 1].name


def _terminal_stats(scn: Scenario, q: np.ndarray, v: np.ndarray, tip: np.ndarray, projector: np.ndarray) -> dict[str, Any]:
    """gPC statistics of the end state from per-point values ``q, v`` ``(n_cp, nv)``, ``tip`` ``(n_cp, 3)``."""
    term = scn.config.terminal

    def ms(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        c = np.tensordot(projector, x, axes=(1, 0))
        return c[0], np.sqrt(np.sum(c[1:] ** 2, axis=0))

    qm, qs = ms(q)
    vm, vs = ms(v)
    pm, ps = ms(tip)
    if term.error == "q":
        em, es = qm - scn.qf, qs
    elif term.error == "q_qdot":
        em, es = np.concatenate([qm - scn.qf, vm - scn.vf]), np.concatenate([qs, vs])
    else:
        model = scn.robot.model
        target = frame_path(model, model.getFrameId(str(term.frame)), scn.qf[None, :])[0]
        em, es = pm - target, ps
    out = {
        "q_mean": qm,
        "q_std": qs,
        "qdot_mean": vm,
        "qdot_std": vs,
        "frame_mean": pm,
        "frame_std": ps,
        "max_abs_q_mean_error": float(np.max(np.abs(qm - scn.qf))),
        "max_abs_qdot_mean_error": float(np.max(np.abs(vm - scn.vf))),
        "error_mean": em,
        "error_mean_norm": float(np.linalg.norm(em)),
        "error_variance": float(np.sum(es**2)),
    }
    return out


def _distance_margins(scn: Scenario, q_points: np.ndarray, projector: np.ndarray, alpha: float) -> dict[str, float]:
    """Collision margins of the configured form from per-point configurations ``(n_cp, n_t, nq)``."""
    assert scn.distance is not None
    margin = float(scn.config.constraints.collision.margin)
    n_cp, n_t, _ = q_points.shape
    D = np.stack([[scn.distance.distances(q_points[k, i]) for i in range(n_t)] for k in range(n_cp)])  # (n_cp, n_t, n_pairs)
    out = {"min_distance_points": float(np.min(D))}
    if n_cp == 1:
        out["collision"] = float(np.min(D) - margin)
        out["min_distance"] = float(np.min(D))
        return out
    c = np.tensordot(projector, D, axes=(1, 0))
    mu_d, sd_d = c[0], np.sqrt(np.sum(c[1:] ** 2, axis=0))
    cq = np.tensordot(projector, q_points, axes=(1, 0))
    mu_q, sd_q = cq[0], np.sqrt(np.sum(cq[1:] ** 2, axis=0))
    d_conf = np.stack([scn.distance.distances(x) for x in np.concatenate([mu_q + alpha * sd_q, mu_q - alpha * sd_q])])
    out["collision_configuration"] = float(np.min(d_conf) - margin)
    out["collision_distance"] = float(np.min(mu_d - alpha * sd_d) - margin)
    out["collision"] = out[f"collision_{scn.config.constraints.collision.form}"]
    out["min_distance_mean"] = float(np.min(mu_d))
    return out


def _geometric_margins(scn: Scenario, q_points: np.ndarray, v_points: np.ndarray, projector: np.ndarray, alpha: float) -> dict[str, float]:
    """Joint/velocity limits (every point), half-spaces (mu - alpha sigma) and collision on the grid."""
    cfg = scn.config
    model = scn.robot.model
    out: dict[str, float] = {}
    lo, hi = _state_bounds(scn)
    nv = scn.nv
    x = np.concatenate([q_points, v_points], axis=2)
    for name, sl in (("joint_limits", slice(0, nv)), ("velocity_limits", slice(nv, 2 * nv))):
        keep = np.isfinite(lo[sl])
        if keep.any():
            xs = x[:, :, sl][:, :, keep]
            out[name] = float(np.min(np.minimum(xs - lo[sl][keep], hi[sl][keep] - xs)))
    for i, hs in enumerate(cfg.constraints.half_spaces):
        normal = np.asarray(hs.normal, dtype=float) / np.linalg.norm(hs.normal)
        for frame in hs.frames:
            fid = scn.robot.frame_id(frame)
            y = np.stack([frame_path(model, fid, qk) @ normal - float(hs.offset) for qk in q_points])  # (n_cp, n_t)
            c = np.tensordot(projector, y, axes=(1, 0))
            out[f"half_space[{i}]:{frame}"] = float(np.min(c[0] - alpha * np.sqrt(np.sum(c[1:] ** 2, axis=0))))
    if scn.distance is not None:
        out.update(_distance_margins(scn, q_points, projector, alpha))
    return out


def evaluate_forward(scn: Scenario, plan: Plan, states: ForwardStates | None = None, n_grid: int = 401) -> ForwardEvaluation:
    """Replay a forward plan adaptively and measure its statistics, margins and transcription error.

    The nominal robot and (with a declared distribution) every collocation point's
    robot are integrated with :func:`chaosplan.integrate.replay_forward`; the gPC
    statistics come from those replays with the LSCM projector, so nothing here
    trusts the NLP's transcription. ``margins`` are for the robot(s) the plan was made
    for (the family for an uncertain plan, the nominal robot otherwise),
    ``margins_family`` over the declared distribution (None without one).

    ``arrays`` (``trajectories.npz``): ``t`` (n_t,) [s]; ``tau`` (n_t, nv) [N m], also
    as ``tau_mean``/``tau_nominal`` with ``tau_std`` zeros (the input is
    deterministic); ``q``, ``qdot`` the nominal robot's (n_t, nv); ``q_mean``,
    ``q_std``, ``qdot_mean``, ``qdot_std`` (n_t, nv) over the family (the nominal
    robot's with zero std without one); ``q_points``, ``qdot_points``
    (n_cp, n_t, nv); ``tip_nominal``, ``tip_mean``, ``tip_std`` (n_t, 3) [m] and
    ``tip_points`` (n_cp, n_t, 3) of frame ``tip_frame``; ``theta_points``
    (n_cp, n_params); and with ``states`` the NLP's own ``nlp_*`` arrays.
    """
    cfg = scn.config
    model = scn.robot.model
    nv = model.nv
    alpha = float(cfg.constraints.alpha)
    t = np.linspace(0.0, plan.t_f, n_grid)
    tau = plan.evaluate(t)  # (n_t, nv)
    frame = report_frame(scn)
    fid = scn.robot.frame_id(frame)

    nominal = replay_forward(scn.inertia.model_at(scn.inertia.nominal), plan, scn.q0, scn.v0, t, REPLAY_RTOL, REPLAY_ATOL)
    tip_nominal = frame_path(model, fid, nominal.q)
    if scn.gpc is not None:
        coll = scn.gpc.collocation
        thetas = np.asarray(coll.physical_points)
        projector = np.asarray(coll.projector)
        reps = [replay_forward(scn.inertia.model_at(th), plan, scn.q0, scn.v0, t, REPLAY_RTOL, REPLAY_ATOL) for th in thetas]
        q_points = np.stack([r.q for r in reps])  # (n_cp, n_t, nv)
        v_points = np.stack([r.v for r in reps])
        tip_points = np.stack([frame_path(model, fid, r.q) for r in reps])  # (n_cp, n_t, 3)

        def ms(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            c = np.tensordot(projector, x, axes=(1, 0))
            return c[0], np.sqrt(np.sum(c[1:] ** 2, axis=0))

        (q_mean, q_std), (v_mean, v_std), (tip_mean, tip_std) = ms(q_points), ms(v_points), ms(tip_points)
    else:
        thetas = np.zeros((0, 0))
        projector = np.ones((1, 1))
        q_points, v_points, tip_points = (np.zeros((0, n_grid, d)) for d in (nv, nv, 3))
        q_mean, v_mean, tip_mean = nominal.q, nominal.v, tip_nominal
        q_std, v_std, tip_std = np.zeros_like(nominal.q), np.zeros_like(nominal.v), np.zeros_like(tip_nominal)

    arrays: dict[str, Any] = {
        "t": t,
        "tau": tau,
        "tau_mean": tau,
        "tau_std": np.zeros_like(tau),
        "tau_nominal": tau,
        "tau_points": np.zeros((0, n_grid, nv)),
        "q": nominal.q,
        "qdot": nominal.v,
        "q_mean": q_mean,
        "q_std": q_std,
        "qdot_mean": v_mean,
        "qdot_std": v_std,
        "q_points": q_points,
        "qdot_points": v_points,
        "tip_frame": np.array(frame),
        "tip_nominal": tip_nominal,
        "tip_mean": tip_mean,
        "tip_std": tip_std,
        "tip_points": tip_points,
        "theta_points": thetas,
        **label_arrays(scn, plan),
        "formulation": np.array("forward"),
    }
    if states is not None:
        arrays.update(states.arrays())

    torque = {
        "torque_upper": float(np.min(scn.tau_upper - tau)),
        "torque_lower": float(np.min(tau - scn.tau_lower)),
    }
    bound = cfg.terminal.variance_max
    terminal: dict[str, Any] = {
        "error": cfg.terminal.error,
        "frame": frame,
        "variance_max": bound,
        "nominal": _terminal_stats(scn, nominal.q[-1:], nominal.v[-1:], tip_nominal[-1:], np.ones((1, 1))),
        "family": None,
        "nlp": None,
    }
    nominal_margins = {**torque, **_geometric_margins(scn, nominal.q[None], nominal.v[None], np.ones((1, 1)), alpha)}
    family = None
    if scn.gpc is not None:
        terminal["family"] = _terminal_stats(scn, q_points[:, -1], v_points[:, -1], tip_points[:, -1], projector)
        family = {**torque, **_geometric_margins(scn, q_points, v_points, projector, alpha)}
        if bound is not None:
            family["terminal_variance"] = float(bound) - terminal["family"]["error_variance"]
    transcription = None
    if states is not None:
        tip_nlp = np.stack([frame_path(model, fid, qk[-1:])[0] for qk in states.q])
        terminal["nlp"] = _terminal_stats(scn, states.q[:, -1], states.v[:, -1], tip_nlp, states.projector)
        transcription = transcription_error(scn, plan, states)
    if scn.uncertain:
        assert family is not None
        margins = family
    else:
        margins = nominal_margins
    return ForwardEvaluation(arrays=arrays, margins=margins, margins_family=family, transcription=transcription, terminal=terminal)
