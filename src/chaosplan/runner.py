"""One run: scenario -> NLP -> IPOPT -> evaluation (:func:`run_scenario`; nothing is written).

This is what ``chaosplan run`` calls; it is importable so scripts and tests can run
a config without the command line. The run folder's files (and ``plan.html``, the
viewer's page) are written a layer above, by :mod:`chaosplan.run_writer`, so that the
runner imports no visualisation.
"""

from __future__ import annotations

import dataclasses
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO


from chaosplan.broad_phase import BroadPhase
from chaosplan.config import RunConfig, load_config
from chaosplan.errors import ConfigError, PlanningError
from chaosplan.evaluation import Evaluation, ForwardEvaluation
from chaosplan.formulations import ForwardNLP, HybridNLP, InverseNLP, PlanResult, get_formulation
from chaosplan.nlp import KernelProblem, Solution, ViolationLabels, bounds_only
from chaosplan.output import RESULT_FORMAT
from chaosplan.plan import Plan
from chaosplan.bspline import quadrature_weights
from chaosplan.refine import (DENSE_TOL, MAX_NODE_DOUBLINGS, REFINE_ROUNDS, SAFETY, active_constraints, dense_breaks, dense_grid_size,
                              describe_break, hard_margins, margin_notes, passes_through, say_why, tightened)
from chaosplan.scenario import Scenario, build_scenario
from chaosplan.terms.backoff import Backoffs, only_bounds_differ


@dataclass
class RunResult:
    """What a run produced.

    Attributes:
        scenario: The resolved run.
        nlp: The formulation's NLP (inspect ``nlp.problem``).
        plan: The portable plan (``plan.json``).
        solution: IPOPT's answer.
        evaluation: The plan replayed independently of the NLP (``trajectories.npz``, margins).
        result: ``result.json``'s content.
        build_time: Seconds to build the NLP.
        planned: The formulation's :class:`~chaosplan.formulations.PlanResult` (with the NLP's states).
    """

    scenario: Scenario
    nlp: InverseNLP | ForwardNLP | HybridNLP
    plan: Plan
    solution: Solution
    evaluation: Evaluation
    result: dict[str, Any]
    build_time: float
    planned: PlanResult | None = None


def objective_name(cfg: RunConfig) -> str:
    """``time``, ``effort``... or ``a*time+b*effort`` for a weighted sum."""
    terms = cfg.objective.terms
    if len(terms) == 1:
        return next(iter(terms))
    return "+".join(f"{w:g}*{n}" for n, w in terms.items())


def warm_start_plan(scn: Scenario, progress: TextIO | None = None, _chain: tuple[Path, ...] = ()) -> Plan | None:
    """The plan of the config named by ``solver.warm_start`` (relative to this config), solved first; None without one.

    The named config is of the same formulation and robot (and hybrid split), or, for a
    ``closed_loop`` run, any plan of the same robot (the controller then tracks that plan's
    motion). Its own warm start is solved before it (a chain, e.g. hybrid -> deterministic
    closed loop -> uncertain closed loop).

    Raises:
        ConfigError: The named config does not load, does not fit, or the chain is a cycle.
        PlanningError: Its solve failed.
    """
    name = scn.config.solver.warm_start
    if name is None:
        return None
    path = Path(str(name))
    if not path.is_absolute():
        path = scn.base_dir / path
    if path.resolve() in _chain:
        raise ConfigError("solver.warm_start", f"{path} is in a cycle of warm starts ({' -> '.join(p.name for p in _chain)} -> {path.name})")
    try:
        cfg, base = load_config(path)
    except ConfigError as exc:
        raise ConfigError("solver.warm_start", str(exc)) from None
    own = scn.config
    if own.formulation == "closed_loop":
        if cfg.robot != own.robot:
            raise ConfigError("solver.warm_start", f"{path} must be a config of the same robot")
    elif cfg.formulation != own.formulation or cfg.robot != own.robot or cfg.hybrid != own.hybrid:
        raise ConfigError("solver.warm_start", f"{path} must be a {own.formulation} config of the same robot" + (" and hybrid split" if own.hybrid else ""))
    inner = build_scenario(cfg, base)
    before = warm_start_plan(inner, progress, _chain + (path.resolve(),))
    if progress is not None:
        progress.write(f"  warm start: solving {path.name} first\n")
    return get_formulation(cfg.formulation).run(inner, progress=progress, warm_start=before)[1].plan


