"""A plain run keeps its promises between the NLP's nodes (issue 23, items 3 and 5).

The plan's torques are checked on a grid finer than the run's with ``pin.rnea`` and the
closed form of an affine quantity's statistics (the torques are affine in the payload mass,
so mu and sigma follow from two robots of the family), never with numbers the run printed.
"""

from __future__ import annotations

import json
from typing import Any

from types import SimpleNamespace

import numpy as np
import pinocchio as pin
import pytest

from chaosplan import cli
from chaosplan.refine import active_constraints, dense_breaks, dense_grid_size, tightened
from chaosplan.terms.backoff import Backoffs, torque_bounds


def _coarse(paper_config: Any, n_nodes: int = 21) -> dict[str, Any]:
    """The Sec. 5.2 uncertain plan with few nodes: it holds its torque bounds at the nodes and breaks them between."""
    d = paper_config(True)
    d["trajectory"]["n_nodes"] = n_nodes
    return d


def _family_torque_extremes(res: Any, n: int = 2001) -> tuple[float, float]:
    """max(mu + sigma) and min(mu - sigma) of the plan's torques on ``n`` times, by pin.rnea on two masses.

    The torque is affine in the payload mass m (tau = a + b m), so its mean is tau(E m) and its
    standard deviation |b| std(m): exact for any distribution of m.
    """
    scn, plan = res.scenario, res.plan
    dist = scn.config.uncertainty.parameters[0]["distribution"]
    mean, std = float(dist["mean"]), float(dist["std"])
    t = np.linspace(0.0, plan.t_f, n)
    q, v, a = (np.asarray(plan.evaluate(t, k)) for k in range(3))
    taus = []
    for m in (mean, mean + 1.0):
        model = scn.inertia.model_at(np.array([m]))
        data = model.createData()
        taus.append(np.stack([pin.rnea(model, data, q[i], v[i], a[i]) for i in range(n)]))
    mu, sd = taus[0], np.abs(taus[1] - taus[0]) * std
    return float(np.max(mu + sd)), float(np.min(mu - sd))


def test_backoffs_tighten_only_what_broke(scenario: Any, paper_config: Any) -> None:
    """tightened() backs each broken joint's bound off by SAFETY times its excess; the builds read it."""
    scn = scenario(paper_config(True))
    breaks = dense_breaks({"torque_upper": [{"name": "joint1", "margin": -0.02, "t": 0.3},
                                            {"name": "joint2", "margin": 0.5, "t": 0.1}]})
    assert [b["name"] for b in breaks] == ["joint1"]
    bo = tightened(Backoffs(), breaks)
    import dataclasses

    lo, hi = torque_bounds(dataclasses.replace(scn, backoffs=bo))
    assert hi[0] == pytest.approx(10.0 - 1.5 * 0.02 - 1e-6) and hi[1] == 10.0 and np.all(lo == -10.0)
    assert torque_bounds(scn)[1] is scn.tau_upper  # no back-off: the claimed bounds themselves
    assert dense_grid_size(51, 121) % 50 == 1 and dense_grid_size(401, 121) >= 481


def test_a_broken_half_space_is_backed_off_where_the_nlp_reads_it() -> None:
    """A half-space's break is kept under its group (half_space[i]:frame): the NLP's offsets and result.json read it.

    (It was kept under the frame's name alone: the NLP never saw it and writing the failed round raised.)"""
    from chaosplan.terms.backoff import half_spaces
    from chaosplan.terms.half_space import HalfSpace

    breaks = dense_breaks({"half_space[0]:tool0": [{"name": "tool0", "margin": -0.002, "t": 0.4}],
                           "half_space[0]:wrist": [{"name": "wrist", "margin": 0.3, "t": 0.1}]})
    bo = tightened(Backoffs(), breaks)
    assert bo.to_list() == [{"constraint": "half_space[0]:tool0", "name": "tool0", "amount": pytest.approx(1.5 * 0.002 + 1e-6)}]
    scn = SimpleNamespace(backoffs=bo, half_spaces=[HalfSpace(index=0, frames=("tool0", "wrist"), normal=np.array([0.0, 0.0, 1.0]),
                                                              offset=0.05)])
    offsets = {h.frames[0]: h.offset for h in half_spaces(scn)}
    assert offsets == {"tool0": pytest.approx(0.05 + 1.5 * 0.002 + 1e-6), "wrist": 0.05}


