r"""IPOPT's acceptable-level test, applied to the iterates of a solve that IPOPT gave up on.

IPOPT stops with ``Solved_To_Acceptable_Level`` only when 15 iterates *in a row* meet its
acceptable level (``acceptable_tol``, ``acceptable_iter``). A degenerate NLP can pass that level
and then lose it: the Panda shelf closed loop (``configs/panda_shelf_closed_loop.yaml``) meets
it at iteration 192 (dual infeasibility 2e-7, violation 9e-12, every multiplier of the 146
distance pairs below 1e-3), then takes a 26-unit Newton step, wanders and ends 100 iterations
later in ``Restoration_Failed``. Its iterate of iteration 192 is a KKT point to the acceptable
level all the same.

:class:`IterateRecorder` (the solve's iteration callback) keeps the feasible iterates (variables
and multipliers); when IPOPT ends in one of :data:`RESCUABLE`, :func:`acceptable_iterate`
evaluates the optimality error of the candidates, recomputed from the NLP's own Lagrangian
gradient (not IPOPT's printed figures, which in the restoration phase are the restoration
problem's), and returns the best that meets the acceptable level: the one the solve then keeps
(status ``Acceptable_Iterate``; ``result.json`` ``acceptable_iterate``). The plan still faces
every check of the run (dense grid, replays, validation) as any converged plan does.

Why our own code: IPOPT has no "best acceptable iterate" option, and CasADi's iteration
callback sees only the iterate, so the test has to be repeated outside.

The recorder also stops a solve that has stalled, where it is asked to (``stall_window``: an attempt a
retry follows, :func:`chaosplan.runner._refine_with_retries`): IPOPT has no such test either. A stall is
``stall_window`` iterations whose objectives all lie within :data:`STALL_BAND` of each other (relative)
and that brought the solve no nearer to feasibility (:data:`STALL_FEASIBILITY`; once an iterate before
them was feasible, the objective alone). An uncertain UR5 problem of ``scripts/benchmark_problems.py``
went on from iteration 120 to its budget of 1000 with t_f between 4.7985 and 4.7994 s and the
infeasibility between 1e-13 and 1e-2, where the retry found t_f 0.484 s in 93 iterations. The
deterministic twin of another sat at its t_f bound of 12 s (within 5e-3) for 275 iterations while its
infeasibility fell from 8e-2 to 1e-2, then converged to 0.504 s: that is progress.
"""

from __future__ import annotations

import time
from collections import deque
from dataclasses import dataclass
from typing import Any, Callable, TextIO

import casadi as ca
import numpy as np

#: IPOPT's statuses after which a recorded acceptable iterate is kept: it gave up, it did not
#: conclude that the problem is infeasible or that a function could not be evaluated.
RESCUABLE = frozenset({"Restoration_Failed", "Maximum_Iterations_Exceeded", "Error_In_Step_Computation",
                       "Maximum_CpuTime_Exceeded", "Maximum_WallTime_Exceeded"})
#: IPOPT's multiplier scale s_max of its optimality error (Waechter and Biegler 2006, eq. (5)).
S_MAX = 100.0
#: How many recorded iterates (least printed dual infeasibility first) are tested.
CANDIDATES = 8
#: At most this much memory [bytes] of recorded iterates (the oldest are dropped first).
MEMORY = 256 * 2**20
#: A stall's objectives lie within this share of their largest magnitude (:class:`IterateRecorder`'s ``stall_window``)
STALL_BAND = 1e-3
#: ... and, while no iterate before it was feasible, its least infeasibility is not below this share of theirs.
STALL_FEASIBILITY = 0.5


@dataclass
class Iterate:
    """One recorded iterate: IPOPT's iteration number, the variables and the multipliers, the constraints' values."""

    iteration: int
    x: np.ndarray
    lam_x: np.ndarray
    lam_g: np.ndarray
    g: np.ndarray

    @property
    def nbytes(self) -> int:
        return self.x.nbytes + self.lam_x.nbytes + self.lam_g.nbytes + self.g.nbytes