def run_scenario(
    scn: Scenario, progress: TextIO | None = None, n_grid: int = 401, warm_start: Plan | None = None
) -> RunResult:
    """Build, solve and evaluate the plan of a scenario (nothing is written).

    Args:
        scn: The validated run.
        progress: Stream for IPOPT's per-iteration progress (None: quiet).
        n_grid: Times of the evaluation grid.
        warm_start: A plan of the same formulation, robot and spline that starts the NLP
            (e.g. the plan of a neighbouring problem); default: the config's
            ``solver.warm_start`` solved first, else the formulation's own guess.

    Raises:
        PlanningError: IPOPT failed.
        ConfigError: A warm start that does not fit.
    """
    form = get_formulation(scn.config.formulation)
    if warm_start is not None and warm_start.formulation != form.name and form.name != "closed_loop":
        raise ConfigError("solver.warm_start", f"a {warm_start.formulation!r} plan cannot start this {form.name!r} run")
    if warm_start is None:
        warm_start = warm_start_plan(scn, progress)
    times = {"build_time": 0.0, "start_time": 0.0, "setup_time": 0.0, "solve_time": 0.0, "iterations": 0}
    refined, broad, retried = _refine_with_retries(form, scn, warm_start, progress, times, n_grid)
    scn, nlp, planned, ev_dense, refinement = refined
    plan, sol = planned.plan, planned.solution
    # The run's own grid; and the transcription error, which the refinement's dense evaluations leave out
    ev = form.evaluate(scn, planned, n_grid) if refinement["n_grid"] != n_grid or isinstance(ev_dense, ForwardEvaluation) else ev_dense
    h = scn.hybrid  # a hybrid plan's states are its unactuated joints'
    state_joints = list(scn.robot.joint_names) if h is None else [h.joint_names[i] for i in h.unactuated]
    active = active_constraints(nlp.problem, sol, state_joints=state_joints)
    build_time, start_time, setup_time, solve_time = (times[key] for key in ("build_time", "start_time", "setup_time", "solve_time"))
    iterations = times["iterations"]
    cfg = scn.config
    result = {
        "format": RESULT_FORMAT,
        "name": cfg.name,
        "status": sol.status,
        "acceptable_iterate": sol.acceptable_iterate,
        "success": True,
        "formulation": cfg.formulation,
        "mode": cfg.mode,
        "objective": {"name": objective_name(cfg), "value": sol.objective, "terms": sol.terms},
        "t_f": plan.t_f,
        "iterations": iterations,  # over the broad phase's and the refinement's rounds
        "solve_time": solve_time,
        "setup_time": setup_time,
        "build_time": build_time,
        "start_time": start_time,
        "nlp": {"n_variables": nlp.problem.n_x, "n_constraints": nlp.problem.n_g, "n_nodes": len(scn.s_nodes),
                "symbolic": _symbolic(nlp.problem), "compiled_kernels": list(getattr(nlp.problem, "compiled", []))},
        "gpc": scn.gpc.to_dict(cfg.gpc) if scn.gpc is not None else None,
        "alpha": float(cfg.constraints.alpha),
        "self_collision": scn.self_collision.to_dict() if scn.self_collision is not None else None,
        "broad_phase": broad.to_dict() if broad is not None else None,
        "nominal_start": retried["nominal_start"],
        "box_curvature": retried["box_curvature"],
        "margins_nlp": sol.margins,
        "margins": ev.margins,
        "margins_family": ev.margins_family,
        "max_torque_mean_plus_alpha_std": float((abs(ev.arrays["tau_mean"]) + cfg.constraints.alpha * ev.arrays["tau_std"]).max()),
        "refinement": refinement,
        "margins_dense": ev_dense.margins,
        "places": [{"constraint": g, **p} for g, entries in ev_dense.places.items() for p in entries],
        "active": active,
        "t_f_set_by": say_why(active, ev_dense.places, scn.free_time and "time" in scn.objective_terms),
        "margin_notes": margin_notes(scn, ev_dense),
    }
    if isinstance(ev, ForwardEvaluation):
        result.update(ev.result_fields())
    if planned.starts:
        result["starts"] = planned.starts  # every start of the first solve and how it ended; the kept one has the least objective
    result["checks"] = run_checks(result)
    result["success"] = all(c["passed"] for c in result["checks"].values())
    result["peak_memory_mb"] = peak_memory_mb()
    return RunResult(scn, nlp, plan, sol, ev, result, build_time, planned)


