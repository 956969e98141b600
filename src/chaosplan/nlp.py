"""The NLP container: decision variables, constraint groups and objective terms.

Formulations contribute named pieces to an :class:`NLPBuilder`; :meth:`NLPBuilder.build`
returns an inspectable :class:`Problem` (sizes, bounds, the CasADi expressions), and
:meth:`Problem.solve` runs IPOPT on it. The two steps are separate so that a problem
can be looked at, counted or benchmarked without solving it.

The NLP is CasADi SX: one expanded graph (small robots: the fastest to evaluate), or
SX around per-node kernels (:meth:`NLPBuilder.call`, :class:`KernelProblem`: the arms,
the forward and the closed-loop plans), as each formulation declares
(:meth:`chaosplan.formulations.base.Formulation.builder`). Numeric callbacks (coal signed distances) cannot take SX inputs;
when there are any, the SX part is wrapped into one function ``nlp_core`` and
called, together with the callbacks, from a small MX graph.
"""

from __future__ import annotations

import contextlib
import contextvars
import copy
import dataclasses
import hashlib
import sys
import time
from dataclasses import dataclass, field
from typing import Any, Iterator, TextIO

import casadi as ca
import numpy as np

from chaosplan.acceptable import RESCUABLE, IterateRecorder, acceptable_iterate
from chaosplan.errors import ChaosplanError, PlanningError

_SUCCESS = {"Solve_Succeeded", "Solved_To_Acceptable_Level"}


@dataclass
class Variable:
    """A block of decision variables (stored column-major like CasADi)."""

    name: str
    sym: ca.SX
    lb: np.ndarray
    ub: np.ndarray
    x0: np.ndarray
    #: How an auxiliary variable starts from the others: an SX expression of the primary
    #: variables (those without a ``start``), a callable ``evaluate -> array`` (``evaluate(expr)``
    #: gives an SX expression of the primary variables at the start), or None (``x0``).
    start: Any = None

    @property
    def size(self) -> int:
        return int(self.sym.numel())


@dataclass
class ConstraintGroup:
    """``lb <= expr <= ub`` elementwise; ``expr`` is a column (flattened)."""

    name: str
    expr: ca.SX
    lb: np.ndarray
    ub: np.ndarray
    #: The expression's shape before it was flattened (column-major): how an element maps to a node and a joint or pair.
    shape: tuple[int, int] | None = None

    @property
    def size(self) -> int:
        return int(self.expr.numel())


@dataclass
class ExternalConstraint:
    """``lb <= fn(arg) <= ub`` with ``fn`` a numeric ``casadi.Function`` (e.g. a Callback).

    ``hessian``, when given, is ``(arg, lam) -> sum_i lam_i Hess fn_i(arg)`` over ``vec(arg)``
    (``lam`` shaped like ``fn``'s output): the curvature a problem that assembles its own
    Hessian of the Lagrangian adds for this constraint (CasADi cannot differentiate a
    numeric callback twice).
    """

    name: str
    fn: ca.Function
    arg: ca.SX
    lb: np.ndarray
    ub: np.ndarray
    hessian: ca.Function | None = None

    @property
    def size(self) -> int:
        return int(self.fn.size_out(0)[0] * self.fn.size_out(0)[1])


@dataclass
class KernelCall:
    """``fn`` evaluated once per column of ``args`` (``fn.map(n)``), kept out of the expanded graph.

    ``out`` is a placeholder symbol ``(sum of fn's output rows, n)`` that the rest of the NLP
    uses in place of the outputs; :class:`KernelProblem` evaluates ``fn`` and its derivatives
    mapped over the columns and assembles the NLP's derivatives from them.
    """

    fn: ca.Function
    args: list[Any]  # (rows_j, n) SX or DM
    out: ca.SX
    n: int


def symbolic(expr: Any, kind: type = ca.SX) -> Any:
    """``expr`` as a CasADi matrix: an SX or MX expression as it is, a number or array as ``kind``."""
    return expr if isinstance(expr, (ca.SX, ca.MX)) else kind(expr)


def zeros_like(expr: Any) -> Any:
    """Zeros of the shape and symbolic kind (SX or MX) of ``expr``."""
    return (ca.MX if isinstance(expr, ca.MX) else ca.SX).zeros(*expr.shape)


def _column(expr: Any, kind: type = ca.SX) -> Any:
    expr = symbolic(expr, kind)
    return ca.reshape(expr, expr.numel(), 1)


def _bound(value: Any, n: int) -> np.ndarray:
    """A bound (scalar, or an array shaped like the expression) flattened column-major like CasADi."""
    arr = np.asarray(value, dtype=float)
    return np.array(np.broadcast_to(arr.reshape(-1, order="F") if arr.ndim else arr, (n,)), dtype=float)


