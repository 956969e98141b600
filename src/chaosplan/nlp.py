"""The NLP container: decision variables, constraint groups and objective terms.

Formulations contribute named pieces to an :class:`NLPBuilder`; :meth:`NLPBuilder.build`
returns an inspectable :class:`Problem` (sizes, bounds, the CasADi expressions), and
:meth:`Problem.solve` runs IPOPT on it. The two steps are separate so that a problem
can be looked at, counted or benchmarked without solving it.

Everything symbolic is CasADi SX (expanded graphs are several times faster than MX
here, docs/design.md). Numeric callbacks (coal signed distances) cannot take SX inputs;
when there are any, the SX part is wrapped into one function ``nlp_core`` and
called, together with the callbacks, from a small MX graph.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any, TextIO

import casadi as ca
import numpy as np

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
        kind: The symbolic type of the variables. ``ca.SX`` (the default) expands the
            whole NLP into one scalar graph: fastest to evaluate for small robots. ``ca.MX``
            keeps every per-node Function (dynamics, kinematics) as a call, mapped over
            the nodes, so derivatives are generated once per Function and not for one
            expanded graph: what a 6-7 DOF arm needs (see :func:`symbolic_kind`).
    """

    def __init__(self, kind: type = ca.SX) -> None:
        self.kind = kind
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

    def lift(self, name: str, expr: Any) -> Any:
        """In MX: a variable ``name`` tied to ``expr`` by the linear equality group ``lift:NAME`` (it starts at
        ``expr``); in SX: ``expr`` itself.

        For per-node values that are linear in shared variables (a spline's values at the nodes:
        ``B P``). Lifted, every node's nonlinear terms depend on their own variables only, so the
        Hessian of the Lagrangian is block-diagonal and CasADi colours it with a few directions per
        node instead of one per shared variable; the equalities are linear, so IPOPT's Newton steps
        are those of the unlifted problem. Measured on the Panda, time-optimal around a sphere: the
        Hessian 0.26 -> 0.05 s per iteration. In SX the graph is expanded and differentiated as a
        whole, and lifting would only add variables.
        """
        if self.kind is not ca.MX:
            return expr
        var = self.variable(name, expr.shape, start=expr)
        self.constrain(f"lift:{name}", var - expr, 0.0, 0.0)
        return var

    def constrain(self, name: str, expr: Any, lb: Any = -np.inf, ub: Any = np.inf) -> None:
        """Add ``lb <= expr <= ub`` (bounds broadcast over the flattened expression)."""
        e = _column(expr, self.kind)
        n = int(e.numel())
        if n == 0:
            return
        self.constraints.append(ConstraintGroup(name, e, _bound(lb, n), _bound(ub, n)))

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

    def constant(self, value: float) -> Any:
        """A constant of the builder's symbolic kind (e.g. a fixed final time)."""
        return self.kind(value)

    def build(self, assemble_derivatives: bool = False) -> "Problem":
        """Assemble the NLP: a :class:`Problem`, or with ``assemble_derivatives`` an
        :class:`AssembledProblem` (derivatives built in SX around the numeric callbacks)."""
        if self.kind is ca.MX:
            return Problem(self)  # the callbacks sit in the MX graph; CasADi derives through the mapped Functions
        return AssembledProblem(self) if assemble_derivatives else Problem(self)