def _refine_with_retries(form: Any, scn: Scenario, warm_start: Plan | None, progress: TextIO | None, times: dict[str, Any],
                         n_grid: int) -> tuple[tuple[Any, ...], BroadPhase | None, dict[str, dict[str, Any] | None]]:
    """:func:`_refine`, and again another way when the plan as configured fails (IPOPT, or the dense grid still broken
    after the refinement), where ``solver.nominal_start`` and ``solver.box_curvature`` say so.

    IPOPT's path from the straight joint line through obstacles is where the arms' plans failed
    (``scripts/benchmark_problems.py``), and each retry answers one way it went wrong:

    * ``box_curvature`` (inverse plans of arms with box obstacles): without the robot-box distances' curvature an
      uncertain UR5 and an uncertain xArm7 problem stopped at IPOPT's 3000 iterations within 1e-5 of feasibility; with
      it they converged in 136 and 91 iterations (it is not the default: on a third problem it led the deterministic
      plan to t_f 9.6 s, where without it the plan is 0.506 s).
    * ``nominal_start`` (uncertain inverse plans): an uncertain UR5 NLP pushed t_f to its upper bound to get clear
      and ended at 9.4 s with the wrist 8 cm through a 4 cm sphere between the nodes, where the nominal robot's plan
      (0.504 s, 369 iterations) started it at 0.506 s in 125 iterations. The nominal plan is one solve of the same
      constraints for the nominal robot (``mode: deterministic``).

    ``on`` applies one from the start, ``auto`` as a retry, in that order (the one-solve retry first), and the first
    plan whose checks pass is kept (else the first one, as configured). An attempt that a retry follows stops at
    :data:`RETRY_BUDGET` iterations or once it has stalled for :data:`STALL_WINDOW` (status ``Stalled``), and a
    first plan that passes through an obstacle between the nodes is not refined then (on that UR5 problem its
    back-offs and doubled nodes cost 60 s and failed). Every attempt's iterations and time count in the run's.

    Returns:
        :func:`_refine`'s result, the broad phase of the plan kept, and ``result.json``'s ``nominal_start`` and
        ``box_curvature`` (None where they do not apply).
    """
    records = _retry_records(form, scn, warm_start)
    start = warm_start
    for name, record in records.items():
        if record is not None and record["setting"] == "on":
            record.update(used=True, reason=f"solver.{name}: on")
            if name == "nominal_start":
                start = _nominal_plan(form, scn, progress, times, record)
            else:
                scn = _with_box_curvature(scn)
    retries = [name for name, record in records.items() if record is not None and record["setting"] == "auto"]
    configured = scn.config.solver.max_iter

    def attempt(name: str | None, more: bool) -> tuple[tuple[Any, ...], BroadPhase | None]:
        """One attempt: as configured (``name`` None) or with retry ``name``; stopped at the budget when ``more`` follow."""
        s, st = _with_limits(scn, min(configured, RETRY_BUDGET), STALL_WINDOW) if more else scn, start
        if name == "box_curvature":
            s = _with_box_curvature(s)
        elif name == "nominal_start":
            st = _nominal_plan(form, s, progress, times, records[name])
        b = BroadPhase.of(s, st)
        return _refine(form, s, b, st, progress, times, n_grid, stop_if_through=more), b

    kept, error, reason = None, None, None
    try:
        kept = attempt(None, bool(retries))
    except PlanningError as exc:
        error, reason = exc, str(exc)
    if kept is not None and kept[0][4]["broken"]:
        reason = f"dense_grid: {describe_break(kept[0][4]['broken'][0])}"
    for k, name in enumerate(retries if reason is not None else []):
        record = records[name]
        assert record is not None
        record.update(used=True, reason=reason)
        if progress is not None:
            progress.write(f"  the plan failed ({reason}): solving again with solver.{name} (auto)\n")
        try:
            out = attempt(name, k + 1 < len(retries))
        except PlanningError as exc:
            record.update(passed=False, error=str(exc))
            reason = str(exc)
            continue
        record["passed"] = not out[0][4]["broken"]
        if record["passed"]:
            kept = out
            break
        reason = f"dense_grid: {describe_break(out[0][4]['broken'][0])}"
    if kept is None:
        raise error from None  # the plan as configured failed (within the budget), and every retry: its failure is the run's
    return (_with_limits(kept[0][0], configured, None), *kept[0][1:]), kept[1], records  # config.yaml: the configured max_iter


