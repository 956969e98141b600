"""The many-problem benchmark's own parts (scripts/benchmark_problems.py, scripts/drake_kto.py), without planning.

Its problems are what the docs say they are (seeded, the ends clear of every obstacle, the deterministic twin the
mean payload known), and the fine-grid margins it reports for both tools are Pinocchio's and coal's numbers.
"""

from __future__ import annotations

import json
import struct
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

SCRIPTS = Path(__file__).resolve().parents[1] / "scripts"
sys.path.insert(0, str(SCRIPTS))

import benchmark_problems as bp  # noqa: E402
import drake_kto  # noqa: E402

from chaosplan.api import load_scenario  # noqa: E402


@pytest.fixture(scope="module")
def ur5_problems() -> list[bp.Problem]:
    return [bp.make_problem("ur5", k) for k in range(3)]


def test_problems_are_seeded_and_their_ends_clear_of_every_obstacle(ur5_problems: list[bp.Problem]) -> None:
    from chaosplan.collision import SignedDistance, obstacles_from_config

    again = bp.make_problem("ur5", 1)
    assert again.uncertain == ur5_problems[1].uncertain  # the same seed, the same problem
    assert len({json.dumps(p.uncertain["task"]) for p in ur5_problems}) == 3
    for pb in ur5_problems:
        cfg = pb.uncertain
        obstacles = cfg["constraints"]["obstacles"]
        assert 1 <= len(obstacles) <= 3 and obstacles[0]["name"] == "sphere"
        scn = load_scenario(cfg)
        sd = SignedDistance(scn.robot.model, scn.robot.collision_model, obstacles_from_config(obstacles))
        margin = cfg["constraints"]["collision"]["margin"]
        for q in (cfg["task"]["q0"], cfg["task"]["qf"]):
            assert np.min(sd.distances(np.array(q))) >= margin  # both ends clear
        # init's sphere is in the way: the joint-space line passes through it
        line = [np.array(cfg["task"]["q0"]) + s * (np.array(cfg["task"]["qf"]) - np.array(cfg["task"]["q0"])) for s in np.linspace(0, 1, 21)]
        first = SignedDistance(scn.robot.model, scn.robot.collision_model, obstacles_from_config(obstacles[:1]))
        assert min(float(np.min(first.distances(q))) for q in line) < 0.0


def test_the_deterministic_twin_knows_the_mean_payload(ur5_problems: list[bp.Problem]) -> None:
    pb = ur5_problems[0]
    p = pb.uncertain["uncertainty"]["parameters"][0]
    det = pb.deterministic
    assert det["mode"] == "deterministic" and "uncertainty" not in det and "gpc" not in det
    assert det["robot"]["payloads"] == [{"frame": p["frame"], "mass": p["distribution"]["mean"]}]
    assert {k: v for k, v in det.items() if k not in ("mode", "name", "robot")} == \
        {k: v for k, v in pb.uncertain.items() if k not in ("mode", "name", "robot", "uncertainty", "gpc")}


def test_fine_margins_are_pinocchios_and_coals(ur5_problems: list[bp.Problem]) -> None:
    """At rest at the start: the torque is gravity with the payload as a point mass at its frame, by Pinocchio
    on the URDF's model with the mass added by hand; the distance is coal's least one less the margin."""
    from chaosplan.collision import SignedDistance, obstacles_from_config
    from chaosplan.robot import load_robot

    det = ur5_problems[0].deterministic
    scn = load_scenario(det)
    q0 = np.array(det["task"]["q0"])
    n = 5
    out = bp.fine_margins(scn, np.linspace(0.0, 1.0, n), np.tile(q0, (n, 1)), np.zeros((n, 6)), np.zeros((n, 6)))
    robot = load_robot("erd:ur5")
    model = robot.model.copy()
    frame = model.frames[model.getFrameId(det["robot"]["payloads"][0]["frame"])]
    model.inertias[frame.parentJoint] += pin.Inertia(det["robot"]["payloads"][0]["mass"], frame.placement.translation, np.zeros((3, 3)))
    g = pin.computeGeneralizedGravity(model, model.createData(), q0)
    limit = robot.model.effortLimit
    assert out["torque_margin"] == pytest.approx(float(np.min(limit - np.abs(g))), abs=1e-9)
    assert out["torque_ratio"] == pytest.approx(float(np.max(np.abs(g) / limit)), abs=1e-12)
    sd = SignedDistance(robot.model, robot.collision_model, obstacles_from_config(det["constraints"]["obstacles"]))
    assert out["distance_margin"] == pytest.approx(float(np.min(sd.distances(q0))) - det["constraints"]["collision"]["margin"], abs=1e-9)
    assert out["half_space_margin"] > 0.0


