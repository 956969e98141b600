#!/usr/bin/env python
r"""Benchmark of the inverse-dynamics planner: deterministic against uncertain, regressor against per-sample.

What it measures, for every case: the NLP size (variables, constraints), the time
to build it (:func:`~chaosplan.formulations.inverse.build_inverse`), the time
CasADi takes to set IPOPT up (``nlpsol``: the symbolic Jacobian and exact Hessian
of the expanded SX graph), IPOPT's own wall time and iterations, the objective
and the return status. Cases:

* the planar 2-link arm, time-optimal pick-and-place
  (``configs/pick_place_inverse_time_deterministic.yaml`` and
  ``configs/pick_place_inverse_time.yaml``, uncertain payload mass at ``tip``);
* a UR5 (``erd:ur5``) moving between two configurations in a fixed
  :math:`t_f = 2` s with the effort objective (Eq. 21 / 51), uncertain payload
  mass at ``tool0``, no obstacles and no half-spaces (config: :data:`UR5_CONFIG`);

each planned once for the nominal robot (Eq. 18) and, for the uncertain robot
(Eq. 50), with ``n_cp`` = 3, 6, 12, 24 collocation points (rule ``hammersley``,
``gpc.order`` 2, so ``n_b`` = 3) in both ``gpc.dynamics_form``\ s:

``regressor``
    RNEA is linear in the dynamic parameters, :math:`\tau = Y(q, \dot q, \ddot q)\,\pi`,
    and the configuration is deterministic, so one ``Y`` per time node gives the
    torque coefficients :math:`c_j = Y \hat\pi_j` of all collocation points:
    ``n_b`` products per node whatever ``n_cp`` is.
``per_sample``
    RNEA at each of the ``n_cp`` collocation points, then the LSCM projector (Eq. 42).

Both forms describe the same NLP (the objective must agree), and because the
payload mass enters the dynamic parameters affinely an expansion of order >= 1 is
exact: the uncertain objective must not depend on ``n_cp`` either. ``--check``
tests both on the quick set.

Timings are wall-clock seconds of one run (``--repeat N``: the minimum of N runs);
on a loaded machine they are noisy, the iteration counts are not. A ``per_sample`` case whose time,
extrapolated linearly in ``n_cp`` from the previous case of its series, exceeds
``--budget`` seconds (default 60) is skipped and marked so in the table.

Usage::

    python scripts/benchmark.py                 # full benchmark, a few minutes on 2 cores
    python scripts/benchmark.py --quick         # 2-link only, n_cp 3 and 12
    python scripts/benchmark.py --check         # quick set; non-zero exit if a case fails
    python scripts/benchmark.py --json out.json # also write the rows
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
import json
import math
import platform
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import casadi as ca
import numpy as np
import yaml

from chaosplan.config import parse_config
from chaosplan.errors import PlanningError
from chaosplan.formulations import inverse
from chaosplan.formulations.inverse import build_inverse, solve_inverse
from chaosplan.scenario import build_scenario

REPO = Path(__file__).resolve().parents[1]
CONFIGS = REPO / "configs"

N_CP_FULL = (3, 6, 12, 24)
N_CP_QUICK = (3, 12)
FORMS = ("regressor", "per_sample")
RULE = "hammersley"
GPC_ORDER = 2
#: Relative tolerance of the objective comparisons of --check.
OBJECTIVE_RTOL = 1e-6

#: UR5 with an uncertain payload at the tool frame, effort-optimal in a fixed 2 s.
#: From the upright arm to a slightly bent pose (tool 0.9-1.0 m above the base plane);
#: along the optimum the elbow stays within [-0.5, 0] rad, clear of the folded-arm joint
#: limit an effort optimum seeks when it starts from a horizontal forearm (the joint
#: limits are inactive, the wrist velocity limits of 3.2 rad/s are active).
#: Torque bounds: the URDF's effort limits (150 N m shoulder and elbow, 28 N m wrist).
UR5_CONFIG: dict[str, Any] = {
    "name": "ur5_payload_effort",
    "description": "UR5, effort-optimal in 2 s, uncertain payload U(mean 2 kg, std 0.5 kg) at tool0",
    "robot": {"urdf": "erd:ur5"},
    "formulation": "inverse",
    "mode": "uncertain",
    "uncertainty": {
        "parameters": [
            {"name": "payload_mass", "kind": "payload", "frame": "tool0", "distribution": {"type": "uniform", "mean": 2.0, "std": 0.5}}
        ]
    },
    "gpc": {"order": GPC_ORDER, "n_points": 6, "rule": RULE},
    "task": {
        "q0": [0.0, "-pi/2", 0.0, "-pi/2", 0.0, 0.0],
        "qf": ["pi/2", "-pi/3", "-pi/6", "-pi/2", "pi/4", "pi/4"],
        "t_f": 2.0,
    },
    "trajectory": {"degree": 5, "n_ctrl": 8, "n_nodes": 21},
    "objective": {"terms": {"effort": 1.0}},
    "constraints": {"alpha": 1.0},
}


@dataclass
class Case:
    """One planning problem to time."""

    robot: str
    mode: str  # "deterministic" | "uncertain"
    dynamics_form: str
    n_cp: int | None  # None when deterministic (the nominal robot only)
    config: dict[str, Any]

    @property
    def series(self) -> tuple[str, str, str]:
        """Cases of one series differ only in n_cp (used to extrapolate their cost)."""
        return (self.robot, self.mode, self.dynamics_form)

    @property
    def cost_grows_with_n_cp(self) -> bool:
        """per_sample evaluates RNEA n_cp times per node; the regressor form's NLP does not depend on n_cp."""
        return self.mode == "uncertain" and self.dynamics_form == "per_sample"


