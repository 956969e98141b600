"""Shared fixtures: the paper's Sec. 5.2 runs, solved once per test session.

``configs/pick_place_inverse_time.yaml`` (the uncertain plan, Eq. 50) and
``configs/pick_place_inverse_time_deterministic.yaml`` (its deterministic twin,
Eq. 18) are solved with :func:`chaosplan.runner.run_scenario` the first time a
test asks for them; every test that uses them is marked ``slow``.

Variants of a config are built as dicts from the YAML (``paper_config``), edited,
validated with :func:`chaosplan.config.parse_config` and built with
:func:`chaosplan.scenario.build_scenario` relative to ``configs/`` (``solve``).
"""

from __future__ import annotations

import copy
import faulthandler
import os
import tempfile
from pathlib import Path
from typing import Any, Callable

import pytest
import yaml

from chaosplan.config import parse_config
from chaosplan.runner import RunResult, run_scenario
from chaosplan.scenario import Scenario, build_scenario

REPO = Path(__file__).resolve().parents[1]
CONFIGS = REPO / "configs"
ROBOTS = REPO / "robots"

#: A small uncertain closed loop of the planar arm (PD, nominal feed-forward): cheap to build and solve.
PLANAR_CLOSED_LOOP: dict[str, Any] = {
    "name": "cl_planar", "robot": {"urdf": "planar_2link"}, "formulation": "closed_loop", "mode": "uncertain",
    "uncertainty": {"parameters": [{"name": "m", "kind": "payload", "frame": "tip",
                                    "distribution": {"type": "uniform", "mean": 1.0, "std": 0.5}}]},
    "gpc": {"order": 2, "rule": "roots"},
    "task": {"q0": [0.5, 0.5], "qf": [-0.5, -0.5], "t_f": 1.5},
    "trajectory": {"degree": 5, "n_ctrl": 10, "n_nodes": 21},
    "objective": {"terms": {"effort": 1.0}},
    "terminal": {"hard_mean": True, "error": "q", "frame": "tip"},
    "controller": {"law": "pd", "kp": [60, 60], "kd": [10, 10], "feedforward": "nominal"},
    "constraints": {"torque": {"lower": [-40, -40], "upper": [40, 40]}, "joint_limits": True, "velocity_limits": True},
}
UNCERTAIN_CONFIG = CONFIGS / "pick_place_inverse_time.yaml"
DETERMINISTIC_CONFIG = CONFIGS / "pick_place_inverse_time_deterministic.yaml"

_RAW: dict[Path, dict[str, Any]] = {}


#: Seconds one test may run before the session ends (exit status 1) with every thread's traceback on stderr
#: (``CHAOSPLAN_TEST_TIMEOUT``; 0: never). The slowest test takes about a minute: a test past this is stuck, and CI
#: should say where rather than run into its own time limit with nothing to show.
TEST_TIMEOUT = float(os.environ.get("CHAOSPLAN_TEST_TIMEOUT", "900"))
_STDERR: Any = None  # the session's stderr, duplicated before pytest captures the tests' (the watchdog writes there)


def pytest_configure(config: pytest.Config) -> None:
    """Compiled kernels (``solver.compile: auto`` builds them in the background) go to a folder of the session's,
    not the user's cache; the command-line runs the tests start inherit it."""
    global _STDERR
    if "CHAOSPLAN_CACHE" not in os.environ:
        os.environ["CHAOSPLAN_CACHE"] = tempfile.mkdtemp(prefix="chaosplan-test-kernels-")
    _STDERR = os.fdopen(os.dup(2), "w")


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item: pytest.Item, nextitem: pytest.Item | None) -> Any:
    """The watchdog of :data:`TEST_TIMEOUT`: ``faulthandler``'s, whose C thread fires even when a test is stuck in
    C code holding the GIL (a Python timer would wait for it)."""
    if TEST_TIMEOUT > 0:
        faulthandler.dump_traceback_later(TEST_TIMEOUT, exit=True, file=_STDERR)
    try:
        yield
    finally:
        if TEST_TIMEOUT > 0:
            faulthandler.cancel_dump_traceback_later()


def sphere_clearance(robot: Any, centre: Any, radius: float) -> Callable[[Any], float]:
    """``q -> `` the least signed distance of the robot's collision geometry to a sphere, by Pinocchio's
    ``computeDistance`` (meshes as coal's convex hulls, as the planner sees them): an independent check."""
    import coal
    import numpy as np
    import pinocchio as pin

    model, gm = robot.model, robot.collision_model.copy()
    for go in gm.geometryObjects:
        if isinstance(go.geometry, coal.BVHModelBase):
            go.geometry.buildConvexHull(True, "Qt")
            go.geometry = go.geometry.convex
    sid = gm.addGeometryObject(pin.GeometryObject("sphere_test", 0, pin.SE3(np.eye(3), np.asarray(centre, dtype=float)),
                                                  coal.Sphere(radius)))
    for g in range(gm.ngeoms - 1):
        gm.addCollisionPair(pin.CollisionPair(g, sid))
    gd, data = gm.createData(), model.createData()

    def clearance(q: Any) -> float:
        pin.updateGeometryPlacements(model, data, gm, gd, np.asarray(q, dtype=float))
        return min(pin.computeDistance(gm, gd, k).min_distance for k in range(len(gm.collisionPairs)))

    return clearance


def config_dict(path: Path) -> dict[str, Any]:
    """A fresh, editable copy of a YAML config as a dict."""
    if path not in _RAW:
        _RAW[path] = yaml.safe_load(path.read_text())
    return copy.deepcopy(_RAW[path])


def scenario_from_dict(d: dict[str, Any]) -> Scenario:
    """Validate a config dict and build its scenario (relative paths from ``configs/``)."""
    return build_scenario(parse_config(d), CONFIGS)


def solve_dict(d: dict[str, Any], n_grid: int = 401) -> RunResult:
    """Validate, build, solve and evaluate a config dict."""
    return run_scenario(scenario_from_dict(d), n_grid=n_grid)


@pytest.fixture(autouse=True)
def _seeded_pinocchio() -> None:
    """Pinocchio's own generator (``pin.randomConfiguration``) seeded for every test: a run is the run CI repeats."""
    import pinocchio as pin

    pin.seed(0)


@pytest.fixture
def paper_config() -> Callable[[bool], dict[str, Any]]:
    """``paper_config(uncertain)``: an editable copy of one of the two Sec. 5.2 configs."""

    def make(uncertain: bool = True) -> dict[str, Any]:
        return config_dict(UNCERTAIN_CONFIG if uncertain else DETERMINISTIC_CONFIG)

    return make


@pytest.fixture
def solve() -> Callable[..., RunResult]:
    """``solve(config_dict, n_grid=401)`` -> :class:`~chaosplan.runner.RunResult`."""
    return solve_dict


@pytest.fixture
def scenario() -> Callable[[dict[str, Any]], Scenario]:
    """``scenario(config_dict)`` -> :class:`~chaosplan.scenario.Scenario` (validated, not solved)."""
    return scenario_from_dict


@pytest.fixture(scope="session")
def uncertain_run() -> RunResult:
    """The uncertain time-optimal pick-and-place (Eq. 50, 54), solved once."""
    return solve_dict(config_dict(UNCERTAIN_CONFIG))


@pytest.fixture(scope="session")
def deterministic_run() -> RunResult:
    """Its deterministic twin (Eq. 18), planned for the nominal 1 kg payload, solved once."""
    return solve_dict(config_dict(DETERMINISTIC_CONFIG))
