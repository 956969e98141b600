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
node (``scripts/benchmark.py`` measures it against RNEA at every collocation point).

Statistics of the torques (orthonormal basis): :math:`\mu = c_0`,
:math:`\sigma^2 = \sum_{j \ge 1} c_j^2`. (Eq. 48 as printed omits the square on
the coefficients; this is the variance of the expansion.)
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping, TextIO

import casadi as ca
import numpy as np

from chaosplan.bspline import fit_free_control_points, joint_line
from chaosplan.errors import ConfigError, PlanningError
from chaosplan.evaluation import Evaluation, evaluate_plan
from chaosplan.formulations.base import Formulation, PlanResult, Start, final_time, solve_starts
from chaosplan.nlp import Problem, symbolic
from chaosplan.plan import Plan
from chaosplan.replay import inverse_replayer
from chaosplan.scenario import Scenario
from chaosplan.terms import JerkInputs, JointBox, Quantities, TorqueBounds, apply_objective
from chaosplan.terms.backoff import collision_term, half_spaces, torque_bounds

__all__ = ["Inverse", "InverseNLP", "build_inverse", "solve_inverse", "torque_coefficient_function"]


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
        head, tail = scn.end_control_points(t_f)
        return np.vstack([head, values["P"], tail]), t_f


def torque_coefficient_function(scn: Scenario, pi_coeffs: np.ndarray) -> ca.Function:
    """``tau_coeffs(q, v, a) -> C`` (nv, n_b): gPC coefficients of the torques at one node (RNEA is linear in the
    dynamic parameters, and the torque of the joint effects in theirs).

    Of two expressions, the one of fewer operations: RNEA once per coefficient row with its numbers in (a row's zero
    parameters fold away, the kinematics shared by ``ca.cse``), or the shared regressor times the rows. Every
    derivative kernel follows from it: on the Panda with an uncertain payload (rows of 70, 4 and 0 parameters)
    RNEA by rows has 1532 operations against the regressor's 3870, its Jacobian 20 483 against 55 779 and its
    weighted Hessian 36 725 against 82 786; the regressor is the smaller one when many rows share the kinematics.

    Args:
        pi_coeffs: gPC coefficients of the points' parameters, (n_b, n_pi [+ n_e]); one row
            for a deterministic robot.
    """
    nv, n_pi = scn.nv, scn.dynamics.n_params
    q, v, a = ca.SX.sym("q", nv), ca.SX.sym("v", nv), ca.SX.sym("a", nv)
    armature = np.asarray(scn.robot.model.armature, dtype=float)
    by_rows = ca.cse(ca.horzcat(*[scn.dynamics.rnea_expr(q, v, a, ca.SX(ca.sparsify(ca.DM(row))), with_armature=k == 0)
                                  for k, row in enumerate(pi_coeffs[:, :n_pi])]))
    shared = ca.mtimes(scn.dynamics.regressor(q, v, a), ca.sparsify(ca.DM(pi_coeffs[:, :n_pi].T)))  # (nv, n_b)
    shared[:, 0] = shared[:, 0] + armature * a
    C = min((by_rows, shared), key=lambda e: ca.Function("count", [q, v, a], [e]).n_instructions())
    if pi_coeffs.shape[1] > n_pi:  # the joint effects (friction, armature, wrenches): linear in their coefficients too
        C = C + ca.mtimes(scn.point_dynamics.effect_regressor(q, v, a), ca.sparsify(ca.DM(pi_coeffs[:, n_pi:].T)))
    return ca.Function("tau_coeffs", [q, v, a], [C], ["q", "v", "a"], ["C"])


def _guess(scn: Scenario, t_f: float, offset: np.ndarray | None = None) -> np.ndarray:
    """Free control points of a start, fitted at the nodes.

    The minimum-jerk path along the straight joint-space line (zero end velocity and
    acceleration, so the guess asks for moderate torques) plus ``offset * sin(pi s)^2``.
    """
    return fit_free_control_points(scn.spline, scn.s_nodes, joint_line(scn, scn.s_nodes, offset), *scn.end_control_points(t_f))