class NLPBuilder:
    """Collects variables, constraints and objective terms of one NLP.

    Args:
        kernels: Keep every per-node Function (dynamics, kinematics) as one Function mapped over
            the nodes and differentiated once (:class:`KernelProblem`: what a 6-7 DOF arm needs;
            its expanded graph's exact Hessian took minutes and gigabytes), instead of expanding
            the whole NLP into one scalar graph (the fastest for small robots).
        compile: The kernels' C: ``on`` (built and cached), ``auto`` (when cached), ``off``.
    """

    #: The symbolic type of every variable and expression.
    kind = ca.SX

    def __init__(self, kernels: bool = False, compile: str = "off") -> None:
        self.kernels = kernels
        self.compile = compile  # the kernels' C: "on" (built and cached), "auto" (when cached), "off"
        self.calls: list[KernelCall] = []
        self.variables: list[Variable] = []
        self.constraints: list[ConstraintGroup] = []
        self.external: list[ExternalConstraint] = []
        self.objective_terms: list[tuple[str, float, ca.SX]] = []

    def variable(
        self, name: str, shape: tuple[int, int], lb: Any = -np.inf, ub: Any = np.inf, x0: Any = 0.0, start: Any = None
    ) -> ca.SX:
        """Add a (rows, cols) block of decision variables; returns its symbol.

        ``start`` makes it an auxiliary variable whose start follows the primary ones
        (:meth:`Problem.start_vector`): an SX expression of them, or ``evaluate -> array``.
        """
        sym = self.kind.sym(name, *shape)
        n = shape[0] * shape[1]
        self.variables.append(Variable(name, sym, _bound(lb, n), _bound(ub, n), _bound(x0, n), start))
        return sym

    def epigraph_sigma(self, name: str, var: Any, x0: Any = None, group: str | None = None) -> ca.SX:
        r"""A standard deviation as an epigraph variable: :math:`s \ge 0,\ s^2 \ge \mathrm{var}`.

        Used wherever :math:`\sigma` enters a constraint monotonically (Eq. 48, 54):
        :math:`\sqrt{\mathrm{var}}` has unbounded curvature at :math:`\mathrm{var} = 0` (a
        quantity insensitive to the uncertainty somewhere) and IPOPT crawled with it
        (300-800 iterations on the 2-link case against about 100). At a solution the
        active bounds make :math:`s = \sigma`; elsewhere :math:`s` only over-estimates it.

        Args:
            name: The variable's name; its constraint group is ``group`` (default ``name:epigraph``).
            var: The variance expression (any shape).
            x0: A constant start; default :math:`\sqrt{\max(\mathrm{var}, 0)} + 10^{-3}` at the start
                of the primary variables.
        """
        var = symbolic(var, self.kind)
        start = None if x0 is not None else ca.sqrt(ca.fmax(var, 0.0)) + 1e-3
        sym = self.variable(name, var.shape, lb=0.0, x0=0.0 if x0 is None else x0, start=start)
        self.constrain(group or f"{name}:epigraph", sym**2 - var, lb=0.0)
        return sym

    def call(self, fn: ca.Function, *args: Any) -> Any:
        """``fn`` column by column over ``args`` (each ``(rows, n)``, or ``(rows, 1)`` for every column): its
        outputs ``(rows_i, n)`` (a tuple when ``fn`` has several).

        With ``kernels`` the outputs are placeholders and ``fn`` stays one Function, mapped
        over the columns and differentiated once (:class:`KernelProblem`); its arguments must be
        affine in the variables. Otherwise ``fn.map(n)`` is called in the graph (expanded in SX).
        """
        n = max(int(a.shape[1]) for a in args if hasattr(a, "shape"))
        if not self.kernels:
            out = fn.map(n)(*args)
            return out
        rows = [int(fn.size_out(i)[0]) for i in range(fn.n_out())]
        if any(int(fn.size_out(i)[1]) != 1 for i in range(fn.n_out())):
            raise ChaosplanError(f"kernel {fn.name()!r}: every output must be a column")
        cols = []
        for j, a in enumerate(args):
            a = symbolic(a, ca.SX)
            if a.shape != (int(fn.size_in(j)[0]), n) and a.shape != (int(fn.size_in(j)[0]), 1):
                raise ChaosplanError(f"kernel {fn.name()!r}: argument {j} is {a.shape}, expected ({fn.size_in(j)[0]}, {n})")
            cols.append(a if a.shape[1] == n else ca.repmat(a, 1, n))
        ph = ca.SX.sym(f"{fn.name()}_{len(self.calls)}", sum(rows), n)
        self.calls.append(KernelCall(fn, cols, ph, n))
        outs = ca.vertsplit(ph, list(np.cumsum([0] + rows)))
        return outs[0] if len(outs) == 1 else tuple(outs)

    def lift(self, name: str, expr: Any, kernel_argument: bool = False) -> Any:
        """With ``kernels``: a variable ``name`` tied to ``expr`` by the linear equality group ``lift:NAME`` (it
        starts at ``expr``) for a ``kernel_argument`` or an expression of kernel outputs (every node's kernel
        then depends on its own variables, and a numeric callback's argument is a selection of variables,
        where its curvature can be placed); without: ``expr`` itself.

        For per-node values that are linear in shared variables (a spline's values at the nodes:
        ``B P``). Lifted, every node's nonlinear terms depend on their own variables only, so the
        Hessian of the Lagrangian is block-diagonal and CasADi colours it with a few directions per
        node instead of one per shared variable; the equalities are linear, so IPOPT's Newton steps
        are those of the unlifted problem. Measured on the Panda, time-optimal around a sphere: the
        Hessian 0.26 -> 0.05 s per iteration. In SX the graph is expanded and differentiated as a
        whole, and lifting would only add variables; with ``kernels`` a kernel's outputs are lifted (another
        kernel may take them: its arguments must be affine in the variables), other expressions are not.
        """
        if not (self.kernels and (kernel_argument or (
                self.calls and ca.depends_on(expr, ca.vertcat(*[ca.vec(c.out) for c in self.calls]))))):
            return expr
        var = self.variable(name, expr.shape, start=expr)
        self.constrain(f"lift:{name}", var - expr, 0.0, 0.0)
        return var

    def constrain(self, name: str, expr: Any, lb: Any = -np.inf, ub: Any = np.inf) -> None:
        """Add ``lb <= expr <= ub`` (bounds broadcast over the flattened expression)."""
        sym = symbolic(expr, self.kind)
        e = _column(sym, self.kind)
        n = int(e.numel())
        if n == 0:
            return
        self.constraints.append(ConstraintGroup(name, e, _bound(lb, n), _bound(ub, n), (int(sym.shape[0]), int(sym.shape[1]))))

    def constrain_external(
        self, name: str, fn: ca.Function, arg: Any, lb: Any = -np.inf, ub: Any = np.inf, hessian: ca.Function | None = None
    ) -> None:
        """Add ``lb <= fn(arg) <= ub`` for a numeric function of an SX expression (see :class:`ExternalConstraint`)."""
        c = ExternalConstraint(name, fn, symbolic(arg, self.kind), np.empty(0), np.empty(0), hessian)
        c.lb, c.ub = _bound(lb, c.size), _bound(ub, c.size)
        self.external.append(c)

    def minimize(self, name: str, expr: Any, weight: float = 1.0) -> None:
        """Add ``weight * expr`` to the objective (kept by name for reporting)."""
        self.objective_terms.append((name, float(weight), symbolic(expr, self.kind)))

    @property
    def groups(self) -> list[ConstraintGroup | ExternalConstraint]:
        """Every constraint group in the order of the NLP's ``g``: the SX ones, then the external ones."""
        return list(self.constraints) + list(self.external)

    def constant(self, value: float) -> Any:
        """A constant of the builder's symbolic kind (e.g. a fixed final time)."""
        return self.kind(value)

    def build(self, assemble_derivatives: bool = False) -> "Problem":
        """Assemble the NLP: a :class:`KernelProblem` around kernels, else a :class:`Problem`, or with
        ``assemble_derivatives`` an :class:`AssembledProblem` (derivatives built in SX around the numeric callbacks).
        Inside :func:`bounds_only`: the :class:`Bounds` alone."""
        if _BOUNDS_ONLY.get():
            return Bounds.of(self)  # type: ignore[return-value]
        if self.calls:
            return KernelProblem(self)
        return AssembledProblem(self) if assemble_derivatives else Problem(self)


_BOUNDS_ONLY: contextvars.ContextVar[bool] = contextvars.ContextVar("chaosplan_bounds_only", default=False)


@contextlib.contextmanager
def bounds_only() -> Iterator[None]:
    """Inside the block, :meth:`NLPBuilder.build` gives the :class:`Bounds` of the NLP, not a :class:`Problem`: the
    numbers a build computes, without its derivatives (0.2-0.3 s of an arm's 0.25-0.45 s build), for a caller
    that has the same NLP with other bounds already (:meth:`Problem.with_bounds`; a refinement round's
    back-offs, :func:`chaosplan.runner._build`)."""
    token = _BOUNDS_ONLY.set(True)
    try:
        yield
    finally:
        _BOUNDS_ONLY.reset(token)


