r"""Inverse-dynamics planning: deterministic (Eq. 18) and uncertain (Eq. 50).

The joint trajectory is a clamped B-spline (deterministic, Eq. 4) whose end
control points impose the hard initial and terminal conditions (Eq. 19). At every
time node the torques follow from RNEA, one set per collocation point (Eq. 35),
and their gPC coefficients from the LSCM projector (Eq. 42).

RNEA is linear in the dynamic parameters, :math:`\tau = Y(q, \dot q, \ddot q)\,\pi
+ \mathrm{armature} \odot \ddot q`. With inertial uncertainty the configuration is
deterministic, so one regressor ``Y`` per node serves every collocation point, and
the torque coefficients are :math:`c_j = Y\,\hat\pi_j` with
:math:`\hat\pi = A^\# \Pi` the gPC coefficients of the parameters, computed once.
The uncertain problem then costs ``n_b`` (not ``n_cp``) products with ``Y`` per
node (``gpc.dynamics_form: regressor``, the default). ``per_sample`` evaluates RNEA
at every collocation point instead, for comparison.

Statistics of the torques (orthonormal basis): :math:`\mu = c_0`,
:math:`\sigma^2 = \sum_{j \ge 1} c_j^2`. (Eq. 48 as printed omits the square on
the coefficients; this is the variance of the expansion.)
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TextIO

import casadi as ca
import numpy as np

from chaosplan.errors import ConfigError
from chaosplan.nlp import NLPBuilder, Problem, Solution
from chaosplan.pce import tensor_quadrature
from chaosplan.plan import Plan
from chaosplan.scenario import Scenario

#: Smoothing of |x| as sqrt(x^2 + eps^2) - eps in the power objective [N m rad/s].
ABS_EPS = 1e-3


@dataclass
class InverseNLP:
    """The built inverse-dynamics NLP and how to read its solution.

    Attributes:
        scenario: The validated run.
        problem: The NLP (inspect ``problem.n_x``, ``problem.n_g``, ``problem.group_slices``).
        n_head: Fixed control points at the start (end conditions).
        n_tail: Fixed control points at the end.
    """

    scenario: Scenario
    problem: Problem
    n_head: int
    n_tail: int

    def control_points(self, values: dict[str, np.ndarray]) -> tuple[np.ndarray, float]:
        """The full control points (n_ctrl, nv) and t_f [s] of a solution."""
        scn = self.scenario
        t_f = float(values["t_f"].reshape(-1)[0]) if "t_f" in values else scn.t_f_initial
        head, tail = _end_points(scn, t_f)
        return np.vstack([np.asarray(head, dtype=float), values["P"], np.asarray(tail, dtype=float)]), t_f


def _end_points(scn: Scenario, t_f: object) -> tuple[object, object]:
    zero = 0.0 if scn.config.trajectory.zero_end_acceleration else None
    ends = scn.spline.end_control_points(scn.q0, scn.v0, scn.qf, scn.vf, t_f, a0=zero, af=zero)
    return ends.head, ends.tail


def torque_coefficient_function(scn: Scenario, pi_coeffs: np.ndarray) -> ca.Function:
    """``tau_coeffs(q, v, a) -> C`` (nv, n_b): gPC coefficients of the torques at one node.

    Args:
        pi_coeffs: gPC coefficients of the dynamic parameters, (n_b, n_pi); one row
            for a deterministic robot.
    """
    dyn = scn.dynamics
    nv = scn.nv
    q, v, a = ca.SX.sym("q", nv), ca.SX.sym("v", nv), ca.SX.sym("a", nv)
    armature = np.asarray(scn.robot.model.armature, dtype=float)
    form = scn.config.gpc.dynamics_form
    if form == "regressor" or pi_coeffs.shape[0] == 1:
        Y = dyn.regressor(q, v, a)  # (nv, n_pi)
        C = ca.mtimes(Y, ca.sparsify(ca.DM(pi_coeffs.T)))  # (nv, n_b)
    else:  # per_sample: RNEA at every collocation point, then the projector (Eq. 42)
        assert scn.gpc is not None
        T = ca.horzcat(*[dyn.rnea(q, v, a, ca.DM(pi)) - armature * a for pi in scn.gpc.pi_points])  # (nv, n_cp)
        C = ca.mtimes(T, ca.DM(scn.gpc.collocation.projector.T))
    C[:, 0] = C[:, 0] + armature * a
    return ca.Function("tau_coeffs", [q, v, a], [C], ["q", "v", "a"], ["C"])


def _guess(scn: Scenario, t_f: float, n_head: int, n_tail: int) -> np.ndarray:
    """Free control points of the initial guess.

    The minimum-jerk path along the straight joint-space line (zero end velocity and
    acceleration, so the guess asks for moderate torques) plus ``offset * sin(pi s)^2``.
    """
    s = scn.s_nodes
    offset = scn.config.solver.initial_guess.offset
    q_guess = scn.q0 + np.outer(10 * s**3 - 15 * s**4 + 6 * s**5, scn.qf - scn.q0)
    if offset is not None:
        q_guess = q_guess + np.outer(np.sin(np.pi * s) ** 2, np.asarray(offset, dtype=float))
    head, tail = (np.asarray(x, dtype=float) for x in _end_points(scn, t_f))
    B = scn.spline.basis(s)
    n_free = scn.spline.n_ctrl - n_head - n_tail
    rhs = q_guess - B[:, :n_head] @ head - B[:, n_head + n_free :] @ tail
    return np.linalg.lstsq(B[:, n_head : n_head + n_free], rhs, rcond=None)[0]


def build_inverse(scn: Scenario) -> InverseNLP:
    r"""Build the NLP of Eq. (18) (``mode: deterministic``) or Eq. (50) (``mode: uncertain``).

    Decision variables: the free control points ``P`` and, for a free final
    time, ``t_f``. Constraints at every node: torque bounds (on
    :math:`\mu \pm \alpha\sigma`, Eq. 48/54, when uncertain), joint position and
    velocity limits, half-spaces on frame positions (the wall), signed distance
    to the obstacles.
    """
    cfg = scn.config
    if cfg.formulation != "inverse":
        raise ConfigError("formulation", f"build_inverse got a {cfg.formulation!r} config")
    nv, N = scn.nv, len(scn.s_nodes)
    sp = scn.spline
    model = scn.robot.model
    zero_acc = cfg.trajectory.zero_end_acceleration
    n_head = n_tail = 3 if zero_acc else 2
    n_free = sp.n_ctrl - n_head - n_tail
    terms = cfg.objective.terms
    if "time" in terms and not scn.free_time:
        raise ConfigError("objective.terms.time", "a time objective needs a free final time (task.t_f: {free: true, ...})")
    if "jerk" in terms and sp.degree < 3:
        raise ConfigError("objective.terms.jerk", "the jerk objective needs a spline of degree >= 3")

    b = NLPBuilder()
    if scn.free_time:
        tf_cfg = cfg.task.t_f
        t_f = b.variable("t_f", (1, 1), lb=tf_cfg.lower, ub=tf_cfg.upper, x0=tf_cfg.initial)
    else:
        t_f = ca.SX(scn.t_f_initial)
    Pf = b.variable("P", (n_free, nv), x0=_guess(scn, scn.t_f_initial, n_head, n_tail))
    head, tail = _end_points(scn, t_f)
    P = ca.vertcat(ca.SX(head), Pf, ca.SX(tail))  # (n_ctrl, nv)

    Q = ca.mtimes(sp.basis_casadi(scn.s_nodes, 0), P)  # (N, nv)
    V = ca.mtimes(sp.basis_casadi(scn.s_nodes, 1), P) / t_f
    A = ca.mtimes(sp.basis_casadi(scn.s_nodes, 2), P) / t_f**2

    pi_coeffs = scn.planning_pi_coeffs()
    n_b = pi_coeffs.shape[0]
    coeff_fn = torque_coefficient_function(scn, pi_coeffs)
    C_all = coeff_fn.map(N)(Q.T, V.T, A.T)  # (nv, N * n_b): node n is columns n*n_b .. n*n_b + n_b - 1
    mu = ca.horzcat(*[C_all[:, n * n_b] for n in range(N)])  # (nv, N)
    alpha = float(cfg.constraints.alpha)

    lb_tau = np.tile(scn.tau_lower[:, None], (1, N))
    ub_tau = np.tile(scn.tau_upper[:, None], (1, N))
    if n_b > 1:
        # mu +/- alpha sigma within bounds, with sigma an epigraph variable (s >= 0,
        # s^2 >= var) instead of sqrt(var): the square root has unbounded curvature where
        # sigma = 0 (a torque insensitive to the payload at some node) and IPOPT crawled
        # (300-800 iterations on the 2-link case against about 100 with the epigraph).
        # At a solution the active bounds make s = sigma; elsewhere s only over-estimates.
        var = ca.horzcat(*[ca.sum2(C_all[:, n * n_b + 1 : (n + 1) * n_b] ** 2) for n in range(N)])
        sig = b.variable("sigma_tau", (nv, N), lb=0.0, x0=1.0)
        b.constrain("sigma_epigraph", sig**2 - var, lb=0.0)
        b.constrain("torque_upper", mu + alpha * sig, ub=ub_tau)
        b.constrain("torque_lower", mu - alpha * sig, lb=lb_tau)
    else:
        b.constrain("torque", mu, lb=lb_tau, ub=ub_tau)

    if cfg.constraints.joint_limits:
        lo, hi = np.asarray(model.lowerPositionLimit), np.asarray(model.upperPositionLimit)
        keep = [i for i in range(nv) if np.isfinite(lo[i]) and np.isfinite(hi[i]) and lo[i] < hi[i]]
        if keep:
            b.constrain("joint_limits", Q[:, keep], lb=np.tile(lo[keep], (N, 1)), ub=np.tile(hi[keep], (N, 1)))
    if cfg.constraints.velocity_limits:
        vmax = np.asarray(model.velocityLimit)
        keep = [i for i in range(nv) if np.isfinite(vmax[i]) and vmax[i] > 0]
        if keep:
            b.constrain("velocity_limits", V[:, keep], lb=np.tile(-vmax[keep], (N, 1)), ub=np.tile(vmax[keep], (N, 1)))
    for i, hs in enumerate(cfg.constraints.half_spaces):
        normal = np.asarray(hs.normal, dtype=float)
        normal /= np.linalg.norm(normal)
        for frame in hs.frames:
            fk = scn.dynamics.frame_placement(frame).map(N)
            p = fk(Q.T)[0]  # (3, N)
            b.constrain(f"half_space[{i}]:{frame}", ca.mtimes(normal[None, :], p), lb=float(hs.offset))
    if scn.distance is not None:
        dist_fn = scn.distance.casadi_function(N)
        b.constrain_external("collision", dist_fn, Q.T, lb=float(cfg.constraints.collision.margin))

    z = np.asarray(cfg.objective.joint_weights if cfg.objective.joint_weights is not None else np.ones(nv), dtype=float)
    w = ca.DM(scn.w_nodes)
    if "time" in terms:
        b.minimize("time", t_f, terms["time"])
    if "effort" in terms:  # Eq. (21) / (51): E[tau^2] = sum_j c_j^2
        per_node = ca.vertcat(*[ca.sum1(z * ca.sum2(C_all[:, n * n_b : (n + 1) * n_b] ** 2)) for n in range(N)])
        b.minimize("effort", t_f * ca.dot(w, per_node), terms["effort"])
    if "power" in terms:  # Eq. (22) / (52) as the true E|tau_i qdot_i| of the surrogate, by quadrature
        if n_b > 1:
            assert scn.gpc is not None
            basis = scn.gpc.collocation.basis
            xi_q, w_q = tensor_quadrature(basis.distributions, cfg.gpc.quadrature_points)
            Psi = ca.DM(basis.evaluate(xi_q))  # (n_q, n_b)
        else:
            Psi, w_q = ca.DM.ones(1, 1), np.ones(1)
        per_node = []
        for n in range(N):
            tau_q = ca.mtimes(Psi, C_all[:, n * n_b : (n + 1) * n_b].T)  # (n_q, nv): torque at quadrature points
            prod = tau_q * ca.repmat(V[n, :], tau_q.shape[0], 1)
            sabs = ca.sqrt(prod**2 + ABS_EPS**2) - ABS_EPS
            per_node.append(ca.dot(ca.DM(w_q), ca.mtimes(sabs, ca.DM(z))))
        b.minimize("power", t_f * ca.dot(w, ca.vertcat(*per_node)), terms["power"])
    if "jerk" in terms:  # Eq. (23) / (53): E[taudot^2], taudot by the chain rule through RNEA
        J = ca.mtimes(sp.basis_casadi(scn.s_nodes, 3), P) / t_f**3
        qs, vs, as_, js = (ca.SX.sym(n, nv) for n in ("q", "v", "a", "j"))
        Cn = coeff_fn(qs, vs, as_)
        Cdot = ca.reshape(ca.jtimes(ca.reshape(Cn, -1, 1), ca.vertcat(qs, vs, as_), ca.vertcat(vs, as_, js)), nv, n_b)
        rate = ca.Function("tau_coeffs_rate", [qs, vs, as_, js], [ca.sum1(z * ca.sum2(Cdot**2))])
        per_node = rate.map(N)(Q.T, V.T, A.T, J.T)
        b.minimize("jerk", t_f * ca.dot(w, per_node.T), terms["jerk"])

    return InverseNLP(scn, b.build(), n_head, n_tail)


def solve_inverse(nlp: InverseNLP, progress: TextIO | None = None) -> tuple[Plan, Solution]:
    """Solve with IPOPT and return the plan.

    Raises:
        PlanningError: IPOPT failed (status, iterations, worst violation).
    """
    s = nlp.scenario.config.solver
    sol = nlp.problem.solve(
        max_iter=s.max_iter, tol=s.tol, acceptable_tol=s.acceptable_tol, print_level=s.print_level, linear_solver=s.linear_solver, progress=progress
    )
    P, t_f = nlp.control_points(sol.values)
    return Plan.from_scenario(nlp.scenario, "inverse", "q", P, t_f), sol