def build_inverse(scn: Scenario, kernels: bool | None = None, terms: Mapping[str, float] | None = None,
                  t_f: float | None = None) -> InverseNLP:
    r"""Build the NLP of Eq. (18) (``mode: deterministic``) or Eq. (50) (``mode: uncertain``).

    Decision variables: the free control points ``P`` and, for a free final
    time, ``t_f``. Constraints at every node: torque bounds (on
    :math:`\mu \pm \alpha\sigma`, Eq. 48/54, when uncertain), half-spaces on frame
    positions (the wall), signed distance to the obstacles. Joint position and velocity
    limits on the control points of the position and velocity splines, so that they
    hold between the nodes too (convex hull).

    Args:
        kernels: Override the formulation's choice of per-node kernels (:meth:`Inverse.kernels`; tests).
        terms: Objective terms other than the run's (the effort start's ``{"effort": 1}``).
        t_f: A fixed final time other than the run's (the effort start's ``task.t_f.initial``).
    """
    nv = scn.nv
    sp = scn.spline
    n_head = n_tail = scn.n_fixed_end
    terms = scn.objective_terms if terms is None else dict(terms)
    if "jerk" in terms and sp.degree < 3:
        raise ConfigError("objective.terms.jerk", "the jerk objective needs a spline of degree >= 3")

    b = Inverse.builder(scn, kernels)
    tf = final_time(b, scn) if t_f is None else b.constant(t_f)
    Pf = b.variable("P", (sp.n_ctrl - n_head - n_tail, nv), x0=_guess(scn, scn.t_f_initial, scn.guesses[0].offset))
    head, tail = scn.end_control_points(tf)
    P = ca.vertcat(symbolic(head), Pf, symbolic(tail))  # (n_ctrl, nv)
    # (N, nv) each: the derivatives in normalised time, lifted into variables with kernels
    # (NLPBuilder.lift: linear in P, so IPOPT's Newton steps are those of the unlifted NLP), then in seconds
    Qn, Vn, An = (b.lift(name, ca.mtimes(sp.basis_casadi(scn.s_nodes, k), P), kernel_argument=True)
                  for k, name in enumerate(("q_nodes", "v_nodes", "a_nodes")))
    Q, V = Qn, Vn / tf
    coeff_fn, C, var = _torque_coefficients(scn, b, (Qn, Vn, An), tf)
    TorqueBounds(*torque_bounds(scn), scn.alpha).apply(b, C[0], var, epigraph_group="sigma_epigraph", sigma_x0=1.0)
    _geometry(scn, b, P, Q, tf)

    Jn = ca.mtimes(sp.basis_casadi(scn.s_nodes, 3), P)
    # Jerk with kernels: a kernel of its own, in normalised time (expanded, a Panda's took 60 s and 7 GB to build)
    jerk = (JerkInputs(coeff_fn, (Qn, Vn, An, Jn), normalised=True) if b.kernels
            else JerkInputs(coeff_fn, (Q, V, An / tf**2, Jn / tf**3)))
    # Eq. (21)-(23), (51)-(53): the velocities are deterministic, the torques uncertain
    apply_objective(b, Quantities(tf, scn.joint_weights, scn.w_nodes, C, V.T, scn.planning_quadrature, jerk=jerk), terms)
    return InverseNLP(scn, b.build(), n_head, n_tail)


def _torque_coefficients(scn: Scenario, b: Any, kinematics: tuple[Any, Any, Any], t_f: Any) -> tuple[ca.Function, list[Any], Any]:
    """The torques' gPC coefficients at every node from the shared regressor (Eq. 42): the per-node function,
    ``n_b`` coefficient matrices ``(nv, N)``, and the variance ``(nv, N)`` (None for one robot)."""
    nv, N = scn.nv, len(scn.s_nodes)
    Qn, Vn, An = kinematics
    pi_coeffs = scn.planning_pi_coeffs()
    n_b = pi_coeffs.shape[0]
    coeff_fn = torque_coefficient_function(scn, pi_coeffs)
    if b.kernels:  # one kernel column per node, vec of its (nv, n_b) coefficients; t_f an argument (affine ones only)
        q, v, a, tf = ca.SX.sym("q", nv), ca.SX.sym("v", nv), ca.SX.sym("a", nv), ca.SX.sym("t_f")
        column = ca.Function("tau_coeffs_column", [q, v, a, tf], [ca.vec(coeff_fn(q, v / tf, a / tf**2))],
                             ["q", "v", "a", "t_f"], ["c"])
        C_all = ca.reshape(b.call(column, Qn.T, Vn.T, An.T, t_f), nv, N * n_b)
    else:
        C_all = coeff_fn.map(N)(Qn.T, (Vn / t_f).T, (An / t_f**2).T)  # (nv, N * n_b): node n is columns n*n_b .. n*n_b + n_b - 1
    C = [C_all[:, j::n_b] for j in range(n_b)]  # n_b of (nv, N)
    var = ca.horzcat(*[ca.sum2(C_all[:, n * n_b + 1 : (n + 1) * n_b] ** 2) for n in range(N)]) if n_b > 1 else None
    return coeff_fn, C, var