@dataclass
class Bounds:
    """The bounds and starts of an NLP's variables and constraint groups, by name and size (:func:`bounds_only`)."""

    variables: list[tuple[str, int, np.ndarray, np.ndarray, np.ndarray]]  # name, size, lb, ub, x0
    groups: list[tuple[str, int, np.ndarray, np.ndarray]]  # name, size, lb, ub

    @classmethod
    def of(cls, builder: NLPBuilder) -> "Bounds":
        return cls([(v.name, v.size, v.lb, v.ub, v.x0) for v in builder.variables],
                   [(c.name, c.size, c.lb, c.ub) for c in builder.groups])

    def in_variables(self, expr: Any) -> Any:
        """What a build asks of its problem (the hybrid one): ``expr``, as a :class:`Problem` without kernels gives it
        (the hybrid plans have none; a :class:`KernelProblem` would put its kernels in, which a Bounds has not)."""
        return expr


#: IPOPT's options for a start from the solution of the same NLP with slightly other bounds (a refinement round):
#: the point and multipliers as they are, pushed off the bounds by little, and a barrier parameter near the one
#: the last solve ended with, so IPOPT does not walk away from the solution first (mu_init 0.1, its default,
#: undid most of the start: the Panda's rounds took 64-135 iterations for a back-off of 1e-3 N m).
WARM_START_OPTIONS = {
    "ipopt.warm_start_init_point": "yes",
    "ipopt.mu_init": 1e-6,
    "ipopt.warm_start_bound_push": 1e-9,
    "ipopt.warm_start_bound_frac": 1e-9,
    "ipopt.warm_start_slack_bound_push": 1e-9,
    "ipopt.warm_start_slack_bound_frac": 1e-9,
    "ipopt.warm_start_mult_bound_push": 1e-9,
}


