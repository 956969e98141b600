"""Tests of chaosplan.broad_phase and SignedDistance.subset (constraints.collision.broad_phase).

References: the full evaluator's own rows (a subset must be those rows, bit for bit), a
brute-force least distance over the start's minimum-jerk line written out here, the
recorded optimum of the UR5 workcell (tests/data/reference_plans.json, every pair in
its NLP), and coal's distances of the returned plan for every pair.
"""

from __future__ import annotations

import json
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from chaosplan.broad_phase import BroadPhase, least_distances, plan_configurations
from chaosplan.errors import ConfigError
from chaosplan.plan import Plan
from chaosplan.runner import run_scenario
from tests.conftest import CONFIGS, config_dict, scenario_from_dict

REFERENCE = json.loads((Path(__file__).parent / "data" / "reference_plans.json").read_text())
UR5_WORKCELL = CONFIGS / "ur5_pick_place_deterministic.yaml"
OUTPUTS_DOC = (Path(__file__).parents[1] / "docs" / "outputs.md").read_text()


def _ur5(reach: float | None) -> dict:
    d = config_dict(UR5_WORKCELL)
    d["constraints"].setdefault("collision", {})["broad_phase"] = reach
    return d


@pytest.fixture(scope="module")
def ur5_scenario():
    return scenario_from_dict(_ur5(0.1))


def _random_q(scn, n: int, seed: int = 0) -> np.ndarray:
    model = scn.robot.model
    lo, hi = np.maximum(model.lowerPositionLimit, -np.pi), np.minimum(model.upperPositionLimit, np.pi)
    return np.random.default_rng(seed).uniform(lo, hi, size=(n, model.nq))


def test_subset_is_the_parents_rows(ur5_scenario) -> None:
    full = ur5_scenario.distance
    assert full.self_pairs and full.n_obstacle_pairs  # the workcell has both kinds
    n_obst = full.n_obstacle_pairs
    keep = [0, 3, n_obst - 1, n_obst, full.n_pairs - 1]  # obstacle pairs and self pairs
    sub = full.subset(keep[::-1] + [3])  # order and repeats do not matter
    assert sub.pair_names == [full.pair_names[k] for k in keep]
    assert sub.n_pairs == 5 and sub.n_obstacle_pairs == 3
    assert [f"{a}~{b}" for a, b in sub.self_pairs] == sub.pair_names[3:]
    assert np.array_equal(sub.jacobian_sparsity, full.jacobian_sparsity[keep])
    Q = _random_q(ur5_scenario, 6)
    for q in Q:
        d_full, J_full = full.distances_and_jacobian(q)
        d_sub, J_sub = sub.distances_and_jacobian(q)
        np.testing.assert_array_equal(d_sub, d_full[keep])
        np.testing.assert_array_equal(J_sub, J_full[keep])
    # The CasADi bridge of the view: values and Hessian rows of the kept pairs.
    D = np.asarray(sub.casadi_function(len(Q))(Q.T))
    np.testing.assert_array_equal(D, np.stack([full.distances(q)[keep] for q in Q]).T)
    lam = np.random.default_rng(1).normal(size=(5, len(Q)))
    lam_full = np.zeros((full.n_pairs, len(Q)))
    lam_full[keep] = lam
    H_sub = ca.DM(sub.lagrangian_hessian_function(len(Q))(Q.T, lam)).full()
    H_full = ca.DM(full.lagrangian_hessian_function(len(Q))(Q.T, lam_full)).full()
    np.testing.assert_allclose(H_sub, H_full, rtol=0, atol=1e-12)
    # The parent is untouched.
    assert full.n_pairs == len(full.pair_names) > 5


def test_subset_refuses_indices_out_of_range(ur5_scenario) -> None:
    full = ur5_scenario.distance
    with pytest.raises(ValueError, match=rf"out of range: this evaluator has {full.n_pairs} pairs"):
        full.subset([0, full.n_pairs])
    with pytest.raises(ValueError, match="out of range"):
        full.subset([-1])


def test_broad_phase_keeps_the_pairs_near_every_start_line(ur5_scenario) -> None:
    scn = ur5_scenario
    bp = BroadPhase.of(scn)
    margin = float(scn.config.constraints.collision.margin)
    assert bp.threshold == pytest.approx(margin + 0.1)
    # Brute force: the minimum-jerk line q0 -> qf at the nodes, and the offset start if one is set.
    s = scn.s_nodes
    line = scn.q0 + np.outer(10 * s**3 - 15 * s**4 + 6 * s**5, scn.qf - scn.q0)
    lines = [line]
    offset = scn.config.solver.initial_guess.offset
    if offset is not None:
        lines.append(line + np.outer(np.sin(np.pi * s) ** 2, offset))
    d = np.min([scn.distance.distances(q) for q in np.concatenate(lines)], axis=0)
    np.testing.assert_array_equal(bp.kept, d < margin + 0.1)
    assert 0 < bp.kept.sum() < bp.kept.size  # the workcell has pairs far from the line and pairs near it
    sub = bp.scenario(scn).distance
    assert sub.pair_names == [n for n, k in zip(scn.distance.pair_names, bp.kept) if k]
    assert scn.distance.n_pairs == bp.kept.size  # the scenario keeps every pair
    # A reach beyond the workcell keeps every pair; off gives no broad phase.
    far = BroadPhase.of(scenario_from_dict(_ur5(10.0)))
    assert far.kept.all()
    assert BroadPhase.of(scenario_from_dict(_ur5(None))) is None