@dataclass
class Row:
    """What one case gave. Times in [s]; NaN where not measured."""

    robot: str
    mode: str
    dynamics_form: str
    n_cp: int | None
    n_b: int | None  # None when skipped
    n_variables: int | None
    n_constraints: int | None
    build_time: float  # build_inverse
    setup_time: float  # CasADi nlpsol construction (symbolic derivatives), before IPOPT starts
    solve_time: float  # IPOPT wall time
    total_time: float  # build + setup + solve
    iterations: int
    objective: float
    status: str
    success: bool
    note: str = ""


@dataclass
class Report:
    rows: list[Row] = field(default_factory=list)
    wall_time: float = 0.0


# ---------------------------------------------------------------------------- cases


def _load_yaml(name: str) -> dict[str, Any]:
    return yaml.safe_load((CONFIGS / name).read_text())


def _uncertain(base: dict[str, Any], n_cp: int, form: str) -> dict[str, Any]:
    cfg = copy.deepcopy(base)
    cfg["mode"] = "uncertain"
    cfg["gpc"] = {**cfg.get("gpc", {}), "order": GPC_ORDER, "n_points": n_cp, "rule": RULE}
    return cfg


def _deterministic(base: dict[str, Any]) -> dict[str, Any]:
    cfg = copy.deepcopy(base)
    cfg["mode"] = "deterministic"
    return cfg


def robot_cases(robot: str, det: dict[str, Any], unc: dict[str, Any], n_cps: Sequence[int]) -> list[Case]:
    """The deterministic case, then every (form, n_cp) of the uncertain one.

    The deterministic problem has one parameter vector (``Y pi_nominal`` in either form), so it is run once.
    """
    cases = [Case(robot, "deterministic", "regressor", None, _deterministic(det))]
    for form in FORMS:
        cases += [Case(robot, "uncertain", form, n, _uncertain(unc, n, form)) for n in n_cps]
    return cases


def benchmark_cases(quick: bool) -> list[Case]:
    """The 2-link cases (and, unless ``quick``, the UR5 ones)."""
    n_cps = N_CP_QUICK if quick else N_CP_FULL
    cases = robot_cases(
        "2-link", _load_yaml("pick_place_inverse_time_deterministic.yaml"), _load_yaml("pick_place_inverse_time.yaml"), n_cps
    )
    if not quick:
        cases += robot_cases("UR5", UR5_CONFIG, UR5_CONFIG, n_cps)
    return cases