def _geometry(scn: Scenario, b: Any, P: Any, Q: Any, t_f: Any) -> None:
    """Joint and velocity limits on the splines' control points, half-spaces and collision at the nodes.

    The limits on the control points of the position and velocity splines hold at every instant by the
    convex hull, not only at the nodes (at the nodes the Panda's and UR5's time-optimal plans passed the
    velocity limits by 0.005-0.007 rad/s in between, and an uncertain Panda effort plan a joint limit by
    0.002 rad; the hull costs the time-optimal ones 0.45 % of t_f).
    """
    nv, N, sp = scn.nv, len(scn.s_nodes), scn.spline
    JointBox("joint_limits", scn.state_lower[:nv], scn.state_upper[:nv]).apply(b, P)
    JointBox("velocity_limits", scn.state_lower[nv:], scn.state_upper[nv:]).apply_hull(b, sp.derivative_control_points(P, 1, 1.0), t_f)
    for h in half_spaces(scn):
        for frame in h.frames:
            h.apply(b, frame, [scn.dynamics.frame_placement(frame).map(N)(Q.T)[0]], np.ones((1, 1)), 0.0)
    collision = collision_term(scn)
    if collision is not None:
        # With kernels (6-7 DOF arms) Q is lifted, so the distances' curvature can join the Hessian
        # (KernelProblem): without it the UR5 took 293 iterations around a sphere. The expanded build
        # of a small robot leaves the distances uncurved: the planar arm passed its box in 46 iterations.
        collision.apply_one(b, Q.T, curvature=b.kernels)


#: ``solver.effort_start: auto`` is on for robots of at most this many joints. Measured: on the planar
#: arm the effort start finds the best optimum where the straight line stops 35-42 % slower; on the UR5
#: and the Panda (t_f set by their velocity limits) both reach the same t_f, and the effort start cost
#: 1.5-2x the time (the UR5 workcell with self-collision: 243 iterations, 49 s, against 98, 11 s).
EFFORT_START_AUTO_MAX_JOINTS = 4


def uses_effort_start(scn: Scenario) -> bool:
    """Whether the solve starts from the effort-optimal plan (``solver.effort_start``)."""
    setting = scn.effort_start_setting
    if setting == "off" or not scn.free_time or "time" not in scn.objective_terms:
        return False
    return setting == "on" or (not scn.guess_set and scn.nv <= EFFORT_START_AUTO_MAX_JOINTS)


def _effort_start(nlp: InverseNLP, progress: TextIO | None) -> tuple[np.ndarray, dict]:
    """The start from the effort-optimal plan of the same constraints at t_f = ``task.t_f.initial``.

    A homotopy, not a guess of our own: the effort-optimal path is smooth and unique enough
    to be found from a straight joint line, and it already takes the shape (on the planar
    arm: the folded elbow) that the time-optimal one needs; started on the line, the
    time-optimal NLP of the planar arm stops at t_f = 1.70 s, from the effort plan at 1.25 s
    (the best known with 30 control points). The effort plan is solved to the run's own
    tolerance: stopped at 1e-4 it left the planar arm in the slow basin. Falls back to
    ``initial_guess`` when the effort plan does not converge (a t_f too short for the torque
    limits), saying so in the record.
    """
    scn = nlp.scenario
    t_f0 = scn.t_f_initial
    aux = build_inverse(scn, terms={"effort": 1.0}, t_f=t_f0)
    if progress is not None:
        progress.write(f"  effort-optimal plan at t_f = {t_f0:g} s (the time-optimal NLP's start)\n")
    try:
        sol, (rec,) = solve_starts([Start("effort", t_f0, aux.problem.start_vector({}))], [aux], Inverse.solver_options(scn), progress)
    except PlanningError as exc:
        return nlp.problem.start_vector({}), {"effort_status": exc.status, "effort_iterations": exc.iterations}
    info = {"effort_status": sol.status, "effort_iterations": sol.iterations, "effort_solve_time": rec["solve_time"]}
    return nlp.problem.start_vector({"t_f": np.array([[t_f0]]), "P": np.asarray(sol.values["P"])}), info