class Problem:
    """An assembled NLP, ready to inspect or solve.

    Attributes:
        n_x: Number of decision variables.
        n_g: Number of constraints.
        group_slices: Where each named constraint group sits in ``g``.
    """

    def __init__(self, builder: NLPBuilder) -> None:
        self.variables = list(builder.variables)
        self.groups: list[ConstraintGroup | ExternalConstraint] = list(builder.constraints) + list(builder.external)
        self.objective_terms = list(builder.objective_terms)
        x = ca.vertcat(*[ca.reshape(v.sym, v.size, 1) for v in self.variables])
        self._x_sx = x
        kind = builder.kind
        f = sum((w * e for _, w, e in self.objective_terms), kind(0))
        g_sx = ca.vertcat(*[c.expr for c in builder.constraints]) if builder.constraints else kind(0, 1)
        terms = ca.vertcat(*[e for _, _, e in self.objective_terms])
        if kind is ca.MX:
            self._init_mx(builder, f, g_sx, terms)
        elif builder.external:
            self.term_function = ca.Function("objective_terms", [x], [terms], ["x"], ["terms"])
            core = ca.Function("nlp_core", [x], [f, g_sx] + [c.arg for c in builder.external], ["x"], ["f", "g"] + [f"arg_{c.name}" for c in builder.external])
            xm = ca.MX.sym("x", x.numel())
            outs = core(xm)
            ext = [ca.reshape(c.fn(a), -1, 1) for c, a in zip(builder.external, outs[2:])]
            self.nlp = {"x": xm, "f": outs[0], "g": ca.vertcat(outs[1], *ext)}
        else:
            self.term_function = ca.Function("objective_terms", [x], [terms], ["x"], ["terms"])
            self.nlp = {"x": x, "f": f, "g": g_sx}
        self.lbx = np.concatenate([v.lb for v in self.variables])
        self.ubx = np.concatenate([v.ub for v in self.variables])
        self.x0 = np.concatenate([v.x0 for v in self.variables])
        self.lbg = np.concatenate([c.lb for c in self.groups]) if self.groups else np.empty(0)
        self.ubg = np.concatenate([c.ub for c in self.groups]) if self.groups else np.empty(0)
        self.group_slices: dict[str, slice] = {}
        start = 0
        for c in self.groups:
            self.group_slices[c.name] = slice(start, start + c.size)
            start += c.size
        self.g_function = ca.Function("constraints", [self.nlp["x"]], [self.nlp["g"]], ["x"], ["g"])

    def _init_mx(self, builder: NLPBuilder, f: Any, g: Any, terms: Any) -> None:
        """The NLP in MX: one symbolic ``x`` split into the variables, the callbacks called in the graph."""
        syms = [v.sym for v in self.variables]
        ext = [ca.reshape(c.fn(c.arg), -1, 1) for c in builder.external]
        body = ca.Function("nlp_body", syms, [f, ca.vertcat(g, *ext), terms])
        xm = ca.MX.sym("x", sum(v.size for v in self.variables))
        parts, start = [], 0
        for v in self.variables:
            parts.append(ca.reshape(xm[start : start + v.size], v.sym.shape[0], v.sym.shape[1]))
            start += v.size
        f_m, g_m, t_m = body(*parts)
        self.nlp = {"x": xm, "f": f_m, "g": g_m}
        self.term_function = ca.Function("objective_terms", [xm], [t_m], ["x"], ["terms"])

    @property
    def n_x(self) -> int:
        return int(self.lbx.size)

    @property
    def n_g(self) -> int:
        return int(self.lbg.size)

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
            fn = ca.Function("start_expr", [k.sym for k in known], [symbolic(expr, type(known[0].sym))])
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
        x0: np.ndarray | None = None,
        progress: TextIO | None = None,
        extra_options: dict[str, Any] | None = None,
    ) -> "Solution":
        """Run IPOPT (exact Hessian).

        Args:
            progress: Stream for a one-line-per-iteration progress display (None: quiet).

        Raises:
            PlanningError: IPOPT did not converge; carries its status, iterations
                and the worst constraint violation.
        """
        opts: dict[str, Any] = {
            "ipopt.max_iter": max_iter,
            "ipopt.tol": tol,
            "ipopt.acceptable_tol": acceptable_tol,
            "ipopt.print_level": print_level,
            "ipopt.linear_solver": linear_solver,
            "ipopt.sb": "yes",
            "print_time": False,
        }
        monitor = None
        if progress is not None:
            monitor = _Progress(self.n_x, self.n_g, self.lbg, self.ubg, progress)
            opts["iteration_callback"] = monitor
        opts.update(extra_options or {})
        t_setup = time.perf_counter()
        solver = ca.nlpsol("planner", "ipopt", self.nlp, opts)  # builds the exact Jacobian and Hessian
        setup_time = time.perf_counter() - t_setup
        bad = np.flatnonzero(~(self.lbg <= self.ubg))
        if bad.size:
            name = next(n for n, s in self.group_slices.items() if s.start <= bad[0] < s.stop)
            raise PlanningError("Invalid_Bounds", 0, float("nan"), detail=f"constraint group {name!r} has lower bound above upper bound")
        t0 = time.perf_counter()
        try:
            sol = solver(x0=self.x0 if x0 is None else x0, lbx=self.lbx, ubx=self.ubx, lbg=self.lbg, ubg=self.ubg)
        except RuntimeError as exc:  # CasADi reports evaluation failures (NaN, a callback error) this way
            raise PlanningError("Evaluation_Error", int(solver.stats().get("iter_count", 0)), float("nan"), detail=str(exc).strip().splitlines()[-1]) from exc
        wall = time.perf_counter() - t0
        stats = solver.stats()
        x = np.asarray(sol["x"]).reshape(-1)
        status = str(stats.get("return_status", "unknown"))
        iterations = int(stats.get("iter_count", -1))
        violation = self.max_violation(x)
        if progress is not None:
            progress.write(f"  IPOPT: {status} after {iterations} iterations in {wall:.2f} s\n")
        if status not in _SUCCESS:
            raise PlanningError(status, iterations, violation)
        terms = np.asarray(self.term_function(x)).reshape(-1)
        return Solution(
            x=x,
            values=self.unpack(x),
            objective=float(sol["f"]),
            terms={name: float(v) for (name, _, _), v in zip(self.objective_terms, terms)},
            status=status,
            iterations=iterations,
            solve_time=wall,
            setup_time=setup_time,
            max_violation=violation,
            margins=self.constraint_margins(x),
        )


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