class Problem:
    """An assembled NLP, ready to inspect or solve.

    Attributes:
        n_x: Number of decision variables.
        n_g: Number of constraints.
        group_slices: Where each named constraint group sits in ``g``.
    """

    def __init__(self, builder: NLPBuilder) -> None:
        self._options: dict[str, Any] = {}  # nlpsol options: derivative Functions of our own (grad_f, jac_g, hess_lag)
        self.labels: ViolationLabels | None = None  # names of nodes, joints and pairs for a failure's violations (the runner sets it)
        # The solution of the same NLP with other bounds (a refinement round's previous solve, set by the runner):
        # IPOPT starts from its variables and multipliers with a small barrier (WARM_START_OPTIONS)
        self.warm: Solution | None = None
        self.variables = list(builder.variables)
        self.groups: list[ConstraintGroup | ExternalConstraint] = builder.groups
        self.objective_terms = list(builder.objective_terms)
        x = ca.vertcat(*[ca.reshape(v.sym, v.size, 1) for v in self.variables])
        self._x_sx = x
        f = sum((w * e for _, w, e in self.objective_terms), ca.SX(0))
        g_sx = ca.vertcat(*[c.expr for c in builder.constraints]) if builder.constraints else ca.SX(0, 1)
        terms = ca.vertcat(*[e for _, _, e in self.objective_terms])
        self._init_sx(builder, x, f, g_sx, terms)
        self._stack_bounds()
        self.group_slices: dict[str, slice] = {}
        start = 0
        for c in self.groups:
            self.group_slices[c.name] = slice(start, start + c.size)
            start += c.size
        self.g_function = ca.Function("constraints", [self.nlp["x"]], [self.nlp["g"]], ["x"], ["g"])

    def _stack_bounds(self) -> None:
        self.lbx = np.concatenate([v.lb for v in self.variables])
        self.ubx = np.concatenate([v.ub for v in self.variables])
        self.x0 = np.concatenate([v.x0 for v in self.variables])
        self.lbg = np.concatenate([c.lb for c in self.groups]) if self.groups else np.empty(0)
        self.ubg = np.concatenate([c.ub for c in self.groups]) if self.groups else np.empty(0)

    def with_bounds(self, bounds: Bounds) -> "Problem | None":
        """This NLP with the bounds and starts of ``bounds``, its functions shared; None unless ``bounds`` has its
        variables and constraint groups (names and sizes, in order). The expressions are not compared: the caller
        knows they are the same (:func:`bounds_only`)."""
        if ([(name, size) for name, size, *_ in bounds.variables] != [(v.name, v.size) for v in self.variables]
                or [(name, size) for name, size, *_ in bounds.groups] != [(c.name, c.size) for c in self.groups]):
            return None
        new = copy.copy(self)
        new.variables = [dataclasses.replace(v, lb=lb, ub=ub, x0=x0) for v, (_, _, lb, ub, x0) in zip(self.variables, bounds.variables)]
        new.groups = [dataclasses.replace(c, lb=lb, ub=ub) for c, (_, _, lb, ub) in zip(self.groups, bounds.groups)]
        new._stack_bounds()
        new._options = dict(self._options)
        new.labels, new.warm = None, None
        return new

    def _init_sx(self, builder: NLPBuilder, x: Any, f: Any, g: Any, terms: Any) -> None:
        """The NLP of an expanded SX graph (with the callbacks, a small MX graph around it)."""
        self.term_function = ca.Function("objective_terms", [x], [terms], ["x"], ["terms"])
        if not builder.external:
            self.nlp = {"x": x, "f": f, "g": g}
            return
        core = ca.Function("nlp_core", [x], [f, g] + [c.arg for c in builder.external], ["x"], ["f", "g"] + [f"arg_{c.name}" for c in builder.external])
        xm = ca.MX.sym("x", x.numel())
        outs = core(xm)
        ext = [ca.reshape(c.fn(a), -1, 1) for c, a in zip(builder.external, outs[2:])]
        self.nlp = {"x": xm, "f": outs[0], "g": ca.vertcat(outs[1], *ext)}

    @staticmethod
    def n_g_total(builder: NLPBuilder) -> int:
        return sum(c.size for c in builder.groups)

    def in_variables(self, expr: Any) -> Any:
        """``expr`` (of the builder's) as an expression of the decision variables alone (see :class:`KernelProblem`)."""
        return expr

    @property
    def n_x(self) -> int:
        return int(self.lbx.size)

    @property
    def n_g(self) -> int:
        return int(self.lbg.size)

    @property
    def warm_fits(self) -> bool:
        """Whether :attr:`warm` fits this NLP (its variables and multipliers): :meth:`solve` then starts from it, not from ``x0``."""
        w = self.warm
        return w is not None and w.x.size == self.n_x and w.lam_g is not None and w.lam_g.size == self.n_g

    def start_vector(self, values: dict[str, Any]) -> np.ndarray:
        """IPOPT's start ``x0`` from the primary variables' values, clipped to the variable bounds.

        A primary variable missing from ``values`` takes its ``x0``; an auxiliary variable
        (one declared with ``start``) takes its start evaluated at the values of every
        variable declared before it (so an auxiliary variable may follow from another).
        """
        vals = {
            v.name: np.asarray(values.get(v.name, v.x0.reshape(v.sym.shape, order="F")), dtype=float)
            for v in self.variables
            if v.start is None
        }
        known = [v for v in self.variables if v.start is None]

        def evaluate(expr: Any) -> np.ndarray:
            fn = ca.Function("start_expr", [k.sym for k in known], [self.in_variables(symbolic(expr, type(known[0].sym)))])
            return np.asarray(fn(*[vals[k.name].reshape(k.sym.shape) for k in known]))

        for v in self.variables:
            if v.start is None:
                continue
            start = v.start if isinstance(v.start, (ca.SX, ca.MX, ca.DM)) else None
            vals[v.name] = np.asarray(evaluate(start) if start is not None else v.start(evaluate), dtype=float)
            known.append(v)
        x0 = np.concatenate([np.asarray(vals[v.name], dtype=float).reshape(v.sym.shape).reshape(-1, order="F") for v in self.variables])
        return np.clip(x0, self.lbx, self.ubx)

    def unpack(self, x: np.ndarray) -> dict[str, np.ndarray]:
        """Split a solution vector into the named variable blocks (with their shapes)."""
        out, start = {}, 0
        for v in self.variables:
            out[v.name] = np.asarray(x[start : start + v.size]).reshape(v.sym.shape, order="F")
            start += v.size
        return out

    def constraint_margins(self, x: np.ndarray) -> dict[str, float]:
        """Smallest margin of every constraint group at ``x`` (negative = violated)."""
        g = np.asarray(self.g_function(x)).reshape(-1)
        return {name: float(np.min(np.minimum(g[s] - self.lbg[s], self.ubg[s] - g[s]))) for name, s in self.group_slices.items()}

    def largest_violations(self, x: np.ndarray, count: int = 3, tol: float = 1e-6) -> list[str]:
        """The constraint groups worst violated at ``x`` (IPOPT's last iterate), one line each, worst first.

        Each group is named by its worst element: where the group's shape and
        :attr:`labels` (a :class:`ViolationLabels`, set by the runner from the scenario)
        allow it, by node (with its time) and joint or collision pair, e.g.
        ``collision[forearm_link, sphere] at node 17 (t = 0.42 s) 0.012``; else by its
        index in the group. Why: a solver failure that names only IPOPT's status leaves
        the user guessing which link, joint or bound made the problem infeasible.
        """
        g = np.asarray(self.g_function(x)).reshape(-1)
        found = []
        for c in self.groups:
            sl = self.group_slices.get(c.name)
            if sl is None or sl.stop - sl.start != c.size:
                continue
            gi, lo, hi = g[sl], self.lbg[sl], self.ubg[sl]
            with np.errstate(invalid="ignore"):
                v = np.fmax(lo - gi, gi - hi)
            v = np.where(np.isfinite(v), v, -np.inf) if np.all(np.isfinite(gi)) else np.where(np.isfinite(gi), v, np.inf)
            k = int(np.argmax(v)) if v.size else 0
            if v.size and v[k] > tol:
                found.append((float(v[k]), c, k))
        found.sort(key=lambda item: -item[0])
        labels = getattr(self, "labels", None)
        t_f = _t_f_of(self.unpack(x)) if labels is not None else None
        out = []
        for amount, c, k in found[:count]:
            shape = c.shape if isinstance(c, ConstraintGroup) else (int(c.fn.size_out(0)[0]), int(c.fn.size_out(0)[1]))
            where = labels.where(c.name, shape, k, t_f) if labels is not None else ""
            out.append(f"{c.name}{where or f'[{k}]'} {amount:.3g}")
        return out

    def max_violation(self, x: np.ndarray) -> float:
        g = np.asarray(self.g_function(x)).reshape(-1)
        viol = np.concatenate([[0.0], self.lbg - g, g - self.ubg, self.lbx - x, x - self.ubx])
        return float(np.max(viol[np.isfinite(viol)]))

    def solve(
        self,
        *,
        max_iter: int = 3000,
        tol: float = 1e-8,
        acceptable_tol: float = 1e-6,
        print_level: int = 0,
        linear_solver: str = "mumps",
        mumps_pivot_order: int = 7,
        x0: np.ndarray | None = None,
        progress: TextIO | None = None,
        extra_options: dict[str, Any] | None = None,
        stall_window: int | None = None,
    ) -> "Solution":
        """Run IPOPT (exact Hessian).

        Args:
            mumps_pivot_order: MUMPS's fill-reducing ordering (``linear_solver`` mumps only; 7, IPOPT's default, lets
                MUMPS choose; the formulations choose per case: :meth:`~chaosplan.formulations.base.Formulation.pivot_order`).
            progress: Stream for a one-line-per-iteration progress display (None: quiet).
            stall_window: Stop IPOPT once this many iterations have stalled (:class:`~chaosplan.acceptable.IterateRecorder`).

        A solve that IPOPT gives up on (:data:`~chaosplan.acceptable.RESCUABLE`) after an iterate met its
        acceptable level keeps that iterate (status ``Acceptable_Iterate``, :mod:`chaosplan.acceptable`).

        Raises:
            PlanningError: IPOPT did not converge; carries its status, iterations
                and the worst constraint violation.
        """
        opts: dict[str, Any] = {"ipopt.max_iter": max_iter, "ipopt.tol": tol, "ipopt.acceptable_tol": acceptable_tol,
                                "ipopt.print_level": print_level, "ipopt.linear_solver": linear_solver, "ipopt.sb": "yes",
                                "print_time": False}
        if linear_solver == "mumps":
            opts["ipopt.mumps_pivot_order"] = mumps_pivot_order
        monitor = IterateRecorder(self.lbx, self.ubx, self.lbg, self.ubg, acceptable_tol, progress, stall_window)
        opts["iteration_callback"] = monitor
        opts.update(self._options)
        opts.update(extra_options or {})
        start: dict[str, Any] = {"x0": self.x0 if x0 is None else x0}
        warm = self.warm
        if warm is not None and self.warm_fits:
            start = {"x0": warm.x, "lam_x0": warm.lam_x, "lam_g0": warm.lam_g}
            opts.update(WARM_START_OPTIONS)
        t_setup = time.perf_counter()
        solver = ca.nlpsol("planner", "ipopt", self.nlp, opts)  # builds the exact Jacobian and Hessian
        setup_time = time.perf_counter() - t_setup
        bad = np.flatnonzero(~(self.lbg <= self.ubg))
        if bad.size:
            name = next(n for n, s in self.group_slices.items() if s.start <= bad[0] < s.stop)
            raise PlanningError("Invalid_Bounds", 0, float("nan"), detail=f"constraint group {name!r} has lower bound above upper bound")
        t0 = time.perf_counter()
        try:
            sol = solver(**start, lbx=self.lbx, ubx=self.ubx, lbg=self.lbg, ubg=self.ubg)
        except RuntimeError as exc:  # CasADi reports evaluation failures (NaN, a callback error) this way
            raise PlanningError("Evaluation_Error", int(solver.stats().get("iter_count", 0)), float("nan"), detail=str(exc).strip().splitlines()[-1]) from exc
        wall = time.perf_counter() - t0
        stats = solver.stats()
        status = "Stalled" if monitor.stalled is not None else str(stats.get("return_status", "unknown"))
        iterations = int(stats.get("iter_count", -1))
        if progress is not None:
            progress.write(f"  IPOPT: {status} after {iterations} iterations in {wall:.2f} s\n")
        x, lam_x, lam_g, kept = self._outcome(sol, solver, monitor, status, iterations, acceptable_tol, start["x0"], progress)
        status = "Acceptable_Iterate" if kept is not None else status
        violation = self.max_violation(x)
        terms = np.asarray(self.term_function(x)).reshape(-1)
        return Solution(
            x=x,
            values=self.unpack(x),
            objective=float(sol["f"]) if kept is None else float(sum(w * t for (_, w, _), t in zip(self.objective_terms, terms))),
            terms={name: float(v) for (name, _, _), v in zip(self.objective_terms, terms)},
            status=status,
            iterations=iterations,
            solve_time=wall,
            setup_time=setup_time,
            max_violation=violation,
            margins=self.constraint_margins(x),
            lam_g=lam_g,
            lam_x=lam_x,
            acceptable_iterate=kept,
        )

    def _outcome(self, sol: dict[str, Any], solver: ca.Function, monitor: IterateRecorder, status: str, iterations: int,
                 acceptable_tol: float, x0: np.ndarray, progress: TextIO | None) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict[str, Any] | None]:
        """The variables and multipliers the solve keeps: IPOPT's answer when it converged; after a failure in
        :data:`~chaosplan.acceptable.RESCUABLE`, the recorded iterate that met the acceptable level
        (:func:`~chaosplan.acceptable.acceptable_iterate`; with what it met, ``acceptable_iterate``), else the failure.

        Raises:
            PlanningError: IPOPT failed and no iterate met the acceptable level.
        """
        x = np.asarray(sol["x"]).reshape(-1)
        lam_x, lam_g = (np.asarray(sol[k]).reshape(-1) for k in ("lam_x", "lam_g"))
        if status in _SUCCESS:
            return x, lam_x, lam_g, None
        found = acceptable_iterate(monitor, solver, acceptable_tol, np.asarray(x0, dtype=float).reshape(-1)) if status in RESCUABLE else None
        if found is None:
            worst = self.largest_violations(x)
            detail = "; ".join(([monitor.stalled] if monitor.stalled else [])
                               + (["largest violations at IPOPT's last iterate: " + "; ".join(worst)] if worst else []))
            raise PlanningError(status, iterations, self.max_violation(x), violations=worst, detail=detail)
        it, err = found
        kept = {"ipopt_status": status, "iteration": it.iteration, **err}
        if progress is not None:
            progress.write(f"  kept iteration {it.iteration}: it met IPOPT's acceptable level (dual infeasibility {err['dual_infeasibility']:.2e}, "
                           f"complementarity {err['complementarity']:.2e}, violation {err['violation']:.2e}; acceptable_tol {acceptable_tol:g})\n")
        return np.clip(it.x, self.lbx, self.ubx), it.lam_x, it.lam_g, kept  # within the bounds IPOPT relaxed (honor_original_bounds)


