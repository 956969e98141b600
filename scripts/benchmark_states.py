#!/usr/bin/env python
r"""Benchmark of the formulations that integrate states (forward, hybrid) and of Monte Carlo validation.

``scripts/benchmark.py`` times the inverse-dynamics planner; this script times the
planners whose NLP carries one state trajectory per collocation point (Hermite-Simpson,
:mod:`chaosplan.formulations.forward` and :mod:`chaosplan.formulations.hybrid`), whose
size grows linearly with ``n_cp``, and the cost per draw of ``chaosplan validate``.

For every case it reports the NLP size (variables, constraints), the time to build it,
the time CasADi takes to set IPOPT up (``nlpsol``: the exact Jacobian and Hessian),
IPOPT's wall time and iterations, the objective, the measured transcription error
(the NLP's states against an adaptive DOP853 replay of the same plan) and the rest of
the wall time ("other": the adaptive replays of the nominal robot and of every
collocation point's robot, and for a hybrid run its warm start, continuation stages
and the multistart solves not kept). Cases:

* ``configs/pick_place_forward_effort_deterministic.yaml`` (Eq. 17) and
  ``configs/pick_place_forward_effort.yaml`` (Eq. 43) with ``gpc.n_points`` =
  n_b, 2 n_b, 3 n_b (the config's), 4 n_b (n_b = 5 at order 4);
* ``configs/pick_place_forward_variance.yaml`` (Eq. 45) at the config's n_cp;
* ``configs/double_pendulum_hybrid_power_deterministic.yaml`` (Eq. 19) and
  ``configs/double_pendulum_hybrid_power.yaml`` and ``..._narrow.yaml`` (Eq. 55) at the configs' n_cp;

and Monte Carlo validation (:func:`chaosplan.validation.validate_run`) of one plan
of each formulation (inverse, forward, hybrid) with ``--samples`` draws: seconds per
draw, split into the replay and the geometry (frame positions, coal distances).

Timings are wall-clock seconds of one run; on a loaded machine they are noisy, the
iteration counts are not.

Usage::

    python scripts/benchmark_states.py            # everything, about 5 minutes on 2 cores
    python scripts/benchmark_states.py --quick    # n_cp = n_b and 2 n_b, deterministic cases, 50 draws
    python scripts/benchmark_states.py --check    # the quick set; exit 1 if a case fails
    python scripts/benchmark_states.py --json out.json
"""

from __future__ import annotations

import argparse
import copy
import json
import math
import platform
import sys
import tempfile
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Sequence

import yaml

from chaosplan.config import parse_config
from chaosplan.errors import ChaosplanError, PlanningError
from chaosplan.run_writer import write_outputs
from chaosplan.runner import run_scenario
from chaosplan.scenario import build_scenario
from chaosplan.validation import validate_run

REPO = Path(__file__).resolve().parents[1]
CONFIGS = REPO / "configs"
FORWARD_UNCERTAIN = "pick_place_forward_effort"
FORWARD_DETERMINISTIC = "pick_place_forward_effort_deterministic"
FORWARD_VARIANCE = "pick_place_forward_variance"
HYBRID_UNCERTAIN = "double_pendulum_hybrid_power"
HYBRID_DETERMINISTIC = "double_pendulum_hybrid_power_deterministic"
HYBRID_NARROW = "double_pendulum_hybrid_power_narrow"
INVERSE_UNCERTAIN = "pick_place_inverse_time"


@dataclass
class Row:
    """One timed planning problem."""

    config: str
    formulation: str
    mode: str
    n_b: int | None
    n_cp: int | None
    n_variables: int | None = None
    n_constraints: int | None = None
    build_s: float = math.nan
    setup_s: float = math.nan
    solve_s: float = math.nan
    evaluate_s: float = math.nan
    iterations: int | None = None
    objective: float = math.nan
    transcription_error: float = math.nan
    status: str = ""


@dataclass
class ValidationRow:
    """The cost of validating one plan."""

    config: str
    formulation: str
    n_samples: int
    seconds_per_sample: float = math.nan
    replay_s: float = math.nan
    geometry_s: float = math.nan
    status: str = ""


def _load(name: str) -> dict[str, Any]:
    return yaml.safe_load((CONFIGS / f"{name}.yaml").read_text())


def _with_n_cp(d: dict[str, Any], n_cp: int) -> dict[str, Any]:
    d = copy.deepcopy(d)
    d.setdefault("gpc", {})["n_points"] = int(n_cp)
    return d


def planning_cases(quick: bool) -> list[dict[str, Any]]:
    """The config dicts to time (see the module docstring)."""
    cases = [_load(FORWARD_DETERMINISTIC)]
    unc = _load(FORWARD_UNCERTAIN)
    n_b = build_scenario(parse_config(unc), CONFIGS).gpc.n_b  # type: ignore[union-attr]
    cases += [_with_n_cp(unc, k * n_b) for k in ((1, 2) if quick else (1, 2, 3, 4))]
    if not quick:
        cases.append(_load(FORWARD_VARIANCE))
    cases.append(_load(HYBRID_DETERMINISTIC))
    if not quick:
        cases += [_load(HYBRID_UNCERTAIN), _load(HYBRID_NARROW)]
    return cases