def test_a_failed_refinement_round_counts_in_the_runs_iterations_and_solve_time(solve: Any, paper_config: Any,
                                                                               monkeypatch: pytest.MonkeyPatch) -> None:
    """A refinement round IPOPT does not solve (here: made to fail after 0.3 s and 40 iterations) is in result.json's
    iterations and solve_time: the run spent them (it then doubles the nodes, as without the failure)."""
    import time as _time

    from chaosplan.errors import PlanningError
    from chaosplan.formulations.inverse import Inverse

    real, calls = Inverse.solve, []

    def second_fails(*args: Any, **kwargs: Any) -> Any:
        calls.append(1)
        if len(calls) == 2:
            _time.sleep(0.3)
            raise PlanningError("Maximum_Iterations_Exceeded", 40, 1e-3)
        return real(*args, **kwargs)

    monkeypatch.setattr(Inverse, "solve", staticmethod(second_fails))
    res = solve(paper_config(False))
    r = res.result
    failed = r["refinement"]["failed_solves"]
    assert len(calls) >= 3 and len(failed) == 1 and "Maximum_Iterations_Exceeded" in failed[0]["error"]
    assert r["iterations"] == sum(h["iterations"] for h in r["refinement"]["history"]) + 40
    assert r["solve_time"] >= 0.3


@pytest.mark.slow
def test_coarse_plan_is_refined_until_the_fine_grid_holds(solve: Any, paper_config: Any) -> None:
    """21 nodes: mu +/- sigma leaves +/-10 N m between the nodes; the run backs off and re-solves until it holds."""
    res = solve(_coarse(paper_config))
    ref = res.result["refinement"]
    assert ref["rounds"] >= 1 and ref["converged"] and res.result["success"]
    assert min(ref["margins_before"]["torque_upper"], ref["margins_before"]["torque_lower"]) < -1e-3  # it did break
    assert res.result["checks"]["dense_grid"]["passed"]
    hi, lo = _family_torque_extremes(res, 4001)  # 10x finer than the run's grid, independently of it
    assert hi <= 10.0 + 1e-6 and lo >= -10.0 - 1e-6
    # the half-space x >= 0 of the elbow and tip, by Pinocchio's frame placements on the fine grid
    scn, plan = res.scenario, res.plan
    model, data = scn.robot.model, scn.robot.model.createData()
    for q in np.asarray(plan.evaluate(np.linspace(0.0, plan.t_f, 2001))):
        pin.framesForwardKinematics(model, data, q)
        for frame in ("joint2", "tip"):
            assert data.oMf[model.getFrameId(frame)].translation[0] >= -1e-6


@pytest.mark.slow
def test_unrefinable_plan_exits_4_naming_the_place(paper_config: Any, tmp_path: Any, monkeypatch: Any, capsys: Any) -> None:
    """No refinement round and no doubling allowed: the dense-grid check fails, exit 4, files written with success: false."""
    import yaml

    import chaosplan.runner as runner

    monkeypatch.setattr(runner, "REFINE_ROUNDS", 0)
    monkeypatch.setattr(runner, "MAX_NODE_DOUBLINGS", 0)
    path = tmp_path / "coarse.yaml"
    d = _coarse(paper_config)
    path.write_text(yaml.safe_dump(d))
    (tmp_path / "out").mkdir()
    status = cli.main(["run", str(path), "--out", str(tmp_path / "out"), "--quiet", "--no-plots", "--no-html"])
    err = capsys.readouterr().err
    assert status == cli.EXIT_CHECK
    line = next(x for x in err.splitlines() if x.startswith("chaosplan: error:"))
    assert "dense_grid" in line and "torque_" in line and "joint" in line and "at t = " in line and "N m" in line
    result = json.loads((tmp_path / "out" / "result.json").read_text())
    assert result["success"] is False and not result["checks"]["dense_grid"]["passed"]
    assert "violated" not in err


@pytest.mark.slow
def test_velocity_limit_sets_t_f(solve: Any, paper_config: Any) -> None:
    """With the torques unbounded and the velocity at 1 rad/s, the velocity limit is what sets t_f."""
    d = paper_config(False)
    d["constraints"]["torque"] = {"lower": [-1e4, -1e4], "upper": [1e4, 1e4]}
    d["constraints"]["velocity_limit_margin"] = 19.0  # the URDF's 20 rad/s, less 19
    d["constraints"].pop("obstacles")  # (the stretched arm then touches the post: collision holds t_f too)
    d["constraints"].pop("half_spaces")
    d["trajectory"]["n_nodes"] = 41
    res = solve(d)
    active = res.result["active"]
    assert active and all(a["name"] == "velocity_limits" for a in active if a["kind"] == "constraint")
    assert res.result["t_f_set_by"].startswith("t_f set by velocity_limits")
    assert res.plan.t_f >= (np.pi / 3) / 1.0  # the joints move pi/3 at most 1 rad/s
    assert "torque_upper" not in [a["name"] for a in active]