def _retry_records(form: Any, scn: Scenario, warm_start: Plan | None) -> dict[str, dict[str, Any] | None]:
    """``result.json``'s ``box_curvature`` and ``nominal_start`` before the solve (None where they do not apply), in the
    order of the retries: the one-solve retry first."""
    solver, inverse = scn.config.solver, form.name == "inverse"
    records: dict[str, dict[str, Any] | None] = {"box_curvature": None, "nominal_start": None}
    if (inverse and solver.box_curvature != "off" and form.kernels(scn) and scn.distance is not None
            and bool(scn.distance.box_pairs.any())):
        records["box_curvature"] = {"setting": solver.box_curvature, "used": False, "reason": None}
    if inverse and scn.uncertain and warm_start is None and solver.nominal_start != "off":
        records["nominal_start"] = {"setting": solver.nominal_start, "used": False, "reason": None}
    return records


#: The iterations of an attempt that a retry follows (``solver.nominal_start``, ``solver.box_curvature``: ``auto``), at
#: most: the benchmark's plans that converged took 60-700 iterations, the ones that failed ran to 3000 (200 s on a
#: loaded machine) before a retry that converged in about a hundred.
RETRY_BUDGET = 1000
#: ... and stops once its objective has stalled for this many iterations (:class:`~chaosplan.acceptable.IterateRecorder`):
#: that UR5 problem's first attempt stalled from iteration 120 to its budget.
STALL_WINDOW = 200


def _with_limits(scn: Scenario, max_iter: int, stall_window: int | None) -> Scenario:
    """``scn`` with ``solver.max_iter`` set to ``max_iter`` and its solves' ``stall_window`` (``scn`` itself where both are)."""
    solver = scn.config.solver
    if max_iter == solver.max_iter and stall_window == scn.stall_window:
        return scn
    config = scn.config.model_copy(update={"solver": solver.model_copy(update={"max_iter": max_iter})})
    return dataclasses.replace(scn, config=config, stall_window=stall_window)


def _with_box_curvature(scn: Scenario) -> Scenario:
    """``scn`` whose distances give IPOPT the box obstacles' curvature too (``solver.box_curvature``)."""
    assert scn.distance is not None
    return dataclasses.replace(scn, distance=scn.distance.with_box_curvature())