def _t_f_of(values: dict[str, np.ndarray]) -> float | None:
    """The final time at an iterate, when it is a decision variable ``t_f``."""
    t = values.get("t_f")
    return None if t is None or np.asarray(t).size != 1 else float(np.asarray(t).reshape(-1)[0])


@dataclass
class ViolationLabels:
    """Names for the elements of constraint groups: nodes (and their times), joints, collision pairs.

    A group of shape ``(r, c)`` (column-major) has its node axis where a dimension is
    the number of nodes (or a multiple: the ``mu +/- alpha sigma`` copies; one less:
    the intervals of a transcription), and its joints or pairs along the other
    (collision and distance groups: the pairs; else the joints, when the size fits).

    Attributes:
        s_nodes: Normalised times of the nodes, ``(N,)`` in [0, 1].
        t_f: The final time when it is fixed (else taken from the iterate).
        joints: Joint names (planning order).
        pairs: Collision pair names, ``"link, obstacle"``.
    """

    s_nodes: np.ndarray
    t_f: float | None
    joints: list[str]
    pairs: list[str]

    @classmethod
    def of(cls, scn: Any) -> "ViolationLabels":
        """The labels of a scenario's NLP."""
        t_f = scn.config.task.t_f
        pairs = [", ".join(p) if isinstance(p, (tuple, list)) else str(p) for p in scn.distance.pair_names] if scn.distance is not None else []
        return cls(np.asarray(scn.s_nodes, dtype=float), float(t_f) if isinstance(t_f, (int, float)) else None,
                   list(scn.robot.joint_names), pairs)

    def where(self, group: str, shape: tuple[int, int] | None, k: int, t_f: float | None) -> str:
        """``[joint or pair] at node i (t = ... s)`` for element ``k`` of a group of ``shape``, or "" when it cannot tell."""
        if shape is None or shape[0] * shape[1] == 0:
            return ""
        r, c = k % shape[0], k // shape[0]
        n = len(self.s_nodes)
        names = self.pairs if group.startswith(("collision", "distance", "q_collision")) else self.joints
        node_axis = next((ax for ax, d in ((1, shape[1]), (0, shape[0])) if d >= n - 1 and (d % n == 0 or d == n - 1)), None)
        if node_axis is None:
            return ""
        node, comp, size = (c, r, shape[0]) if node_axis == 1 else (r, c, shape[1])
        dim = shape[node_axis]
        label = f"[{names[comp]}]" if size == len(names) and size > 1 or (size == 1 and len(names) == 1) else (f"[{comp}]" if size > 1 else "")
        if dim == n - 1:
            return f"{label} in interval {node} (nodes {node}-{node + 1})"
        i = node % n
        tf = self.t_f if self.t_f is not None else t_f
        when = f" (t = {self.s_nodes[i] * tf:.3g} s)" if tf is not None else f" (s = {self.s_nodes[i]:.3g})"
        copy = f", copy {node // n} of {dim // n}" if dim > n else ""
        return f"{label} at node {i}{when}{copy}"


@dataclass
class Solution:
    """IPOPT's answer: the variables, objective (total and per term) and statistics."""

    x: np.ndarray
    values: dict[str, np.ndarray]
    objective: float
    terms: dict[str, float]
    status: str
    iterations: int
    solve_time: float
    setup_time: float  # seconds CasADi spent building the solver (derivatives) before IPOPT ran
    max_violation: float
    margins: dict[str, float] = field(default_factory=dict)
    lam_g: np.ndarray | None = None  # IPOPT's constraint multipliers (what sets the optimum: chaosplan.runner)
    lam_x: np.ndarray | None = None  # and the variable bounds'
    # IPOPT gave up (its status ipopt_status) after this iterate had met its acceptable level: chaosplan.acceptable
    acceptable_iterate: dict[str, Any] | None = None


def selection_indices(arg: ca.SX, x: ca.SX) -> list[int] | None:
    """Indices ``idx`` with ``arg == x[idx]`` if ``arg`` is a plain selection of decision variables, else None."""
    J = ca.Function("selection", [x], [ca.jacobian(arg, x)])(np.zeros(x.numel()))
    rows, cols = J.sparsity().get_triplet()
    vals = np.asarray(J.nonzeros(), dtype=float)
    n = int(arg.numel())
    if len(rows) != n or sorted(rows) != list(range(n)) or not np.all(vals == 1.0):
        return None
    idx = [c for _, c in sorted(zip(rows, cols))]
    probe = np.random.default_rng(0).standard_normal(x.numel())
    if not np.array_equal(np.asarray(ca.Function("arg", [x], [arg])(probe)).reshape(-1, order="F"), probe[idx]):
        return None
    return idx


