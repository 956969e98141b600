"""The Python API: what the ``chaosplan`` command does, as functions returning typed objects.

In a notebook::

    import chaosplan
    scn = chaosplan.load_scenario("configs/pick_place_inverse_time_deterministic.yaml")  # or a dict
    result = chaosplan.solve(scn)                   # RunResult: .plan, .solution, .evaluation, .result
    chaosplan.write_outputs(result, "out/demo", plots=False, html=False)
    report = chaosplan.validate("out/demo", samples=200)   # ValidationReport: .data, .arrays

Every function the CLI uses is reachable from ``chaosplan``'s top level
(:data:`chaosplan.__all__`).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any, Mapping, TextIO

from chaosplan.config import RunConfig, load_config
from chaosplan.plan import Plan
from chaosplan.runner import RunResult, run_scenario
from chaosplan.scenario import Scenario, build_scenario

if TYPE_CHECKING:  # imported by validate(): its modules (scipy.stats, the Dask engine) cost a solve 0.3-0.4 s CPU
    from chaosplan.validation import ValidationReport

__all__ = ["load_scenario", "solve", "validate"]


def load_scenario(source: str | Path | Mapping[str, Any] | RunConfig, base_dir: str | Path | None = None) -> Scenario:
    """A resolved, validated run from a YAML file, a mapping (what the file would hold) or a :class:`RunConfig`.

    Args:
        source: The config.
        base_dir: The folder its relative paths are taken from (default: the file's folder,
            or the current folder for a mapping or a RunConfig).

    Raises:
        ConfigError, RobotError, DistributionError: Bad input, named by its key path.
    """
    if isinstance(source, RunConfig):
        return build_scenario(source, Path(base_dir) if base_dir is not None else Path.cwd())
    cfg, base = load_config(source, base_dir=base_dir)
    return build_scenario(cfg, base)


def solve(
    source: str | Path | Mapping[str, Any] | RunConfig | Scenario,
    progress: TextIO | None = None,
    warm_start: Plan | None = None,
    n_grid: int = 401,
) -> RunResult:
    """Plan: build the NLP of the config's formulation, solve it with IPOPT and replay the plan.

    Nothing is written (:func:`chaosplan.write_outputs` writes the run folder).

    Args:
        source: A config (file, mapping, RunConfig) or a scenario from :func:`load_scenario`.
        progress: A stream for IPOPT's progress (e.g. ``sys.stderr``); None: quiet.
        warm_start: A plan of the same formulation, robot and spline that starts the NLP.
        n_grid: Times of the evaluation grid.

    Raises:
        PlanningError: IPOPT failed (its status, iterations and worst violation).
    """
    scn = source if isinstance(source, Scenario) else load_scenario(source)
    return run_scenario(scn, progress=progress, n_grid=n_grid, warm_start=warm_start)


def validate(
    folder: str | Path,
    samples: int,
    seed: int = 0,
    confidence: float = 0.95,
    write: bool = False,
    plots: bool = False,
    progress: TextIO | None = None,
) -> ValidationReport:
    """Monte Carlo validation of the run folder ``folder`` over ``samples`` draws (``chaosplan validate``).

    Args:
        write: Also write ``validation.json``/``validation.npz`` (and with ``plots`` the figures) into the folder.

    Raises:
        ChaosplanError: A folder that is not a finished run, or bad arguments.
    """
    from chaosplan.validation import validate_run, write_validation

    report = validate_run(folder, samples, seed=seed, confidence=confidence, progress=progress)
    if write:
        write_validation(report, plots=plots)
    return report
