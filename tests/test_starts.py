"""IPOPT's starts cost no more than they must.

* A kernel problem's start expands its kernels in SX once for all its auxiliary variables, and the start is the
  one an expansion per variable gives, bit for bit (``KernelProblem.start_vector``).
* A refinement round that IPOPT starts from the last round's solution computes no start from the plan
  (``formulations.base.lazy``): a start it would throw away replays every point's robot.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import casadi as ca
import numpy as np
import pytest
from conftest import PLANAR_CLOSED_LOOP

from chaosplan.api import load_scenario
from chaosplan.formulations import get_formulation
from chaosplan.formulations.base import Start, lazy, solve_starts
from chaosplan.formulations.forward import ForwardNLP
from chaosplan.nlp import KernelProblem, Problem
from chaosplan.runner import run_scenario

REPO = Path(__file__).resolve().parents[1]

#: The planar closed loop with computed torque and its gains optimised (the gains couple every node's kernels)
CLOSED_LOOP = {**PLANAR_CLOSED_LOOP, "controller": {"law": "computed_torque", "kp": [60, 60], "kd": [10, 10], "feedforward": "zero",
                                                   "optimize_gains": True, "kp_bounds": {"lower": 20, "upper": 200},
                                                   "kd_bounds": {"lower": 5, "upper": 40}}}


@pytest.mark.parametrize("case", ["planar", "ur5"])
def test_a_kernel_problems_start_expands_its_kernels_once_and_is_the_start_of_one_expansion_per_variable(
        case: str, monkeypatch: pytest.MonkeyPatch) -> None:
    spec = CLOSED_LOOP if case == "planar" else REPO / "configs" / "ur5_closed_loop.yaml"
    scn = load_scenario(spec)
    nlp = get_formulation(scn.config.formulation).build(scn)
    problem = nlp.problem
    assert isinstance(problem, KernelProblem)
    maps, needs = [], []
    real_map, real_in = ca.Function.map, KernelProblem.in_variables

    def counted(self: ca.Function, *args: Any) -> ca.Function:
        maps.append(self.name())
        return real_map(self, *args)

    def in_variables(self: KernelProblem, expr: Any) -> Any:
        needs.append(isinstance(expr, ca.SX) and ca.depends_on(expr, self._kernels[0]))
        return real_in(self, expr)

    monkeypatch.setattr(ca.Function, "map", counted)
    monkeypatch.setattr(KernelProblem, "in_variables", in_variables)
    x0 = nlp.start()
    kernels, n_need = len(problem._kernels[1]), sum(needs)
    assert n_need > 1, "the start evaluates fewer than two expressions of the kernels (nothing to check)"
    assert len(maps) == kernels  # once, however many variables follow from the kernels
    assert problem._expanded is None and not problem._keep_expansion  # the expanded graph is not kept past the start

    maps.clear()
    monkeypatch.setattr(KernelProblem, "start_vector", Problem.start_vector)  # the kernels expanded per expression
    again = nlp.start()
    assert len(maps) == kernels * n_need
    np.testing.assert_array_equal(x0, again)


@dataclass
class _Warm:
    """A stage whose problem starts from the last round's solution: it records the ``x0`` it was given."""

    fits: bool
    given: list[Any] = field(default_factory=list)

    @property
    def problem(self) -> "_Warm":
        return self

    @property
    def warm_fits(self) -> bool:
        return self.fits

    def solve(self, x0: Any = None, progress: Any = None, **options: Any) -> Any:
        self.given.append(x0)
        return SimpleNamespace(x=np.zeros(2), iterations=3, status="Solve_Succeeded", objective=1.0)


def test_a_start_is_not_computed_for_a_solve_that_starts_from_the_last_rounds_solution() -> None:
    computed = []

    def start() -> np.ndarray:
        computed.append(1)
        return np.ones(2)

    warm = _Warm(fits=True)
    solve_starts([Start("warm_start", 1.0, lazy(start))], [warm], {})
    assert computed == [] and warm.given == [None]
    cold = _Warm(fits=False)
    solve_starts([Start("warm_start", 1.0, lazy(start))], [cold], {})
    assert computed == [1] and np.array_equal(cold.given[0], np.ones(2))
    # a continuation's earlier stages need the start: it is computed
    computed.clear()
    solve_starts([Start("warm_start", 1.0, lazy(start))], [_Warm(fits=False), _Warm(fits=True)], {})
    assert computed == [1]


@pytest.mark.slow
def test_a_forward_run_with_refinement_rounds_computes_its_start_once(monkeypatch: pytest.MonkeyPatch) -> None:
    calls = []
    real = ForwardNLP.start

    def start(self: ForwardNLP, *args: Any, **kwargs: Any) -> np.ndarray:
        calls.append(self.problem.warm_fits)
        return real(self, *args, **kwargs)

    monkeypatch.setattr(ForwardNLP, "start", start)
    res = run_scenario(load_scenario(REPO / "configs" / "pick_place_forward_effort.yaml"))
    rounds = res.result["refinement"]["rounds"]
    assert rounds >= 1, "the config no longer refines: pick another with refinement rounds"
    assert calls == [False]  # the first solve's start; the rounds start from the last solution
    assert res.result["success"]


def test_a_closed_loop_round_from_the_last_solution_solves_no_continuation_stage(monkeypatch: pytest.MonkeyPatch) -> None:
    """With ``solver.continuation`` a closed loop's first solve goes through the reduced spreads; a refinement round
    that starts from the last solution builds and solves none of them (the last stage would drop their result)."""
    from chaosplan.formulations import closed_loop

    spec = {**CLOSED_LOOP, "solver": {"continuation": [0.5]}}
    scn = load_scenario(spec)
    nlp = closed_loop.build_closed_loop(scn)
    spreads = []
    real = closed_loop.build_closed_loop

    def build(scn: Any, spread: float = 1.0, kernels: Any = None) -> Any:
        spreads.append(spread)
        return real(scn, spread, kernels)

    monkeypatch.setattr(closed_loop, "build_closed_loop", build)
    first = closed_loop.solve_closed_loop(nlp)
    assert spreads == [0.5]
    solves = []
    real_solve = Problem.solve

    def solve(self: Problem, **kwargs: Any) -> Any:
        solves.append(kwargs.get("x0"))
        return real_solve(self, **kwargs)

    monkeypatch.setattr(KernelProblem, "solve", solve)
    nlp.problem.warm = first.solution
    again = closed_loop.solve_closed_loop(nlp, warm_start=first.plan)
    assert spreads == [0.5] and solves == [None]  # one solve, from the last solution, no start computed
    assert again.solution.iterations < first.solution.iterations
