r"""Pareto sweep between effort and terminal variance of a forward plan.

For every weight :math:`w \ge 0` of a list the forward NLP (Eq. 43) is solved with
the objective

.. math::  J_w = \int_0^{t_f} \sum_i z_i \tau_i^2\,dt \;+\; w\, \sum_i \mathrm{Var}[e_i(t_f)],

effort (Eq. 21 = 51) plus :math:`w` times the terminal variance :math:`J_{S2}` (Eq. 45),
with :math:`e = y(t_f) - y_f` as ``terminal.error`` defines it and :math:`z_i` the
config's ``objective.joint_weights``. The config's objective is replaced by these two
terms; everything else (terminal conditions, ``terminal.variance_max``, constraints,
gPC, spline, solver options) is kept. ``w`` is in (N m)^2 s per unit of the terminal
variance (rad^2 for ``terminal.error: q``).

The weights are solved in increasing order, each warm-started from the torques of
the last weight that succeeded (``run_scenario(warm_start=plan)``): a continuation
along the front. On Dask (``--workers K`` / ``--scheduler ADDRESS``,
:mod:`chaosplan.distributed`) the chain is replaced by a star: the smallest weight is
solved first, from the formulation's own guess, then every other weight at once, each
warm-started from the smallest weight's plan (from the guess if it failed). The star
does not depend on the number of workers, so a parallel sweep gives the same front on
any cluster; it can differ from a serial sweep's where the continuation led IPOPT to
another local optimum. Every plan is then replayed adaptively
(:func:`chaosplan.evaluation.evaluate_forward`), and the front is
reported from the replays' gPC statistics (``terminal.family``), not from the
NLP's transcribed states (those are kept beside them as ``terminal_variance_nlp``).

For a weighted sum with global optima the effort is non-decreasing and the
terminal variance non-increasing in :math:`w`; a weighted sum only reaches the
convex part of the front. A point is *non-dominated* when no other successful point
has both less (or equal) effort and less (or equal) variance, one of them by more
than :data:`DOMINANCE_RTOL`.

This module writes tables (CSV, JSON) but no figures: :func:`write_front_plot`
imports :mod:`chaosplan.plots` (matplotlib) only when it is called.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence, TextIO

import numpy as np

from chaosplan.config import ObjectiveConfig, RunConfig
from chaosplan.distributed import Engine, read_folder_files, write_folder_files
from chaosplan.errors import ConfigError, PlanningError
from chaosplan.evaluation import ForwardEvaluation, report_frame
from chaosplan.output import atomic_write, write_json
from chaosplan.plan import Plan
from chaosplan.runner import RunResult, run_folder_config, run_scenario
from chaosplan.scenario import Scenario

__all__ = [
    "DOMINANCE_RTOL",
    "PARETO_FORMAT",
    "ParetoPoint",
    "SweepResult",
    "non_dominated",
    "pareto_scenario",
    "parse_weights",
    "run_sweep",
    "write_front_plot",
    "write_front_tables",
]

#: Format tag of ``pareto.json``.
PARETO_FORMAT = "chaosplan.pareto/1"
#: Relative margin by which a point must be better in one objective to dominate another.
DOMINANCE_RTOL = 1e-6


@dataclass
class ParetoPoint:
    """One weight of the sweep: the solve and the replayed terminal statistics.

    Attributes:
        weight: :math:`w` of :math:`J_S2` in the objective.
        status: IPOPT's return status.
        success: Whether IPOPT converged (the statistics below are None otherwise).
        iterations: IPOPT iterations.
        solve_time: Seconds in IPOPT (wall time of the failed attempt when it failed).
        max_violation: Worst constraint violation IPOPT reported when it failed.
        effort: :math:`\\int \\sum_i z_i \\tau_i^2 dt` [(N m)^2 s] of the plan (exact, Gram matrix).
        terminal_variance: :math:`\\sum_i \\mathrm{Var}[e_i(t_f)]` from the adaptive
            replays of the collocation points' robots (gPC, LSCM projector).
        terminal_variance_nlp: The same from the NLP's transcribed states.
        terminal_mean_error: :math:`\\|E[e(t_f)]\\|` from the replays.
        q_std: Std of every joint's terminal position, (nv,) [rad | m], from the replays.
        frame_std: Std of the report frame's terminal position, (3,) [m], from the replays.
        t_f: Duration [s].
        run: The full run (plan, evaluation, result dict) when it succeeded.
        non_dominated: Set by :func:`run_sweep` over the successful points.
    """

    weight: float
    status: str
    success: bool
    iterations: int
    solve_time: float
    max_violation: float | None = None
    effort: float | None = None
    terminal_variance: float | None = None
    terminal_variance_nlp: float | None = None
    terminal_mean_error: float | None = None
    q_std: np.ndarray | None = None
    frame_std: np.ndarray | None = None
    t_f: float | None = None
    run: RunResult | None = field(default=None, repr=False)
    non_dominated: bool = False

    def row(self, joint_names: Sequence[str]) -> dict[str, Any]:
        """The point as one flat table row (CSV column -> value; None for a failed point)."""
        q_std = [None] * len(joint_names) if self.q_std is None else [float(v) for v in self.q_std]
        f_std = [None] * 3 if self.frame_std is None else [float(v) for v in self.frame_std]
        return {
            "weight": self.weight,
            "status": self.status,
            "success": self.success,
            "non_dominated": self.non_dominated,
            "effort": self.effort,
            "terminal_variance": self.terminal_variance,
            "terminal_variance_nlp": self.terminal_variance_nlp,
            "terminal_mean_error": self.terminal_mean_error,
            **{f"q_std_{n}": v for n, v in zip(joint_names, q_std)},
            **{f"frame_std_{a}": v for a, v in zip("xyz", f_std)},
            "t_f": self.t_f,
            "iterations": self.iterations,
            "solve_time": self.solve_time,
            "max_violation": self.max_violation,
        }


@dataclass
class SweepResult:
    """All points of a sweep, in increasing weight.

    Attributes:
        name: The config's name.
        terminal_error: ``terminal.error`` of the config (what the variance is of).
        frame: The frame whose terminal std ``frame_std`` is.
        joint_names: The robot's joints (the columns of ``q_std``).
        points: One :class:`ParetoPoint` per weight.
    """

    name: str
    terminal_error: str
    frame: str
    joint_names: list[str]
    points: list[ParetoPoint]

    @property
    def failed(self) -> list[ParetoPoint]:
        return [p for p in self.points if not p.success]

    def to_dict(self) -> dict[str, Any]:
        """``pareto.json``'s content."""
        return {
            "format": PARETO_FORMAT,
            "name": self.name,
            "objective": "effort + weight * terminal_variance",
            "terminal_error": self.terminal_error,
            "frame": self.frame,
            "joint_names": self.joint_names,
            "points": [
                {
                    **{k: v for k, v in p.row(self.joint_names).items() if not k.startswith(("q_std_", "frame_std_"))},
                    "q_std": None if p.q_std is None else p.q_std,
                    "frame_std": None if p.frame_std is None else p.frame_std,
                }
                for p in self.points
            ],
        }