class IterateRecorder(ca.Callback):
    """IPOPT's iteration callback: keeps the iterates within ``tol`` of feasibility, and prints one line per
    iteration (objective, infeasibility, time) on ``stream`` when one is given.

    With ``stall_window``, it stops IPOPT (``User_Requested_Stop``) once that many iterations have stalled (the
    module's docstring); :attr:`stalled` then says why."""

    def __init__(self, lbx: np.ndarray, ubx: np.ndarray, lbg: np.ndarray, ubg: np.ndarray, tol: float,
                 stream: TextIO | None = None, stall_window: int | None = None) -> None:
        ca.Callback.__init__(self)
        self.lbx, self.ubx, self.lbg, self.ubg, self.tol, self.stream = lbx, ubx, lbg, ubg, tol, stream
        self.iteration = 0
        self.window: deque[tuple[float, float]] = deque(maxlen=stall_window + 1 if stall_window else 0)
        self.least_before = np.inf  # the least infeasibility of the iterations before the window
        self.stalled: str | None = None
        self.kept: deque[Iterate] = deque()
        self._bytes = 0
        self.t0 = time.perf_counter()
        self.construct("progress", {})

    def get_n_in(self) -> int:
        return ca.nlpsol_n_out()

    def get_n_out(self) -> int:
        return 1

    def get_name_in(self, i: int) -> str:
        return ca.nlpsol_out(i)

    def get_name_out(self, i: int) -> str:
        return "ret"

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        name = ca.nlpsol_out(i)
        if name == "f":
            return ca.Sparsity.scalar()
        if name in ("x", "lam_x"):
            return ca.Sparsity.dense(self.lbx.size)
        if name in ("g", "lam_g"):
            return ca.Sparsity.dense(self.lbg.size)
        return ca.Sparsity(0, 0)

    def eval(self, arg: list[Any]) -> list[Any]:
        names = ca.nlpsol_out()
        g, x = (np.asarray(arg[names.index(k)], dtype=float).reshape(-1) for k in ("g", "x"))
        inf, f = _violation(g, self.lbg, self.ubg), float(arg[names.index("f")])
        if self.stream is not None:
            self.stream.write(f"  iter {self.iteration:4d}  objective {f: .6e}  infeasibility {inf:.2e}  [{time.perf_counter() - self.t0:6.2f} s]\n")
            self.stream.flush()
        if inf <= self.tol:  # the variables are within their bounds as IPOPT relaxed them (bound_relax_factor)
            lam_x, lam_g = (np.asarray(arg[names.index(k)], dtype=float).reshape(-1).copy() for k in ("lam_x", "lam_g"))
            self._keep(Iterate(self.iteration, x.copy(), lam_x, lam_g, g.copy()))
        self.stalled = self._stall(f, inf)
        self.iteration += 1
        return [int(self.stalled is not None)]  # non-zero: CasADi asks IPOPT to stop

    def _stall(self, f: float, inf: float) -> str | None:
        """Why the solve has stalled with this iteration's objective ``f`` and infeasibility ``inf``, or None (no
        ``stall_window``: never)."""
        window = self.window
        if window.maxlen == 0:
            return None
        if len(window) == window.maxlen:
            self.least_before = min(self.least_before, window[0][1])  # the iteration leaving the window
        window.append((f, inf))
        if len(window) < window.maxlen:
            return None
        f_window, inf_window = np.array(window).T
        lo, hi = float(f_window.min()), float(f_window.max())  # NaN when one is
        if not hi - lo <= STALL_BAND * float(np.abs(f_window).max()):
            return None
        if self.least_before > self.tol and inf_window.min() < STALL_FEASIBILITY * self.least_before:
            return None  # not feasible yet, but getting there
        return (f"stalled: the objective stayed within {lo:.7g} .. {hi:.7g} for the last {len(window) - 1} iterations "
                f"and the infeasibility came no nearer to 0 than {inf_window.min():.2g}")

    def _keep(self, it: Iterate) -> None:
        while self.kept and self._bytes + it.nbytes > MEMORY:
            self._bytes -= self.kept.popleft().nbytes
        self.kept.append(it)
        self._bytes += it.nbytes