def _nominal_plan(form: Any, scn: Scenario, progress: TextIO | None, times: dict[str, Any], record: dict[str, Any]) -> Plan:
    """The nominal robot's plan of ``scn``'s constraints (one solve, with the broad phase), recorded in ``record``."""
    nominal = dataclasses.replace(scn, config=scn.config.model_copy(update={"mode": "deterministic"}), backoffs=Backoffs())
    if progress is not None:
        progress.write("  the nominal robot's plan first (solver.nominal_start)\n")
    before = dict(times)
    _, planned = _solve(form, nominal, BroadPhase.of(nominal, None), None, progress, times)
    record["nominal"] = {"status": planned.solution.status, "iterations": times["iterations"] - before["iterations"],
                         "t_f": float(planned.plan.t_f), "solve_time": times["solve_time"] - before["solve_time"]}
    return planned.plan


def _doubled_nodes(scn: Scenario) -> Scenario:
    """``scn`` with ``trajectory.n_nodes`` doubled (``2 n - 1``: the old nodes stay nodes, Simpson's rule still applies)."""
    cfg = scn.config
    n = 2 * len(scn.s_nodes) - 1
    s_nodes, w_nodes = quadrature_weights(n)
    config = cfg.model_copy(update={"trajectory": cfg.trajectory.model_copy(update={"n_nodes": n})})
    return dataclasses.replace(scn, config=config, s_nodes=s_nodes, w_nodes=w_nodes, backoffs=Backoffs())


