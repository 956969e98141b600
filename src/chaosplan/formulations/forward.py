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
:func:`chaosplan.evaluation.transcription_error` integrates the same torques
adaptively (:func:`chaosplan.integrate.replay_forward`) for every collocation point's
robot and reports :math:`\max |q_{NLP} - q_{adaptive}|` against ``transcription.tolerance``.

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
:data:`chaosplan.terms.collision.SIGMA_EPS`.

**Objectives**: ``effort`` :math:`\int_0^{t_f} \sum_i z_i \tau_i^2\,dt` and ``jerk``
:math:`\int_0^{t_f} \sum_i z_i \dot\tau_i^2\,dt` exactly, as quadratic forms with
the spline's Gram matrices (no quadrature error: the torques are deterministic, so
Eq. 51 equals Eq. 21); ``power`` :math:`\int E|\tau_i \dot q_i|` with the expectation
of the surrogate on a Gauss rule and the node quadrature in time; ``time`` for a free
:math:`t_f`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, TextIO

import casadi as ca
import numpy as np

from chaosplan.bspline import joint_line
from chaosplan.dynamics.numeric import rnea_trajectory
from chaosplan.errors import ConfigError
from chaosplan.evaluation import ForwardEvaluation, evaluate_forward
from chaosplan.formulations.base import Formulation, PlanResult, Start, TranscribedNLP, final_time, lazy, solve_starts
from chaosplan.integrate import replay_forward
from chaosplan.nlp import NLPBuilder
from chaosplan.pce.projection import mean_std, symbolic_coefficients
from chaosplan.plan import Plan
from chaosplan.replay import forward_replayer
from chaosplan.scenario import Scenario
from chaosplan.terms import Quantities, TorqueBounds, apply_objective, terminal_errors
from chaosplan.terms.backoff import collision_term, command_bounds, half_spaces, state_bounds
from chaosplan.transcription import HermiteSimpson, TranscribedStates
from chaosplan.uncertainty.effects import start_of

__all__ = [
    "Forward",
    "ForwardNLP",
    "ForwardStates",
    "build_forward",
    "guess_path",
    "guess_torques",
    "noise_commands",
    "solve_forward",
    "state_geometry",
    "state_derivative_function",
]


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
        return mean_std(self.projector, values)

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
class ForwardNLP(TranscribedNLP):
    """The built forward-dynamics NLP and how to read its solution (fields: :class:`TranscribedNLP`)."""

    def control_points(self, values: dict[str, np.ndarray]) -> tuple[np.ndarray, float]:
        """The torque spline's control points ``(n_ctrl, nv)`` [N m] and t_f [s] of a solution."""
        t_f = float(values["t_f"].reshape(-1)[0]) if "t_f" in values else self.scenario.t_f_initial
        return np.asarray(values["P"], dtype=float), t_f

    def states(self, values: dict[str, np.ndarray]) -> ForwardStates:
        """The per-point state trajectories of a solution (or of a start, ``problem.unpack(nlp.start())``)."""
        scn, nv = self.scenario, self.scenario.nv
        _, t_f = self.control_points(values)
        X, Xm = self.transcription.unpack(values["x"], values["x_mid"], self.n_cp)  # (n_cp, N, nx), (n_cp, N-1, nx)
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

    def torques_of(self, plan: Plan) -> np.ndarray:
        """The control points of a forward plan that fits this NLP (a warm start), ``(n_ctrl, nv)`` [N m].

        Raises:
            ConfigError: The plan is not a torque plan of this robot and spline.
        """
        scn = self.scenario
        if plan.quantity != "tau" or plan.joint_names != scn.robot.joint_names:
            raise ConfigError("solver.warm_start", f"a {plan.quantity!r} plan of {plan.joint_names} cannot start a torque plan of {scn.robot.joint_names}")
        P = np.asarray(plan.control_points, dtype=float)
        if P.shape != (scn.spline.n_ctrl, scn.nv) or plan.degree != scn.spline.degree:
            raise ConfigError("solver.warm_start", f"the plan's spline (degree {plan.degree}, {P.shape[0]} control points) differs from trajectory.degree/n_ctrl")
        return P

    def start(self, tau_guess: np.ndarray | None = None) -> np.ndarray:
        """IPOPT's start: the torques ``tau_guess`` ``(n_ctrl, nv)`` (default :func:`guess_torques`) and
        every point's robot driven by them (a dynamically consistent start: only the terminal
        conditions and the geometry are violated); a point whose replay fails starts on the guess path."""
        scn = self.scenario
        t_f0 = scn.t_f_initial
        P0 = guess_torques(scn, t_f0) if tau_guess is None else np.asarray(tau_guess, dtype=float).reshape(scn.spline.n_ctrl, scn.nv)
        plan = Plan.from_scenario(scn, "forward", "tau", P0, t_f0)

        def replay(theta: np.ndarray) -> Any:
            model, effects = scn.inertia.robot_at(theta)
            q0, v0 = start_of(effects, scn.q0, scn.v0)

            def states(t: np.ndarray) -> np.ndarray:
                r = replay_forward(model, plan, q0, v0, t, rtol=1e-8, atol=1e-8, effects=effects)
                return np.clip(np.hstack([r.q, r.v]), scn.state_lower, scn.state_upper)

            return states

        def fallback(t: np.ndarray) -> np.ndarray:
            q, v, _ = guess_path(scn, t / t_f0, t_f0)
            return np.clip(np.hstack([q, v]), scn.state_lower, scn.state_upper)

        X0, Xm0 = self.transcription.guess([replay(th) for th in self.thetas], t_f0, fallback)
        return self.problem.start_vector({"t_f": np.array([[t_f0]]), "P": P0, "x": X0, "x_mid": Xm0})