def _violation(v: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> float:
    return float(np.max(np.concatenate([[0.0], lo - v, v - hi])))


def _gaps(v: np.ndarray, lam: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """The gap to the bound each multiplier belongs to by CasADi's sign (positive: the upper; inf: no such bound)."""
    return np.where(lam > 0, hi - v, v - lo)


def _complementarity(v: np.ndarray, lam: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """|multiplier| times the gap to its bound, per element (a zero multiplier: no term)."""
    with np.errstate(invalid="ignore"):
        out = np.abs(lam) * _gaps(v, lam, lo, hi)
    return np.where(lam == 0, 0.0, out)


def _clean(v: np.ndarray, lam: np.ndarray, lo: np.ndarray, hi: np.ndarray, threshold: float) -> np.ndarray:
    """The multipliers with those that cannot be part of a KKT point set to zero: one whose side has no bound, or
    whose product with its gap exceeds ``threshold`` (CasADi's constraint multipliers are IPOPT's y, which near
    convergence differ from the bound multipliers of the slacks by up to the dual infeasibility: on a constraint
    2600 units from its bound, 2.5e-9 of it makes 6.6e-6 of complementarity). The stationarity is then tested
    with what is left, so the certificate is of one consistent set of multipliers."""
    product = _complementarity(v, lam, lo, hi)
    return np.where((product > threshold) | ~np.isfinite(product), 0.0, lam)


def optimality_error(rec: IterateRecorder, it: Iterate, grad_lagrangian: Callable[..., Any], s_f: float = 1.0) -> dict[str, float]:
    r"""IPOPT's optimality error of an iterate: the dual infeasibility
    :math:`s_f \|\nabla f + J^T\lambda_g + \lambda_x\|_\infty / s_d`, the complementarity
    :math:`s_f \max |\lambda| \cdot \text{gap} / s_c` and the constraints' violation (unscaled; the variables are
    within their bounds as IPOPT relaxes them, and the kept iterate is put back within them, as IPOPT does with
    ``honor_original_bounds``), with
    :math:`s_d = \max(s_{max}, s_f (\|\lambda_g\|_1 + \|\lambda_x\|_1)/(m + n)) / s_{max}` and :math:`s_c` the same
    over the bound and inequality multipliers (``multiplier_scale`` is :math:`s_d`: IPOPT prints the dual
    infeasibility before that division).

    ``s_f`` is IPOPT's objective scaling (:func:`objective_scaling`); its scaling of the constraint rows
    (factors at most 1) is left out, which can only make the multipliers' scale, and so the error, no smaller.
    """
    grad = np.asarray(grad_lagrangian(it.x, 1.0, it.lam_g)).reshape(-1)
    dual = s_f * float(np.max(np.abs(grad + it.lam_x))) if grad.size else 0.0
    ineq = rec.lbg < rec.ubg
    compl = np.concatenate([[0.0], _complementarity(it.x, it.lam_x, rec.lbx, rec.ubx),
                            _complementarity(it.g[ineq], it.lam_g[ineq], rec.lbg[ineq], rec.ubg[ineq])])
    n_all, n_bound = it.x.size + it.g.size, it.x.size + int(ineq.sum())
    s_d = max(S_MAX, s_f * (np.abs(it.lam_g).sum() + np.abs(it.lam_x).sum()) / max(n_all, 1)) / S_MAX
    s_c = max(S_MAX, s_f * (np.abs(it.lam_x).sum() + np.abs(it.lam_g[ineq]).sum()) / max(n_bound, 1)) / S_MAX
    violation = _violation(it.g, rec.lbg, rec.ubg)
    return {"dual_infeasibility": dual / s_d, "complementarity": s_f * float(np.nanmax(compl)) / s_c, "violation": violation,
            "multiplier_scale": s_d}


def objective_scaling(solver: ca.Function, x0: np.ndarray, p: np.ndarray) -> float:
    """IPOPT's gradient-based objective scaling (its default ``nlp_scaling_method``): the objective is
    multiplied by min(1, ``nlp_scaling_max_gradient`` / its largest gradient entry at the start), 100 / that."""
    grad_f = np.asarray(solver.get_function("nlp_grad_f")(x0, p)[1]).reshape(-1)
    largest = float(np.max(np.abs(grad_f))) if grad_f.size else 0.0
    return min(1.0, S_MAX / largest) if largest > 0 else 1.0


def acceptable_iterate(rec: IterateRecorder, solver: ca.Function, acceptable_tol: float, x0: np.ndarray) -> tuple[Iterate, dict[str, float]] | None:
    """The recorded iterate of least optimality error whose every part is at most ``acceptable_tol``
    (IPOPT's acceptable level without its ``acceptable_iter`` persistence), or None.

    The candidates are the :data:`CANDIDATES` recorded iterates of least dual infeasibility as IPOPT
    printed it (``solver.stats()``), each with its multipliers cleaned (:func:`_clean`) and then tested with
    :func:`optimality_error`, scaled as IPOPT scaled the NLP that started from ``x0`` (:func:`objective_scaling`).
    The iterate returned carries the cleaned multipliers.
    """
    if not rec.kept:
        return None
    printed = solver.stats().get("iterations", {}).get("inf_du", [])
    ranked = sorted(rec.kept, key=lambda it: (printed[it.iteration] if it.iteration < len(printed) else np.inf, -it.iteration))
    grad = solver.get_function("nlp_grad")
    p = np.zeros(grad.size1_in(1) * grad.size2_in(1))
    s_f = objective_scaling(solver, x0, p)

    def grad_lagrangian(x: np.ndarray, lam_f: float, lam_g: np.ndarray) -> Any:
        return grad(x, p, lam_f, lam_g)[2]

    ineq = rec.lbg < rec.ubg
    threshold = acceptable_tol / s_f  # s_c >= 1: the scaled complementarity of what is kept is within the level
    best: tuple[float, Iterate, dict[str, float]] | None = None
    for it in ranked[:CANDIDATES]:
        lam_g = it.lam_g.copy()
        lam_g[ineq] = _clean(it.g[ineq], it.lam_g[ineq], rec.lbg[ineq], rec.ubg[ineq], threshold)
        cleaned = Iterate(it.iteration, it.x, _clean(it.x, it.lam_x, rec.lbx, rec.ubx, threshold), lam_g, it.g)
        err = optimality_error(rec, cleaned, grad_lagrangian, s_f)
        worst = max(err["dual_infeasibility"], err["complementarity"], err["violation"])
        if worst <= acceptable_tol and (best is None or worst < best[0]):
            best = (worst, cleaned, err)
    return None if best is None else best[1:]