# ---------------------------------------------------------------------------- running


def warm_up() -> None:
    """Load the IPOPT plugin once, so the first case is not charged for it."""
    x = ca.SX.sym("x")
    solver = ca.nlpsol("warm_up", "ipopt", {"x": x, "f": (x - 1) ** 2}, {"ipopt.print_level": 0, "ipopt.sb": "yes", "print_time": False})
    solver(x0=0.0)


def per_sample_coefficient_function(scn: Any, pi_coeffs: np.ndarray) -> ca.Function:
    """The ``per_sample`` form, kept here for the comparison (the product builds the regressor form,
    :func:`chaosplan.formulations.inverse.torque_coefficient_function`): RNEA at every collocation
    point, then the LSCM projector (Eq. 42)."""
    if pi_coeffs.shape[0] == 1:
        return inverse.torque_coefficient_function(scn, pi_coeffs)
    nv = scn.nv
    q, v, a = ca.SX.sym("q", nv), ca.SX.sym("v", nv), ca.SX.sym("a", nv)
    armature = np.asarray(scn.robot.model.armature, dtype=float)
    T = ca.horzcat(*[scn.dynamics.rnea(q, v, a, ca.DM(pi)) - armature * a for pi in scn.gpc.pi_points])  # (nv, n_cp)
    C = ca.mtimes(T, ca.DM(scn.gpc.collocation.projector.T))
    C[:, 0] = C[:, 0] + armature * a
    return ca.Function("tau_coeffs", [q, v, a], [C], ["q", "v", "a"], ["C"])


def run_case(case: Case) -> Row:
    """Build and solve one case; a solver failure becomes the row's status."""
    scn = build_scenario(parse_config(case.config, f"{case.robot} {case.mode}"), CONFIGS)
    n_b = scn.gpc.n_b if (scn.uncertain and scn.gpc is not None) else 1
    t0 = time.perf_counter()
    regressor = inverse.torque_coefficient_function
    if case.dynamics_form == "per_sample":
        inverse.torque_coefficient_function = per_sample_coefficient_function
    try:
        nlp = build_inverse(scn)
    finally:
        inverse.torque_coefficient_function = regressor
    t1 = time.perf_counter()
    common = dict(
        robot=case.robot,
        mode=case.mode,
        dynamics_form=case.dynamics_form,
        n_cp=case.n_cp,
        n_b=n_b,
        n_variables=nlp.problem.n_x,
        n_constraints=nlp.problem.n_g,
        build_time=t1 - t0,
    )
    try:
        sol = solve_inverse(nlp).solution
    except PlanningError as exc:
        t2 = time.perf_counter()
        return Row(**common, setup_time=math.nan, solve_time=math.nan, total_time=t2 - t0, iterations=exc.iterations,
                   objective=math.nan, status=exc.status, success=False, note=f"setup + solve {t2 - t1:.2f} s")
    t2 = time.perf_counter()
    return Row(**common, setup_time=sol.setup_time, solve_time=sol.solve_time, total_time=t2 - t0,
               iterations=sol.iterations, objective=sol.objective, status=sol.status, success=True)


TIME_FIELDS = ("build_time", "setup_time", "solve_time", "total_time")


def run_case_repeated(case: Case, repeat: int) -> Row:
    """:func:`run_case` ``repeat`` times; every time column is the minimum over the runs."""
    rows = [run_case(case) for _ in range(max(1, repeat))]
    best = {name: min(getattr(r, name) for r in rows) for name in TIME_FIELDS}
    return dataclasses.replace(rows[0], **best)


def skipped_row(case: Case, predicted: float, budget: float) -> Row:
    return Row(case.robot, case.mode, case.dynamics_form, case.n_cp, None, None, None, math.nan, math.nan, math.nan, math.nan, 0,
               math.nan, "skipped", False, note=f"predicted ~{predicted:.0f} s > budget {budget:.0f} s (--budget)")


