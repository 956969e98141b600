"""What every formulation provides, and the one result type its solve returns.

A formulation (:data:`chaosplan.formulations.FORMULATIONS`) is a short declaration of
what varies between the paper's problems: its decision variables and how every
collocation point's trajectory is produced (inverse: regressor torques along the
joint spline; forward: states through ABA; hybrid: the partitioned equations of
motion). The objective and constraint terms come from :mod:`chaosplan.terms`, the
state transcription from :mod:`chaosplan.transcription`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, TextIO

import numpy as np

from chaosplan.nlp import Problem, Solution
from chaosplan.plan import Plan
from chaosplan.transcription import HermiteSimpson

__all__ = ["Formulation", "PlanResult", "TranscribedNLP", "final_time"]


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


@dataclass(frozen=True)
class Formulation:
    """One planning formulation, as the runner, the CLI, validation and the tests look it up.

    Attributes:
        name: ``inverse``, ``forward`` or ``hybrid`` (the config's ``formulation``).
        build: ``build(scenario) -> nlp``: the NLP, inspectable, not solved (no start computed).
        solve: ``solve(nlp, progress=None, warm_start=None) -> PlanResult``; ``warm_start`` is
            a plan of the same robot that starts the NLP.
        evaluate: ``evaluate(scenario, result, n_grid) -> Evaluation``: the plan replayed
            independently of the NLP over the collocation points.
        replayer: ``replayer(scenario, plan, t, rtol, atol) -> Replayer``: how one drawn
            robot follows the plan (Monte Carlo validation).
    """

    name: str
    build: Callable[..., Any]
    solve: Callable[..., PlanResult]
    evaluate: Callable[..., Any]
    replayer: Callable[..., Any]

    def run(self, scenario: Any, progress: TextIO | None = None, warm_start: Plan | None = None) -> tuple[Any, PlanResult]:
        """Build and solve: ``(nlp, result)``."""
        nlp = self.build(scenario)
        return nlp, self.solve(nlp, progress=progress, warm_start=warm_start)


def final_time(b: Any, scn: Any) -> Any:
    """``t_f`` of an NLP: the variable ``t_f`` within ``task.t_f``'s bounds when free, else the constant."""
    bounds = scn.t_f_bounds
    return b.variable("t_f", (1, 1), lb=bounds[0], ub=bounds[1], x0=scn.t_f_initial) if bounds else b.constant(scn.t_f_initial)