class _Progress(ca.Callback):
    """IPOPT iteration callback printing one line per iteration: objective and infeasibility."""

    def __init__(self, nx: int, ng: int, lbg: np.ndarray, ubg: np.ndarray, stream: TextIO) -> None:
        ca.Callback.__init__(self)
        self.nx, self.ng, self.lbg, self.ubg, self.stream = nx, ng, lbg, ubg, stream
        self.iteration = 0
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
            return ca.Sparsity.dense(self.nx)
        if name in ("g", "lam_g"):
            return ca.Sparsity.dense(self.ng)
        return ca.Sparsity(0, 0)

    def eval(self, arg: list[Any]) -> list[Any]:
        g = np.asarray(arg[ca.nlpsol_out().index("g")]).reshape(-1)
        f = float(arg[ca.nlpsol_out().index("f")])
        inf = float(np.max(np.concatenate([[0.0], self.lbg - g, g - self.ubg]))) if g.size else 0.0
        self.stream.write(f"  iter {self.iteration:4d}  objective {f: .6e}  infeasibility {inf:.2e}  [{time.perf_counter() - self.t0:6.2f} s]\n")
        self.stream.flush()
        self.iteration += 1
        return [0]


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
        self._options: dict[str, Any] = {}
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
        g_ext, J_ext = [], []
        row = n_sx
        for c in builder.external:
            idx = selection_indices(c.arg, x)
            if idx is None:
                raise ChaosplanError(f"external constraint {c.name!r}: its argument must be a selection of decision variables")
            shape = c.arg.shape
            e = ca.reshape(c.fn(ca.reshape(xm[idx], shape[0], shape[1])), -1, 1)
            g_ext.append(e)
            J_ext.append(ca.jacobian(e, xm))
            if c.hessian is not None:
                out = c.fn.size_out(0)
                lam_c = ca.reshape(lam_gm[row : row + c.size], out[0], out[1])
                H_c = c.hessian(ca.reshape(xm[idx], shape[0], shape[1]), lam_c)  # over vec(arg)
                S = ca.DM(ca.Sparsity.triplet(len(idx), n_x, list(range(len(idx))), list(idx)), 1.0)  # x[idx] = S x
                hess_m = hess_m + ca.triu(ca.mtimes([S.T, H_c, S]))
            row += c.size
        self._options["hess_lag"] = ca.Function(
            "nlp_hess_l", [xm, pm, lam_fm, lam_gm], [hess_m], ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"]
        )
        g_all = ca.vertcat(g_m, *g_ext)
        self._options["jac_g"] = ca.Function("nlp_jac_g", [xm, pm], [g_all, ca.vertcat(J_m, *J_ext)], ["x", "p"], ["g", "jac_g_x"])
        self.nlp = {"x": xm, "f": f_m, "g": g_all}

    def solve(self, **kwargs: Any) -> "Solution":  # type: ignore[override]
        extra = {**self._options, **(kwargs.pop("extra_options", None) or {})}
        return super().solve(extra_options=extra, **kwargs)


__all__ = [
    "AssembledProblem",
    "ConstraintGroup",
    "ExternalConstraint",
    "NLPBuilder",
    "Problem",
    "Solution",
    "Variable",
    "selection_indices",
]