# --------------------------------------------------------------------------- pieces


def state_derivative_function(scn: Scenario) -> ca.Function:
    """``state_derivative(x, tau, pi) -> xdot`` with ``x = (q, v)`` and ABA (Eq. 13, 34); ``pi`` a point's
    parameters (:attr:`Scenario.point_dynamics`: with the joint effects, ``tau`` is the command)."""
    nv = scn.nv
    x = ca.SX.sym("x", 2 * nv)
    tau = ca.SX.sym("tau", nv)
    pi = ca.SX.sym("pi", scn.point_dynamics.n_params)
    a = scn.point_dynamics.aba(x[:nv], x[nv:], tau, pi)
    return ca.Function("state_derivative", [x, tau, pi], [ca.vertcat(x[nv:], a)], ["x", "tau", "pi"], ["xdot"])


def noise_commands(scn: Scenario, thetas: np.ndarray, pis: np.ndarray, s_sets: list[np.ndarray], act: np.ndarray) -> list[list[Any]]:
    r"""Every point's actuator noise at the normalised times of each of ``s_sets``, ``(n_a, m)``, as the command that
    adds it: :math:`d / k` (the point's gain), so that :math:`k (	au + d / k) + eta = k	au + eta + d`
    (the ABA of :attr:`Scenario.point_dynamics` takes commands); zeros without ``actuator_noise``."""
    out = []
    for s in s_sets:
        D = scn.inertia.disturbances_at(thetas, np.asarray(s) * scn.t_f_initial)
        if D is None:
            out.append([0.0] * thetas.shape[0])
            continue
        layout = scn.inertia.layout
        assert layout is not None
        gains = [layout.blocks(np.asarray(p, dtype=float)[scn.dynamics.n_params :])["gain"][act] for p in pis]
        out.append([ca.DM((Dk[:, act] / g[None, :]).T) for Dk, g in zip(D, gains)])
    return out


