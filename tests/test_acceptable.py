"""A solve IPOPT gives up on keeps an iterate that met IPOPT's acceptable level (chaosplan.acceptable)."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

import chaosplan.acceptable as acceptable
from chaosplan.errors import PlanningError
from chaosplan.nlp import NLPBuilder


def rosenbrock(n: int = 6):
    """A chained Rosenbrock valley with an active upper bound (0.95 < 1) and an inactive ring constraint:
    bound multipliers and complementarity are part of its optimality error."""
    b = NLPBuilder()
    x = b.variable("x", (n, 1), lb=-2.0, ub=0.95, x0=np.full(n, -1.0))
    b.minimize("rosen", sum(100 * (x[i + 1] - x[i] ** 2) ** 2 + (1 - x[i]) ** 2 for i in range(n - 1)))
    b.constrain("ring", ca.sumsqr(x), ub=4.0)
    return b.build()


def test_an_acceptable_iterate_is_kept_and_its_error_is_ipopts() -> None:
    problem = rosenbrock()
    full = problem.solve()
    assert full.status == "Solve_Succeeded" and full.acceptable_iterate is None
    # One iteration short of convergence: IPOPT's last iterate is within the acceptable level (1e-6) but it has
    # not been for acceptable_iter (15) iterates in a row, so IPOPT reports the iteration limit.
    cut = problem.solve(max_iter=full.iterations - 1)
    assert cut.status == "Acceptable_Iterate"
    kept = cut.acceptable_iterate
    assert kept["ipopt_status"] == "Maximum_Iterations_Exceeded" and kept["iteration"] == full.iterations - 1
    assert max(kept["dual_infeasibility"], kept["complementarity"], kept["violation"]) <= 1e-6
    np.testing.assert_allclose(cut.x, full.x, atol=1e-5)
    assert np.all(cut.x <= 0.95)  # IPOPT relaxes the bounds by 1e-8; the kept iterate is put back within them
    assert cut.objective == pytest.approx(full.objective, rel=1e-6)
    assert cut.terms["rosen"] == pytest.approx(cut.objective)
    assert cut.iterations == full.iterations - 1


def test_the_recomputed_dual_infeasibility_equals_ipopts_printed_one(monkeypatch: pytest.MonkeyPatch) -> None:
    """optimality_error from the NLP's own Lagrangian gradient, scaled as IPOPT scales the objective, against
    the dual infeasibility IPOPT printed at the same iterates (the independent check of the formula; IPOPT
    prints it before the division by the multipliers' scale s_d)."""
    seen = []
    original = acceptable.acceptable_iterate

    def spy(rec, solver, tol, x0):
        grad = solver.get_function("nlp_grad")
        p = np.zeros(0)
        s_f = acceptable.objective_scaling(solver, x0, p)
        printed = solver.stats()["iterations"]["inf_du"]
        for it in rec.kept:
            err = acceptable.optimality_error(rec, it, lambda x, lf, lg: grad(x, p, lf, lg)[2], s_f)
            seen.append((err["dual_infeasibility"] * err["multiplier_scale"], printed[it.iteration]))
        return original(rec, solver, tol, x0)

    monkeypatch.setattr("chaosplan.nlp.acceptable_iterate", spy)
    problem = rosenbrock()
    problem.solve(max_iter=problem.solve().iterations - 1)
    ours, ipopts = np.array(seen).T
    # Near convergence, where acceptance is decided (far from it, one early iterate of 24 differs: IPOPT's own
    # figure there is not of the multipliers its iteration callback reports)
    near = ipopts < 1e-2
    assert near.sum() >= 3
    np.testing.assert_allclose(ours[near], ipopts[near], rtol=1e-6, atol=1e-12)
    assert np.mean(np.isclose(ours, ipopts, rtol=1e-6)) > 0.9


def test_a_solve_without_an_acceptable_iterate_still_fails() -> None:
    with pytest.raises(PlanningError) as info:
        rosenbrock().solve(max_iter=5)
    assert info.value.status == "Maximum_Iterations_Exceeded"


def test_the_recorder_keeps_only_feasible_iterates_within_its_memory(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(acceptable, "MEMORY", 3 * 4 * 6 * 8)  # three iterates of 6 variables and 6 constraints
    inf = np.full(6, np.inf)
    rec = acceptable.IterateRecorder(-inf, inf, np.zeros(6), np.zeros(6), tol=1e-6)
    for k in range(5):
        rec._keep(acceptable.Iterate(k, *(np.zeros(6) for _ in range(4))))
    assert [it.iteration for it in rec.kept] == [2, 3, 4]
    names = ca.nlpsol_out()
    arg = {"x": np.zeros(6), "lam_x": np.zeros(6), "lam_g": np.zeros(6), "g": np.full(6, 1e-3), "f": 0.0}
    rec.eval([arg.get(name, np.zeros(0)) for name in names])  # infeasible by 1e-3: not kept
    assert [it.iteration for it in rec.kept] == [2, 3, 4] and rec.iteration == 1


def test_complementarity_pairs_each_multiplier_with_its_own_bound() -> None:
    v, lo, hi = np.array([0.0, 1.0, 0.5, 2.0]), np.array([0.0, -np.inf, 0.0, 0.0]), np.array([1.0, 1.0, 1.0, np.inf])
    lam = np.array([-2.0, 3.0, 0.0, 0.0])  # CasADi's signs: negative on the lower bound, positive on the upper
    np.testing.assert_array_equal(acceptable._complementarity(v, lam, lo, hi), [0.0, 0.0, 0.0, 0.0])
    lam = np.array([-2.0, 3.0, 0.5, -1.0])
    np.testing.assert_allclose(acceptable._complementarity(v, lam, lo, hi), [0.0, 0.0, 0.25, 2.0])


def test_cleaning_drops_the_multipliers_no_kkt_point_can_have() -> None:
    v, lo, hi = np.array([3.0, 3.0, 1.0, 0.0, 2600.0]), np.array([1.0, -np.inf, -np.inf, 0.0, 0.0]), np.array([np.inf, 4.0, np.inf, np.inf, np.inf])
    lam = np.array([1e-13, -1e-13, 5.0, -7.0, -2.5e-9])  # no bound on its side (3); active (-7 at 0); 6.5e-6 of product
    np.testing.assert_array_equal(acceptable._clean(v, lam, lo, hi, 1e-6), [0.0, 0.0, 0.0, -7.0, 0.0])
    lam[4] = -2.5e-12  # 6.5e-9: within the threshold, kept
    assert acceptable._clean(v, lam, lo, hi, 1e-6)[4] == -2.5e-12


def test_a_stalled_solve_is_stopped_and_fails_with_its_reason() -> None:
    """stall_window: IPOPT is stopped once that many iterations' objectives lie within STALL_BAND of each other;
    the solve then fails (status Stalled) however near it was. Without the window the same NLP converges."""
    b = NLPBuilder()
    x = b.variable("x", (6, 1), lb=-2.0, ub=0.95, x0=np.full(6, -1.0))
    rosen = sum(100 * (x[i + 1] - x[i] ** 2) ** 2 + (1 - x[i]) ** 2 for i in range(5))
    b.minimize("offset", 1e4 + rosen)  # from 12020 at the start; the valley's last 10 units are within 1e-3 of 1e4
    problem = b.build()
    full = problem.solve()
    assert full.status == "Solve_Succeeded" and full.iterations > 10
    with pytest.raises(PlanningError) as info:
        problem.solve(stall_window=4)
    n = info.value.iterations
    assert info.value.status == "Stalled" and 4 <= n < full.iterations
    assert "stalled: the objective stayed within 1000" in str(info.value) and "for the last 4 iterations" in str(info.value)
    # An objective that moves (the valley alone) is not stopped by the same window while it moves.
    assert rosenbrock().solve(stall_window=4).status == "Solve_Succeeded"


def test_a_stall_is_a_window_of_objectives_within_the_band_and_no_nearer_to_feasibility() -> None:
    def stalls(objectives: list[float], infeasibilities: list[float]) -> list[str | None]:
        inf = np.full(2, np.inf)
        rec = acceptable.IterateRecorder(-inf, inf, np.zeros(0), np.zeros(0), tol=1e-6, stall_window=3)
        said = []
        for f, v in zip(objectives, infeasibilities):
            said.append(rec._stall(f, v))
            rec.iteration += 1
        return said

    feasible = [0.0] * 10
    said = stalls([5.0, 10.0, 10.004, 10.008, 10.009, float("nan"), 10.0, 10.0, 10.0, 10.0], feasible)
    # 10.0 .. 10.009 (4 objectives, 3 iterations) is within 1e-3 of 10.009; a window holding 5.0 or NaN is not
    assert [s is not None for s in said] == [False] * 4 + [True, False, False, False, False, True]
    assert said[4] == ("stalled: the objective stayed within 10 .. 10.009 for the last 3 iterations "
                       "and the infeasibility came no nearer to 0 than 0")
    # Not feasible yet: a window whose least infeasibility halves the least before it is progress; one that
    # does not is a stall, and so is any window once an iterate before it was feasible (1e-7 <= tol)
    said = stalls([10.0] * 8, [1.0, 0.4, 0.4, 0.4, 0.3, 0.25, 0.2, 0.2])
    assert [s is not None for s in said] == [False] * 4 + [False, True, True, True]  # 0.3 < 0.5 * 1.0; 0.25 >= 0.5 * 0.4
    said = stalls([10.0] * 6, [1e-7, 0.4, 0.4, 0.4, 1e-9, 0.3])
    assert [s is not None for s in said] == [False] * 4 + [True, True]  # the first window has nothing before it
    never = acceptable.IterateRecorder(np.zeros(0), np.zeros(0), np.zeros(0), np.zeros(0), tol=1e-6)
    assert all(never._stall(1.0, 1.0) is None for _ in range(10))
