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
``trajectory.n_nodes`` uniform nodes, exactly as the forward formulation
(:mod:`chaosplan.formulations.forward`): states at the nodes and midpoints are
decision variables, the actuated kinematics come from the spline at the nodes and
midpoints, and the measured error against an adaptive integration
(:func:`chaosplan.integrate.replay_hybrid`, DOP853 with Pinocchio's ``crba`` and
``nonLinearEffects``) is reported as ``transcription`` (:func:`transcription_error`).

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
config (e.g. the deterministic twin) solved first; its plan starts this NLP.
``solver.continuation`` solves the uncertain NLP first at fractions of the spread;
with ``terminal.hard_mean`` and ``terminal.variance_max`` those stages are a
feasibility phase (J_S2 alone, no variance bound; ``build_hybrid(feasibility=True)``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

import casadi as ca
import numpy as np
import pinocchio as pin
from scipy.integrate import simpson

from chaosplan.config import InitialGuess, load_config
from chaosplan.errors import ChaosplanError, ConfigError, PlanningError
from chaosplan.evaluation import frame_path, label_arrays
from chaosplan.formulations.forward import (
    REPLAY_ATOL,
    REPLAY_RTOL,
    ForwardEvaluation,
    ForwardStates,
    _geometric_margins,
    report_frame,
    _state_bounds,
    _SXDerivativesProblem,
    _terminal_stats,
    _trajectory_points,
    compare_with_replays,
)
from chaosplan.integrate import replay_hybrid
from chaosplan.nlp import NLPBuilder, Solution
from chaosplan.pce import tensor_quadrature
from chaosplan.plan import Plan
from chaosplan.scenario import HybridSplit, Scenario, build_scenario

__all__ = [
    "HybridEvaluation",
    "HybridNLP",
    "HybridStart",
    "HybridStates",
    "build_hybrid",
    "evaluate_hybrid",
    "hybrid_dynamics_function",
    "solve_hybrid",
    "transcription_error",
]

#: Unsupported pieces of a config for the hybrid formulation, with the reason.
_UNSUPPORTED_TERMS = {"jerk": "the jerk objective is not implemented for formulation 'hybrid'"}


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
    dyn = scn.dynamics
    nv = scn.nv
    act, una = [int(i) for i in hs.actuated], [int(i) for i in hs.unactuated]
    q, v = ca.SX.sym("q", nv), ca.SX.sym("v", nv)
    a_act = ca.SX.sym("a_act", len(act))
    pi = ca.SX.sym("pi", dyn.n_params)
    M = dyn.crba(q, pi)
    h = dyn.nle(q, v, pi)
    tau_u = -ca.DM(hs.stiffness) * (q[una] - ca.DM(hs.rest)) - ca.DM(hs.damping) * v[una]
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
class HybridStart:
    """One start of the NLP and how it ended (``HybridNLP.starts`` after :func:`solve_hybrid`)."""

    label: str
    t_f0: float  # [s]; iterations and solve_time add up every continuation stage
    status: str = "not run"
    objective: float = float("nan")
    iterations: int = 0
    solve_time: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        return {
            "label": self.label,
            "t_f0": self.t_f0,
            "status": self.status,
            "objective": self.objective if np.isfinite(self.objective) else None,
            "iterations": self.iterations,
            "solve_time": self.solve_time,
        }


@dataclass
class HybridNLP:
    """The built hybrid-dynamics NLP and how to read its solution.

    Attributes:
        scenario: The validated run (``formulation: hybrid``).
        problem: The NLP (inspect ``problem.n_x``, ``problem.n_g``, ``problem.group_slices``).
        thetas: Parameter values of the unactuated trajectories, ``(n_cp, n_params)``.
        pi_points: Their dynamic parameters, ``(n_cp, n_pi)``.
        projector: LSCM projector ``(n_b, n_cp)`` (``[[1]]`` when deterministic).
        s_mid: Normalised midpoint times, ``(N - 1,)``.
        n_head: Fixed control points at the start of the actuated spline (end conditions).
        n_tail: Fixed control points at its end.
        aux: ``aux(t_f, P, x, x_mid) -> start values of the auxiliary variables`` (epigraph
            sigma: sqrt(var) + 1e-3; power slacks: |tau qdot| + 1e-3).
        aux_names: Their variable names, in the order of ``aux``'s outputs.
        torques: ``torques(t_f, P, x, x_mid) -> tau_a`` ``(n_a, n_cp N)`` at the nodes.
        starts: The starts tried by :func:`solve_hybrid` and their outcomes.
    """

    scenario: Scenario
    problem: _SXDerivativesProblem
    thetas: np.ndarray
    pi_points: np.ndarray
    projector: np.ndarray
    s_mid: np.ndarray
    n_head: int
    n_tail: int
    aux: ca.Function
    aux_names: list[str]
    torques: ca.Function
    starts: list[HybridStart] = field(default_factory=list)

    @property
    def n_cp(self) -> int:
        return int(self.pi_points.shape[0])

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
        X = np.asarray(values["x"]).reshape(2 * n_u, n_cp, N).transpose(1, 2, 0)  # (n_cp, N, 2 n_u)
        Xm = np.asarray(values["x_mid"]).reshape(2 * n_u, n_cp, N - 1).transpose(1, 2, 0)

        def full(s: np.ndarray, Xu: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            q, v = np.zeros((n_cp, s.size, nv)), np.zeros((n_cp, s.size, nv))
            q[:, :, hs.actuated] = scn.spline.basis(s) @ P
            v[:, :, hs.actuated] = scn.spline.basis(s, 1) @ P / t_f
            q[:, :, hs.unactuated], v[:, :, hs.unactuated] = Xu[:, :, :n_u], Xu[:, :, n_u:]
            return q, v

        q, v = full(scn.s_nodes, X)
        qm, vm = full(self.s_mid, Xm)
        T = np.asarray(self.torques(*self._primary(values)))  # (n_a, n_cp N)
        tau = np.zeros((n_cp, N, nv))
        tau[:, :, hs.actuated] = T.reshape(len(hs.actuated), n_cp, N).transpose(1, 2, 0)
        tau[:, :, hs.unactuated] = -hs.stiffness * (q[:, :, hs.unactuated] - hs.rest) - hs.damping * v[:, :, hs.unactuated]
        return HybridStates(
            t=scn.s_nodes * t_f, t_mid=self.s_mid * t_f, thetas=self.thetas, q=q, v=v, q_mid=qm, v_mid=vm, projector=self.projector, tau=tau
        )

    def _primary(self, values: dict[str, np.ndarray]) -> list[np.ndarray]:
        return [np.array([[self._t_f(values)]]), values["P"], values["x"], values["x_mid"]]

    def start_vector(self, t_f: float, P_free: np.ndarray, X: np.ndarray, Xm: np.ndarray) -> np.ndarray:
        """IPOPT's start ``x0`` from the primary variables; auxiliary variables start just above their lower envelopes."""
        values: dict[str, np.ndarray] = {"t_f": np.array([[t_f]]), "P": P_free, "x": X, "x_mid": Xm}
        aux = self.aux(*self._primary(values))
        aux = [aux] if isinstance(aux, ca.DM) else list(aux)
        for name, start in zip(self.aux_names, aux):
            values[name] = np.asarray(start)
        parts = []
        for v in self.problem.variables:
            if v.name not in values:  # pragma: no cover - every variable is primary or auxiliary
                raise ChaosplanError(f"start_vector: no start value for variable {v.name!r}")
            parts.append(np.asarray(values[v.name], dtype=float).reshape(v.sym.shape).reshape(-1, order="F"))
        x0 = np.concatenate(parts)
        return np.clip(x0, self.problem.lbx, self.problem.ubx)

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
        if scn.free_time:
            tf_cfg = scn.config.task.t_f
            t_f = float(np.clip(t_f, tf_cfg.lower, tf_cfg.upper))  # type: ignore[union-attr]
        elif abs(t_f - scn.t_f_initial) > 1e-12:
            raise ConfigError("solver.warm_start", f"the plan lasts {plan.t_f:g} s; this run's t_f is fixed at {scn.t_f_initial:g} s")
        P = np.asarray(plan.control_points, dtype=float)
        P_free = P[self.n_head : P.shape[0] - self.n_tail]
        head, tail = _end_points(scn, t_f)
        plan = Plan.from_scenario(scn, "hybrid", "q", np.vstack([head, P_free, tail]), t_f, driven_joints=self.split.actuated_names)
        X, Xm = _guess_states(self, plan)
        return self.start_vector(t_f, P_free, X, Xm)

    def start_from_guess(self, guess: InitialGuess) -> tuple[np.ndarray, float]:
        """A start from an ``InitialGuess`` (pumping actuated path, integrated unactuated states); returns (x0, t_f0)."""
        scn = self.scenario
        t_f0 = float(guess.t_f) if guess.t_f is not None and scn.free_time else scn.t_f_initial
        P_free = _guess_control_points(scn, guess, t_f0, self.n_head, self.n_tail)
        head, tail = _end_points(scn, t_f0)
        plan = Plan.from_scenario(scn, "hybrid", "q", np.vstack([head, P_free, tail]), t_f0, driven_joints=self.split.actuated_names)
        X, Xm = _guess_states(self, plan)
        return self.start_vector(t_f0, P_free, X, Xm), t_f0


# --------------------------------------------------------------------------- pieces


def _end_points(scn: Scenario, t_f: Any) -> tuple[Any, Any]:
    """Head and tail control points of the actuated spline (hard actuated ICs and TCs, Eq. 19)."""
    act = _split(scn).actuated
    zero = 0.0 if scn.config.trajectory.zero_end_acceleration else None
    ends = scn.spline.end_control_points(scn.q0[act], scn.v0[act], scn.qf[act], scn.vf[act], t_f, a0=zero, af=zero)
    if isinstance(t_f, (ca.SX, ca.MX)):
        return ends.head, ends.tail
    return np.asarray(ends.head, dtype=float), np.asarray(ends.tail, dtype=float)


def _guess_path(scn: Scenario, guess: InitialGuess, s: np.ndarray) -> np.ndarray:
    r"""Actuated joints' guess path ``(len(s), n_a)``: minimum-jerk line + ``offset sin^2(pi s)`` + ``amplitude sin(pi s) sin(2 pi cycles s)``."""
    act = _split(scn).actuated
    dq = scn.qf[act] - scn.q0[act]
    q = scn.q0[act] + np.outer(10 * s**3 - 15 * s**4 + 6 * s**5, dq)
    if guess.offset is not None:
        q = q + np.outer(np.sin(np.pi * s) ** 2, np.asarray(guess.offset, dtype=float)[act])
    if guess.amplitude is not None:
        q = q + np.outer(np.sin(np.pi * s) * np.sin(2 * np.pi * float(guess.cycles) * s), np.asarray(guess.amplitude, dtype=float)[act])
    return q


def _guess_control_points(scn: Scenario, guess: InitialGuess, t_f: float, n_head: int, n_tail: int) -> np.ndarray:
    """Free control points ``(n_free, n_a)`` fitted to the guess path by least squares, end control points fixed."""
    s = np.linspace(0.0, 1.0, max(201, 10 * scn.spline.n_ctrl))
    head, tail = _end_points(scn, t_f)
    B = scn.spline.basis(s)
    n_free = scn.spline.n_ctrl - n_head - n_tail
    rhs = _guess_path(scn, guess, s) - B[:, :n_head] @ head - B[:, n_head + n_free :] @ tail
    return np.linalg.lstsq(B[:, n_head : n_head + n_free], rhs, rcond=None)[0]


def _unactuated_bounds(scn: Scenario) -> tuple[np.ndarray, np.ndarray]:
    """Bounds on ``x_u = (q_u, v_u)`` from the model's limits (as configured), ``(2 n_u,)`` each."""
    una = _split(scn).unactuated
    lo, hi = _state_bounds(scn)
    nv = scn.nv
    idx = np.concatenate([una, nv + una])
    return lo[idx], hi[idx]


def _guess_states(nlp: HybridNLP, plan: Plan) -> tuple[np.ndarray, np.ndarray]:
    """Unactuated states ``x`` ``(2 n_u, n_cp N)`` and ``x_mid`` ``(2 n_u, n_cp (N-1))``: every point's robot driven by ``plan``.

    A point whose replay fails starts at rest in its initial state instead.
    """
    scn, hs = nlp.scenario, nlp.split
    N = len(scn.s_nodes)
    n_u = len(hs.unactuated)
    t_fine = np.linspace(0.0, plan.t_f, 2 * N - 1)  # nodes (even indices) and midpoints (odd)
    xs = []
    for theta in nlp.thetas:
        try:
            r = replay_hybrid(scn.inertia.model_at(theta), plan, scn.q0, scn.v0, t_fine, hs.passive_dict(), rtol=1e-8, atol=1e-8)
            x = np.hstack([r.q[:, hs.unactuated], r.v[:, hs.unactuated]])
            if not np.all(np.isfinite(x)):
                raise ChaosplanError("non-finite state")
        except ChaosplanError:
            x = np.tile(np.concatenate([scn.q0[hs.unactuated], scn.v0[hs.unactuated]]), (2 * N - 1, 1))
        xs.append(np.clip(x, *_unactuated_bounds(scn)))
    X = np.stack(xs)  # (n_cp, 2N-1, 2 n_u)
    x_nodes = X[:, 0::2].transpose(2, 0, 1).reshape(2 * n_u, -1)
    x_mid = X[:, 1::2].transpose(2, 0, 1).reshape(2 * n_u, -1)
    return x_nodes, x_mid


def _check_supported(scn: Scenario) -> None:
    cfg = scn.config
    for term, why in _UNSUPPORTED_TERMS.items():
        if term in cfg.objective.terms:
            raise ConfigError(f"objective.terms.{term}", why)
    if cfg.constraints.obstacles:
        raise ConfigError("constraints.obstacles", "collision constraints are not implemented for formulation 'hybrid'")
    if cfg.constraints.half_spaces:
        raise ConfigError("constraints.half_spaces", "half-space constraints are not implemented for formulation 'hybrid'")
    if "time" in cfg.objective.terms and not scn.free_time:
        raise ConfigError("objective.terms.time", "a time objective needs a free final time (task.t_f: {free: true, ...})")


# --------------------------------------------------------------------------- the NLP


def _spread_points(scn: Scenario, spread: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Trajectory points with the parameters moved to ``nominal + spread * (theta_k - nominal)`` (continuation)."""
    thetas, pis, proj = _trajectory_points(scn)
    if spread == 1.0 or thetas.shape[0] == 1:
        return thetas, pis, proj
    nominal = np.asarray(scn.inertia.nominal, dtype=float)
    thetas = nominal + float(spread) * (thetas - nominal)
    return thetas, np.asarray(scn.inertia.dynamic_parameters_at(thetas), dtype=float), proj


def build_hybrid(scn: Scenario, spread: float = 1.0, feasibility: bool = False) -> HybridNLP:
    r"""Build the NLP of Eq. (19) (``mode: deterministic``) or Eq. (55) (``mode: uncertain``).

    Decision variables: ``t_f`` when free, the actuated spline's free control points
    ``P`` ``(n_ctrl - n_head - n_tail, n_a)``, every point's unactuated states at the
    nodes ``x`` ``(2 n_u, n_cp N)`` and midpoints ``x_mid`` ``(2 n_u, n_cp (N - 1))``
    (point ``k`` in columns ``k N .. k N + N - 1``), and the epigraph variables
    ``sigma_tau`` ``(n_a, 2N - 1)`` of the torques' standard deviations when uncertain.
    The start is ``solver.initial_guess`` (:meth:`HybridNLP.start_from_guess`).

    Args:
        scn: The validated run.
        spread: Fraction of the declared spread (``solver.continuation``): the collocation
            points' parameters are ``nominal + spread * (theta_k - nominal)`` with the same
            projector, i.e. the statistics are those of ``nominal + spread * (theta - nominal)``.
        feasibility: The feasibility phase of :func:`solve_hybrid`: the objective is
            J_S2 alone (``terminal_variance``, weight 1) and ``terminal.variance_max`` is
            not imposed; every other constraint (hard mean, torque bounds) is kept.

    Raises:
        ConfigError: A term or option the hybrid formulation does not support, or a
            config that is not ``formulation: hybrid``.
    """
    cfg = scn.config
    if cfg.formulation != "hybrid":
        raise ConfigError("formulation", f"build_hybrid needs formulation 'hybrid', got {cfg.formulation!r}")
    hs = _split(scn)
    _check_supported(scn)
    act, una = [int(i) for i in hs.actuated], [int(i) for i in hs.unactuated]
    n_a, n_u = len(act), len(una)
    s = np.asarray(scn.s_nodes, dtype=float)
    N = len(s)
    if not np.allclose(np.diff(s), 1.0 / (N - 1), rtol=0, atol=1e-12):
        raise ConfigError("trajectory.n_nodes", "Hermite-Simpson here needs uniform nodes")
    s_mid = 0.5 * (s[:-1] + s[1:])
    M = N - 1
    sp = scn.spline
    terms = {"terminal_variance": 1.0} if feasibility else cfg.objective.terms
    thetas, pis, proj = _spread_points(scn, spread)
    n_cp, n_b = pis.shape[0], proj.shape[0]
    uncertain = n_cp > 1
    alpha = float(cfg.constraints.alpha)
    term = cfg.terminal
    n_head = n_tail = 3 if cfg.trajectory.zero_end_acceleration else 2
    n_free = sp.n_ctrl - n_head - n_tail

    b = NLPBuilder()
    if scn.free_time:
        tf_cfg = cfg.task.t_f
        t_f = b.variable("t_f", (1, 1), lb=tf_cfg.lower, ub=tf_cfg.upper, x0=tf_cfg.initial)  # type: ignore[union-attr]
    else:
        t_f = ca.SX(scn.t_f_initial)
    Pf = b.variable("P", (n_free, n_a))
    head, tail = _end_points(scn, t_f)
    P = ca.vertcat(ca.SX(head), Pf, ca.SX(tail))  # (n_ctrl, n_a)
    lo_x, hi_x = _unactuated_bounds(scn)
    x_start = np.concatenate([scn.q0[una], scn.v0[una]])
    lbX, ubX = np.tile(lo_x[:, None], (1, n_cp * N)), np.tile(hi_x[:, None], (1, n_cp * N))
    lbX[:, 0::N] = ubX[:, 0::N] = x_start[:, None]  # x_k(0) = (q0_u, v0_u) for every point
    X = b.variable("x", (2 * n_u, n_cp * N), lb=lbX, ub=ubX)
    Xm = b.variable("x_mid", (2 * n_u, n_cp * M), lb=np.tile(lo_x[:, None], (1, n_cp * M)), ub=np.tile(hi_x[:, None], (1, n_cp * M)))
    primary = [ca.reshape(t_f, 1, 1) if scn.free_time else ca.SX.sym("t_f_fixed", 1, 1), Pf, X, Xm]

    # Actuated kinematics from the spline at the nodes and midpoints (Eq. 6-9, derivatives scale with 1/t_f).
    def kin(sv: np.ndarray) -> tuple[ca.SX, ca.SX, ca.SX]:
        return tuple(ca.mtimes(sp.basis_casadi(sv, k), P) / t_f**k for k in range(3))  # type: ignore[return-value]

    Qa, Va, Aa = kin(s)  # (N, n_a) each
    Qam, Vam, Aam = kin(s_mid)  # (N - 1, n_a)

    # Hermite-Simpson, separated form, for every collocation point (as forward.build_forward).
    h = t_f / (N - 1)
    f = _unactuated_derivative(scn)
    fN, fM = f.map(N), f.map(M)
    Xk = [X[:, k * N : (k + 1) * N] for k in range(n_cp)]
    Xmk = [Xm[:, k * M : (k + 1) * M] for k in range(n_cp)]
    mid_def, simpson_def, Tn, Tm = [], [], [], []
    for k in range(n_cp):
        pk = ca.DM(pis[k])
        F, tau_n = fN(Xk[k], Qa.T, Va.T, Aa.T, pk)  # (2 n_u, N), (n_a, N)
        Fm, tau_m = fM(Xmk[k], Qam.T, Vam.T, Aam.T, pk)  # (2 n_u, N-1), (n_a, N-1)
        mid_def.append(Xmk[k] - 0.5 * (Xk[k][:, :-1] + Xk[k][:, 1:]) - h / 8 * (F[:, :-1] - F[:, 1:]))
        simpson_def.append(Xk[k][:, 1:] - Xk[k][:, :-1] - h / 6 * (F[:, :-1] + 4 * Fm + F[:, 1:]))
        Tn.append(tau_n)
        Tm.append(tau_m)
    b.constrain("dynamics_midpoint", ca.horzcat(*mid_def), 0.0, 0.0)
    b.constrain("dynamics_simpson", ca.horzcat(*simpson_def), 0.0, 0.0)

    def coeffs(mats: list[ca.SX]) -> list[ca.SX]:
        """gPC coefficients (Eq. 41) of per-point values of equal shape."""
        return [sum(float(proj[j, k]) * mats[k] for k in range(n_cp)) for j in range(n_b)]

    def mean_var(mats: list[ca.SX]) -> tuple[ca.SX, ca.SX]:
        C = coeffs(mats)
        return C[0], sum((c**2 for c in C[1:]), ca.SX.zeros(*mats[0].shape))

    # Torque bounds on mu +/- alpha sigma of the actuated torques, nodes and midpoints (Eq. 48, 56).
    T_all = [ca.horzcat(Tn[k], Tm[k]) for k in range(n_cp)]  # (n_a, 2N - 1): nodes, then midpoints
    lb_tau = np.tile(scn.tau_lower[act][:, None], (1, 2 * N - 1))
    ub_tau = np.tile(scn.tau_upper[act][:, None], (1, 2 * N - 1))
    aux_names, aux_exprs = [], []
    if uncertain and alpha > 0:
        mu, var = mean_var(T_all)
        sig = b.variable("sigma_tau", (n_a, 2 * N - 1), lb=0.0)
        b.constrain("sigma_tau:epigraph", sig**2 - var, lb=0.0)
        aux_names.append("sigma_tau")
        aux_exprs.append(ca.sqrt(ca.fmax(var, 0.0)) + 1e-3)
        b.constrain("torque_upper", mu + alpha * sig, ub=ub_tau)
        b.constrain("torque_lower", mu - alpha * sig, lb=lb_tau)
    else:
        mu = mean_var(T_all)[0]
        b.constrain("torque", mu, lb=lb_tau, ub=ub_tau)

    # Joint and velocity limits of the actuated joints at the nodes (the unactuated ones are variable bounds).
    lo_q, hi_q = _state_bounds(scn)
    for name, expr, lo, hi in (("joint_limits", Qa, lo_q[act], hi_q[act]), ("velocity_limits", Va, lo_q[scn.nv + np.asarray(act)], hi_q[scn.nv + np.asarray(act)])):
        keep = [i for i in range(n_a) if np.isfinite(lo[i])]
        if keep:
            b.constrain(f"actuated_{name}", expr[:, keep], lb=np.tile(lo[keep], (N, 1)), ub=np.tile(hi[keep], (N, 1)))

    # Terminal conditions (Eq. 44-45, 55-56).
    xT = [Xk[k][:, N - 1] for k in range(n_cp)]
    x_goal = np.concatenate([scn.qf[una], scn.vf[una]])
    if term.hard_mean:
        b.constrain("terminal_mean", mean_var(xT)[0] - ca.DM(x_goal), 0.0, 0.0)
    if term.error == "q":
        err = [x[:n_u] - ca.DM(scn.qf[una]) for x in xT]
    elif term.error == "q_qdot":
        err = [x - ca.DM(x_goal) for x in xT]
    else:
        fk = scn.dynamics.frame_placement(str(term.frame))
        target = np.asarray(fk(scn.qf)[0]).reshape(-1)
        err = []
        for x in xT:
            q_end = ca.SX(scn.qf)
            q_end[una] = x[:n_u]
            err.append(fk(q_end)[0] - ca.DM(target))
    e_mean, e_var = mean_var(err)
    if "terminal_error" in terms:  # J_S1, Eq. (44), squared
        b.minimize("terminal_error", ca.sumsqr(e_mean), terms["terminal_error"])
    if "terminal_variance" in terms:  # J_S2, Eq. (45)
        b.minimize("terminal_variance", ca.sum1(e_var), terms["terminal_variance"])
    if term.variance_max is not None and uncertain and not feasibility:  # Eq. (56)
        b.constrain("terminal_variance", ca.sum1(e_var), ub=float(term.variance_max))

    # Objectives: Simpson on every interval with the midpoints, the quadrature of the transcription.
    z_all = np.asarray(cfg.objective.joint_weights if cfg.objective.joint_weights is not None else np.ones(scn.nv), dtype=float)
    z = z_all[act]
    w_time = np.concatenate([np.r_[1.0, np.full(N - 2, 2.0), 1.0], np.full(M, 4.0)]) / (6.0 * (N - 1))  # (2N-1,) on [0, 1]
    if "time" in terms:
        b.minimize("time", t_f, terms["time"])
    if "effort" in terms:  # Eq. (51): E[tau^2] = sum_j c_j^2
        C = coeffs(T_all)
        e2 = sum((c**2 for c in C), ca.SX.zeros(n_a, 2 * N - 1))
        b.minimize("effort", t_f * ca.mtimes(ca.mtimes(ca.DM(z[None, :]), e2), ca.DM(w_time)), terms["effort"])
    if "power" in terms:  # Eq. (52) as the true E|tau_i qdot_i| of the surrogate, by quadrature in xi
        if uncertain:
            assert scn.gpc is not None
            basis = scn.gpc.collocation.basis
            xi_q, w_q = tensor_quadrature(basis.distributions, cfg.gpc.quadrature_points)
            Psi = basis.evaluate(xi_q)  # (n_q, n_b)
        else:
            Psi, w_q = np.ones((1, 1)), np.ones(1)
        # |p| as an epigraph: slack s >= p, s >= -p (exact; a smoothed sqrt(p^2 + eps^2) has curvature
        # 1/eps where the power changes sign, and IPOPT crawled at the iteration limit on the swing-up).
        C = coeffs(T_all)  # n_b of (n_a, 2N - 1)
        V_all = ca.horzcat(Va.T, Vam.T)  # (n_a, 2N - 1), deterministic
        n_q = Psi.shape[0]
        prod = ca.vertcat(*[sum(float(Psi[i, j]) * C[j] for j in range(n_b)) * V_all for i in range(n_q)])  # (n_q n_a, 2N-1)
        slack = b.variable("power_slack", (n_q * n_a, 2 * N - 1), lb=0.0)
        b.constrain("power_slack:upper", slack - prod, lb=0.0)
        b.constrain("power_slack:lower", slack + prod, lb=0.0)
        aux_names.append("power_slack")
        aux_exprs.append(ca.fabs(prod) + 1e-3)
        wz = np.kron(np.asarray(w_q, dtype=float), z)  # (n_q n_a,): quadrature weight times joint weight
        b.minimize("power", t_f * ca.mtimes(ca.mtimes(ca.DM(wz[None, :]), slack), ca.DM(w_time)), terms["power"])

    aux = ca.Function("hybrid_aux", primary, aux_exprs if aux_exprs else [ca.SX.zeros(0, 1)], ["t_f", "P", "x", "x_mid"], aux_names or ["none"])
    torques = ca.Function("hybrid_torques", primary, [ca.horzcat(*Tn)], ["t_f", "P", "x", "x_mid"], ["tau_a"])
    nlp = HybridNLP(scn, _SXDerivativesProblem(b), thetas, pis, proj, s_mid, n_head, n_tail, aux, aux_names, torques)
    x0, _ = nlp.start_from_guess(cfg.solver.initial_guess)
    nlp.problem.x0 = x0
    return nlp


# --------------------------------------------------------------------------- solving


def _starts(nlp: HybridNLP, progress: TextIO | None) -> list[tuple[str, np.ndarray, float]]:
    """The starts to solve: the warm start's plan, else initial_guess and every multistart entry."""
    scn = nlp.scenario
    s = scn.config.solver
    if s.warm_start is not None:
        plan = _warm_start_plan(scn, progress)
        return [(f"warm_start:{s.warm_start}", nlp.start_from_plan(plan), float(plan.t_f))]
    out = [("initial_guess", nlp.problem.x0, float(s.initial_guess.t_f or scn.t_f_initial))]
    for i, g in enumerate(s.multistart):
        x0, t_f0 = nlp.start_from_guess(g)
        out.append((f"multistart[{i}]", x0, t_f0))
    return out


def _warm_start_plan(scn: Scenario, progress: TextIO | None) -> Plan:
    """Solve the config named by ``solver.warm_start`` (relative to this config) and return its plan."""
    path = Path(str(scn.config.solver.warm_start))
    if not path.is_absolute():
        path = scn.base_dir / path
    try:
        cfg, base = load_config(path)
    except ConfigError as exc:
        raise ConfigError("solver.warm_start", str(exc)) from None
    if cfg.formulation != "hybrid" or cfg.robot != scn.config.robot or cfg.hybrid != scn.config.hybrid:
        raise ConfigError("solver.warm_start", f"{path} must be a hybrid config of the same robot and hybrid split")
    if cfg.solver.warm_start is not None:
        raise ConfigError("solver.warm_start", f"{path} has a warm start of its own (chains are not followed)")
    if progress is not None:
        progress.write(f"  warm start: solving {path.name} first\n")
    plan, _, _ = solve_hybrid(build_hybrid(build_scenario(cfg, base)), progress=progress)
    return plan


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
    t = scn.config.terminal
    return bool(scn.uncertain and t.hard_mean and t.variance_max is not None)


def solve_hybrid(nlp: HybridNLP, progress: TextIO | None = None) -> tuple[Plan, Solution, HybridStates]:
    """Solve every start with IPOPT (exact Hessian) and keep the converged one of least objective.

    ``nlp.starts`` records every start's status, objective, iterations and time.

    Raises:
        PlanningError: No start converged (the status etc. of the last failure, with a
            summary of every start).
    """
    s = nlp.scenario.config.solver
    best: Solution | None = None
    last: PlanningError | None = None
    nlp.starts = []
    spreads = list(s.continuation) if nlp.n_cp > 1 else []
    if spreads and _feasibility_phase(nlp.scenario):
        # Feasibility phase: every continuation stage minimises J_S2 under the hard mean and torque
        # bounds (no variance bound), so the full-spread stage starts near the least-variance plan.
        stages = [build_hybrid(nlp.scenario, spread=f, feasibility=True) for f in spreads] + [nlp]
    else:
        stages = [build_hybrid(nlp.scenario, spread=f) for f in spreads] + [nlp]

    def run(problem: Any, x0: np.ndarray) -> Solution:
        return problem.solve(
            max_iter=s.max_iter,
            tol=s.tol,
            acceptable_tol=s.acceptable_tol,
            print_level=s.print_level,
            linear_solver=s.linear_solver,
            x0=x0,
            progress=progress,
            extra_options={"ipopt.mu_strategy": s.mu_strategy},
        )

    for label, x0, t_f0 in _starts(nlp, progress):
        rec = HybridStart(label, t_f0)
        nlp.starts.append(rec)
        t0 = time.perf_counter()
        try:
            prev = nlp  # the layout of x0 (the start is built for the full NLP)
            for stage, spread in zip(stages, spreads + [1.0]):
                x0 = _carry_over(prev, x0, stage)
                if progress is not None:
                    phase = " (feasibility: min J_S2)" if stage is not nlp and _feasibility_phase(nlp.scenario) else ""
                    progress.write(f"  start {label} (t_f0 = {t_f0:.3f} s), spread {spread:g}{phase}\n")
                sol = run(stage.problem, x0)
                rec.iterations += sol.iterations
                prev, x0 = stage, sol.x
        except PlanningError as exc:
            rec.status, rec.solve_time = exc.status, time.perf_counter() - t0
            rec.iterations += exc.iterations
            last = exc
            continue
        rec.status, rec.objective, rec.solve_time = sol.status, sol.objective, time.perf_counter() - t0
        if best is None or sol.objective < best.objective:
            best = sol
    if best is None:
        assert last is not None
        summary = "; ".join(f"{r.label}: {r.status} after {r.iterations} iterations" for r in nlp.starts)
        raise PlanningError(last.status, last.iterations, last.max_violation, detail=f"no start converged ({summary})")
    return nlp.plan(best.values), best, nlp.states(best.values)


# --------------------------------------------------------------------------- evaluation


@dataclass
class HybridEvaluation(ForwardEvaluation):
    """A hybrid plan replayed adaptively (:func:`evaluate_hybrid`).

    Besides :class:`~chaosplan.formulations.forward.ForwardEvaluation`'s fields:

    Attributes:
        objective_replay: The objective terms recomputed from the replays (``power``
            and ``effort`` of the actuated torques, nominal and over the family).
        starts: The starts the solve tried (see :class:`HybridStart`); empty if unknown.
        actuated: Names of the actuated joints.
    """

    objective_replay: dict[str, Any] = field(default_factory=dict)
    starts: list[dict[str, Any]] = field(default_factory=list)
    actuated: list[str] = field(default_factory=list)

    def result_fields(self) -> dict[str, Any]:
        """What ``result.json`` adds for a hybrid plan: ``transcription``, ``terminal``, ``objective_replay``, ``starts``, ``actuated_joints``."""
        return {
            **super().result_fields(),
            "objective_replay": self.objective_replay,
            "starts": self.starts,
            "actuated_joints": self.actuated,
        }


def transcription_error(
    scn: Scenario, plan: Plan, states: ForwardStates, rtol: float = REPLAY_RTOL, atol: float = REPLAY_ATOL
) -> dict[str, Any]:
    """How far the NLP's unactuated states are from an adaptive integration of the same plan.

    Every trajectory of the NLP (one per collocation point) is replayed with
    :func:`chaosplan.integrate.replay_hybrid` on ``UncertainInertia.model_at(theta_k)``
    and compared at the nodes and midpoints (the actuated joints agree exactly).

    Returns:
        ``max_abs_q_error`` [rad], ``max_abs_qdot_error`` [rad/s], per point, the
        ``tolerance`` of ``transcription.tolerance``, ``within_tolerance``, the settings.
    """
    passive = _split(scn).passive_dict()

    def replay(model: pin.Model, t: np.ndarray) -> Any:
        return replay_hybrid(model, plan, scn.q0, scn.v0, t, passive, rtol=rtol, atol=atol)

    return compare_with_replays(scn, states, replay, {"method": "DOP853", "integrator": "replay_hybrid", "rtol": rtol, "atol": atol})


def _objective_from_replays(scn: Scenario, t: np.ndarray, tau_a: np.ndarray, v_a: np.ndarray, projector: np.ndarray | None) -> dict[str, float]:
    """``power`` (E|tau qdot|, surrogate on the Gauss rule) and ``effort`` (E tau^2) over time by Simpson's rule.

    Args:
        tau_a: Actuated torques, ``(n_cp, n_t, n_a)`` (one row without a family).
        v_a: Actuated velocities ``(n_t, n_a)`` (deterministic).
        projector: LSCM projector, None for a single robot.
    """
    z_all = np.asarray(scn.config.objective.joint_weights if scn.config.objective.joint_weights is not None else np.ones(scn.nv))
    z = z_all[_split(scn).actuated]
    if projector is None:
        tau_q, w_q = tau_a, np.ones(1)
        e2 = tau_a[0] ** 2
    else:
        assert scn.gpc is not None
        c = np.tensordot(projector, tau_a, axes=(1, 0))  # (n_b, n_t, n_a)
        basis = scn.gpc.collocation.basis
        xi_q, w_q = tensor_quadrature(basis.distributions, scn.config.gpc.quadrature_points)
        tau_q = np.tensordot(basis.evaluate(xi_q), c, axes=(1, 0))  # (n_q, n_t, n_a)
        e2 = np.sum(c**2, axis=0)
    abs_power = np.tensordot(w_q, np.abs(tau_q * v_a[None]), axes=(0, 0))  # (n_t, n_a)
    return {"power": float(simpson(abs_power @ z, x=t)), "effort": float(simpson(e2 @ z, x=t))}


def evaluate_hybrid(
    scn: Scenario, plan: Plan, states: ForwardStates | None = None, n_grid: int = 401, starts: list[HybridStart] | None = None
) -> HybridEvaluation:
    """Replay a hybrid plan adaptively and measure its statistics, margins and transcription error.

    The nominal robot and (with a declared distribution) every collocation point's
    robot are replayed with :func:`chaosplan.integrate.replay_hybrid`; statistics come
    from those replays with the LSCM projector, nothing from the NLP. ``margins`` are
    for the robot(s) the plan was made for, ``margins_family`` over the declared
    distribution (None without one), with the torque bounds on ``mu +/- alpha sigma``
    of the actuated torques and ``terminal_variance`` the slack of ``terminal.variance_max``.

    ``arrays`` (``trajectories.npz``): the keys of
    :func:`~chaosplan.formulations.forward.evaluate_forward`, with ``tau_mean``,
    ``tau_std`` (n_t, nv) the gPC statistics of the replayed torques (``pin.rnea``;
    unactuated columns: the passive torque), ``tau_nominal``/``tau`` the nominal
    robot's, ``tau_points`` (n_cp, n_t, nv), ``qddot`` the nominal robot's
    accelerations, ``actuated`` (n_a,) the actuated joint names,
    ``formulation`` = ``"hybrid"``, and the NLP's ``nlp_*`` arrays with ``states``.
    """
    cfg = scn.config
    hs = _split(scn)
    model = scn.robot.model
    nv = model.nv
    alpha = float(cfg.constraints.alpha)
    act = hs.actuated
    t = np.linspace(0.0, plan.t_f, n_grid)
    frame = report_frame(scn)
    fid = scn.robot.frame_id(frame)
    passive = hs.passive_dict()

    def replay(theta: np.ndarray) -> Any:
        return replay_hybrid(scn.inertia.model_at(theta), plan, scn.q0, scn.v0, t, passive, REPLAY_RTOL, REPLAY_ATOL)

    nominal = replay(scn.inertia.nominal)
    tip_nominal = frame_path(model, fid, nominal.q)
    projector = None
    if scn.gpc is not None:
        coll = scn.gpc.collocation
        thetas = np.asarray(coll.physical_points)
        projector = np.asarray(coll.projector)
        reps = [replay(th) for th in thetas]
        q_points, v_points, tau_points = (np.stack([getattr(r, k) for r in reps]) for k in ("q", "v", "tau"))  # (n_cp, n_t, nv)
        tip_points = np.stack([frame_path(model, fid, r.q) for r in reps])

        def ms(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            c = np.tensordot(projector, x, axes=(1, 0))
            return c[0], np.sqrt(np.sum(c[1:] ** 2, axis=0))

        (q_mean, q_std), (v_mean, v_std), (tip_mean, tip_std), (tau_mean, tau_std) = ms(q_points), ms(v_points), ms(tip_points), ms(tau_points)
    else:
        thetas = np.zeros((0, 0))
        q_points, v_points, tau_points, tip_points = (np.zeros((0, n_grid, d)) for d in (nv, nv, nv, 3))
        q_mean, v_mean, tip_mean, tau_mean = nominal.q, nominal.v, tip_nominal, nominal.tau
        q_std, v_std, tip_std, tau_std = (np.zeros_like(x) for x in (nominal.q, nominal.v, tip_nominal, nominal.tau))

    arrays: dict[str, Any] = {
        "t": t,
        "tau": nominal.tau,
        "tau_mean": tau_mean,
        "tau_std": tau_std,
        "tau_nominal": nominal.tau,
        "tau_points": tau_points,
        "q": nominal.q,
        "qdot": nominal.v,
        "qddot": nominal.a,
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
        "actuated": np.array(hs.actuated_names, dtype=str),
        "formulation": np.array("hybrid"),
    }
    if states is not None:
        arrays.update(states.arrays())

    def torque_margins(mean: np.ndarray, spread: np.ndarray) -> dict[str, float]:
        return {
            "torque_upper": float(np.min(scn.tau_upper[act] - (mean[:, act] + spread[:, act]))),
            "torque_lower": float(np.min((mean[:, act] - spread[:, act]) - scn.tau_lower[act])),
        }

    bound = cfg.terminal.variance_max
    terminal: dict[str, Any] = {
        "error": cfg.terminal.error,
        "error_joints": hs.unactuated_names,
        "frame": frame,
        "variance_max": bound,
        "nominal": _terminal_stats(scn, nominal.q[-1:], nominal.v[-1:], tip_nominal[-1:], np.ones((1, 1))),
        "family": None,
        "nlp": None,
    }
    zero = np.zeros_like(nominal.tau)
    nominal_margins = {**torque_margins(nominal.tau, zero), **_geometric_margins(scn, nominal.q[None], nominal.v[None], np.ones((1, 1)), alpha)}
    objective_replay: dict[str, Any] = {"nominal": _objective_from_replays(scn, t, nominal.tau[None][:, :, act], nominal.v[:, act], None), "family": None}
    family = None
    if projector is not None:
        terminal["family"] = _terminal_stats(scn, q_points[:, -1], v_points[:, -1], tip_points[:, -1], projector)
        family = {**torque_margins(tau_mean, alpha * tau_std), **_geometric_margins(scn, q_points, v_points, projector, alpha)}
        if bound is not None:
            family["terminal_variance"] = float(bound) - terminal["family"]["error_variance"]
        objective_replay["family"] = _objective_from_replays(scn, t, tau_points[:, :, act], nominal.v[:, act], projector)
    transcription = None
    if states is not None:
        tip_nlp = np.stack([frame_path(model, fid, qk[-1:])[0] for qk in states.q])
        terminal["nlp"] = _terminal_stats(scn, states.q[:, -1], states.v[:, -1], tip_nlp, states.projector)
        transcription = transcription_error(scn, plan, states)
    margins = family if scn.uncertain and family is not None else nominal_margins
    return HybridEvaluation(
        arrays=arrays,
        margins=margins,
        margins_family=family,
        transcription=transcription,
        terminal=terminal,
        objective_replay=objective_replay,
        starts=[s.to_dict() for s in (starts or [])],
        actuated=hs.actuated_names,
    )