class AssembledProblem(Problem):
    """A :class:`Problem` whose derivatives are assembled in SX before IPOPT sees them.

    With numeric callbacks (coal distances) the base class wraps the SX part into one
    function called from an MX graph, and CasADi then derives the exact Hessian
    through that graph: for the forward NLP (thousands of states) building the solver
    took 40 s and more. Here every callback takes a plain selection of decision
    variables (auxiliary variables tied to expressions by SX equality constraints),
    so the Hessian of the Lagrangian is the SX Hessian of the SX part plus, for every
    callback that has one (:attr:`ExternalConstraint.hessian`), its
    multiplier-weighted curvature placed at its variables: ``hess_lag``, ``grad_f`` and
    ``jac_g`` are built directly (the callbacks' Jacobians by MX, placed at their
    variables' columns). Without the distances' curvature (coal gives gradients only)
    IPOPT's Newton steps ignored how the distance bends, and the forward problems with
    an obstacle near the family's motion ended in restoration failures.
    """

    def __init__(self, builder: NLPBuilder) -> None:
        super().__init__(builder)
        if builder.external:
            self._assemble(builder)

    def _assemble(self, builder: NLPBuilder) -> None:
        x = self._x_sx
        n_x = int(x.numel())
        f = sum((w * e for _, w, e in self.objective_terms), ca.SX(0))
        g_sx = ca.vertcat(*[c.expr for c in builder.constraints]) if builder.constraints else ca.SX(0, 1)
        n_sx = int(g_sx.numel())
        p = ca.SX.sym("p", 0)
        lam_f, lam_g = ca.SX.sym("lam_f"), ca.SX.sym("lam_g", self.n_g)
        lagrangian = lam_f * f + ca.dot(lam_g[:n_sx], g_sx)
        hess = ca.triu(ca.hessian(lagrangian, x)[0])
        hess_sx = ca.Function("nlp_hess_sx", [x, lam_f, lam_g], [hess])
        self._options["grad_f"] = ca.Function("nlp_grad_f", [x, p], [f, ca.gradient(f, x)], ["x", "p"], ["f", "grad_f_x"])
        core = ca.Function("nlp_sx", [x], [f, g_sx, ca.jacobian(g_sx, x)], ["x"], ["f", "g", "jac_g_x"])
        xm, pm = ca.MX.sym("x", n_x), ca.MX.sym("p", 0)
        lam_fm, lam_gm = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", self.n_g)
        f_m, g_m, J_m = core(xm)
        hess_m = hess_sx(xm, lam_fm, lam_gm)
        g_ext, J_ext, H_ext = _external_rows(builder, x, xm, lam_gm, n_sx)
        hess_m = hess_m + sum(H_ext, ca.MX(n_x, n_x))
        self._options["hess_lag"] = ca.Function(
            "nlp_hess_l", [xm, pm, lam_fm, lam_gm], [hess_m], ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"]
        )
        g_all = ca.vertcat(g_m, *g_ext)
        self._options["jac_g"] = ca.Function("nlp_jac_g", [xm, pm], [g_all, ca.vertcat(J_m, *J_ext)], ["x", "p"], ["g", "jac_g_x"])
        self.nlp = {"x": xm, "f": f_m, "g": g_all}


def _external_rows(builder: NLPBuilder, x: ca.SX, xm: ca.MX, lam_gm: ca.MX, row: int) -> tuple[list[Any], list[Any], list[Any]]:
    """The callbacks' rows of ``g`` at ``xm``, their Jacobians and their upper-triangular curvature
    (multipliers from row ``row`` of ``lam_gm``); every callback's argument must select variables."""
    g_ext, J_ext, H_ext = [], [], []
    for c in builder.external:
        idx = selection_indices(c.arg, x)
        if idx is None:
            raise ChaosplanError(f"external constraint {c.name!r}: its argument must be a selection of decision variables")
        shape = c.arg.shape
        e = ca.reshape(c.fn(ca.reshape(xm[idx], shape[0], shape[1])), -1, 1)
        g_ext.append(e)
        J_ext.append(ca.jacobian(e, xm))
        if c.hessian is not None:
            H_ext.append(_placed_curvature(c, idx, xm, lam_gm[row : row + c.size]))
        row += c.size
    return g_ext, J_ext, H_ext


def _placed_curvature(c: ExternalConstraint, idx: list[int], xm: Any, lam: Any) -> Any:
    """The upper triangle of callback ``c``'s curvature weighted by its multipliers ``lam`` (its rows of
    ``lam_g``), placed at its variables ``x[idx]`` in the ``(n_x, n_x)`` Hessian."""
    out, shape = c.fn.size_out(0), c.arg.shape
    H_c = c.hessian(ca.reshape(xm[idx], shape[0], shape[1]), ca.reshape(lam, out[0], out[1]))  # over vec(arg)
    n_x = int(xm.numel())
    S = ca.DM(ca.Sparsity.triplet(len(idx), n_x, list(range(len(idx))), list(idx)), 1.0)  # x[idx] = S x
    return ca.triu(ca.mtimes([S.T, H_c, S]))