def run_case(d: dict[str, Any]) -> tuple[Row, Any]:
    """Build, solve and evaluate one config dict; the row and the run (None on failure)."""
    cfg = parse_config(d)
    scn = build_scenario(cfg, CONFIGS)
    n_b = scn.gpc.n_b if scn.gpc is not None else None
    n_cp = scn.gpc.n_cp if (scn.gpc is not None and cfg.mode == "uncertain") else None
    row = Row(cfg.name, cfg.formulation, cfg.mode, n_b if cfg.mode == "uncertain" else None, n_cp)
    t0 = time.perf_counter()
    try:
        res = run_scenario(scn, n_grid=201)
    except PlanningError as exc:
        row.status = f"FAILED: {exc.status}"
        return row, None
    total = time.perf_counter() - t0
    r = res.result
    row.n_variables, row.n_constraints = r["nlp"]["n_variables"], r["nlp"]["n_constraints"]
    row.build_s, row.setup_s, row.solve_s = r["build_time"], r["setup_time"], r["solve_time"]
    row.evaluate_s = total - row.build_s - row.setup_s - row.solve_s
    row.iterations, row.objective, row.status = r["iterations"], r["objective"]["value"], r["status"]
    tr = r.get("transcription")
    if tr:
        row.transcription_error = tr["max_abs_q_error"]
    return row, res


def validation_row(res: Any, n_samples: int, folder: Path) -> ValidationRow:
    """Write the run into ``folder`` and validate it with ``n_samples`` draws."""
    cfg = res.scenario.config
    row = ValidationRow(cfg.name, cfg.formulation, n_samples)
    write_outputs(res, folder, plots=False, html=False)
    try:
        rep = validate_run(folder, n_samples, seed=0)
    except ChaosplanError as exc:
        row.status = f"FAILED: {exc}"
        return row
    d = rep.data
    row.seconds_per_sample = d["seconds_per_sample"]
    row.replay_s, row.geometry_s = d["seconds_per_sample_replay"], d["seconds_per_sample_geometry"]
    row.status = "ok"
    return row


def _f(x: float | None, spec: str) -> str:
    return "-" if x is None or (isinstance(x, float) and math.isnan(x)) else format(x, spec)


def format_rows(rows: Sequence[Row]) -> str:
    head = ("config", "mode", "n_b", "n_cp", "vars", "cons", "build s", "setup s", "solve s", "other s", "iter", "objective", "transcr. rad", "status")
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        cells = (r.config, r.mode, _f(r.n_b, "d"), _f(r.n_cp, "d"), _f(r.n_variables, "d"), _f(r.n_constraints, "d"),
                 _f(r.build_s, ".2f"), _f(r.setup_s, ".2f"), _f(r.solve_s, ".2f"), _f(r.evaluate_s, ".2f"),
                 _f(r.iterations, "d"), _f(r.objective, ".4g"), _f(r.transcription_error, ".1e"), r.status)
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def format_validation(rows: Sequence[ValidationRow]) -> str:
    head = ("config", "formulation", "draws", "ms per draw", "replay ms", "geometry ms", "status")
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        cells = (r.config, r.formulation, str(r.n_samples), _f(1e3 * r.seconds_per_sample, ".1f"),
                 _f(1e3 * r.replay_s, ".1f"), _f(1e3 * r.geometry_s, ".1f"), r.status)
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="n_cp = n_b and 2 n_b, the deterministic cases, 50 draws")
    parser.add_argument("--check", action="store_true", help="run the quick set; exit 1 if a case fails")
    parser.add_argument("--samples", type=int, default=None, metavar="N", help="validation draws (default 200; 50 with --quick)")
    parser.add_argument("--json", type=Path, metavar="FILE", help="also write the rows as JSON")
    args = parser.parse_args(argv)
    quick = args.quick or args.check
    n_samples = args.samples or (50 if quick else 200)

    print(f"chaosplan benchmark (states): {platform.processor() or platform.machine()}, python {platform.python_version()}", file=sys.stderr)
    rows: list[Row] = []
    runs: dict[str, Any] = {}
    for d in planning_cases(quick):
        row, res = run_case(d)
        print(f"  {row.config} ({row.mode}, n_cp={row.n_cp}): {row.status}, {row.solve_s:.2f} s", file=sys.stderr)
        rows.append(row)
        if res is not None:
            runs.setdefault(row.formulation, res)
    if "inverse" not in runs:
        row, res = run_case(_with_n_cp(_load(INVERSE_UNCERTAIN), 9))
        if res is not None:
            runs["inverse"] = res
    vrows: list[ValidationRow] = []
    with tempfile.TemporaryDirectory(prefix="chaosplan-bench-") as tmp:
        for formulation, res in sorted(runs.items()):
            vrows.append(validation_row(res, n_samples, Path(tmp) / formulation))
            print(f"  validate {vrows[-1].config}: {vrows[-1].status}", file=sys.stderr)

    print("Planning (formulations with states):\n")
    print(format_rows(rows))
    print("\nMonte Carlo validation:\n")
    print(format_validation(vrows))
    if args.json is not None:
        args.json.write_text(json.dumps({"planning": [asdict(r) for r in rows], "validation": [asdict(r) for r in vrows]}, indent=1, default=str))
    failed = [r.config for r in rows if not r.status.startswith(("Solve_Succeeded", "Solved_To"))]
    failed += [f"validate {r.config}" for r in vrows if r.status != "ok"]
    if args.check and failed:
        print(f"benchmark check failed: {', '.join(failed)}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
