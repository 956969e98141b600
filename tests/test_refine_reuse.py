"""A refinement round that backs off bounds alone takes the last round's NLP with new bounds (``chaosplan.runner._build``).

Checked against a full build of the same backed-off scenario, for every formulation: the same bounds and starts,
bit for bit, and the same functions (objective, constraints and their derivatives) at random points; the
back-offs do move the bounds (else the comparison would be empty). A half-space's back-off, other nodes or other
collision pairs get a full build. And a run that reuses gives the plan of a run that builds every round.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np
import pytest

from conftest import PLANAR_CLOSED_LOOP

from chaosplan import cli
from chaosplan.api import load_scenario
from chaosplan.formulations import get_formulation
from chaosplan.runner import _build
from chaosplan.terms.backoff import Backoffs, only_bounds_differ

REPO = Path(__file__).resolve().parents[1]
CONFIGS = REPO / "configs"

CASES = {
    "inverse": CONFIGS / "pick_place_inverse_time.yaml",
    "inverse_uncertain_arm": CONFIGS / "ur5_pick_place.yaml",
    "forward": CONFIGS / "pick_place_forward_effort_deterministic.yaml",
    "hybrid": CONFIGS / "double_pendulum_hybrid_power_deterministic.yaml",
    "closed_loop": PLANAR_CLOSED_LOOP,
}


def _backoffs(scn: Any) -> Backoffs:
    """Some back-off of every group that enters the NLP as bounds alone."""
    joints = list(scn.robot.joint_names)
    bo = Backoffs(torque_upper={joints[0]: 0.3}, torque_lower={joints[-1]: 0.2}, joint_limits={joints[0]: 0.01},
                  velocity_limits={joints[-1]: 0.05})
    if scn.distance is not None:
        bo = dataclasses.replace(bo, collision={scn.distance.pair_names[0]: 0.004})
    return bo


def _functions(problem: Any) -> dict[str, ca.Function]:
    """The problem's objective and constraints, and the derivatives it hands IPOPT."""
    out = {"f_g": ca.Function("f_g", [problem.nlp["x"]], [problem.nlp["f"], problem.nlp["g"]])}
    out.update({k: v for k, v in problem._options.items() if k in ("grad_f", "jac_g", "hess_lag")})
    return out


@pytest.mark.parametrize("case", list(CASES))
def test_a_round_of_bound_back_offs_reuses_the_nlp_with_the_bounds_of_a_full_build(case: str) -> None:
    scn = load_scenario(CASES[case])
    form = get_formulation(scn.config.formulation)
    first = form.build(scn)
    backed = dataclasses.replace(scn, backoffs=_backoffs(scn))
    assert only_bounds_differ(scn, backed)
    full = form.build(backed)
    reused = _build(form, backed, first)
    assert reused.scenario is backed and type(reused) is type(full) and type(reused.problem) is type(full.problem)
    assert reused.problem.nlp is first.problem.nlp  # the first round's functions: no new derivatives
    a, b = reused.problem, full.problem
    for key in ("lbx", "ubx", "lbg", "ubg", "x0"):
        np.testing.assert_array_equal(getattr(a, key), getattr(b, key), err_msg=key)
    moved = [k for k in ("lbx", "ubx", "lbg", "ubg") if not np.array_equal(getattr(a, k), getattr(first.problem, k))]
    assert set(moved) >= {"lbg", "ubg"}, moved  # the torque and collision back-offs reached the bounds
    assert a.group_slices == b.group_slices
    for f in dataclasses.fields(full):  # the formulation's other fields: the same numbers
        if f.name not in ("scenario", "problem"):
            x, y = getattr(reused, f.name), getattr(full, f.name)
            if isinstance(x, np.ndarray):
                np.testing.assert_array_equal(x, y, err_msg=f.name)
    rng = np.random.default_rng(0)
    fa, fb = _functions(a), _functions(b)
    assert fa.keys() == fb.keys()
    for _ in range(3):
        x = np.clip(b.x0 + 0.05 * rng.standard_normal(b.n_x), b.lbx, b.ubx)
        lam = rng.standard_normal(b.n_g)
        for name, fn in fa.items():
            args = {"f_g": [x], "grad_f": [x, []], "jac_g": [x, []], "hess_lag": [x, [], 1.0, lam]}[name]
            for u, v in zip(fn(*args) if fn.n_out() > 1 else [fn(*args)], fb[name](*args) if fn.n_out() > 1 else [fb[name](*args)]):
                u, v = np.asarray(ca.densify(u)), np.asarray(ca.densify(v))
                np.testing.assert_allclose(u, v, rtol=1e-12, atol=1e-12 * max(1.0, float(np.max(np.abs(v), initial=0.0))),
                                           err_msg=f"{case}: {name}")


def test_other_back_offs_nodes_or_pairs_are_a_full_build() -> None:
    scn = load_scenario(CONFIGS / "pick_place_forward_effort_deterministic.yaml")
    form = get_formulation(scn.config.formulation)
    first = form.build(scn)
    frame_group = "half_space[0]:" + scn.half_spaces[0].frames[0]
    for other in (dataclasses.replace(scn, backoffs=Backoffs(half_space={frame_group: 0.01})),  # moves an expression
                  dataclasses.replace(scn, s_nodes=scn.s_nodes.copy()),
                  dataclasses.replace(scn, distance=scn.distance.subset([0]))):
        assert not only_bounds_differ(scn, other)
        assert _build(form, other, first).problem.nlp is not first.problem.nlp


def test_the_broad_phase_keeps_its_evaluator_while_its_pairs_stay() -> None:
    from chaosplan.broad_phase import BroadPhase

    scn = load_scenario(CONFIGS / "pick_place_forward_effort_deterministic.yaml")
    broad = BroadPhase(scn.distance, 0.01, 0.1, np.array([True] + [False] * (scn.distance.n_pairs - 1)))
    one, two = broad.scenario(scn), broad.scenario(dataclasses.replace(scn, backoffs=Backoffs(torque_upper={"joint1": 0.1})))
    assert one.distance is two.distance and one.distance.n_pairs == 1 and only_bounds_differ(one, two)
    broad.kept[:] = True
    assert broad.scenario(scn).distance is not one.distance and broad.scenario(scn).distance.n_pairs == scn.distance.n_pairs


def test_a_run_that_reuses_the_nlp_gives_the_plan_of_one_that_builds_every_round(tmp_path: Path,
                                                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    """The bundled planar forward plan (one round of a collision back-off) and time-optimal inverse plan (two rounds of
    torque back-offs), with the reuse and without."""
    from chaosplan.formulations.base import Formulation

    for name in ("pick_place_forward_effort_deterministic", "pick_place_inverse_time"):
        results = {}
        for reuse in (True, False):
            monkeypatch.setattr(Formulation, "bounds_only_rebuilds", reuse)
            out = tmp_path / f"{name}-{reuse}"
            assert cli.main(["run", str(CONFIGS / f"{name}.yaml"), "--out", str(out), "--quiet", "--no-plots", "--no-html"]) == 0
            results[reuse] = (json.loads((out / "result.json").read_text()), json.loads((out / "plan.json").read_text()))
        (r1, p1), (r0, p0) = results[True], results[False]
        assert r1["refinement"]["rounds"] >= 1
        assert [h["iterations"] for h in r1["refinement"]["history"]] == [h["iterations"] for h in r0["refinement"]["history"]]
        np.testing.assert_allclose(np.asarray(p1["control_points"]), np.asarray(p0["control_points"]), rtol=0, atol=1e-9)
        assert r1["t_f"] == pytest.approx(r0["t_f"], abs=1e-12)