def guess_path(scn: Scenario, s: np.ndarray, t_f: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Minimum-jerk joint-space line plus ``offset * sin(pi s)^2``: q, v, a at ``s`` (as the inverse guess)."""
    dq = scn.qf - scn.q0
    offset = scn.guesses[0].offset
    off = np.zeros(scn.nv) if offset is None else offset
    q = joint_line(scn, s, off)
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
    q, v, a = guess_path(scn, s, t_f)
    tau = rnea_trajectory(scn.inertia.model_at(scn.inertia.nominal), q, v, a)
    P = np.linalg.lstsq(scn.spline.basis(s), tau, rcond=None)[0]
    # Control points within the torque bounds keep the whole spline within them (convex hull).
    return np.clip(P, *command_bounds(scn))


# --------------------------------------------------------------------------- the NLP


def build_forward(scn: Scenario, kernels: bool | None = None) -> ForwardNLP:
    r"""Build the NLP of Eq. (17) (``mode: deterministic``) or Eq. (43) (``mode: uncertain``).

    Decision variables: the torque control points ``P`` ``(n_ctrl, nv)``, every
    point's states at the nodes ``x`` ``(2 nv, n_cp N)`` and midpoints ``x_mid``
    ``(2 nv, n_cp (N - 1))`` (:class:`~chaosplan.transcription.HermiteSimpson`), the
    epigraph variables of the standard deviations in constraints, and ``t_f`` when free.
    No start is computed here (:meth:`ForwardNLP.start`). ``kernels`` overrides the formulation's
    choice of per-node kernels (:meth:`Formulation.kernels`; tests).
    """
    nv, nx, sp = scn.nv, 2 * scn.nv, scn.spline
    hs = HermiteSimpson(scn.s_nodes)
    thetas, pis, proj = scn.planning_points
    n_cp = pis.shape[0]

    b = Forward.builder(scn, kernels)
    t_f = final_time(b, scn)
    P = b.variable("P", (sp.n_ctrl, nv))
    st = hs.states(b, nx, n_cp, *state_bounds(scn), scn.planning_starts())

    # Every point's robot driven by the one torque spline, at the nodes and midpoints.
    # (N, nv), (N-1, nv) [N m]; with kernels lifted (NLPBuilder.lift), so every node's ABA depends on its own variables only
    Tn, Tm = (b.lift(name, ca.mtimes(sp.basis_casadi(s, 0), P)) for name, s in (("tau_nodes", hs.s), ("tau_mid", hs.s_mid)))
    f = state_derivative_function(scn)
    Dn, Dm = noise_commands(scn, thetas, pis, [hs.s, hs.s_mid], np.arange(nv))  # every point's actuator noise, as commands
    hs.defects(b, t_f, st, [b.call(f, X, Tn.T + D, ca.DM(pk)) for X, D, pk in zip(st.nodes, Dn, pis)],
               [b.call(f, Xm, Tm.T + D, ca.DM(pk)) for Xm, D, pk in zip(st.mids, Dm, pis)])

    # Torque bounds on the deterministic input: on the control points, hence everywhere (convex hull); with
    # uncertain actuators on the command, so that every robot's motors deliver within the bounds.
    TorqueBounds(*command_bounds(scn), scn.alpha).apply(b, P, joint_axis=1)
    scn.terminal.apply(b, st.ends, np.concatenate([scn.qf, scn.vf]), _terminal_errors(scn, st.ends), proj)
    state_geometry(scn, b, st, proj)
    # Eq. (21)-(23): time, and the effort and jerk exact (the torques are a deterministic spline); Eq. (52): the
    # power E|tau qdot| by quadrature, the velocities uncertain
    qdot = symbolic_coefficients(proj, [X[nv:, :] for X in st.nodes])  # n_b of (nv, N)
    apply_objective(b, Quantities(t_f, scn.joint_weights, scn.w_nodes, Tn.T, qdot, scn.planning_quadrature, torque_spline=(P, sp)),
                    scn.objective_terms)
    return ForwardNLP(scn, b.build(assemble_derivatives=True), thetas, pis, proj, hs)


def _terminal_errors(scn: Scenario, x_end: list[ca.SX]) -> list[ca.SX]:
    """Every point's terminal error ``e_k`` of ``terminal.error`` (every joint is integrated)."""
    term = scn.terminal_error
    fk = scn.dynamics.frame_placement(str(term.frame)) if term.kind == "frame" else None
    return terminal_errors(term.kind, x_end, scn.qf, scn.vf, range(scn.nv), fk)


def state_geometry(scn: Scenario, b: NLPBuilder, st: TranscribedStates, proj: np.ndarray) -> None:
    """Half-spaces and collision on every point's configurations at nodes 1 .. N-1 (node 0 is the fixed start)."""
    nv, n_cp = scn.nv, proj.shape[1]
    Qk = [X[:nv, 1:] for X in st.nodes]  # (nv, N-1) each
    M = int(Qk[0].shape[1])
    Q_all = ca.horzcat(*Qk)  # (nv, n_cp M)
    for h in half_spaces(scn):
        for frame in h.frames:
            p = scn.dynamics.frame_placement(frame).map(n_cp * M)(Q_all)[0]  # (3, n_cp M)
            h.apply(b, frame, [p[:, k * M : (k + 1) * M] for k in range(n_cp)], proj, scn.alpha)
    collision = collision_term(scn)
    if collision is not None:
        if n_cp == 1:
            collision.apply_one(b, Qk[0])
        else:
            collision.apply_family(b, Qk, proj)


def solve_forward(nlp: ForwardNLP, progress: TextIO | None = None, warm_start: Plan | None = None) -> PlanResult:
    """Solve with IPOPT (exact Hessian): the torque plan, the solution and the NLP's states.

    Args:
        warm_start: A forward plan of the same robot and spline whose torques start the
            NLP (e.g. the plan of a neighbouring problem); default :func:`guess_torques`.

    Raises:
        PlanningError: IPOPT failed (status, iterations, worst violation).
    """
    scn = nlp.scenario
    if warm_start is None:
        start = Start("initial_guess", scn.t_f_initial, lazy(nlp.start))
    else:
        torques = nlp.torques_of(warm_start)  # checked at once: a plan that does not fit is a ConfigError either way
        start = Start(scn.warm_start_label, float(warm_start.t_f), lazy(lambda: nlp.start(torques)))
    sol, _ = solve_starts([start], [nlp], Forward.solver_options(scn), progress)
    P, t_f = nlp.control_points(sol.values)
    return PlanResult(Plan.from_scenario(scn, "forward", "tau", P, t_f), sol, nlp.states(sol.values))


class Forward(Formulation):
    """Forward dynamics (Eq. 17, 43): the torques' B-spline; every collocation point's states through ABA,
    per-node kernels (ABA of every point at every node: one Function, differentiated once)."""

    name = "forward"

    build = staticmethod(build_forward)
    solve = staticmethod(solve_forward)
    replayer = staticmethod(forward_replayer)

    def evaluate(self, scenario: Scenario, result: PlanResult, n_grid: int = 401, transcription: bool = True) -> ForwardEvaluation:
        return evaluate_forward(scenario, result.plan, result.states, n_grid, transcription)