def _refine(form: Any, scn: Scenario, broad: BroadPhase | None, warm_start: Plan | None, progress: TextIO | None,
            times: dict[str, Any], n_grid: int, stop_if_through: bool = False) -> tuple[Scenario, Any, PlanResult, Any, dict[str, Any]]:
    """Solve, check the claims on the dense grid, back the broken bounds off and solve again from the plan.

    At most :data:`~chaosplan.refine.REFINE_ROUNDS` refinement solves; if the dense grid still breaks, the
    nodes are doubled (at most :data:`~chaosplan.refine.MAX_NODE_DOUBLINGS` times) and the back-offs start
    again from none. The evaluation is always against the claimed bounds. ``stop_if_through``: no refinement
    when the first plan passes through an obstacle between the nodes (:func:`~chaosplan.refine.passes_through`;
    the caller has a better start to try).

    Returns:
        The scenario solved last (its nodes), its NLP, its plan, the dense-grid evaluation and
        ``result.json``'s ``refinement``.
    """
    backoffs, rounds, doublings, starts, failed = Backoffs(), [], 0, [], []
    warm_solution = None  # the last solve's solution, while the next NLP is the same one with other bounds
    last = None  # the last plan solved, its scenario and evaluation: what a failed refinement solve falls back to
    while True:
        n_dense = dense_grid_size(n_grid, len(scn.s_nodes))
        try:
            nlp, planned = _solve(form, dataclasses.replace(scn, backoffs=backoffs) if backoffs else scn, broad, warm_start, progress, times,
                                  warm_solution, last[1] if warm_solution is not None and last is not None else None)
        except PlanningError as exc:
            if last is None:  # the first solve: the NLP as configured fails
                raise
            # The back-offs asked more than the robot can give (a bound tightened at a node where it is
            # already nearly active at rest): fewer between-node excesses need more nodes, not more back-off
            failed.append({"round": len(rounds), "n_nodes": len(scn.s_nodes), "backoffs": backoffs.to_list(), "error": str(exc)})
            if doublings < MAX_NODE_DOUBLINGS:
                scn, backoffs, warm_solution = _doubled_nodes(scn), Backoffs(), None
                doublings += 1
                if progress is not None:
                    progress.write(f"  refinement round {len(rounds)} failed to solve ({exc}): doubling the nodes to "
                                   f"{len(scn.s_nodes)} and solving again from the plan without back-offs\n")
                continue
            scn, nlp, planned, ev, breaks, backoffs = last
            if progress is not None:
                progress.write(f"  refinement round {len(rounds)} failed to solve ({exc}): the last plan solved stands\n")
            break
        ev = form.evaluate(scn, planned, n_dense, transcription=False)  # the margins; the plan kept is evaluated with it (run_scenario)
        breaks = dense_breaks(ev.places)
        starts = starts if rounds else planned.starts  # the first solve's starts (the refinement's start from the plan)
        rounds.append({"round": len(rounds), "n_nodes": len(scn.s_nodes), "status": planned.solution.status,
                       "acceptable_iterate": planned.solution.acceptable_iterate, "iterations": int(planned.solution.iterations),
                       "t_f": float(planned.plan.t_f), "objective": float(planned.solution.objective),
                       "backoffs": backoffs.to_list(), "margins": hard_margins(ev.margins, ev.places), "broken": breaks})
        last = (scn, nlp, planned, ev, breaks, backoffs)
        if not breaks:
            break
        through = passes_through(breaks, scn.config.constraints.collision.margin) if stop_if_through and len(rounds) == 1 else None
        if through is not None:
            if progress is not None:
                progress.write(f"  dense grid ({n_dense} times): the plan passes through an obstacle between the nodes "
                               f"({describe_break(through)}): not refined\n")
            break
        warm_start = planned.plan
        if sum(1 for r in rounds if r["n_nodes"] == len(scn.s_nodes)) <= REFINE_ROUNDS:
            backoffs, action, warm_solution = tightened(backoffs, breaks), "backing the bounds off", planned.solution
        elif doublings < MAX_NODE_DOUBLINGS:
            scn, backoffs, action = _doubled_nodes(scn), Backoffs(), f"doubling the nodes to {2 * len(scn.s_nodes) - 1}"
            doublings, warm_solution = doublings + 1, None
        else:
            break
        if progress is not None:
            progress.write(f"  dense grid ({n_dense} times): {len(breaks)} broken, worst {describe_break(breaks[0])}: "
                           f"{action} and solving again from the plan (refinement round {len(rounds)})\n")
    if progress is not None and len(rounds) > 1:
        progress.write(f"  dense grid ({n_dense} times): {'holds' if not breaks else f'{len(breaks)} still broken'} "
                       f"after {len(rounds) - 1} refinement round(s)\n")
    refinement = {"n_grid": n_dense, "tolerance": DENSE_TOL, "safety": SAFETY, "max_rounds": REFINE_ROUNDS,
                  "max_node_doublings": MAX_NODE_DOUBLINGS, "rounds": len(rounds) - 1, "node_doublings": doublings,
                  "n_nodes": len(scn.s_nodes), "converged": not breaks, "backoffs": backoffs.to_list(),
                  "margins_before": rounds[0]["margins"], "margins_after": rounds[-1]["margins"],
                  "broken": breaks, "history": rounds, "failed_solves": failed}
    return scn, nlp, dataclasses.replace(planned, starts=starts), ev, refinement


