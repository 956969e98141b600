"""``chaosplan export``: a run folder's plan sampled at a fixed rate as CSV or ROS-shaped JSON.

References: the plan's own spline (scipy ``BSpline`` built from ``plan.json`` alone, with its
derivatives), the config's end conditions, ``json`` and ``csv`` of the standard library.
"""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest
from scipy.interpolate import BSpline

from chaosplan import cli
from chaosplan.api import solve
from chaosplan.export import ExportError, export_run, sample_times
from chaosplan.runner import write_outputs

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
