"""What every formulation provides: the :class:`Formulation` interface, the one start loop
(:func:`solve_starts`) and the one result type its solve returns.

A formulation (:data:`chaosplan.formulations.FORMULATIONS`) states what varies between the
paper's problems: its decision variables and how every collocation point's trajectory is
produced (inverse: regressor torques along the joint spline; forward: states through ABA;
hybrid: the partitioned equations of motion; closed loop: the controller in the loop). The
objective and constraint terms come from :mod:`chaosplan.terms`, the state transcription
from :mod:`chaosplan.transcription`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any, Callable, ClassVar, TextIO

import numpy as np

from chaosplan.errors import PlanningError
from chaosplan.formulations.support import SUPPORT, Support
from chaosplan.nlp import NLPBuilder, Problem, Solution
from chaosplan.plan import Plan
from chaosplan.transcription import HermiteSimpson

__all__ = ["Formulation", "PlanResult", "Start", "TranscribedNLP", "final_time", "solve_starts"]


@dataclass
class TranscribedNLP:
    """What the NLPs that integrate states share (forward and hybrid).

    Attributes:
        scenario: The validated run.
        problem: The NLP (inspect ``problem.n_x``, ``problem.n_g``, ``problem.group_slices``).
        thetas: Parameter values of the state trajectories, ``(n_cp, n_params)``.
        pi_points: Their dynamic parameters, ``(n_cp, n_pi)``.
        projector: LSCM projector, ``(n_b, n_cp)`` (``[[1]]`` when deterministic).
        transcription: The Hermite-Simpson transcription of the states.
    """

    scenario: Any
    problem: Problem
    thetas: np.ndarray
    pi_points: np.ndarray
    projector: np.ndarray
    transcription: HermiteSimpson

    @property
    def n_cp(self) -> int:
        return int(self.pi_points.shape[0])

    @property
    def s_mid(self) -> np.ndarray:
        """Normalised midpoint times, ``(N - 1,)``."""
        return self.transcription.s_mid


@dataclass
class PlanResult:
    """What a formulation's solve returns.

    Attributes:
        plan: The portable plan (:class:`~chaosplan.plan.Plan`).
        solution: IPOPT's answer (objective, terms, status, iterations, times, margins).
        states: The trajectories the NLP believes in (forward and hybrid plans), None for inverse plans.
        starts: The starts tried and how each ended (hybrid plans), as dicts for ``result.json``.
    """

    plan: Plan
    solution: Solution
    states: Any = None
    starts: list[dict[str, Any]] = field(default_factory=list)


@dataclass
class Start:
    """One start of an NLP: its label (``result.json``'s ``starts``), its t_f and its ``x0``.

    ``x0`` is IPOPT's start, or a callable ``progress -> (x0, info)`` for a start that is itself
    solved for (the inverse effort-optimal plan), ``info`` joining the start's record, or that costs
    replays (:func:`lazy`): not called when IPOPT starts from the last refinement round's solution.
    """

    label: str
    t_f0: float
    x0: np.ndarray | Callable[[TextIO | None], tuple[np.ndarray, dict[str, Any]]]


def lazy(x0: Callable[[], np.ndarray]) -> Callable[[TextIO | None], tuple[np.ndarray, dict[str, Any]]]:
    """A :class:`Start`'s ``x0`` computed only when a solve needs it: a refinement round's NLP starts from the last
    round's solution (:attr:`~chaosplan.nlp.Problem.warm_fits`), and the start from the plan, every point's robot
    replayed (and the closed loop's lifted torques), would be thrown away (0.8 s of the Panda shelf closed loop's round)."""
    return lambda progress: (x0(), {})


def _no_start_converged(records: list[dict[str, Any]], last: PlanningError) -> PlanningError:
    summary = "; ".join(f"{r['label']}: {r['status']} after {r['iterations']} iterations" for r in records)
    return PlanningError(last.status, last.iterations, last.max_violation, detail=f"no start converged ({summary})"
                         + (f"; the last start's largest violations: {'; '.join(last.violations)}" if last.violations else ""),
                         violations=last.violations)


def solve_starts(
    starts: list[Start],
    stages: list[Any],
    options: dict[str, Any],
    progress: TextIO | None = None,
    carry_over: Callable[[Any, np.ndarray, Any], np.ndarray] | None = None,
    describe: Callable[[Any], str] | None = None,
) -> tuple[Solution, list[dict[str, Any]]]:
    """Solve every start through every stage and keep the converged one of least objective.

    The one start loop of every formulation: multistart (``starts``), warm start (one start), and
    continuation (``stages``: the NLPs every start goes through in order, the last one the run's; each
    stage starts from the last one's solution, moved by ``carry_over(done, x, next)`` when their
    variables differ).

    Args:
        starts: The starts; their ``x0`` are laid out for the last stage's NLP.
        stages: NLPs with a ``problem`` (:class:`~chaosplan.nlp.Problem`).
        options: :meth:`~chaosplan.nlp.Problem.solve`'s keyword arguments.
        describe: A stage's words in the progress lines (its spread).

    Returns:
        The best solution and every start's record (label, t_f0, status, objective, iterations
        and solve_time summed over the stages, kept).

    Raises:
        PlanningError: No start converged: the one start's failure, or a summary of every start's.
    """
    best: Solution | None = None
    last: PlanningError | None = None
    records: list[dict[str, Any]] = []
    tell = len(starts) > 1 or len(stages) > 1
    for start in starts:
        rec: dict[str, Any] = {"label": start.label, "t_f0": start.t_f0, "status": "not run", "objective": None,
                               "iterations": 0, "solve_time": 0.0, "kept": False}
        records.append(rec)
        t0 = time.perf_counter()
        try:
            x0 = start.x0
            if callable(x0) and len(stages) == 1 and stages[0].problem.warm_fits:
                x0 = None  # IPOPT starts from the last round's solution (Problem.warm), not from this start
            elif callable(x0):
                x0, info = x0(progress)
                rec.update(info)
            prev = stages[-1]  # the layout of x0
            for stage in stages:
                if carry_over is not None:
                    x0 = carry_over(prev, x0, stage)
                if progress is not None and tell:
                    progress.write(f"  start {start.label} (t_f0 = {start.t_f0:.3f} s){describe(stage) if describe else ''}\n")
                sol = stage.problem.solve(x0=x0, progress=progress, **options)
                rec["iterations"] += sol.iterations
                prev, x0 = stage, sol.x
        except PlanningError as exc:
            rec.update(status=exc.status, solve_time=time.perf_counter() - t0)
            rec["iterations"] += exc.iterations
            last = exc
            continue
        rec.update(status=sol.status, objective=sol.objective, solve_time=time.perf_counter() - t0)
        if best is None or sol.objective < best.objective:
            best = sol
            for r in records:
                r["kept"] = r is rec
    if best is None:
        assert last is not None
        raise last if len(starts) == 1 else _no_start_converged(records, last)
    return best, records


class Formulation:
    """One planning formulation: its declaration, its NLP policy, build, solve, evaluation and replayer.

    The runner, the CLI, validation and the tests look a formulation up by its config name
    (:func:`chaosplan.formulations.get_formulation`) and call it through this interface. A
    subclass sets :attr:`name` and provides :meth:`build`, :meth:`solve`, :meth:`evaluate` and
    :meth:`replayer` (the first, second and last are its module's functions); its declaration (:attr:`supports`) is in :mod:`chaosplan.formulations.support`,
    where the config's validation reads it.
    """

    #: The config's ``formulation``.
    name: ClassVar[str] = ""
    #: Whether :meth:`build`'s NLP object is its scenario, its problem and fields that back-offs of bounds do not
    #: change, so that a refinement round may take the last round's NLP with new bounds
    #: (:func:`chaosplan.runner._build`; ``tests/test_refine_reuse.py`` checks each formulation).
    bounds_only_rebuilds: ClassVar[bool] = True

    @property
    def supports(self) -> Support:
        """What this formulation builds (objective terms, constraints, sections, solver keys)."""
        return SUPPORT[self.name]

    # ---- NLP policy: the measured best per case (docs/design.md), not a config switch

    @classmethod
    def kernels(cls, scn: Any) -> bool:
        """Whether the NLP keeps its per-node Functions as kernels (:class:`~chaosplan.nlp.KernelProblem`)."""
        return True

    @classmethod
    def mu_strategy(cls, scn: Any) -> str:
        """IPOPT's barrier update when ``solver.mu_strategy`` is ``auto``."""
        return "monotone"

    @classmethod
    def pivot_order(cls, scn: Any) -> int:
        """MUMPS's ordering (IPOPT's ``mumps_pivot_order``) when ``solver.mumps_pivot_order`` is ``auto``: MUMPS's own
        choice, IPOPT's default (with AMD the bundled hybrid swing-up of the narrow family ended in another local
        optimum, 27.37 J against 26.24, and the Panda jog took 127 iterations against 52)."""
        return 7

    @classmethod
    def builder(cls, scn: Any, kernels: bool | None = None) -> NLPBuilder:
        """An :class:`~chaosplan.nlp.NLPBuilder` with this formulation's policy (``kernels`` overrides it: tests)."""
        return NLPBuilder(kernels=cls.kernels(scn) if kernels is None else kernels, compile=scn.compile)

    @classmethod
    def solver_options(cls, scn: Any) -> dict[str, Any]:
        """:meth:`~chaosplan.nlp.Problem.solve`'s keyword arguments: ``solver``'s, the barrier update and MUMPS's
        ordering resolved."""
        mu = cls.mu_strategy(scn) if scn.mu_setting == "auto" else scn.mu_setting
        order = cls.pivot_order(scn) if scn.pivot_order_setting == "auto" else int(scn.pivot_order_setting)
        return {**scn.solver_options, "mumps_pivot_order": order, "extra_options": {"ipopt.mu_strategy": mu}}

    # ---- what a formulation does

    def build(self, scenario: Any) -> Any:
        """The NLP, inspectable, not solved (no start computed)."""
        raise NotImplementedError

    def solve(self, nlp: Any, progress: TextIO | None = None, warm_start: Plan | None = None) -> PlanResult:
        """Solve ``nlp``; ``warm_start`` is a plan of the same robot that starts it."""
        raise NotImplementedError

    def evaluate(self, scenario: Any, result: PlanResult, n_grid: int = 401, transcription: bool = True) -> Any:
        """The plan replayed independently of the NLP over the collocation points (an ``Evaluation``); forward,
        hybrid and closed-loop plans with ``transcription`` measure the replay check too (else it is None)."""
        raise NotImplementedError

    def replayer(self, scenario: Any, plan: Plan, t: np.ndarray, rtol: float, atol: float) -> Any:
        """How one drawn robot follows the plan (Monte Carlo validation): a ``Replayer``."""
        raise NotImplementedError

    def run(self, scenario: Any, progress: TextIO | None = None, warm_start: Plan | None = None) -> tuple[Any, PlanResult]:
        """Build and solve: ``(nlp, result)``."""
        nlp = self.build(scenario)
        return nlp, self.solve(nlp, progress=progress, warm_start=warm_start)


def final_time(b: Any, scn: Any) -> Any:
    """``t_f`` of an NLP: the variable ``t_f`` within ``task.t_f``'s bounds when free, else the constant."""
    bounds = scn.t_f_bounds
    return b.variable("t_f", (1, 1), lb=bounds[0], ub=bounds[1], x0=scn.t_f_initial) if bounds else b.constant(scn.t_f_initial)