def _starts(nlp: InverseNLP, warm_start: Plan | None) -> list[Start]:
    """The starts to solve: the warm start's plan, else ``solver.initial_guess`` (or the effort-optimal plan,
    :func:`uses_effort_start`) and every ``solver.multistart`` entry."""
    scn = nlp.scenario
    t_f0 = np.array([[scn.t_f_initial]])
    if warm_start is not None:
        P = np.asarray(warm_start.control_points, dtype=float)
        if warm_start.quantity != "q" or P.shape != (scn.spline.n_ctrl, scn.nv) or warm_start.joint_names != scn.robot.joint_names:
            raise ConfigError("solver.warm_start", "the plan is not an inverse plan of this robot and spline")
        x0 = nlp.problem.start_vector({"t_f": np.array([[warm_start.t_f]]), "P": P[nlp.n_head : P.shape[0] - nlp.n_tail]})
        return [Start(scn.warm_start_label, float(warm_start.t_f), x0)]
    # The problem's own x0, with the auxiliary variables (lifted node values, epigraph slacks) following from it.
    first = (Start("effort_start", scn.t_f_initial, lambda progress: _effort_start(nlp, progress)) if uses_effort_start(scn)
             else Start("initial_guess", scn.t_f_initial, nlp.problem.start_vector({})))
    return [first] + [Start(g.label, scn.t_f_initial, nlp.problem.start_vector({"t_f": t_f0, "P": _guess(scn, scn.t_f_initial, g.offset)}))
                      for g in scn.guesses[1:]]


def solve_inverse(nlp: InverseNLP, progress: TextIO | None = None, warm_start: Plan | None = None) -> PlanResult:
    """Solve every start with IPOPT and keep the converged one of least objective (:func:`solve_starts`).

    Args:
        warm_start: An inverse plan of the same robot and spline whose interior control
            points start the NLP (instead of ``solver.initial_guess`` and ``solver.multistart``).

    Returns:
        The plan of the best start; ``starts`` records every start's outcome when there
        was more than one, or the effort-optimal plan started it.

    Raises:
        PlanningError: No start converged (the last failure's status, with every start's).
        ConfigError: A warm start that does not fit.
    """
    starts = _starts(nlp, warm_start)
    best, records = solve_starts(starts, [nlp], Inverse.solver_options(nlp.scenario), progress)
    P, t_f = nlp.control_points(best.values)
    told = len(starts) > 1 or starts[0].label == "effort_start"  # the run says which start won, and how the effort plan ended
    return PlanResult(Plan.from_scenario(nlp.scenario, "inverse", "q", P, t_f), best, starts=records if told else [])


class Inverse(Formulation):
    """Inverse dynamics (Eq. 18, 50): the joints' B-spline; torques by the regressor form of RNEA."""

    name = "inverse"

    @classmethod
    def kernels(cls, scn: Any) -> bool:
        """Kernels for arms of more than 4 joints: their expanded graph's exact Hessian took minutes and
        gigabytes on the 7-DOF arms; a small robot's expanded graph is the fastest."""
        return scn.nv > 4

    @classmethod
    def mu_strategy(cls, scn: Any) -> str:
        """Adaptive for the arms. Measured on the inverse time-optimal UR5 and Panda plans, with a sphere and
        a half-space or without, deterministic or uncertain: adaptive took 20-78 iterations, monotone 30-268."""
        return "adaptive" if scn.nv > 4 else "monotone"

    @classmethod
    def pivot_order(cls, scn: Any) -> int:
        """AMD: MUMPS's own choice took 1.3-3 times its time in the search direction of the uncertain arms' NLPs (the
        Panda's solves 25-50 % shorter; docs/benchmarks_arms.md "MUMPS's ordering"), every bundled inverse plan the same."""
        return 0

    build = staticmethod(build_inverse)
    solve = staticmethod(solve_inverse)
    replayer = staticmethod(inverse_replayer)

    def evaluate(self, scenario: Scenario, result: PlanResult, n_grid: int = 401, transcription: bool = True) -> Evaluation:
        return evaluate_plan(scenario, result.plan, n_grid)  # no transcription: the inverse plan is its own path
