"""solver.nominal_start and solver.box_curvature: an inverse plan solved again another way when it fails.

``on`` applies one from the start; ``auto`` as a retry when the plan as configured fails, keeping the first plan whose
checks pass (chaosplan.runner._refine_with_retries). The figures of every attempt count in the run's.
"""

from __future__ import annotations

from typing import Any

import pytest

import chaosplan.runner as runner
from chaosplan.errors import ConfigError, PlanningError


def _with(d: dict[str, Any], setting: str) -> dict[str, Any]:
    d.setdefault("solver", {})["nominal_start"] = setting
    return d


@pytest.mark.slow
def test_on_starts_from_the_nominal_plan_and_reaches_the_configured_optimum(paper_config: Any, solve: Any, deterministic_run: Any,
                                                                           uncertain_run: Any) -> None:
    """Sec. 5.2: the nominal robot's plan is the deterministic twin's first solve; from it the uncertain plan reaches the
    optimum the straight-line start reaches, and the iterations of both solves are the run's."""
    res = solve(_with(paper_config(True), "on")).result
    rec = res["nominal_start"]
    assert rec["used"] and rec["setting"] == "on" and rec["reason"] == "solver.nominal_start: on"
    assert rec["nominal"]["status"] == "Solve_Succeeded"
    assert rec["nominal"]["t_f"] == pytest.approx(deterministic_run.result["refinement"]["history"][0]["t_f"], rel=1e-6)
    assert res["success"] and res["t_f"] == pytest.approx(uncertain_run.result["t_f"], rel=1e-4)
    assert res["iterations"] > rec["nominal"]["iterations"] and res["solve_time"] > rec["nominal"]["solve_time"]
    assert uncertain_run.result["nominal_start"] == {"setting": "auto", "used": False, "reason": None}  # it held: not needed
    assert deterministic_run.result["nominal_start"] is None  # not an uncertain plan


def test_auto_retries_from_the_nominal_plan_when_the_plan_as_configured_fails(paper_config: Any, solve: Any,
                                                                               monkeypatch: pytest.MonkeyPatch) -> None:
    """A first solve that fails (here made to: IPOPT's status) is retried from the nominal plan; its failure is the reason."""
    real, calls = runner._refine, []

    budgets = []

    def failing_first(form: Any, scn: Any, broad: Any, warm_start: Any, *args: Any, **kwargs: Any) -> Any:
        calls.append(warm_start)
        budgets.append(scn.config.solver.max_iter)
        if len(calls) == 1:
            raise PlanningError("Maximum_Iterations_Exceeded", 1000, 0.01)
        return real(form, scn, broad, warm_start, *args, **kwargs)

    monkeypatch.setattr(runner, "_refine", failing_first)
    run = solve(paper_config(True))
    res = run.result
    rec = res["nominal_start"]
    assert len(calls) == 2 and calls[0] is None and calls[1] is not None  # the second from the nominal plan
    assert budgets == [runner.RETRY_BUDGET, 3000] and run.scenario.config.solver.max_iter == 3000  # config.yaml's
    assert rec["used"] and rec["passed"] and "Maximum_Iterations_Exceeded" in rec["reason"]
    assert res["success"] and res["iterations"] > rec["nominal"]["iterations"]

    calls.clear()
    budgets.clear()
    with pytest.raises(PlanningError, match="Maximum_Iterations_Exceeded"):  # off: the failure is the run's
        solve(_with(paper_config(True), "off"))
    assert len(calls) == 1 and budgets == [3000]  # no retry follows: the configured iterations


def test_nominal_start_on_needs_an_uncertain_plan_without_a_warm_start(paper_config: Any, scenario: Any) -> None:
    with pytest.raises(ConfigError, match="solver.nominal_start"):
        scenario(_with(paper_config(False), "on"))
    d = _with(paper_config(True), "on")
    d["solver"]["warm_start"] = "pick_place_inverse_time_deterministic.yaml"
    with pytest.raises(ConfigError, match="solver.nominal_start"):
        scenario(d)
    d = paper_config(True)
    d["formulation"] = "forward"
    with pytest.raises(ConfigError, match="solver.nominal_start"):
        scenario(_with(d, "auto"))