def _solve(form: Any, scn: Scenario, broad: BroadPhase | None, warm_start: Plan | None, progress: TextIO | None,
           times: dict[str, Any], warm_solution: Any = None, last_nlp: Any = None) -> tuple[Any, PlanResult]:
    """Build and solve the NLP of ``scn`` (with the broad phase's rounds), adding the times and iterations to ``times``.

    ``warm_solution``: the solution of the same NLP with other bounds (the last refinement round's): IPOPT starts
    from its variables and multipliers where the new NLP has their sizes (:attr:`chaosplan.nlp.Problem.warm`).
    ``last_nlp``: that round's NLP, whose derivatives the new one takes where only bounds moved (:func:`_build`)."""
    while True:
        t0 = time.perf_counter()
        target = broad.scenario(scn) if broad is not None else scn  # the pairs the broad phase keeps
        nlp, last_nlp = _build(form, target, last_nlp), None
        nlp.problem.labels = ViolationLabels.of(target)  # names a failure's violations
        nlp.problem.warm = warm_solution
        round_build = time.perf_counter() - t0
        times["build_time"] += round_build
        if progress is not None:
            pairs = f", {int(broad.kept.sum())} of {broad.kept.size} collision pairs (broad phase)" if broad is not None else ""
            progress.write(f"  NLP: {nlp.problem.n_x} variables, {nlp.problem.n_g} constraints{pairs} (built in {round_build:.2f} s)\n")
        t0 = time.perf_counter()
        try:
            planned = form.solve(nlp, progress=progress, warm_start=warm_start)
        except PlanningError as exc:  # a solve that fails counts too (a refinement round the run goes on from)
            times["iterations"] += int(exc.iterations)
            times["solve_time"] += time.perf_counter() - t0  # its setup with it: the error does not say how long
            raise
        # The solve's time outside the kept start's nlpsol and IPOPT: the start's replays, other starts
        times["start_time"] += time.perf_counter() - t0 - planned.solution.setup_time - planned.solution.solve_time
        times["setup_time"] += planned.solution.setup_time
        times["solve_time"] += planned.solution.solve_time
        times["iterations"] += planned.solution.iterations
        if broad is None:
            return nlp, planned
        added, broken = broad.update(scn, planned, round_build)
        if not added:
            return nlp, planned
        if progress is not None:
            progress.write(f"  broad phase: {len(added)} pairs left out came within {broad.threshold:g} m of the plan "
                           f"({', '.join(added[:4])}{', ...' if len(added) > 4 else ''}): solving again from "
                           f"{'the same start (the plan went through one)' if broken else 'the plan'}\n")
        if not broken:
            warm_start = planned.plan


def _build(form: Any, target: Scenario, last_nlp: Any = None) -> Any:
    """``form``'s NLP of ``target``. When ``last_nlp`` is the NLP of a scenario that differs from ``target`` in the
    back-offs of bounds alone (:func:`~chaosplan.terms.backoff.only_bounds_differ`: a refinement round), it is
    that NLP with ``target``'s bounds (:meth:`~chaosplan.nlp.Problem.with_bounds`): the build computes the numbers
    only (:func:`~chaosplan.nlp.bounds_only`), not the derivatives again (0.2-0.3 s an arm's round)."""
    if last_nlp is not None and form.bounds_only_rebuilds and only_bounds_differ(last_nlp.scenario, target):
        with bounds_only():
            fresh = form.build(target)
        problem = last_nlp.problem.with_bounds(fresh.problem)
        if problem is not None:
            return dataclasses.replace(last_nlp, scenario=target, problem=problem)
    return form.build(target)


def _symbolic(problem: Any) -> str:
    """How the NLP was built (the formulation's policy): ``kernels`` or ``sx`` (one expanded graph)."""
    return "kernels" if isinstance(problem, KernelProblem) else "sx"