# --------------------------------------------------------------------------- input


def parse_weights(text: str | Sequence[float]) -> list[float]:
    """Weights from ``"0,10,1e3"`` (or a sequence), sorted increasingly, duplicates dropped.

    Raises:
        ConfigError: Empty list, a value that is not a number, negative or not finite.
    """
    items = [s.strip() for s in text.split(",")] if isinstance(text, str) else list(text)
    if isinstance(text, str) and items == [""]:
        items = []
    if not items:
        raise ConfigError("--weights", "needs at least one weight, e.g. --weights 0,10,100")
    weights = []
    for item in items:
        try:
            w = float(item)
        except (TypeError, ValueError):
            raise ConfigError("--weights", f"{item!r} is not a number") from None
        if not math.isfinite(w) or w < 0.0:
            raise ConfigError("--weights", f"every weight must be finite and >= 0, got {item!r}")
        weights.append(w)
    return sorted(set(weights))


def _check_config(cfg: RunConfig) -> None:
    """Refuse a config whose plan has no terminal variance to trade against effort."""
    if cfg.formulation == "inverse":
        raise ConfigError(
            "formulation",
            f"the Pareto sweep trades effort against the terminal variance (Eq. 45) of a forward plan; "
            f"config {cfg.name!r} has formulation 'inverse', whose end state is deterministic",
        )
    if cfg.formulation != "forward":
        raise ConfigError("formulation", f"the Pareto sweep supports formulation 'forward' only, config {cfg.name!r} has {cfg.formulation!r}")
    if cfg.mode != "uncertain":
        raise ConfigError(
            "mode",
            f"the Pareto sweep needs mode 'uncertain' (a deterministic NLP has no terminal variance); config {cfg.name!r} has {cfg.mode!r}",
        )