def test_a_collision_deeper_than_the_margin_passes_through_the_obstacle() -> None:
    """What ends the first attempt's refinement under ``auto``: a pair broken by more than the margin and 5 mm; a sag
    between the nodes (smaller), a torque or a shallow break are refined as before."""
    from chaosplan.refine import DEEP_COLLISION, passes_through

    sag = {"constraint": "collision", "name": "wrist~sphere", "margin": -1e-3, "t": 0.1}
    deep = {"constraint": "collision", "name": "wrist~sphere", "margin": -0.0805, "t": 4.6}
    torque = {"constraint": "torque_lower", "name": "elbow", "margin": -0.5, "t": 0.4}
    assert passes_through([torque, sag], 0.01) is None
    assert passes_through([torque, deep, sag], 0.01) is deep
    assert passes_through([{**deep, "margin": -0.015}], 0.02) is None  # within a 2 cm margin: the robot is still clear
    assert passes_through([{**deep, "margin": -(DEEP_COLLISION + 1e-4)}], 0.0) is not None


def test_box_curvature_auto_retries_an_arm_plan_with_the_boxes_curved(monkeypatch: pytest.MonkeyPatch) -> None:
    """The UR5 pick-and-place (a crate and a bin wall): a first attempt that fails is solved again with the robot-box
    pairs curved, and that plan is kept; the first attempt's pairs were not curved."""
    import numpy as np

    from chaosplan.config import load_config
    from chaosplan.scenario import build_scenario
    from conftest import CONFIGS

    real, smooth = runner._refine, []

    def failing_first(form: Any, scn: Any, broad: Any, warm_start: Any, *args: Any, **kwargs: Any) -> Any:
        smooth.append(np.asarray(scn.distance._smooth_pairs & scn.distance.box_pairs).any())
        if len(smooth) == 1:
            raise PlanningError("Maximum_Iterations_Exceeded", 3000, 1e-5)
        return real(form, scn, broad, warm_start, *args, **kwargs)

    monkeypatch.setattr(runner, "_refine", failing_first)
    cfg, base = load_config(CONFIGS / "ur5_pick_place_deterministic.yaml")
    res = runner.run_scenario(build_scenario(cfg, base)).result
    assert smooth == [False, True]
    assert res["nominal_start"] is None  # a deterministic plan
    rec = res["box_curvature"]
    assert rec["used"] and rec["passed"] and "Maximum_Iterations_Exceeded" in rec["reason"] and res["success"]


def test_with_box_curvature_differences_the_box_pairs_only() -> None:
    """A box pair has no curvature by default and its differenced one in the copy (equal to second differences of the
    distance where the witness features stay); the other pairs are the same."""
    import numpy as np

    from chaosplan.config import load_config
    from chaosplan.scenario import build_scenario
    from conftest import CONFIGS

    cfg, base = load_config(CONFIGS / "ur5_pick_place_deterministic.yaml")
    sd = build_scenario(cfg, base).distance
    curved = sd.with_box_curvature()
    boxes = sd.box_pairs
    assert boxes.any() and not (~boxes).all()
    q = np.array([0.3, -1.2, 1.4, -1.6, -1.4, 0.2])
    H0, H1 = sd.hessians(q), curved.hessians(q)
    assert np.all(H0[boxes] == 0.0) and np.array_equal(H0[~boxes], H1[~boxes])
    k = int(np.flatnonzero(boxes)[np.argmin(sd.distances(q)[boxes])])  # the nearest box pair
    h, e = 1e-4, np.eye(6)
    d = lambda x: curved.distances(x)[k]  # noqa: E731
    fd = np.array([[(d(q + h * e[a] + h * e[b]) - d(q + h * e[a] - h * e[b]) - d(q - h * e[a] + h * e[b]) + d(q - h * e[a] - h * e[b]))
                    / (4 * h * h) for b in range(6)] for a in range(6)])
    assert np.abs(H1[k]).max() > 1e-3 and np.allclose(H1[k], fd, atol=1e-3 * np.abs(fd).max() + 1e-6)