def run_all(cases: Sequence[Case], budget: float, repeat: int = 1, stream: Any = sys.stderr) -> Report:
    """Run the cases in order; skip a per_sample case whose extrapolated time exceeds ``budget`` [s].

    The extrapolation is linear in n_cp from the previous case of the series (RNEA
    n_cp times per node; the measured setup and solve times grow about so).
    """
    report = Report()
    last: dict[tuple[str, str, str], Row] = {}
    t_start = time.perf_counter()
    warm_up()
    for k, case in enumerate(cases, start=1):
        form = f" {case.dynamics_form} n_cp={case.n_cp}" if case.mode == "uncertain" else ""
        label = f"[{k:2d}/{len(cases)}] {case.robot} {case.mode}{form}"
        prev = last.get(case.series)
        if case.cost_grows_with_n_cp and prev is not None and prev.n_cp and case.n_cp and math.isfinite(prev.total_time):
            predicted = prev.total_time * case.n_cp / prev.n_cp
            if predicted > budget:
                row = skipped_row(case, predicted, budget)
                report.rows.append(row)
                print(f"{label}: skipped, {row.note}", file=stream, flush=True)
                continue
        row = run_case_repeated(case, repeat)
        report.rows.append(row)
        last[case.series] = row
        print(f"{label}: {row.status}, {row.iterations} iterations, {row.total_time:.1f} s", file=stream, flush=True)
    report.wall_time = time.perf_counter() - t_start
    return report


# ---------------------------------------------------------------------------- output


def _f(x: float, spec: str) -> str:
    return format(x, spec) if math.isfinite(x) else "-"


def _i(x: int | None) -> str:
    return "-" if x is None else str(x)


HEADER = (
    f"{'robot':7s} {'mode':13s} {'dynamics_form':13s} {'n_cp':>4s} {'n_b':>3s} {'vars':>5s} {'cons':>5s} "
    f"{'build':>6s} {'setup':>6s} {'solve':>6s} {'total':>6s} {'iter':>5s} {'objective':>12s}  status"
)


def format_table(rows: Sequence[Row]) -> str:
    lines = [HEADER, "-" * len(HEADER)]
    for r in rows:
        lines.append(
            f"{r.robot:7s} {r.mode:13s} {r.dynamics_form:13s} {_i(r.n_cp):>4s} {_i(r.n_b):>3s} {_i(r.n_variables):>5s} "
            f"{_i(r.n_constraints):>5s} {_f(r.build_time, '6.2f'):>6s} {_f(r.setup_time, '6.2f'):>6s} {_f(r.solve_time, '6.2f'):>6s} "
            f"{_f(r.total_time, '6.2f'):>6s} {r.iterations:>5d} {_f(r.objective, '12.6g'):>12s}  {r.status}"
        )
    return "\n".join(lines)


def ratios(rows: Sequence[Row]) -> list[dict[str, Any]]:
    """Uncertain / deterministic solve time (and total time) per robot, form and n_cp."""
    det = {r.robot: r for r in rows if r.mode == "deterministic"}
    out = []
    for r in rows:
        d = det.get(r.robot)
        if r.mode != "uncertain" or d is None:
            continue
        ok = r.success and d.success
        out.append({
            "robot": r.robot,
            "dynamics_form": r.dynamics_form,
            "n_cp": r.n_cp,
            "solve_ratio": r.solve_time / d.solve_time if ok else math.nan,
            "total_ratio": r.total_time / d.total_time if ok else math.nan,
        })
    return out


def _ratio(x: float) -> str:
    return f"{x:.2f}x" if math.isfinite(x) else "n/a"


def format_ratios(rat: Sequence[dict[str, Any]]) -> str:
    lines = ["uncertain / deterministic time (solve; build+setup+solve in brackets):"]
    keys = dict.fromkeys((x["robot"], x["dynamics_form"]) for x in rat)
    for robot, form in keys:
        parts = [
            f"n_cp={x['n_cp']}: {_ratio(x['solve_ratio'])} ({_ratio(x['total_ratio'])})"
            for x in rat if x["robot"] == robot and x["dynamics_form"] == form
        ]
        lines.append(f"  {robot:7s} {form:11s} " + ", ".join(parts))
    return "\n".join(lines)