def run_checks(result: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """The run's own checks of its plan, independent of the NLP: ``{name: {passed, detail}}``.

    ``dense_grid``: every hard constraint the plan claims (torque bounds, collision and
    half-space margins, joint and velocity limits) holds on the dense evaluation grid, not
    only at the NLP's nodes (after the refinement of :func:`run_scenario`).
    ``transcription`` (forward and hybrid plans): the adaptive replay of every
    collocation point's robot stays within ``transcription.tolerance`` of the states
    the NLP believed. A plan that fails a check is not a success, whatever IPOPT said.
    """
    checks: dict[str, dict[str, Any]] = {}
    ref = result.get("refinement")
    if ref is not None:
        breaks = ref["broken"]
        detail = (f"every hard constraint holds on the {ref['n_grid']}-point grid" if not breaks else
                  f"{'; '.join(describe_break(b) for b in breaks[:3])}{f' (and {len(breaks) - 3} more)' if len(breaks) > 3 else ''} "
                  f"on the {ref['n_grid']}-point grid, after {ref['rounds']} refinement round(s) of backed-off bounds")
        checks["dense_grid"] = {"passed": not breaks, "detail": detail}
    tr = result.get("transcription")
    if tr is not None:
        detail = f"max |q_NLP - q_replay| = {tr['max_abs_q_error']:.3g} rad against transcription.tolerance {tr['tolerance']:g} rad"
        step = tr.get("max_abs_q_step_error")
        if not tr["within_tolerance"] and step is not None:
            if step <= tr["tolerance"]:
                gain = tr.get("open_loop_gain")
                closed = result.get("formulation") == "closed_loop"
                cure = ("stiffer or better-placed gains (controller) or more trajectory.n_nodes" if closed
                        else "the plan is right for the model, and only a controller tracking it (feedback) can follow it: "
                        "plan the closed loop (formulation: closed_loop), or a shorter move")
                detail += (f"; over one interval from the NLP's own states the error is {step:.3g} rad (within the tolerance)"
                           + (f", but the {'closed' if closed else 'open'}-loop dynamics amplify state errors by up to {gain:.3g}" if gain is not None else "")
                           + f": {cure}")
            else:
                detail += (f"; over one interval from the NLP's own states the error is {step:.3g} rad: the transcription "
                           "is too coarse here (more trajectory.n_nodes)")
        checks["transcription"] = {"passed": bool(tr["within_tolerance"]), "detail": detail}
    return checks


def failed_checks(result: dict[str, Any]) -> list[str]:
    """One line per failed check of ``result.json`` (empty when the plan passed them all)."""
    return [f"{name}: {c['detail']}" for name, c in result.get("checks", {}).items() if not c["passed"]]


def peak_memory_mb() -> float:
    """This process's peak resident memory so far [MB] (``getrusage``; Linux reports KiB, macOS bytes)."""
    import resource

    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return float(rss) / (1024.0 * 1024.0 if sys.platform == "darwin" else 1024.0)


def run_folder_config(scn: Scenario) -> dict[str, Any]:
    """The validated config of a run as a plain mapping, self-contained for its run folder.

    The keys the user set, with their validated values (angles written as ``pi/6``
    become numbers; defaults stay implicit, so ``parse_config`` accepts the mapping
    again and gives the same config). A ``robot.urdf`` that is a URDF path relative
    to the config's folder becomes absolute, so the run folder can be read from
    anywhere; robot names (``planar_2link``, ``erd:ur5``) stay names.
    """
    data = scn.config.model_dump(mode="python", exclude_unset=True)
    name = scn.config.robot.urdf
    is_path = not name.startswith("erd:") and (name.endswith(".urdf") or os.sep in name or "/" in name)
    if is_path and not Path(name).is_absolute():
        data["robot"]["urdf"] = str(scn.robot.urdf_path)
    # Mesh obstacles' files and scene URDFs, relative to the config's folder, become absolute too.
    cons = data.get("constraints", {})
    for i, ob in enumerate(cons.get("obstacles", [])):
        if isinstance(ob, dict) and ob.get("shape") == "mesh" and "file" in ob:
            ob["file"] = scn.obstacles[i].file
    scene = cons.get("scene")
    for entry, sc in zip(scene if isinstance(scene, list) else [scene] if scene else [], scn.scenes):
        entry["urdf"] = sc.urdf
    # So do the package folders and an SRDF named by path.
    robot = data.get("robot", {})
    if robot.get("package_dirs"):
        robot["package_dirs"] = [str((Path(scn.base_dir) / d).resolve()) for d in robot["package_dirs"]]
    sc_cfg = cons.get("self_collision")
    if isinstance(sc_cfg, dict) and sc_cfg.get("srdf") not in (None, "auto", "none"):
        sc_cfg["srdf"] = str((Path(scn.base_dir) / sc_cfg["srdf"]).resolve())
    return data