def pareto_scenario(scn: Scenario, weight: float) -> Scenario:
    """The scenario with its objective replaced by ``effort + weight * terminal_variance``.

    Raises:
        ConfigError: The config is not a forward, uncertain one.
    """
    cfg = scn.config
    _check_config(cfg)
    objective = ObjectiveConfig(terms={"effort": 1.0, "terminal_variance": float(weight)},
                                joint_weights=cfg.objective.joint_weights)
    new = cfg.model_copy(update={"objective": objective, "name": f"{cfg.name}_w{weight:g}"})
    return dataclasses.replace(scn, config=new)


# --------------------------------------------------------------------------- solving


def _point(weight: float, res: RunResult) -> ParetoPoint:
    """A successful point from its run: effort from the NLP (exact), statistics from the replays."""
    assert isinstance(res.evaluation, ForwardEvaluation)
    fam = res.evaluation.terminal["family"]
    nlp = res.evaluation.terminal["nlp"]
    return ParetoPoint(
        weight=weight,
        status=res.solution.status,
        success=True,
        iterations=res.solution.iterations,
        solve_time=res.solution.solve_time,
        effort=float(res.solution.terms["effort"]),
        terminal_variance=float(fam["error_variance"]),
        terminal_variance_nlp=None if nlp is None else float(nlp["error_variance"]),
        terminal_mean_error=float(fam["error_mean_norm"]),
        q_std=np.asarray(fam["q_std"], dtype=float),
        frame_std=np.asarray(fam["frame_std"], dtype=float),
        t_f=float(res.plan.t_f),
        run=res,
    )


def non_dominated(effort: Sequence[float], variance: Sequence[float], rtol: float = DOMINANCE_RTOL) -> list[bool]:
    """Which (effort, variance) pairs no other pair dominates (both objectives minimised).

    ``j`` dominates ``i`` when it is no worse in both and better in one by more than
    ``rtol`` (relative), so points equal to within round-off do not dominate each other.
    """
    e, v = np.asarray(effort, dtype=float), np.asarray(variance, dtype=float)

    def better(a: float, b: float) -> bool:  # a clearly below b
        return a < b - rtol * max(abs(a), abs(b), 1e-300)

    def no_worse(a: float, b: float) -> bool:
        return not better(b, a)

    out = []
    for i in range(e.size):
        dominated = any(
            no_worse(e[j], e[i]) and no_worse(v[j], v[i]) and (better(e[j], e[i]) or better(v[j], v[i]))
            for j in range(e.size) if j != i
        )
        out.append(not dominated)
    return out


