r"""Hybrid-dynamics planning of underactuated robots: deterministic (Eq. 19) and uncertain (Eq. 55).

The joints are split into actuated :math:`{}^a q` and unactuated :math:`{}^u q`
(``hybrid``: the config names them). The actuated joints' motion is a clamped
B-spline :math:`{}^a q(t) = B(t/t_f)\,P` (deterministic, Eq. 4) whose end control
points impose the hard actuated end conditions of Eq. (19) (as the inverse
formulation). The unactuated joints get zero input torque or a declared passive one,
:math:`{}^u\tau = -k ({}^u q - q_{rest}) - d\,{}^u\dot q`. For every collocation point
:math:`{}_k\mu` (Sec. 4) the partitioned equations of motion
:math:`M(q)\,\ddot q + h(q, \dot q) = S\,\tau` with that point's dynamic parameters
:math:`\pi_k` (Eq. 36) give the unactuated accelerations and the actuated torques
(Eq. 15-16):

.. math::
    {}^u\ddot q_k &= M_{uu}^{-1} \big({}^u\tau - h_u - M_{ua}\,{}^a\ddot q\big), \\
    {}^a\tau_k &= M_{aa}\,{}^a\ddot q + M_{au}\,{}^u\ddot q_k + h_a,

with :math:`M` from CRBA and :math:`h` from RNEA at zero acceleration
(:func:`hybrid_dynamics_function`). The unactuated states :math:`x_k = ({}^u q_k,
{}^u\dot q_k)` start at ``task.q0``/``task.v0`` and are integrated in the NLP, one
trajectory per collocation point, all driven by the one actuated spline.

**Transcription.** Hermite-Simpson collocation in separated form on the
``trajectory.n_nodes`` uniform nodes (:class:`chaosplan.transcription.HermiteSimpson`,
shared with the forward formulation): states at the nodes and midpoints are
decision variables, the actuated kinematics come from the spline at the nodes and
midpoints, and the measured error against an adaptive integration
(:func:`chaosplan.integrate.replay_hybrid`, DOP853 with Pinocchio's ``crba`` and
``nonLinearEffects``) is reported as ``transcription``
(:func:`chaosplan.evaluation.transcription_error`).

**Terminal error** (``terminal.error``): :math:`e_k = {}^u q_k(t_f) - {}^u q_f`
(``q``) or :math:`({}^u q_k(t_f) - {}^u q_f,\ {}^u\dot q_k(t_f) - {}^u\dot q_f)`
(``q_qdot``), or the position of ``terminal.frame`` against its position at
``task.qf`` (``frame``). The actuated joints meet their end conditions exactly, so
their error is zero by construction. ``terminal_error`` is
:math:`J_{S1} = \|E[e]\|^2` (Eq. 44, squared: smooth at zero), ``terminal_variance``
:math:`J_{S2} = \sum_i \mathrm{Var}[e_i]` (Eq. 45), ``terminal.variance_max`` bounds
that sum (Eq. 56), and ``terminal.hard_mean`` imposes :math:`E[x(t_f)] = x_f` (the
hard unactuated TCs of Eq. 19, 55; the paper's case study uses the soft J_S1 instead).

**Constraints**: torque bounds on :math:`\mu \pm \alpha\sigma` of every actuated
torque at every node and midpoint (Eq. 48, 56), with :math:`\sigma` an epigraph
variable :math:`s \ge 0,\ s^2 \ge \mathrm{var}` (as the inverse and forward
formulations); a deterministic plan bounds the nominal robot's torques. Joint and
velocity limits on the actuated spline at the nodes and on every collocation
point's unactuated states (variable bounds).

**Objectives** (the actuated torques are uncertain, so every torque objective is an
expectation): ``effort`` :math:`\int E[\sum_i z_i\,{}^a\tau_i^2]\,dt` (Eq. 51,
:math:`E[\tau^2] = \sum_j c_j^2`); ``power`` :math:`\int E|z_i\,{}^a\tau_i\,{}^a\dot q_i|\,dt`
(J_S4, Eq. 52) as the true expectation of the surrogate on a Gauss rule
(``gpc.quadrature_points``; Eq. 52 as printed, :math:`\sum_j |\tau^j y^j|`, is not
the expectation of the absolute value); ``time``; the terminal terms above. Time
integrals use Simpson's rule on every interval (nodes and midpoints), the
quadrature that matches the transcription.

**Starts.** Swing-up problems have many local optima. The guess of a start
(``solver.initial_guess``, then every ``solver.multistart`` entry) is the
minimum-jerk line of the actuated joints plus ``offset * sin(pi s)^2`` plus the
pumping term ``amplitude * sin(pi s) * sin(2 pi cycles s)``, with its own ``t_f``;
the unactuated states start as every point's robot driven by that motion
(:func:`replay_hybrid`), so the start is dynamically consistent and only the
terminal conditions (and torque bounds) are violated. Every start is solved and the
converged one of least objective is kept. ``solver.warm_start`` names another
config (e.g. the deterministic twin) that the runner solves first; its plan starts
this NLP (``solve_hybrid(warm_start=plan)``).
``solver.continuation`` solves the uncertain NLP first at fractions of the spread;
with ``terminal.hard_mean`` and ``terminal.variance_max`` those stages are a
feasibility phase (J_S2 alone, no variance bound; ``build_hybrid(feasibility=True)``).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any, TextIO

import casadi as ca
import numpy as np

from chaosplan.bspline import fit_free_control_points, joint_line
from chaosplan.errors import ConfigError
from chaosplan.evaluation import HybridEvaluation, evaluate_hybrid
from chaosplan.formulations.base import Formulation, PlanResult, Start, TranscribedNLP, final_time, lazy, solve_starts
from chaosplan.formulations.forward import ForwardStates
from chaosplan.integrate import replay_hybrid
from chaosplan.nlp import symbolic
from chaosplan.pce.projection import mean_variance, symbolic_coefficients
from chaosplan.plan import Plan
from chaosplan.replay import hybrid_replayer
from chaosplan.scenario import Guess, HybridSplit, Scenario
from chaosplan.terms import JointBox, Quantities, TorqueBounds, apply_objective, terminal_errors
from chaosplan.terms.backoff import state_bounds, torque_bounds
from chaosplan.transcription import HermiteSimpson
from chaosplan.uncertainty.effects import start_of

__all__ = [
    "Hybrid",
    "HybridNLP",
    "HybridStates",
    "build_hybrid",
    "hybrid_dynamics_function",
    "solve_hybrid",
]

# --------------------------------------------------------------------------- dynamics


def _split(scn: Scenario) -> HybridSplit:
    if scn.hybrid is None:
        raise ConfigError("hybrid", "the scenario has no actuated/unactuated split (formulation 'hybrid' needs a hybrid section)")
    return scn.hybrid


def hybrid_dynamics_function(scn: Scenario) -> ca.Function:
    r"""``hybrid_dynamics(q, v, a_act, pi) -> (a_u, tau_a)``: the partitioned EOM (Eq. 15-16).

    With :math:`M(q; \pi)` from the CRBA transcription and :math:`h(q, \dot q; \pi)`
    from RNEA at zero acceleration (both armature- and gravity-aware like Pinocchio):

    .. math::
        a_u = M_{uu}^{-1}\big(\tau_u - h_u - M_{ua}\,a_a\big), \qquad
        \tau_a = M_{aa}\,a_a + M_{au}\,a_u + h_a,

    with the passive torque :math:`\tau_u = -k (q_u - q_{rest}) - d\,\dot q_u`.

    Inputs: ``q``, ``v`` ``(nv,)`` (every joint), ``a_act`` ``(n_a,)`` [rad/s^2],
    ``pi`` ``(n_params,)``. Outputs: ``a_u`` ``(n_u,)`` [rad/s^2], ``tau_a`` ``(n_a,)`` [N m].
    """
    hs = _split(scn)
    dyn = scn.point_dynamics  # with the joint effects (friction, armature, wrenches) where declared
    nv = scn.nv
    act, una = [int(i) for i in hs.actuated], [int(i) for i in hs.unactuated]
    q, v = ca.SX.sym("q", nv), ca.SX.sym("v", nv)
    a_act = ca.SX.sym("a_act", len(act))
    pi = ca.SX.sym("pi", dyn.n_params)
    M = dyn.crba(q, pi)
    h = dyn.nle(q, v, pi)
    tau_u = hs.passive_torque(q[una], v[una])
    rhs = tau_u - h[una] - ca.mtimes(M[una, act], a_act)
    M_uu = M[una, una]
    a_u = rhs / M_uu if len(una) == 1 else ca.solve(M_uu, rhs)
    tau_a = ca.mtimes(M[act, act], a_act) + ca.mtimes(M[act, una], a_u) + h[act]
    return ca.Function("hybrid_dynamics", [q, v, a_act, pi], [a_u, tau_a], ["q", "v", "a_act", "pi"], ["a_u", "tau_a"])


def _unactuated_derivative(scn: Scenario) -> ca.Function:
    """``unactuated_derivative(x_u, q_a, v_a, a_a, pi) -> (xdot_u, tau_a)`` with ``x_u = (q_u, v_u)``."""
    hs = _split(scn)
    nv = scn.nv
    act, una = [int(i) for i in hs.actuated], [int(i) for i in hs.unactuated]
    n_a, n_u = len(act), len(una)
    x = ca.SX.sym("x_u", 2 * n_u)
    qa, va, aa = ca.SX.sym("q_a", n_a), ca.SX.sym("v_a", n_a), ca.SX.sym("a_a", n_a)
    pi = ca.SX.sym("pi", scn.dynamics.n_params)
    q, v = ca.SX.zeros(nv), ca.SX.zeros(nv)
    q[act], q[una] = qa, x[:n_u]
    v[act], v[una] = va, x[n_u:]
    a_u, tau_a = hybrid_dynamics_function(scn)(q, v, aa, pi)
    return ca.Function(
        "unactuated_derivative",
        [x, qa, va, aa, pi],
        [ca.vertcat(x[n_u:], a_u), tau_a],
        ["x_u", "q_a", "v_a", "a_a", "pi"],
        ["xdot_u", "tau_a"],
    )


def _scaled(f: ca.Function) -> ca.Function:
    """``f(x_u, s0, s1, s2, t_f, pi)``: :func:`_unactuated_derivative` on the actuated spline's derivatives in
    normalised time (``s_k`` = d^k q_a / ds^k), scaled by ``t_f`` inside."""
    x, pi, t_f = ca.SX.sym("x_u", *f.size_in(0)), ca.SX.sym("pi", *f.size_in(4)), ca.SX.sym("t_f")
    r = [ca.SX.sym(f"s{k}", *f.size_in(1)) for k in range(3)]
    out = f(x, r[0], r[1] / t_f, r[2] / t_f**2, pi)
    return ca.Function("unactuated_derivative_s", [x, *r, t_f, pi], list(out), ["x_u", "s0", "s1", "s2", "t_f", "pi"], ["xdot_u", "tau_a"])


# --------------------------------------------------------------------------- results


@dataclass
class HybridStates(ForwardStates):
    """The trajectories the hybrid NLP believes in, one per collocation point.

    ``q``, ``v`` (and the midpoint arrays) hold every joint: the actuated columns are
    the spline's (the same for every point), the unactuated ones the NLP's states.

    Attributes:
        tau: Actuated torques of the NLP at the nodes, ``(n_cp, N, nv)`` [N m]
            (unactuated columns: the passive torque).
    """

    tau: np.ndarray = field(default_factory=lambda: np.zeros((0, 0, 0)))

    def arrays(self) -> dict[str, np.ndarray]:
        """``nlp_*`` arrays of ``trajectories.npz``: the forward ones plus ``nlp_tau_points/mean/std``."""
        out = super().arrays()
        tau_mean, tau_std = self.mean_std(self.tau)
        out.update(nlp_tau_points=self.tau, nlp_tau_mean=tau_mean, nlp_tau_std=tau_std)
        return out


@dataclass
class HybridNLP(TranscribedNLP):
    """The built hybrid-dynamics NLP and how to read its solution.

    Besides the fields of :class:`~chaosplan.formulations.base.TranscribedNLP` (the
    unactuated states' transcription):

    Attributes:
        n_head: Fixed control points at the start of the actuated spline (end conditions).
        n_tail: Fixed control points at its end.
        torques: ``torques(t_f, P, x, x_mid) -> tau_a`` ``(n_a, n_cp N)`` at the nodes.
        spread: The fraction of the declared spread its points have (continuation stages: < 1).
        feasibility: Whether it is a feasibility stage (J_S2 alone, no variance bound).
    """

    n_head: int = 2
    n_tail: int = 2
    torques: ca.Function | None = None
    spread: float = 1.0
    feasibility: bool = False

    @property
    def split(self) -> HybridSplit:
        return _split(self.scenario)

    def _t_f(self, values: dict[str, np.ndarray]) -> float:
        return float(values["t_f"].reshape(-1)[0]) if "t_f" in values else self.scenario.t_f_initial

    def control_points(self, values: dict[str, np.ndarray]) -> tuple[np.ndarray, float]:
        """The actuated spline's full control points ``(n_ctrl, n_a)`` [rad] and t_f [s] of a solution."""
        t_f = self._t_f(values)
        head, tail = _end_points(self.scenario, t_f)
        return np.vstack([head, np.asarray(values["P"], dtype=float), tail]), t_f

    def plan(self, values: dict[str, np.ndarray]) -> Plan:
        """The portable plan of a solution: ``quantity`` q, ``driven_joints`` the actuated joints."""
        P, t_f = self.control_points(values)
        return Plan.from_scenario(self.scenario, "hybrid", "q", P, t_f, driven_joints=self.split.actuated_names)

    def states(self, values: dict[str, np.ndarray]) -> HybridStates:
        """The per-point trajectories of a solution (or of a start's values)."""
        scn, hs = self.scenario, self.split
        nv, N, n_cp = scn.nv, len(scn.s_nodes), self.n_cp
        n_u = len(hs.unactuated)
        P, t_f = self.control_points(values)
        X, Xm = self.transcription.unpack(values["x"], values["x_mid"], n_cp)  # (n_cp, N, 2 n_u), (n_cp, N-1, 2 n_u)

        def full(s: np.ndarray, Xu: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            q, v = np.zeros((n_cp, s.size, nv)), np.zeros((n_cp, s.size, nv))
            q[:, :, hs.actuated] = scn.spline.basis(s) @ P
            v[:, :, hs.actuated] = scn.spline.basis(s, 1) @ P / t_f
            q[:, :, hs.unactuated], v[:, :, hs.unactuated] = Xu[:, :, :n_u], Xu[:, :, n_u:]
            return q, v

        q, v = full(scn.s_nodes, X)
        qm, vm = full(self.s_mid, Xm)
        primary = [np.array([[t_f]]), values["P"], values["x"], values["x_mid"]]
        assert self.torques is not None
        T = np.asarray(self.torques(*primary))  # (n_a, n_cp N)
        tau = np.zeros((n_cp, N, nv))
        tau[:, :, hs.actuated] = T.reshape(len(hs.actuated), n_cp, N).transpose(1, 2, 0)
        tau[:, :, hs.unactuated] = hs.passive_torque(q[:, :, hs.unactuated], v[:, :, hs.unactuated])
        return HybridStates(
            t=scn.s_nodes * t_f, t_mid=self.s_mid * t_f, thetas=self.thetas, q=q, v=v, q_mid=qm, v_mid=vm, projector=self.projector, tau=tau
        )

    def start_vector(self, t_f: float, P_free: np.ndarray, X: np.ndarray, Xm: np.ndarray) -> np.ndarray:
        """IPOPT's start ``x0`` from the primary variables; auxiliary variables start just above their lower envelopes."""
        return self.problem.start_vector({"t_f": np.array([[t_f]]), "P": P_free, "x": X, "x_mid": Xm})

    def start_from_plan(self, plan: Plan) -> np.ndarray:
        """A start from a hybrid plan of the same robot and split (e.g. the deterministic twin's).

        The plan's interior control points and t_f are taken as they are; the states are
        every collocation point's robot driven by the plan (:func:`replay_hybrid`).

        Raises:
            ConfigError: The plan does not fit this NLP (joints, driven joints, spline size).
        """
        scn = self.scenario
        if plan.driven != self.split.actuated_names or plan.joint_names != scn.robot.joint_names:
            raise ConfigError("solver.warm_start", f"the plan drives {plan.driven} of {plan.joint_names}; this run drives {self.split.actuated_names}")
        if plan.control_points.shape[0] != scn.spline.n_ctrl or plan.degree != scn.spline.degree:
            raise ConfigError("solver.warm_start", "the plan's spline (degree, n_ctrl) differs from trajectory.degree/n_ctrl")
        t_f = float(plan.t_f)
        bounds = scn.t_f_bounds
        if bounds is not None:
            t_f = float(np.clip(t_f, *bounds))
        elif abs(t_f - scn.t_f_initial) > 1e-12:
            raise ConfigError("solver.warm_start", f"the plan lasts {plan.t_f:g} s; this run's t_f is fixed at {scn.t_f_initial:g} s")
        P = np.asarray(plan.control_points, dtype=float)
        return self._start(t_f, P[self.n_head : P.shape[0] - self.n_tail])

    def start_from_guess(self, guess: Guess) -> tuple[np.ndarray, float]:
        """A start from a :class:`~chaosplan.scenario.Guess` (pumping actuated path, integrated unactuated states); returns (x0, t_f0)."""
        scn = self.scenario
        t_f0 = float(guess.t_f) if guess.t_f is not None and scn.free_time else scn.t_f_initial
        return self._start(t_f0, _guess_control_points(scn, guess, t_f0)), t_f0

    def _start(self, t_f: float, P_free: np.ndarray) -> np.ndarray:
        """The start of actuated control points ``P_free``: every point's robot driven by that motion."""
        scn, hs = self.scenario, self.split
        head, tail = _end_points(scn, t_f)
        plan = Plan.from_scenario(scn, "hybrid", "q", np.vstack([head, P_free, tail]), t_f, driven_joints=hs.actuated_names)
        lo, hi = _unactuated_bounds(scn)
        una = hs.unactuated

        def replay(theta: np.ndarray) -> Any:
            model, effects = scn.inertia.robot_at(theta)
            q0, v0 = start_of(effects, scn.q0, scn.v0)

            def states(t: np.ndarray) -> np.ndarray:
                r = replay_hybrid(model, plan, q0, v0, t, hs.passive_dict(), rtol=1e-8, atol=1e-8, effects=effects)
                return np.clip(np.hstack([r.q[:, una], r.v[:, una]]), lo, hi)

            return states

        def at_rest(t: np.ndarray) -> np.ndarray:
            return np.clip(np.tile(np.concatenate([scn.q0[una], scn.v0[una]]), (t.size, 1)), lo, hi)

        X, Xm = self.transcription.guess([replay(th) for th in self.thetas], t_f, at_rest)
        return self.start_vector(t_f, P_free, X, Xm)


# --------------------------------------------------------------------------- pieces


def _end_points(scn: Scenario, t_f: Any) -> tuple[Any, Any]:
    """Head and tail control points of the actuated spline (hard actuated ICs and TCs, Eq. 19)."""
    return scn.end_control_points(t_f, _split(scn).actuated)


def _guess_path(scn: Scenario, guess: Guess, s: np.ndarray) -> np.ndarray:
    r"""Actuated joints' guess path ``(len(s), n_a)``: minimum-jerk line + ``offset sin^2(pi s)`` + ``amplitude sin(pi s) sin(2 pi cycles s)``."""
    act = _split(scn).actuated
    q = joint_line(scn, s, guess.offset)[:, act]
    if guess.amplitude is not None:
        q = q + np.outer(np.sin(np.pi * s) * np.sin(2 * np.pi * float(guess.cycles) * s), np.asarray(guess.amplitude, dtype=float)[act])
    return q


def _guess_control_points(scn: Scenario, guess: Guess, t_f: float) -> np.ndarray:
    """Free control points ``(n_free, n_a)`` fitted to the guess path by least squares, end control points fixed."""
    s = np.linspace(0.0, 1.0, max(201, 10 * scn.spline.n_ctrl))
    return fit_free_control_points(scn.spline, s, _guess_path(scn, guess, s), *_end_points(scn, t_f))


def _unactuated_bounds(scn: Scenario) -> tuple[np.ndarray, np.ndarray]:
    """Bounds on ``x_u = (q_u, v_u)`` from the model's limits (as configured), ``(2 n_u,)`` each."""
    una = _split(scn).unactuated
    idx = np.concatenate([una, scn.nv + una])
    lower, upper = state_bounds(scn)
    return lower[idx], upper[idx]


# --------------------------------------------------------------------------- the NLP


def build_hybrid(scn: Scenario, spread: float = 1.0, feasibility: bool = False, kernels: bool | None = None) -> HybridNLP:
    r"""Build the NLP of Eq. (19) (``mode: deterministic``) or Eq. (55) (``mode: uncertain``).

    Decision variables: ``t_f`` when free, the actuated spline's free control points
    ``P`` ``(n_ctrl - n_head - n_tail, n_a)``, every point's unactuated states at the
    nodes ``x`` ``(2 n_u, n_cp N)`` and midpoints ``x_mid`` ``(2 n_u, n_cp (N - 1))``
    (:class:`~chaosplan.transcription.HermiteSimpson`), the epigraph variables
    ``sigma_tau`` ``(n_a, 2N - 1)`` of the torques' standard deviations when uncertain,
    and the power slacks. No start is computed here (:meth:`HybridNLP.start_from_guess`).

    Args:
        scn: The validated run.
        spread: The fraction of the declared spread the collocation points get (continuation).
        feasibility: A feasibility stage: J_S2 alone as the objective, no variance bound.
        kernels: Override the formulation's choice of per-node kernels (:meth:`Hybrid.kernels`; tests).
    """
    hs = _split(scn)
    act, una = [int(i) for i in hs.actuated], [int(i) for i in hs.unactuated]
    n_a, n_u = len(act), len(una)
    sp = scn.spline
    tr = HermiteSimpson(scn.s_nodes)
    terms = {"terminal_variance": 1.0} if feasibility else scn.objective_terms
    thetas, pis, proj = scn.spread_points(spread)
    n_cp = pis.shape[0]
    n_head = n_tail = scn.n_fixed_end

    b = Hybrid.builder(scn, kernels)
    t_f = final_time(b, scn)
    Pf = b.variable("P", (sp.n_ctrl - n_head - n_tail, n_a))
    head, tail = _end_points(scn, t_f)
    P = ca.vertcat(symbolic(head), Pf, symbolic(tail))  # (n_ctrl, n_a)
    lo_x, hi_x = _unactuated_bounds(scn)
    st = tr.states(b, 2 * n_u, n_cp, lo_x, hi_x, scn.planning_starts(spread)[:, una + [scn.nv + j for j in una]])

    # Actuated kinematics from the spline at the nodes and midpoints (Eq. 6-9, derivatives scale with 1/t_f).
    Qa, Va, Aa = (ca.mtimes(sp.basis_casadi(tr.s, k), P) / t_f**k for k in range(3))  # (N, n_a) each
    Qam, Vam, Aam = (ca.mtimes(sp.basis_casadi(tr.s_mid, k), P) / t_f**k for k in range(3))  # (N - 1, n_a)
    # Every point's unactuated derivatives and actuated torques, (xdot_u, tau_a) per point; the kernel takes the
    # spline's derivatives in normalised time and t_f, so that its arguments are affine in the variables.
    f = _scaled(_unactuated_derivative(scn))
    t_f_arg = ca.reshape(t_f, 1, 1)
    Sn, Sm = ([ca.mtimes(sp.basis_casadi(s, k), P).T for k in range(3)] for s in (tr.s, tr.s_mid))
    at_nodes = [b.call(f, X, *Sn, t_f_arg, ca.DM(pk)) for X, pk in zip(st.nodes, pis)]
    at_mids = [b.call(f, Xm, *Sm, t_f_arg, ca.DM(pk)) for Xm, pk in zip(st.mids, pis)]
    tr.defects(b, t_f, st, [F for F, _ in at_nodes], [F for F, _ in at_mids])

    # Torque bounds on mu +/- alpha sigma of the actuated torques, nodes and midpoints (Eq. 48, 56).
    T_all = [ca.horzcat(Tn, Tm) for (_, Tn), (_, Tm) in zip(at_nodes, at_mids)]  # (n_a, 2N - 1): nodes, then midpoints
    mu, var = mean_variance(proj, T_all)
    TorqueBounds(*(x[act] for x in torque_bounds(scn)), scn.alpha).apply(b, mu, var if n_cp > 1 else None)

    # Joint and velocity limits of the actuated joints at the nodes (the unactuated ones are variable bounds).
    nv, ia = scn.nv, np.asarray(act)
    x_lower, x_upper = state_bounds(scn)
    JointBox("actuated_joint_limits", x_lower[ia], x_upper[ia]).apply(b, Qa)
    JointBox("actuated_velocity_limits", x_lower[nv + ia], x_upper[nv + ia]).apply(b, Va)

    # Terminal conditions (Eq. 44-45, 55-56).
    terminal = replace(scn.terminal, error_weight=terms.get("terminal_error"), variance_weight=terms.get("terminal_variance"))
    terminal.apply(b, st.ends, np.concatenate([scn.qf[una], scn.vf[una]]), _terminal_errors(scn, st.ends), proj, bound_variance=not feasibility)

    # Time; effort (Eq. 51, E[tau^2]) and power (Eq. 52, E|tau qdot|) of the uncertain actuated torques: Simpson on
    # every interval with the midpoints, the quadrature of the transcription.
    q = Quantities(t_f, scn.joint_weights[act], tr.simpson_weights, symbolic_coefficients(proj, T_all), ca.horzcat(Va.T, Vam.T),
                   scn.planning_quadrature)
    apply_objective(b, q, terms)

    primary = [ca.reshape(t_f, 1, 1) if scn.free_time else ca.SX.sym("t_f_fixed", 1, 1), Pf, st.x, st.x_mid]
    problem = b.build(assemble_derivatives=True)
    tau_nodes = problem.in_variables(ca.horzcat(*[Tn for _, Tn in at_nodes]))
    torques = ca.Function("hybrid_torques", primary, [tau_nodes], ["t_f", "P", "x", "x_mid"], ["tau_a"])
    return HybridNLP(scn, problem, thetas, pis, proj, tr, n_head, n_tail, torques, spread, feasibility)


def _terminal_errors(scn: Scenario, x_end: list[ca.SX]) -> list[ca.SX]:
    """Every point's terminal error of the unactuated joints (the actuated ones meet their end conditions exactly)."""
    term = scn.terminal_error
    fk = scn.dynamics.frame_placement(str(term.frame)) if term.kind == "frame" else None
    return terminal_errors(term.kind, x_end, scn.qf, scn.vf, _split(scn).unactuated, fk)


# --------------------------------------------------------------------------- solving


def _starts(nlp: HybridNLP, warm_start: Plan | None) -> list[Start]:
    """The starts to solve: the warm start's plan, else initial_guess and every multistart entry."""
    scn = nlp.scenario
    if warm_start is not None:
        return [Start(scn.warm_start_label, float(warm_start.t_f), lazy(lambda: nlp.start_from_plan(warm_start)))]
    starts = []
    for g in scn.guesses:
        x0, t_f0 = nlp.start_from_guess(g)
        starts.append(Start(g.label, t_f0, x0))
    return starts


def _carry_over(done: HybridNLP, x: np.ndarray, nxt: HybridNLP) -> np.ndarray:
    """The start of the next stage from ``x`` of ``done``: ``x`` itself, or (other variables) its primary variables."""
    if done.problem.n_x == nxt.problem.n_x and [v.name for v in done.problem.variables] == [v.name for v in nxt.problem.variables]:
        return x
    v = done.problem.unpack(x)
    return nxt.start_vector(done._t_f(v), np.asarray(v["P"]), np.asarray(v["x"]), np.asarray(v["x_mid"]))


def _feasibility_phase(scn: Scenario) -> bool:
    """Whether the continuation of :func:`solve_hybrid` runs as a feasibility phase (J_S2 stages).

    It does for an uncertain run with a hard mean (``terminal.hard_mean``) and a variance bound
    (``terminal.variance_max``): there the power-weighted stages from a deterministic warm start
    end locally infeasible (the swing-up's terminal state is unstable and the family spreads).
    """
    t = scn.terminal_error
    return bool(scn.uncertain and t.hard_mean and t.variance_max is not None)


def continuation_stages(nlp: HybridNLP) -> list[HybridNLP]:
    """The NLPs every start goes through: one per ``solver.continuation`` fraction, then ``nlp``.

    With a hard mean and a variance bound the stages are a feasibility phase: they minimise
    J_S2 under the hard mean and the torque bounds (no variance bound), so the full-spread
    stage starts near the least-variance plan.
    """
    spreads = nlp.scenario.continuation if nlp.n_cp > 1 else []
    feasibility = _feasibility_phase(nlp.scenario)
    return [build_hybrid(nlp.scenario, spread=f, feasibility=feasibility) for f in spreads] + [nlp]


def solve_hybrid(nlp: HybridNLP, progress: TextIO | None = None, warm_start: Plan | None = None) -> PlanResult:
    """Solve every start through the continuation's stages with IPOPT (exact Hessian) and keep the converged
    one of least objective (:func:`solve_starts`).

    Args:
        warm_start: A hybrid plan of the same robot and split that starts the NLP instead
            of ``solver.initial_guess`` and ``solver.multistart``.

    Returns:
        The plan, the best solution, the NLP's states and every start's record (``starts``).

    Raises:
        PlanningError: No start converged (the status etc. of the last failure, with a
            summary of every start when there were several).
    """
    # A warm start that is itself an uncertain plan (the refinement's, chaosplan.runner) is at the full spread
    # already: the continuation's reduced-spread stages would only lead back to it
    stages = [nlp] if warm_start is not None and warm_start.mode == "uncertain" else continuation_stages(nlp)

    def describe(stage: HybridNLP) -> str:
        return f", spread {stage.spread:g}{' (feasibility: min J_S2)' if stage.feasibility else ''}"

    best, records = solve_starts(_starts(nlp, warm_start), stages, Hybrid.solver_options(nlp.scenario), progress,
                                 carry_over=_carry_over, describe=describe)
    return PlanResult(nlp.plan(best.values), best, nlp.states(best.values), records)


class Hybrid(Formulation):
    """Hybrid dynamics (Eq. 19, 55-56): the actuated joints' B-spline; the partitioned equations of motion.

    Its NLP is one expanded SX graph: the planar double pendulum's is cheap, and with every point's
    parameters as a kernel input its narrow-family plan took another path (29.70 J against 29.47).
    """

    name = "hybrid"

    @classmethod
    def kernels(cls, scn: Any) -> bool:
        return False

    build = staticmethod(build_hybrid)
    solve = staticmethod(solve_hybrid)
    replayer = staticmethod(hybrid_replayer)

    def evaluate(self, scenario: Scenario, result: PlanResult, n_grid: int = 401, transcription: bool = True) -> HybridEvaluation:
        return evaluate_hybrid(scenario, result.plan, result.states, n_grid, transcription)
