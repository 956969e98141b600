"""chaosplan: optimal motion planning of robots with uncertain dynamics.

Generalized polynomial chaos (least-squares collocation) over B-spline plans,
with Pinocchio dynamics, coal collision and CasADi/IPOPT.

The Python API (:mod:`chaosplan.api`)::

    import chaosplan
    scn = chaosplan.load_scenario("configs/pick_place_inverse_time_deterministic.yaml")
    result = chaosplan.solve(scn)
    chaosplan.write_outputs(result, "out/demo")
    report = chaosplan.validate("out/demo", samples=200)

The planning names are imported on first use, so ``import chaosplan`` stays light.
"""

from __future__ import annotations

from importlib import import_module
from typing import Any

from chaosplan.errors import (
    ChaosplanError,
    ConfigError,
    DistributionError,
    PlanningError,
    PolynomialChaosError,
    RobotError,
    UnsupportedJointError,
)

__version__ = "0.1.0"

#: Public name -> the module that defines it (imported when first used).
_LAZY = {
    "load_scenario": "chaosplan.api",
    "solve": "chaosplan.api",
    "validate": "chaosplan.api",
    "load_config": "chaosplan.config",
    "parse_config": "chaosplan.config",
    "RunConfig": "chaosplan.config",
    "build_scenario": "chaosplan.scenario",
    "Scenario": "chaosplan.scenario",
    "FORMULATIONS": "chaosplan.formulations",
    "Formulation": "chaosplan.formulations",
    "PlanResult": "chaosplan.formulations",
    "get_formulation": "chaosplan.formulations",
    "Plan": "chaosplan.plan",
    "RunResult": "chaosplan.runner",
    "run_config": "chaosplan.run_writer",
    "run_scenario": "chaosplan.runner",
    "write_outputs": "chaosplan.run_writer",
    "Evaluation": "chaosplan.evaluation",
    "Trajectories": "chaosplan.trajectories",
    "RunFolder": "chaosplan.run_folder",
    "load_run_folder": "chaosplan.run_folder",
    "ValidationReport": "chaosplan.validation",
    "validate_run": "chaosplan.validation",
    "write_validation": "chaosplan.validation",
    "run_sweep": "chaosplan.sweep",
    "available_robots": "chaosplan.robot",
    "load_robot": "chaosplan.robot",
}

__all__ = [
    "ChaosplanError",
    "ConfigError",
    "DistributionError",
    "PlanningError",
    "PolynomialChaosError",
    "RobotError",
    "UnsupportedJointError",
    "__version__",
    *sorted(_LAZY),
]


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        value = getattr(import_module(_LAZY[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'chaosplan' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))