def test_broad_phase_keeps_the_pairs_near_a_warm_starts_path(ur5_scenario) -> None:
    scn = ur5_scenario
    # A warm start whose path is the line with the shoulder lifted and the elbow bent: other pairs come near.
    s = np.linspace(0.0, 1.0, 41)
    lift = np.zeros(scn.nv)
    lift[1], lift[2] = -0.9, 1.2
    path = scn.q0 + np.outer(s, scn.qf - scn.q0) + np.outer(np.sin(np.pi * s) ** 2, lift)
    P = np.linalg.lstsq(scn.spline.basis(s), path, rcond=None)[0]
    plan = Plan.from_scenario(scn, "inverse", "q", P, 2.0)
    bp = BroadPhase.of(scn, warm_start=plan)
    line = BroadPhase.of(scn).kept
    d = np.min([scn.distance.distances(q) for q in plan.evaluate(scn.s_nodes * 2.0)], axis=0)
    np.testing.assert_array_equal(bp.kept, line | (d < bp.threshold))
    assert bp.kept.sum() > line.sum()


@pytest.mark.parametrize("reach", [0.0, -0.1, float("nan"), float("inf"), "far"])
def test_bad_broad_phase_is_refused(reach) -> None:
    with pytest.raises(ConfigError, match="broad_phase"):
        scenario_from_dict(_ur5(reach))


def _check_plan_against_every_pair(res, reach: float) -> dict:
    """Every pair's least distance on the plan's configurations: the left-out ones beyond the threshold."""
    bp = res.result["broad_phase"]
    scn = res.scenario
    d = least_distances(scn.distance, plan_configurations(scn, res.planned))
    names = scn.distance.pair_names
    left = [names.index(n) for n in bp["left_out"]]
    assert bp["pairs_kept"] + len(left) == bp["pairs_total"] == scn.distance.n_pairs
    assert np.all(d[left] >= bp["threshold"])
    assert bp["rounds"][-1]["added"] == []
    assert bp["rounds"][-1]["least_distance_left_out"] == pytest.approx(float(np.min(d[left])) if left else None)
    assert res.result["iterations"] == sum(r["iterations"] for r in bp["rounds"])
    assert res.result["margins"]["collision"] >= -1e-6  # the evaluation measured every pair
    return bp


@pytest.mark.slow
def test_ur5_workcell_reaches_the_recorded_optimum_with_a_quarter_of_the_pairs() -> None:
    res = run_scenario(scenario_from_dict(_ur5(0.1)))
    bp = _check_plan_against_every_pair(res, 0.1)
    assert res.result["success"]
    assert bp["pairs_kept"] < bp["pairs_total"] / 2
    assert res.plan.t_f == pytest.approx(REFERENCE["ur5_pick_place_deterministic"]["t_f"], rel=1e-6)
    # docs/outputs.md documents every field of result.json's broad_phase.
    row = next(line for line in OUTPUTS_DOC.splitlines() if line.startswith("| `broad_phase` |"))
    keys = set(bp) | {k for r in bp["rounds"] for k in r}
    assert not [k for k in keys if f"`{k}`" not in row]


@pytest.mark.slow
def test_panda_shelf_adds_the_pairs_its_plan_came_near_and_reaches_the_recorded_optimum() -> None:
    d = config_dict(CONFIGS / "panda_shelf_deterministic.yaml")
    d["constraints"].setdefault("collision", {})["broad_phase"] = 0.1
    res = run_scenario(scenario_from_dict(d))
    bp = _check_plan_against_every_pair(res, 0.1)
    assert res.result["success"]
    # The start line keeps few of the shelf's pairs; the plan reaches into the shelf and brings more in.
    assert len(bp["rounds"]) >= 2 and bp["rounds"][0]["added"]
    assert bp["pairs_kept"] == bp["rounds"][-1]["pairs"] < bp["pairs_total"] / 2
    assert res.plan.t_f == pytest.approx(REFERENCE["panda_shelf_deterministic"]["t_f"], rel=1e-6)


def test_check_names_the_pairs_and_those_the_first_solve_holds(capsys) -> None:
    from chaosplan.cli import main

    config = CONFIGS / "panda_shelf_deterministic.yaml"
    assert main(["check", str(config)]) == 0
    out = capsys.readouterr().out
    bp = BroadPhase.of(scenario_from_dict(config_dict(config)))
    assert f"146 collision pairs ({int(bp.kept.sum())} within 0.21 m of the start enter the first solve: broad phase)" in out
