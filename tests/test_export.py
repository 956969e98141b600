"""``chaosplan export``: a run folder's plan sampled at a fixed rate as CSV or ROS-shaped JSON.

References: the plan's own spline (scipy ``BSpline`` built from ``plan.json`` alone, with its
derivatives), the config's end conditions, ``json`` and ``csv`` of the standard library; for
forward and hybrid plans the adaptive replays of :mod:`chaosplan.integrate` for the nominal robot
of a scenario built here from the config (not from the run folder) and ``pin.aba``.
"""

from __future__ import annotations

import csv
import json
import math

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import yaml
from scipy.interpolate import BSpline

from chaosplan import cli
from chaosplan.api import solve
from chaosplan.config import parse_config
from chaosplan.export import ExportError, export_run, sample_run, sample_times
from chaosplan.integrate import replay_forward
from chaosplan.plan import Plan
from chaosplan.run_writer import write_outputs
from chaosplan.scenario import build_scenario

CONFIGS = Path(__file__).resolve().parents[1] / "configs"

UR5 = {
    "name": "ur5_export", "robot": {"urdf": "erd:ur5"}, "formulation": "inverse", "mode": "deterministic",
    "task": {"q0": [0, -1.5, 1.5, -1.0, -1.5, 0], "qf": [1.0, -1.0, 1.0, -1.5, -1.5, 0.5], "t_f": 2.0},
    "trajectory": {"degree": 5, "n_ctrl": 8, "n_nodes": 11},
    "objective": {"terms": {"effort": 1.0}},
}
PANDA = {
    "name": "panda_export", "robot": {"urdf": "erd:panda", "locked_joints": {"panda_finger_joint1": 0.02, "panda_finger_joint2": 0.02}},
    "formulation": "inverse", "mode": "deterministic",
    "task": {"q0": [0, -0.5, 0, -2.0, 0, 1.6, 0.8], "qf": [0.8, -0.2, 0, -1.6, 0, 1.5, 0.8], "t_f": 1.5},
    "trajectory": {"degree": 5, "n_ctrl": 8, "n_nodes": 11},
    "objective": {"terms": {"effort": 1.0}},
}


@pytest.fixture(scope="module", params=["ur5", "panda"])
def run_dir(request, tmp_path_factory):
    cfg = UR5 if request.param == "ur5" else PANDA
    out = tmp_path_factory.mktemp(request.param)
    write_outputs(solve(cfg, n_grid=101), out, plots=False, html=False)
    return request.param, cfg, out


def test_sample_times_end_exactly_at_t_f() -> None:
    t = sample_times(2.0, 125.0)
    assert len(t) == 251 and t[-1] == 2.0 and np.allclose(np.diff(t), 1 / 125)
    t = sample_times(1.0037, 1000.0)
    assert t[-1] == 1.0037 and t[-2] == pytest.approx(1.003) and np.all(np.diff(t) > 0)


@pytest.mark.parametrize("rate", [0, -5, float("nan"), float("inf"), "fast"])
def test_bad_rate_is_refused(rate, tmp_path) -> None:
    with pytest.raises(ExportError, match="--rate"):
        sample_times(1.0, rate)
    if isinstance(rate, str):  # not a number: argparse refuses it (exit status 2, its usage line)
        with pytest.raises(SystemExit) as exc:
            cli.main(["export", str(tmp_path), "--rate", rate])
        assert exc.value.code == cli.EXIT_ERROR
    else:
        assert cli.main(["export", str(tmp_path), "--rate", str(rate)]) == cli.EXIT_ERROR