NOTES = (
    "build: build_inverse; setup: CasADi nlpsol construction (symbolic Jacobian and exact Hessian),\n"
    "  timed around casadi.nlpsol (Solution.setup_time); solve: IPOPT; wall-clock [s] (min over --repeat runs).\n"
    "deterministic rows: one parameter vector (the nominal robot), solved with Y(q, v, a) pi_nominal whatever\n"
    "  gpc.dynamics_form is; n_b = 1. 2-link objective: t_f [s]; UR5 objective: effort [N^2 m^2 s]."
)


def format_notes(rows: Sequence[Row]) -> str:
    lines = [NOTES]
    for r in rows:
        if r.note:
            lines.append(f"{r.robot} {r.mode} {r.dynamics_form} n_cp={r.n_cp or '-'}: {r.status}, {r.note}")
    return "\n".join(lines)


def _json_value(x: Any) -> Any:
    return None if isinstance(x, float) and not math.isfinite(x) else x


def write_json(path: Path, report: Report, rat: Sequence[dict[str, Any]]) -> None:
    data = {
        "rows": [{k: _json_value(v) for k, v in dataclasses.asdict(r).items()} for r in report.rows],
        "ratios": [{k: _json_value(v) for k, v in x.items()} for x in rat],
        "wall_time": report.wall_time,
        "versions": {"python": platform.python_version(), "casadi": ca.__version__},
        "rule": RULE,
        "gpc_order": GPC_ORDER,
    }
    path.write_text(json.dumps(data, indent=2) + "\n")


# ---------------------------------------------------------------------------- check


def check(rows: Sequence[Row]) -> list[str]:
    """Problems in a set of rows: a failed solve, or objectives that should agree and do not.

    Both dynamics forms build the same NLP, and the payload mass enters the dynamic
    parameters affinely, so every uncertain objective of one robot must be the same.
    """
    problems = [f"{r.robot} {r.mode} {r.dynamics_form} n_cp={r.n_cp or '-'}: {r.status}" for r in rows if not r.success]
    for robot in dict.fromkeys(r.robot for r in rows):
        objs = [r for r in rows if r.robot == robot and r.mode == "uncertain" and r.success]
        if not objs:
            continue
        ref = objs[0].objective
        for r in objs[1:]:
            if abs(r.objective - ref) > OBJECTIVE_RTOL * max(1.0, abs(ref)):
                problems.append(
                    f"{robot} {r.dynamics_form} n_cp={r.n_cp}: objective {r.objective:.10g} differs from "
                    f"{objs[0].dynamics_form} n_cp={objs[0].n_cp}: {ref:.10g}"
                )
    return problems


# ---------------------------------------------------------------------------- main


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="2-link only, n_cp 3 and 12")
    parser.add_argument("--check", action="store_true", help="run the quick set; exit 1 if a case fails or objectives disagree")
    parser.add_argument("--json", type=Path, metavar="FILE", help="write the rows as JSON")
    parser.add_argument("--budget", type=float, default=60.0, metavar="S",
                        help="skip a per_sample case whose time, extrapolated from the previous n_cp of its series, exceeds S seconds (default 60)")
    parser.add_argument("--repeat", type=int, default=1, metavar="N",
                        help="run every case N times and report the minimum of each time (default 1)")
    args = parser.parse_args(argv)

    report = run_all(benchmark_cases(quick=args.quick or args.check), args.budget, args.repeat)
    rat = ratios(report.rows)
    print(format_table(report.rows))
    print()
    print(format_ratios(rat))
    print()
    print(format_notes(report.rows))
    print(f"\nwall time of the benchmark: {report.wall_time:.1f} s")
    if args.json is not None:
        write_json(args.json, report, rat)
    if args.check:
        problems = check(report.rows)
        for p in problems:
            print(f"check failed: {p}", file=sys.stderr)
        if problems:
            return 1
        print("check passed", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