@pytest.mark.slow
def test_torque_bound_sets_t_f(solve: Any, paper_config: Any) -> None:
    """Sec. 5.2's deterministic plan without the post and the wall: only the torque bounds hold t_f."""
    d = paper_config(False)
    d["constraints"].pop("obstacles")
    d["constraints"].pop("half_spaces")
    d["trajectory"]["n_nodes"] = 41
    res = solve(d)
    names = {a["name"] for a in res.result["active"] if a["kind"] == "constraint"}
    assert names and names <= {"torque"}, names
    assert res.result["t_f_set_by"].startswith("t_f set by torque")
    assert active_constraints(res.nlp.problem, res.solution) == res.result["active"]


@pytest.mark.slow
def test_a_refinement_solve_that_fails_leaves_the_last_plan_and_exits_4(tmp_path: Any, monkeypatch: Any, capsys: Any) -> None:
    """7 nodes: the plan breaks mu - sigma by 18 N m between them and the backed-off NLP is infeasible. With no
    node doubling left the run keeps the plan it solved, says why, and exits 4 (not 3: a plan exists)."""
    import chaosplan.runner as runner
    from test_certify import _small_config

    monkeypatch.setattr(runner, "MAX_NODE_DOUBLINGS", 0)
    out = tmp_path / "out"
    status = cli.main(["run", str(_small_config(tmp_path, n_nodes=7)), "--out", str(out), "--no-plots", "--no-html"])
    err = capsys.readouterr().err
    assert status == cli.EXIT_CHECK, err
    assert "refinement round 1 failed to solve (IPOPT failed: status Infeasible_Problem_Detected" in err
    assert "the last plan solved stands" in err
    r = json.loads((out / "result.json").read_text())
    ref = r["refinement"]
    assert [f["round"] for f in ref["failed_solves"]] == [1] and ref["failed_solves"][0]["backoffs"]
    assert ref["backoffs"] == [] and ref["rounds"] == 0 and not ref["converged"]  # the first solve's plan, unbacked
    assert r["success"] is False and not r["checks"]["dense_grid"]["passed"]
    assert r["t_f"] == pytest.approx(ref["history"][0]["t_f"], rel=1e-12)


class _StatesProblem:
    """A problem of one state variable ``x`` ``(4, 3)`` (q1, q2, v1, v2 at 3 nodes, the first fixed: the start) and
    one epigraph ``sigma``, column-major as CasADi flattens it."""

    group_slices: dict[str, slice] = {}

    def __init__(self) -> None:
        lb, ub = -np.ones((4, 3)), np.ones((4, 3))
        lb[:, 0] = ub[:, 0] = 0.2  # x(0) = the start
        self.lbx, self.ubx = np.r_[lb.ravel(order="F"), 0.0], np.r_[ub.ravel(order="F"), np.inf]

    def unpack(self, v: np.ndarray) -> dict[str, np.ndarray]:
        v = np.asarray(v, dtype=float)
        return {"x": v[:12].reshape((4, 3), order="F"), "sigma": v[12:]}


def test_active_state_bounds_are_named_by_joint_and_the_start_is_left_out() -> None:
    """A forward or closed-loop plan's states (q, v rows) at their bounds are the joint and velocity limits of their
    joints; the start state, fixed by its bounds, has the largest multipliers and is no constraint (a closed-loop run
    said 'the bounds of variable x (12 active)' for the 12 start entries of its 3 points)."""
    lam = np.zeros((4, 3))
    lam[:, 0] = 1e3  # the fixed start
    lam[0, 2] = 5.0  # q1 on its bound at the last node
    lam[3, 1] = 2.0  # v2 on its bound at the middle node
    sol = type("Sol", (), {"lam_g": np.zeros(0), "lam_x": np.r_[lam.ravel(order="F"), 7.0]})()
    active = active_constraints(_StatesProblem(), sol, state_joints=["joint1", "joint2"])
    assert active == [{"kind": "bound", "name": "joint_limits", "count": 1, "weight": 5.0, "joints": ["joint1"]},
                      {"kind": "bound", "name": "velocity_limits", "count": 1, "weight": 2.0, "joints": ["joint2"]}]
    plain = active_constraints(_StatesProblem(), sol)  # without the joints: the variable, its start still left out
    assert plain == [{"kind": "bound", "name": "x", "count": 2, "weight": 7.0}]
    from chaosplan.refine import say_why

    assert say_why(active, {}, False) == ("the optimum held by joint_limits of joint joint1 (the states' bounds, 1 active); "
                                          "velocity_limits of joint joint2 (the states' bounds, 1 active)")