def test_export_reproduces_the_spline_and_its_end_conditions(run_dir, tmp_path) -> None:
    name, cfg, out = run_dir
    rate = 125.0 if name == "ur5" else 1000.0
    plan = json.loads((out / "plan.json").read_text())
    spline = BSpline(np.asarray(plan["knots"]), np.asarray(plan["control_points"]), plan["degree"])
    t_f = plan["t_f"]
    # JSON through the command line, loaded with json alone.
    path = tmp_path / "traj.json"
    assert cli.main(["export", str(out), "--rate", str(rate), "--format", "json", "--out", str(path)]) == 0
    msg = json.loads(path.read_text())
    points = msg["points"]
    t = np.array([p["time_from_start"]["sec"] + 1e-9 * p["time_from_start"]["nanosec"] for p in points])
    assert len(points) == math.floor(t_f * rate - 1e-6) + 2 or len(points) == math.ceil(t_f * rate) + 1
    assert t[-1] == pytest.approx(t_f, abs=1e-9) and msg["chaosplan"]["t"][-1] == t_f
    assert np.all(np.diff(t) > 0) and np.max(np.diff(t)) <= 1 / rate + 1e-9
    tt = np.asarray(msg["chaosplan"]["t"])
    for key, k in (("positions", 0), ("velocities", 1), ("accelerations", 2)):
        np.testing.assert_allclose(np.array([p[key] for p in points]), spline(tt, k), atol=1e-9, rtol=1e-9)
    assert msg["joint_names"] == plan["joint_names"]
    assert points[0]["positions"] == [float(x) for x in cfg["task"]["q0"]]
    assert points[-1]["positions"] == [float(x) for x in cfg["task"]["qf"]]
    assert np.max(np.abs(points[0]["velocities"])) < 1e-12 and np.max(np.abs(points[-1]["velocities"])) < 1e-12
    assert len(points[0]["effort"]) == len(plan["joint_names"]) and len(points[0]["effort_std"]) == len(plan["joint_names"])
    # CSV, loaded with csv alone.
    path_csv = export_run(out, rate, "csv", tmp_path / "traj.csv")
    rows = list(csv.reader(path_csv.open()))
    header, data = rows[0], np.array(rows[1:], dtype=float)
    assert header[0] == "t" and data[-1, 0] == t_f and len(data) == len(points)
    nv = len(plan["joint_names"])
    np.testing.assert_allclose(data[:, 1 : 1 + nv], spline(data[:, 0]), atol=1e-9)
    np.testing.assert_array_equal(data[-1, 1 : 1 + nv], np.asarray(cfg["task"]["qf"], dtype=float))
    assert f"tau_mean_{plan['joint_names'][0]}" in header and f"tau_std_{plan['joint_names'][0]}" in header


# --------------------------------------------------------------------------- forward and hybrid plans


def _csv_rows(path: Path) -> tuple[list[str], list[str], np.ndarray]:
    lines = path.read_text().splitlines()
    comments = [ln for ln in lines if ln.startswith("#")]
    rows = list(csv.reader(ln for ln in lines if not ln.startswith("#")))
    return comments, rows[0], np.array(rows[1:], dtype=float)


@pytest.fixture(scope="module")
def forward_run(tmp_path_factory):
    """The bundled deterministic forward pick-and-place, coarsened (no post) to solve in well under a second."""
    cfg = yaml.safe_load((CONFIGS / "pick_place_forward_effort_deterministic.yaml").read_text())
    cfg["trajectory"] = {"degree": 5, "n_ctrl": 10, "n_nodes": 21}
    cfg["gpc"] = {"order": 2, "n_points": 3, "rule": "roots"}
    for key in ("obstacles", "collision"):
        cfg["constraints"].pop(key)
    out = tmp_path_factory.mktemp("forward")
    write_outputs(solve(cfg, n_grid=51), out, plots=False, html=False)
    return cfg, out


