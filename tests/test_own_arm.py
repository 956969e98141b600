"""docs/own_arm.md, step by step, on an arm no bundled config uses (example-robot-data's UR10).

Each step runs the command the page gives and checks what the page says of it, the
plan's claims against Pinocchio and coal rather than against chaosplan's own numbers:
the torques by ``pin.rnea`` at the payload distribution's ends (they are affine in its mass),
the sphere's clearance by ``pin.computeDistance``.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import yaml

from chaosplan import cli
from chaosplan.plan import Plan
from chaosplan.robot import erd_share_dir, load_robot, resolve_frame
from conftest import sphere_clearance

pytestmark = [pytest.mark.slow, pytest.mark.skipif(erd_share_dir() is None, reason="example-robot-data is not installed")]

ARM = "erd:ur10"
DOC = Path(__file__).resolve().parents[1] / "docs" / "own_arm.md"


def _run(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    rc = cli.main(argv)
    out = capsys.readouterr()
    return rc, out.out, out.err


def test_the_page_gives_the_commands_this_test_runs() -> None:
    text = DOC.read_text()
    for command in ("chaosplan robots --arms", f"chaosplan inspect {ARM}", f"chaosplan init {ARM} --out my_ur10.yaml --obstacle in-the-way",
                    "chaosplan check my_ur10.yaml", "chaosplan run my_ur10.yaml --out out/my_ur10",
                    "chaosplan validate out/my_ur10 --samples 500", "chaosplan export out/my_ur10 --rate 125 --format json",
                    "chaosplan view out/my_ur10 --html out/my_ur10/view.html"):
        assert command in text, command


def test_plan_your_own_arm(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # 1. Find the arm and look at it
    rc, out, _ = _run(["robots", "--arms"], capsys)
    assert rc == 0 and any(line.startswith(ARM + " ") and "end effector tool0" in line for line in out.splitlines())
    rc, out, _ = _run(["inspect", ARM], capsys)
    assert rc == 0 and "suggested end-effector frame: tool0" in out
    # 2. A config that runs
    cfg_path = tmp_path / "my_ur10.yaml"
    rc, _, err = _run(["init", ARM, "--out", str(cfg_path), "--obstacle", "in-the-way"], capsys)
    assert rc == 0 and "one sphere on the hand's straight path" in err
    cfg = yaml.safe_load(cfg_path.read_text())
    sphere = cfg["constraints"]["obstacles"][0]
    # 3. Check: the sphere stands in the way of the straight move (and the ends are clear of it)
    rc, out, _ = _run(["check", str(cfg_path)], capsys)
    assert rc == 0 and "obstacle sphere: the joint-space line from task.q0 to task.qf passes " in out
    robot = load_robot(ARM)
    model = robot.model
    clearance = sphere_clearance(robot, sphere["position"], sphere["radius"])

    q0, qf = np.array(cfg["task"]["q0"]), np.array(cfg["task"]["qf"])
    margin = cfg["constraints"]["collision"]["margin"]
    assert clearance(q0) > margin and clearance(qf) > margin
    assert min(clearance(q0 + s * (qf - q0)) for s in np.linspace(0, 1, 41)) < 0
    # 4. Plan
    run = tmp_path / "out" / "my_ur10"
    rc, _, err = _run(["run", str(cfg_path), "--out", str(run), "--no-html"], capsys)
    assert rc == 0, err
    assert "Traceback" not in err and "<-- violated" not in err and "t_f set by " in err
    result = json.loads((run / "result.json").read_text())
    assert result["success"] and result["checks"]["dense_grid"]["passed"] and result["refinement"]["converged"]
    plan = Plan.load(run / "plan.json")
    t = np.linspace(0.0, plan.t_f, 801)
    q, v, a = (plan.evaluate(t, k) for k in range(3))
    assert min(clearance(q[k]) for k in range(0, t.size, 4)) >= margin - 1e-4  # around the sphere, between the nodes too
    # The torques' mean +/- sigma over the payload family within the effort limits: tau is affine in the payload
    # mass (pin.rnea at the support's two ends), so the uniform's exact moments are the midpoint and |slope| std
    dist = cfg["uncertainty"]["parameters"][0]["distribution"]
    half = math.sqrt(3.0) * dist["std"]
    frame = model.frames[resolve_frame(model, cfg["uncertainty"]["parameters"][0]["frame"])]
    ends = []
    for m in (dist["mean"] - half, dist["mean"] + half):
        mdl = model.copy()
        mdl.inertias[frame.parentJoint] += pin.Inertia(float(m), frame.placement.translation, np.zeros((3, 3)))
        d_ = mdl.createData()
        ends.append(np.stack([pin.rnea(mdl, d_, q[k], v[k], a[k]) for k in range(t.size)]))
    mean, std = 0.5 * (ends[0] + ends[1]), np.abs(ends[1] - ends[0]) / (2 * half) * dist["std"]
    effort = np.asarray(model.effortLimit)
    assert np.all(mean + std <= effort + 1e-3) and np.all(mean - std >= -effort - 1e-3)  # between the nodes: 801 times
    # 5. Validate: nothing fails; what is on its bound is inconclusive, and --strict fails it naming the field
    rc, _, err = _run(["validate", str(run), "--samples", "500", "--quiet", "--no-plots"], capsys)
    report = json.loads((run / "validation.json").read_text())
    assert rc == 0 and report["summary"]["claims_failed"] == [], err
    if report["summary"]["claims_inconclusive"]:
        rc, _, err = _run(["validate", str(run), "--samples", "500", "--quiet", "--no-plots", "--strict"], capsys)
        assert rc == 7 and "inconclusive, failed by --strict (validation.json: summary.claims_inconclusive)" in err
        assert "0 failed" not in err
    # 7. Export and look
    rc, _, err = _run(["export", str(run), "--rate", "125", "--format", "json"], capsys)
    assert rc == 0, err
    exported = json.loads((run / "trajectory_125hz.json").read_text())
    assert exported["joint_names"] == list(robot.joint_names)
    np.testing.assert_allclose(exported["points"][-1]["positions"], qf, atol=1e-9)
    rc, _, err = _run(["view", str(run), "--html", str(run / "view.html")], capsys)
    assert rc == 0 and (run / "view.html").stat().st_size > 10_000, err