def run_sweep(
    scn: Scenario,
    weights: Sequence[float],
    out_dir: str | Path | None = None,
    runs: bool = True,
    run_plots: bool = False,
    progress: TextIO | None = None,
    n_grid: int = 401,
    engine: Engine | None = None,
) -> SweepResult:
    """Solve every weight of ``effort + w * terminal_variance``, warm-started along the front.

    A failed weight is recorded with IPOPT's status and the sweep goes on (the next
    weight starts from the last successful plan). With ``out_dir`` the tables are
    rewritten after every weight (so an interrupted sweep leaves what it solved) and
    the front plot at the end.

    Args:
        scn: A forward, uncertain scenario; its objective is replaced (:func:`pareto_scenario`).
        weights: The weights (see :func:`parse_weights`); solved in increasing order.
        out_dir: Folder for ``pareto.csv``, ``pareto.json``, ``pareto.png`` and ``w_<w>/``; None: write nothing.
        runs: Write each successful weight's run folder ``w_<w>/``
            (:func:`chaosplan.run_writer.write_outputs`, without ``plan.html``).
        run_plots: Also write each run folder's PNG plots.
        progress: Stream for one line per weight (None: quiet).
        n_grid: Time samples of the replay.
        engine: Where the weights are solved (:func:`chaosplan.distributed.open_engine`); default
            (or a serial engine): here, the chain of warm starts; a Dask engine: the star
            (module docstring), the run folders made on the workers and written here.

    Returns:
        The points, in increasing weight.

    Raises:
        ConfigError: Bad weights, or a config that is not forward and uncertain.
    """
    weights = parse_weights(list(weights))
    _check_config(scn.config)
    out = None if out_dir is None else Path(out_dir)
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
    sweep = SweepResult(scn.config.name, scn.config.terminal.error, report_frame(scn), scn.robot.joint_names, [])
    if engine is not None and not engine.local:
        _run_star(scn, weights, sweep, out, engine, runs, run_plots, progress, n_grid)
        return sweep
    warm = None
    for w in weights:
        scn_w = pareto_scenario(scn, w)
        t0 = time.perf_counter()
        try:
            res = run_scenario(scn_w, n_grid=n_grid, warm_start=warm)
        except PlanningError as exc:
            point = ParetoPoint(w, exc.status, False, exc.iterations, time.perf_counter() - t0, max_violation=exc.max_violation)
        else:
            point = _point(w, res)
            warm = res.plan
        sweep.points.append(point)
        _mark_front(sweep)
        if progress is not None:
            progress.write(_progress_line(point) + "\n")
        if out is not None:
            if runs and point.run is not None:
                from chaosplan.run_writer import write_outputs

                write_outputs(point.run, out / _run_folder(w), plots=run_plots, html=False)
            write_front_tables(sweep, out)
    if out is not None:
        write_front_plot(sweep, out / "pareto.png")  # also when every weight failed: it names them
    return sweep


@dataclass(frozen=True)
class _SweepSpec:
    """What a worker needs to solve weights: the validated config (self-contained) and the options."""

    config: dict[str, Any]
    base_dir: str
    n_grid: int
    runs: bool
    run_plots: bool


@dataclass
class _Solved:
    """A weight solved on a worker: its point (without the run), its plan, its run folder's files."""

    point: ParetoPoint
    plan: Plan | None
    files: dict[str, bytes]


#: A worker's scenarios by config (Dask keeps no state of ours between tasks).
_SCENARIOS: dict[str, Scenario] = {}


def _solve_weight(spec: _SweepSpec, item: tuple[float, Plan | None]) -> _Solved:
    """Solve one weight on a worker (a :class:`chaosplan.distributed.Engine` task)."""
    import json
    import tempfile

    from chaosplan.config import load_config
    from chaosplan.run_writer import write_outputs
    from chaosplan.scenario import build_scenario

    weight, warm = item
    key = json.dumps([spec.config, spec.base_dir], sort_keys=True, default=str)
    if key not in _SCENARIOS:
        _SCENARIOS.clear()
        cfg, base = load_config(spec.config, base_dir=spec.base_dir)
        _SCENARIOS[key] = build_scenario(cfg, base)
    t0 = time.perf_counter()
    try:
        res = run_scenario(pareto_scenario(_SCENARIOS[key], weight), n_grid=spec.n_grid, warm_start=warm)
    except PlanningError as exc:
        return _Solved(ParetoPoint(weight, exc.status, False, exc.iterations, time.perf_counter() - t0,
                                   max_violation=exc.max_violation), None, {})
    point = _point(weight, res)
    files: dict[str, bytes] = {}
    if spec.runs:
        with tempfile.TemporaryDirectory(prefix="chaosplan-sweep-") as tmp:
            write_outputs(res, tmp, plots=spec.run_plots, html=False)
            files = read_folder_files(tmp)
    point.run = None  # the run (NLP, CasADi functions) stays on the worker; its folder comes back as files
    return _Solved(point, res.plan, files)