def test_drakes_grid_is_put_in_pinocchios_joint_order() -> None:
    names = ["a", "b", "c"]
    row = {"joint_names": ["c", "a", "b"], "t": [0.0, 1.0], "q": [[3, 1, 2], [6, 4, 5]], "v": [[3, 1, 2]] * 2, "a": [[3, 1, 2]] * 2}
    t, q, v, a = bp.drake_grid(row, names)
    np.testing.assert_array_equal(q, [[1, 2, 3], [4, 5, 6]])
    np.testing.assert_array_equal(v[0], [1, 2, 3])


def test_summary_counts_successes_and_ratios_over_the_problems_both_solved() -> None:
    rows = [dict(tool="chaosplan", arm="ur5", mode="uncertain", problem=f"ur5-{k:02d}", success=k != 2, solve_s=2.0 * (k + 1),
                 process_s=3.0 * (k + 1), iterations=10, peak_mb=300.0, t_f=1.0) for k in range(3)]
    rows += [dict(tool="drake_snopt", arm="ur5", mode="deterministic", problem=f"ur5-{k:02d}", success=k != 0, solve_s=1.0,
                  process_s=1.5, iterations=None, peak_mb=200.0, t_f=0.5) for k in range(3)]
    text = bp.summary(rows)
    assert "  2/3   67%" in text and "on  1 problems: solve x4.00, process x4.00, t_f x2.0000" in text


def test_drakes_urdf_has_no_visuals_its_locked_joints_fixed_and_obj_meshes(tmp_path: Path) -> None:
    mesh = tmp_path / "m.stl"
    tri = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], dtype="<f4")
    mesh.write_bytes(b"\0" * 80 + struct.pack("<I", 1) + np.zeros(3, "<f4").tobytes() + tri.tobytes() + b"\0\0")
    urdf = tmp_path / "r.urdf"
    urdf.write_text(f"""<robot name="r"><link name="base"><visual><geometry><box size="1 1 1"/></geometry></visual>
<collision><geometry><mesh filename="package://example-robot-data/m.stl"/></geometry></collision></link><link name="tip"/>
<joint name="j1" type="revolute"><parent link="base"/><child link="tip"/><limit effort="7" velocity="1" lower="-1" upper="1"/></joint>
<joint name="f" type="prismatic"><parent link="tip"/><child link="tip2"/><limit effort="3" velocity="1" lower="0" upper="1"/></joint>
<link name="tip2"/></robot>""")
    path, efforts = drake_kto.drake_urdf({"urdf": str(urdf), "package_root": str(tmp_path), "locked": {"f": 0.0}}, str(tmp_path))
    text = Path(path).read_text()
    assert "<visual>" not in text and 'name="f" type="fixed"' in text and efforts == {"j1": 7.0, "f": 3.0}
    obj = next(tmp_path.glob("*_m.obj")).read_text().split("\n")
    assert obj[:3] == ["v 0 0 0", "v 1 0 0", "v 0 1 0"] and obj[3] == "f 1 2 3"
    with pytest.raises(SystemExit, match="only 0"):
        drake_kto.drake_urdf({"urdf": str(urdf), "package_root": str(tmp_path), "locked": {"f": 0.02}}, str(tmp_path))