def test_forward_export_is_the_nominal_replay_and_the_planned_torques(forward_run, tmp_path) -> None:
    cfg, out = forward_run
    rate = 200.0
    plan = Plan.load(out / "plan.json")
    assert plan.quantity == "tau"
    scn = build_scenario(parse_config(cfg), CONFIGS)
    model = scn.inertia.model_at(scn.inertia.nominal)  # payload 1 kg at the tip
    path = tmp_path / "fw.json"
    assert cli.main(["export", str(out), "--rate", str(rate), "--format", "json", "--out", str(path)]) == 0
    msg = json.loads(path.read_text())
    head, points = msg["chaosplan"], msg["points"]
    t = np.asarray(head["t"])
    assert t[-1] == plan.t_f and len(t) == 301 and np.allclose(np.diff(t), 1 / rate)
    ref = replay_forward(model, plan, scn.q0, scn.v0, t, rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(np.array([p["positions"] for p in points]), ref.q, atol=1e-12, rtol=0)
    np.testing.assert_allclose(np.array([p["velocities"] for p in points]), ref.v, atol=1e-12, rtol=0)
    spline = BSpline(np.asarray(plan.spline.knots_seconds(plan.t_f)), np.asarray(plan.control_points), plan.degree)
    effort = np.array([p["effort"] for p in points])
    np.testing.assert_array_equal(effort, plan.evaluate(t, 0))  # the plan itself, bit for bit
    np.testing.assert_allclose(effort, spline(t), atol=1e-12)
    data = model.createData()
    a = np.stack([pin.aba(model, data, ref.q[k], ref.v[k], spline(t[k])) for k in range(t.size)])
    np.testing.assert_allclose(np.array([p["accelerations"] for p in points]), a, atol=1e-8)
    assert np.all(np.array([p["effort_std"] for p in points]) == 0.0)
    # The header says what the motion is and how far the replay is from the plan.
    result = json.loads((out / "result.json").read_text())
    assert head["formulation"] == "forward" and "open-loop replay" in head["motion"] and "nominal" in head["motion"]
    assert head["transcription"]["max_abs_q_error"] == result["transcription"]["max_abs_q_error"]
    assert head["transcription"]["open_loop_gain"] == result["transcription"]["open_loop_gain"]
    # The replay ends within that error of the goal (the plan's terminal condition is hard).
    assert np.max(np.abs(ref.q[-1] - scn.qf)) <= head["transcription"]["max_abs_q_error"] + 1e-6
    # A robot without the payload moves differently: the export is the config's nominal robot.
    bare = replay_forward(scn.robot.model, plan, scn.q0, scn.v0, t[-1:])
    assert np.max(np.abs(bare.q[-1] - ref.q[-1])) > 1e-3
    # CSV: the same numbers, the header in comment lines.
    comments, header, rows = _csv_rows(export_run(out, rate, "csv", tmp_path / "fw.csv"))
    assert any("open-loop replay" in c for c in comments) and any("open_loop_gain" in c for c in comments)
    assert header[0] == "t" and rows[-1, 0] == plan.t_f
    np.testing.assert_array_equal(rows[:, 1:3], np.array([p["positions"] for p in points]))
    np.testing.assert_array_equal(rows[:, 7:9], effort)


def test_hybrid_export_drives_the_actuated_joints_along_the_spline(tmp_path) -> None:
    """A tiny hybrid plan written by hand (as tests/test_hybrid.py builds one): joint 1 driven, joint 2 swings."""
    from chaosplan.integrate import replay_hybrid

    d = yaml.safe_load((CONFIGS / "double_pendulum_hybrid_power_deterministic.yaml").read_text())
    d["task"] = {"q0": [-math.pi, 0.3], "qf": [-math.pi / 2, 0.0], "t_f": 1.3}
    d["trajectory"] = {"degree": 5, "n_ctrl": 8, "n_nodes": 11}
    d["hybrid"] = {"actuated": ["joint1"], "passive": {"joint2": {"stiffness": 1.5, "damping": 0.2}}}
    scn = build_scenario(parse_config(d), CONFIGS)
    assert scn.hybrid is not None
    P = np.linspace(-math.pi, -math.pi / 2, scn.spline.n_ctrl)[:, None]
    plan = Plan.from_scenario(scn, "hybrid", "q", P, 1.3, driven_joints=scn.hybrid.actuated_names)
    plan.save(tmp_path / "plan.json")
    (tmp_path / "config.yaml").write_text(yaml.safe_dump(d))
    rate = 100.0
    s = sample_run(tmp_path, rate)
    assert s.t[-1] == 1.3 and len(s.t) == 131 and s.info["formulation"] == "hybrid"
    np.testing.assert_allclose(s.q[:, 0], plan.evaluate(s.t, 0)[:, 0], atol=1e-12)
    np.testing.assert_allclose(s.qdot[:, 0], plan.evaluate(s.t, 1)[:, 0], atol=1e-12)
    np.testing.assert_allclose(s.qddot[:, 0], plan.evaluate(s.t, 2)[:, 0], atol=1e-12)
    model = scn.inertia.model_at(scn.inertia.nominal)
    ref = replay_hybrid(model, plan, scn.q0, scn.v0, s.t, passive=scn.hybrid.passive_dict())
    np.testing.assert_allclose(s.q, ref.q, atol=1e-12)
    np.testing.assert_allclose(s.tau_mean, ref.tau, atol=1e-12)
    assert np.ptp(s.q[:, 1]) > 0.05  # the passive joint moves
    # effort is pin.rnea along the replay; the passive joint's is its spring-damper torque
    data = model.createData()
    tau = np.stack([pin.rnea(model, data, s.q[k], s.qdot[k], s.qddot[k]) for k in range(s.t.size)])
    np.testing.assert_allclose(s.tau_mean, tau, atol=1e-9)
    np.testing.assert_allclose(s.tau_mean[:, 1], -1.5 * s.q[:, 1] - 0.2 * s.qdot[:, 1], atol=1e-7)
    msg = json.loads(export_run(tmp_path, rate, "json").read_text())
    assert msg["chaosplan"]["driven_joints"] == ["joint1"] and msg["chaosplan"]["t"][-1] == 1.3
    assert msg["chaosplan"]["transcription"] is None  # no result.json in this folder