def _run_star(
    scn: Scenario, weights: list[float], sweep: SweepResult, out: Path | None, engine: Engine, runs: bool,
    run_plots: bool, progress: TextIO | None, n_grid: int,
) -> None:
    """The smallest weight first, then every other one at once from its plan (module docstring)."""
    spec = _SweepSpec(run_folder_config(scn), str(scn.base_dir), int(n_grid), bool(runs and out is not None), bool(run_plots))
    if progress is not None:
        progress.write(f"  on {engine.description}: w = {weights[0]:g} first, then "
                       f"{len(weights) - 1} weight(s) at once, warm-started from its plan\n")
    warm: Plan | None = None
    for batch in ([weights[0]], weights[1:]):
        items = [(w, warm) for w in batch]
        for _, solved in engine.map(_solve_weight, items, shared=spec, name="chaosplan-sweep"):
            point = solved.point
            if point.weight == weights[0] and solved.plan is not None:
                warm = solved.plan
            sweep.points = sorted([*sweep.points, point], key=lambda p: p.weight)
            _mark_front(sweep)
            if progress is not None:
                progress.write(_progress_line(point) + "\n")
            if out is not None:
                if solved.files:
                    write_folder_files(out / _run_folder(point.weight), solved.files)
                write_front_tables(sweep, out)
    if out is not None:
        write_front_plot(sweep, out / "pareto.png")


def _mark_front(sweep: SweepResult) -> None:
    ok = [p for p in sweep.points if p.success]
    flags = non_dominated([p.effort for p in ok], [p.terminal_variance for p in ok])  # type: ignore[misc]
    for p, f in zip(ok, flags):
        p.non_dominated = f


def _run_folder(weight: float) -> str:
    """``w_<w>``, e.g. ``w_0``, ``w_10``, ``w_0.5``, ``w_1e+04``."""
    return f"w_{weight:g}"


def _progress_line(p: ParetoPoint) -> str:
    if not p.success:
        return f"  w = {p.weight:<8g} {p.status} after {p.iterations} iterations ({p.solve_time:.1f} s)"
    return (f"  w = {p.weight:<8g} effort {p.effort:10.4f}  terminal variance {p.terminal_variance:.5g} "
            f"(NLP {p.terminal_variance_nlp:.5g})  {p.iterations} iterations, {p.solve_time:.1f} s")


# --------------------------------------------------------------------------- writing


def write_front_tables(sweep: SweepResult, out_dir: str | Path) -> list[Path]:
    """Write ``pareto.csv`` (one row per weight) and ``pareto.json``, both atomically."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rows = [p.row(sweep.joint_names) for p in sweep.points]
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(rows[0]) if rows else ["weight"], lineterminator="\n")
    writer.writeheader()
    for r in rows:
        writer.writerow({k: ("" if v is None else (f"{v:.10g}" if isinstance(v, float) else v)) for k, v in r.items()})
    text = buf.getvalue()
    path = out / "pareto.csv"
    atomic_write(path, lambda fh: fh.write(text))
    return [path, write_json(out / "pareto.json", sweep.to_dict())]


def write_front_plot(sweep: SweepResult, path: str | Path) -> Path:
    """Write the front (effort vs terminal variance) as a PNG; imports the plotting edge."""
    from chaosplan.plots import plot_pareto  # visualisation at the edge

    ok = [p for p in sweep.points if p.success]
    return plot_pareto(
        weights=[p.weight for p in ok],
        effort=[p.effort for p in ok],  # type: ignore[misc]
        variance=[p.terminal_variance for p in ok],  # type: ignore[misc]
        non_dominated=[p.non_dominated for p in ok],
        path=path,
        failed=[p.weight for p in sweep.failed],
        title=f"{sweep.name}: effort vs terminal variance",
        variance_label=_variance_label(sweep.terminal_error),
    )


def _variance_label(error: str) -> str:
    unit = {"q": "rad$^2$", "q_qdot": "rad$^2$ + (rad/s)$^2$"}.get(error, "m$^2$")
    return rf"terminal variance $\Sigma_i\, \mathrm{{Var}}[e_i(t_f)]$ [{unit}]"