class KernelProblem(AssembledProblem):
    r"""A :class:`Problem` whose per-node Functions (:meth:`NLPBuilder.call`) stay Functions.

    Expanded, the NLP of a 7-DOF arm's ABA at every node and collocation point is one SX
    graph whose exact Hessian CasADi builds symbolically: tens of seconds and gigabytes on
    the arms, 4.4 s for the 2-link P0-U (15 points, 81 nodes). Kept as MX calls of the mapped
    Functions, CasADi colours the whole graph's Hessian with one direction per coupled
    variable and evaluates it through the MX virtual machine (P0-U: 0.5 s setup, 5.6 s solve).
    Here the rest of the NLP is an SX graph in the variables :math:`x` and placeholders
    :math:`F` of the kernels' outputs, and the derivatives follow the chain rule through
    :math:`F = k(z)`, :math:`z = A x + c` (every kernel argument affine in :math:`x`):

    .. math::
        \nabla^2 \mathcal{L} = L_{xx} + L_{xF} J + J^T L_{Fx} + J^T L_{FF} J
        + A^T \operatorname{blockdiag}_i \nabla_z^2 (w_i^T k)(z_i)\, A,
        \qquad J = \operatorname{blockdiag}_i \nabla_z k(z_i)\, A, \quad w = L_F,

    with :math:`L(x, F) = \lambda_f f + \lambda^T g` differentiated symbolically on the small
    outer graph, and each kernel's Jacobian and weighted Hessian generated once, for one
    column, and evaluated mapped. The callbacks (coal) enter as in :class:`AssembledProblem`.
    """

    def __init__(self, builder: NLPBuilder) -> None:
        self._derivative_kernels: list[tuple[str, tuple[_MappedKernel, ...]]] = []
        self._keep_expansion, self._expanded = False, None  # in_variables' expansion of the kernels, during start_vector
        Problem.__init__(self, builder)

    @property
    def compiled(self) -> list[str]:
        """The kernels whose derivatives run compiled (``solver.compile``): from the cache, or since their
        background build was written (``auto``)."""
        return [name for name, fns in self._derivative_kernels if all(f.compiled for f in fns)]

    def wait_for_compiled(self, timeout: float | None = None) -> bool:
        """Wait for the background builds of its kernels (``solver.compile: auto`` with an empty cache); True when
        none is left, and the next evaluation runs the best of them."""
        return all(f.wait(timeout) for _, fns in self._derivative_kernels for f in fns)

    def _init_sx(self, builder: NLPBuilder, x: Any, f: Any, g: Any, terms: Any) -> None:
        n_x, n_sx = int(x.numel()), int(g.numel())
        groups: dict[int, list[KernelCall]] = {}
        for c in builder.calls:  # every call of one Function becomes one map over all its columns
            groups.setdefault(id(c.fn), []).append(c)
        F = ca.vertcat(*[ca.reshape(ca.horzcat(*[c.out for c in cs]), -1, 1) for cs in groups.values()])
        inner = ca.vertcat(x, F)
        for c in builder.external:
            if ca.depends_on(c.arg, F):
                raise ChaosplanError(f"external constraint {c.name!r}: its argument depends on a kernel's output")
        xm, pm = ca.MX.sym("x", n_x), ca.MX.sym("p", 0)
        lam_fm, lam_gm = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", self.n_g_total(builder))
        # The kernels: their arguments at x, outputs, Jacobians J_k = D_k A_k and the weighted-Hessian maps.
        args_sx, kernels = [], []
        for cs in groups.values():
            Z, kernel = self._kernel(builder, cs, x)
            args_sx += Z
            kernels.append(kernel)
        args_fn = ca.Function("kernel_args", [x], args_sx)(xm)
        args_m = args_fn if isinstance(args_fn, (list, tuple)) else [args_fn]
        F_m, J_blocks, at = [], [], 0
        for fn, jac, hes, n, k, A, n_out in kernels:
            a = args_m[at : at + k]
            F_m.append(ca.reshape(ca.vertcat(*fn.map(n)(*a)) if fn.n_out() > 1 else fn.map(n)(*a), -1, 1))
            D = _block_diagonal(jac.mapped(*a), jac.block, n)
            J_blocks.append(ca.mtimes(D, A))
            at += k
        F_all = ca.vertcat(*F_m)
        J = ca.vertcat(*J_blocks)  # dF/dx
        # The outer graph and its derivatives in (x, F).
        lam_f, lam_g = ca.SX.sym("lam_f"), ca.SX.sym("lam_g", n_sx)
        L = lam_f * f + ca.dot(lam_g, g)
        H, dL = ca.hessian(L, inner)
        m_x = slice(0, n_x)
        m_F = slice(n_x, n_x + int(F.numel()))
        Jg, df = ca.jacobian(g, inner), ca.gradient(f, inner)
        outer = ca.Function("nlp_outer", [x, F], [f, g, terms, df[m_x], df[m_F], Jg[:, m_x], Jg[:, m_F]])
        outer_h = ca.Function("nlp_outer_hess", [x, F, lam_f, lam_g], [H[m_x, m_x], H[m_x, m_F], H[m_F, m_F], dL[m_F]])
        f_m, g_m, t_m, fx, fF, gx, gF = outer(xm, F_all)
        if not ca.depends_on(f, F):  # IPOPT asks for f alone: without the kernels when it does not need them
            f_m, fx = ca.Function("nlp_f", [x], [f, ca.gradient(f, x)])(xm)
        Lxx, LxF, LFF, LF = outer_h(xm, F_all, lam_fm, lam_gm[:n_sx])
        hess = Lxx
        if LxF.nnz():
            cross = ca.mtimes(LxF, J)
            hess = hess + cross + cross.T
        if LFF.nnz():
            hess = hess + ca.mtimes([J.T, LFF, J])
        at, off = 0, 0
        for fn, jac, hes, n, k, A, n_out in kernels:
            a = args_m[at : at + k]
            W = ca.reshape(LF[off : off + n_out * n], n_out, n)
            Hk = _block_diagonal(hes.mapped(*a, W), hes.block, n)
            hess = hess + ca.mtimes([A.T, Hk, A])
            at, off = at + k, off + n_out * n
        g_ext, J_ext, H_ext = _external_rows(builder, x, xm, lam_gm, n_sx)
        hess = ca.triu(hess) + sum(H_ext, ca.MX(n_x, n_x))
        g_all = ca.vertcat(g_m, *g_ext)
        grad = fx + ca.mtimes(J.T, fF) if ca.depends_on(f, F) else fx  # J costs a kernel Jacobian per column
        self._options["grad_f"] = ca.Function("nlp_grad_f", [xm, pm], [f_m, grad], ["x", "p"], ["f", "grad_f_x"])
        self._options["jac_g"] = ca.Function("nlp_jac_g", [xm, pm], [g_all, ca.vertcat(gx + ca.mtimes(gF, J), *J_ext)], ["x", "p"], ["g", "jac_g_x"])
        self._options["hess_lag"] = ca.Function("nlp_hess_l", [xm, pm, lam_fm, lam_gm], [hess], ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"])
        self.nlp = {"x": xm, "f": f_m, "g": g_all}
        self.term_function = ca.Function("objective_terms", [xm], [t_m], ["x"], ["terms"])
        self._kernels = (F, groups)

    def _kernel(self, builder: NLPBuilder, cs: list[KernelCall], x: ca.SX) -> tuple[list[Any], tuple[Any, ...]]:
        """One Function's calls as one kernel: its arguments at ``x`` (constants folded in), and
        ``(fn, jac, hes, n, n_args, A, n_out)``: the Jacobian and weighted Hessian of its outputs in its
        variable arguments (compiled where ``builder.compile`` asks), its columns, and ``A``, the constant
        map from the decision variables to those arguments (which must be affine in them)."""
        fn = cs[0].fn
        n = sum(c.n for c in cs)
        fn, Z = _fold_constants(fn, [ca.horzcat(*[c.args[j] for c in cs]) for j in range(fn.n_in())], x)
        var = [j for j in range(fn.n_in()) if ca.depends_on(Z[j], x)]
        Zv = ca.reshape(ca.vertcat(*[Z[j] for j in var]), -1, 1)  # column by column
        if not ca.is_linear(Zv, x):
            raise ChaosplanError(f"kernel {fn.name()!r}: its arguments must be affine in the decision variables")
        A = ca.Function("kernel_map", [x], [ca.jacobian(Zv, x)])(ca.DM.zeros(int(x.numel())))
        jac_hes, n_out = _derivative_kernels(fn, var, n, builder.compile)
        self._derivative_kernels.append((fn.name(), jac_hes))
        return Z, (fn, *jac_hes, n, len(Z), A, n_out)

    def in_variables(self, expr: Any) -> Any:
        """``expr`` with the kernels' placeholders replaced by the kernels expanded in SX (for the starts of
        auxiliary variables, evaluated once)."""
        F, groups = self._kernels
        if not isinstance(expr, ca.SX) or not ca.depends_on(expr, F):
            return expr
        expanded = self._expanded
        if expanded is None:
            outs = []
            for cs in groups.values():
                fn, n = cs[0].fn, sum(c.n for c in cs)
                r = fn.map(n)(*[ca.horzcat(*[c.args[j] for c in cs]) for j in range(fn.n_in())])
                outs.append(ca.reshape(ca.vertcat(*r) if fn.n_out() > 1 else r, -1, 1))
            expanded = ca.vertcat(*outs)
            if self._keep_expansion:
                self._expanded = expanded
        return ca.substitute(expr, F, expanded)

    def start_vector(self, values: dict[str, Any]) -> np.ndarray:
        """:meth:`Problem.start_vector`, the kernels expanded once for all its auxiliary variables: expanded for each
        one, the Panda shelf closed loop's ten took 3.6 s of its 6 s start (the law and ABA of 4 robots at 81 times)."""
        self._keep_expansion = True
        try:
            return super().start_vector(values)
        finally:
            self._keep_expansion, self._expanded = False, None  # the expanded graph is large; not kept past the start


#: The derivative kernels of the last few kernels built, by their content (:func:`_derivative_kernels`).
_KERNEL_MEMO: dict[tuple[Any, ...], tuple[tuple[_MappedKernel, _MappedKernel], int]] = {}
_KERNEL_MEMO_SIZE = 4


def _derivative_kernels(fn: ca.Function, var: list[int], n: int, mode: str) -> tuple[tuple[_MappedKernel, _MappedKernel], int]:
    """The Jacobian and weighted Hessian of ``fn``'s outputs in its arguments ``var``, mapped over ``n`` columns, and
    the number of outputs of a column.

    Kept for a kernel of the same content (its serialisation), columns, ``solver.compile``, cache folder and
    compiler: a refinement round rebuilds the NLP with other bounds but the same kernels, whose derivatives and C
    source (the cache's key) took 0.3 of the 0.5 s of an uncertain Panda's build. A kept
    :class:`~chaosplan.compiled.SwitchingKernel` goes on from the library it had switched to.
    """
    from chaosplan.compiled import cache_dir, compiler

    key = (hashlib.sha256(fn.serialize().encode()).hexdigest(), tuple(var), n, mode, str(cache_dir()), compiler())
    if key in _KERNEL_MEMO:
        _KERNEL_MEMO[key] = _KERNEL_MEMO.pop(key)  # the most recent last
        return _KERNEL_MEMO[key]
    ins = [ca.SX.sym(f"in{j}", *fn.size_in(j)) for j in range(fn.n_in())]
    out = ca.vertcat(*fn.call(ins))
    zv = ca.vertcat(*[ins[j] for j in var])
    w = ca.SX.sym("w", out.numel())
    jac = ca.Function(f"{fn.name()}_jac", ins, [ca.jacobian(out, zv)])
    hes = ca.Function(f"{fn.name()}_hess", ins + [w], [ca.hessian(ca.dot(w, out), zv)[0]])
    # The Hessian first: with an empty cache its background build is queued (and started) first; it is the
    # dearer of the two in the virtual machine (the uncertain Panda's: 30 ms a call against the Jacobian's 9)
    hes_k = _MappedKernel(hes, n, mode)
    _KERNEL_MEMO[key] = ((_MappedKernel(jac, n, mode), hes_k), int(out.numel()))
    while len(_KERNEL_MEMO) > _KERNEL_MEMO_SIZE:
        del _KERNEL_MEMO[next(iter(_KERNEL_MEMO))]
    return _KERNEL_MEMO[key]


def _fold_constants(fn: ca.Function, Z: list[Any], x: ca.SX) -> tuple[ca.Function, list[Any]]:
    """``fn`` with the arguments that are the same constant in every column (a deterministic plan's inertial
    parameters) folded in, and the remaining arguments.

    Folded, the kernel's derivatives drop the terms of the parameters that are zero, as the expanded graph does, so
    the NLP's sparsity is the expanded graph's and IPOPT factorises the same pattern. (With the parameters as an
    input, a UR5 forward plan around a sphere had 121 more Hessian entries, equal to zero; round-off on another
    pivot order took it to another local optimum, 474.8 against 376.1.)
    """
    fixed = {}
    for j, z in enumerate(Z):
        if not ca.depends_on(z, x) and z.is_constant():
            v = np.asarray(ca.DM(z))
            if np.all(v == v[:, :1]):
                fixed[j] = ca.DM(v[:, :1])
    if not fixed:
        return fn, Z
    ins = [ca.SX.sym(fn.name_in(j), *fn.size_in(j)) for j in range(fn.n_in()) if j not in fixed]
    it = iter(ins)
    outs = fn.call([fixed[j] if j in fixed else next(it) for j in range(fn.n_in())])
    names = [fn.name_in(j) for j in range(fn.n_in()) if j not in fixed]
    return ca.Function(fn.name(), ins, outs, names, fn.name_out()), [z for j, z in enumerate(Z) if j not in fixed]


class _MappedKernel:
    """A kernel's Jacobian or weighted Hessian mapped over its ``n`` columns, run as ``solver.compile`` says:
    ``off`` in CasADi's virtual machine, ``on`` compiled (built when the cache lacks it), ``auto`` compiled
    when the cache holds it, else a :class:`~chaosplan.compiled.SwitchingKernel` that starts in the virtual
    machine and runs the library once its background build is written (the same numbers either way).

    The kernel itself stays in the NLP's graph as it is: CasADi differentiates that graph once in ``nlpsol``
    (a compiled Function has no derivatives).
    """

    def __init__(self, fn: ca.Function, n: int, mode: str) -> None:
        self.block = fn.sparsity_out(0)  # one column's output
        self._switching = None
        self.mapped: ca.Function = fn.map(n)
        self._compiled = False
        if mode == "off":
            return
        from chaosplan.compiled import SwitchingKernel, compiled, compiler

        if compiler() is None:
            if mode == "on":
                print("chaosplan: solver.compile is 'on' but there is no C compiler (set CC): the kernels run in CasADi's virtual machine", file=sys.stderr)
            return
        if mode == "on":
            lib = compiled(fn, build=True)
            assert lib is not None  # there is a compiler, and a failing one raised
            self.mapped, self._compiled = lib.map(n), True
            return
        switching = SwitchingKernel(fn, n)  # the best library the cache holds, the better ones queued
        if switching.best:  # -O1 from the cache: run it directly, no callback
            self.mapped, self._compiled = switching.current, True
        else:
            self._switching = switching  # kept alive here: CasADi does not own callbacks
            self.mapped = switching

    @property
    def compiled(self) -> bool:
        """Whether it runs compiled now."""
        return self._compiled or (self._switching is not None and self._switching.level is not None)

    def wait(self, timeout: float | None = None) -> bool:
        """Wait for its background builds (none but with ``auto`` and an empty cache); True when none is left."""
        return self._switching is None or self._switching.wait(timeout)


def _block_diagonal(stacked: ca.MX, block: ca.Sparsity, n: int) -> ca.MX:
    """A mapped Function's ``n`` outputs (stacked side by side, each of sparsity ``block``) as the
    block-diagonal matrix of them: read column by column, both have the same nonzeros."""
    return ca.sparsity_cast(stacked, ca.diagcat(*[block] * n))


__all__ = [
    "AssembledProblem",
    "ConstraintGroup",
    "ExternalConstraint",
    "NLPBuilder",
    "KernelCall",
    "KernelProblem",
    "Problem",
    "Solution",
    "Variable",
    "selection_indices",
]
