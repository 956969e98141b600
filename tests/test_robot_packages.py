"""A user's own URDF in a ROS package layout, and robots with continuous joints (issue 11).

The workspace is built from example-robot-data's UR5 (its URDF and meshes copied, the
mesh filenames rewritten to ``package://my_ur_description/meshes/...``) as a new user
would lay it out: ``ws/src/my_ur_description/{package.xml, urdf/ur5.urdf, meshes/}``.
References: the file tree the test writes, Pinocchio's ``nq``/``nv`` of the loaded model.
"""

from __future__ import annotations

import json
import math
import re
import shutil
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import yaml

from chaosplan import cli
from chaosplan.errors import RobotError
from chaosplan.robot import find_package, load_robot, resolve_robot

PKG = "my_ur_description"
UR5_TASK = {
    "formulation": "inverse", "mode": "deterministic",
    "task": {"q0": [0, -1.5, 1.5, -1.0, -1.5, 0], "qf": [1.0, -1.0, 1.0, -1.5, -1.5, 0.5], "t_f": 2.0},
    "trajectory": {"degree": 5, "n_ctrl": 8, "n_nodes": 11},
    "objective": {"terms": {"effort": 1.0}},
}


@pytest.fixture(autouse=True)
def _no_ros_env(monkeypatch):
    monkeypatch.delenv("ROS_PACKAGE_PATH", raising=False)
    monkeypatch.delenv("AMENT_PREFIX_PATH", raising=False)


def make_package(root: Path, name: str = PKG, continuous: tuple[str, ...] = ()) -> Path:
    """``root/name`` as a ROS description package of the ERD UR5; returns its URDF."""
    erd_urdf, _ = resolve_robot("erd:ur5")
    ur_desc = erd_urdf.parent.parent  # .../robots/ur_description
    pkg = root / name
    (pkg / "urdf").mkdir(parents=True)
    shutil.copytree(ur_desc / "meshes" / "ur5", pkg / "meshes" / "ur5")
    (pkg / "package.xml").write_text(f'<?xml version="1.0"?>\n<package format="3"><name>{name}</name><version>0.1.0</version></package>\n')
    text = erd_urdf.read_text().replace("package://example-robot-data/robots/ur_description/meshes/", f"package://{name}/meshes/")
    for joint in continuous:
        text, n = re.subn(rf'(<joint name="{joint}" type=)"revolute"', r'\1"continuous"', text)
        assert n == 1, joint
    assert "example-robot-data" not in text
    urdf = pkg / "urdf" / "ur5.urdf"
    urdf.write_text(text)
    return urdf


def write_config(path: Path, urdf: str, **robot) -> Path:
    path.write_text(yaml.safe_dump({"name": "my_ur5", "robot": {"urdf": urdf, **robot}, **UR5_TASK}))
    return path


def test_package_in_the_urdfs_ancestors_needs_no_ros_package_path(tmp_path, capsys) -> None:
    urdf = make_package(tmp_path / "ws" / "src")
    assert find_package(PKG, urdf) == urdf.parent.parent
    robot = load_robot(str(urdf))
    assert robot.model.nq == 6 and robot.collision_model.ngeoms >= 7
    assert str(tmp_path / "ws" / "src") in robot.package_dirs
    assert len(robot.visual_model().geometryObjects) >= 7
    # As the user tried it: a config beside the workspace, `chaosplan check`.
    cfg = write_config(tmp_path / "ws" / "my_ur5.yaml", "src/my_ur_description/urdf/ur5.urdf")
    assert cli.main(["check", str(cfg)]) == 0, capsys.readouterr().err
    assert "ok" in capsys.readouterr().out


def test_package_outside_the_ancestors_via_package_dirs(tmp_path, capsys) -> None:
    # The URDF in one folder, its meshes' package somewhere else (a shared description workspace).
    make_package(tmp_path / "shared" / "src")
    robot_dir = tmp_path / "project" / "robots"
    robot_dir.mkdir(parents=True)
    urdf = robot_dir / "ur5.urdf"
    shutil.move(str(tmp_path / "shared" / "src" / PKG / "urdf" / "ur5.urdf"), urdf)

    with pytest.raises(RobotError) as exc:
        load_robot(str(urdf))
    msg = str(exc.value)
    assert f"package {PKG!r}" in msg and "robot.package_dirs" in msg
    for folder in (robot_dir, tmp_path / "project", tmp_path):  # the ancestors it searched
        assert str(folder) in msg

    robot = load_robot(str(urdf), package_dirs=[str(tmp_path / "shared" / "src")])
    assert robot.model.nq == 6 and robot.collision_model.ngeoms >= 7
    # The package folder itself works too.
    assert load_robot(str(urdf), package_dirs=[str(tmp_path / "shared" / "src" / PKG)]).model.nq == 6

    # The config key, relative to the config's folder; without it `check` fails naming the folders.
    bad = write_config(tmp_path / "project" / "bad.yaml", "robots/ur5.urdf")
    assert cli.main(["check", str(bad)]) != 0
    err = capsys.readouterr().err
    assert PKG in err and str(robot_dir) in err
    good = write_config(tmp_path / "project" / "good.yaml", "robots/ur5.urdf", package_dirs=["../shared/src"])
    assert cli.main(["check", str(good)]) == 0, capsys.readouterr().err


def test_ros_package_path_still_extends_the_search(tmp_path, monkeypatch) -> None:
    make_package(tmp_path / "shared")
    urdf = tmp_path / "elsewhere" / "ur5.urdf"
    urdf.parent.mkdir()
    shutil.move(str(tmp_path / "shared" / PKG / "urdf" / "ur5.urdf"), urdf)
    monkeypatch.setenv("ROS_PACKAGE_PATH", str(tmp_path / "shared"))
    assert load_robot(str(urdf)).model.nq == 6


def test_package_xml_is_preferred_to_a_folder_merely_named_so(tmp_path) -> None:
    urdf = make_package(tmp_path / "ws" / "src")
    decoy = tmp_path / "ws" / "src" / PKG / "urdf" / PKG  # nearer the URDF, no package.xml
    decoy.mkdir()
    assert find_package(PKG, urdf) == tmp_path / "ws" / "src" / PKG


def test_continuous_joints_are_unbounded_revolute_joints_of_one_angle(tmp_path) -> None:
    """A continuous joint is planned as one angle without position limits; its kinematics and
    dynamics are Pinocchio's continuous joint's at (cos, sin) of that angle."""
    urdf = make_package(tmp_path / "ws" / "src", continuous=("wrist_2_joint", "wrist_3_joint"))
    robot = load_robot(str(urdf))
    model = robot.model
    assert (model.nq, model.nv) == (6, 6) and robot.continuous_joints == ["wrist_2_joint", "wrist_3_joint"]
    ref = pin.buildModelFromUrdf(str(urdf))  # Pinocchio's own reading: (cos, sin) per continuous joint
    assert (ref.nq, ref.nv) == (8, 6)
    cont = [model.joints[robot.joint_id(j)].idx_q for j in robot.continuous_joints]
    assert np.all(np.isinf(model.lowerPositionLimit[cont])) and np.all(np.isinf(model.upperPositionLimit[cont]))
    assert np.all(np.isfinite(model.lowerPositionLimit[:4]))  # the revolute joints keep theirs
    assert np.array_equal(model.velocityLimit, ref.velocityLimit) and np.array_equal(model.effortLimit, ref.effortLimit)

    rng = np.random.default_rng(3)
    theta = rng.uniform(-8.0, 8.0, 6)  # past +-2 pi on the continuous joints
    v, a = rng.normal(size=6), rng.normal(size=6)
    q_ref = np.concatenate([theta[:4], [math.cos(theta[4]), math.sin(theta[4]), math.cos(theta[5]), math.sin(theta[5])]])
    data, data_ref = model.createData(), ref.createData()
    assert np.allclose(pin.rnea(model, data, theta, v, a), pin.rnea(ref, data_ref, q_ref, v, a), atol=1e-10)
    pin.framesForwardKinematics(model, data, theta)
    pin.framesForwardKinematics(ref, data_ref, q_ref)
    tool = robot.frame_id("tool0")
    assert np.allclose(data.oMf[tool].homogeneous, data_ref.oMf[tool].homogeneous, atol=1e-12)
    assert robot.collision_model.ngeoms >= 7 and len(robot.visual_model().geometryObjects) >= 7

    # A continuous joint without <limit>: unbounded effort and velocity too, as urdfdom reads it.
    text = urdf.read_text()
    bare = re.sub(r'(<joint name="wrist_3_joint" type="continuous">.*?)<limit[^>]*/>', r"\1", text, count=1, flags=re.S)
    assert bare != text
    urdf.write_text(bare)
    last = load_robot(str(urdf)).model
    assert np.isinf(last.effortLimit[5]) and np.isinf(last.velocityLimit[5]) and np.isfinite(last.effortLimit[4])

    # Locking a continuous joint still works: the angle, one coordinate.
    locked = load_robot(str(urdf), locked_joints={"wrist_3_joint": 0.5})
    assert (locked.model.nq, locked.model.nv) == (5, 5) and locked.continuous_joints == ["wrist_2_joint"]


def test_a_plan_winds_a_continuous_joint_past_two_pi_and_exports_it(tmp_path, capsys) -> None:
    """A UR5 whose wrist 3 is continuous plans a turn of 7 rad in 4 s (its revolute URDF allows +-2 pi; 3.2 rad/s),
    and the exported trajectory ends at the goal angle."""
    urdf = make_package(tmp_path / "ws" / "src", continuous=("wrist_3_joint",))
    data = dict(UR5_TASK, task={"q0": [0, -1.5, 1.5, -1.0, -1.5, 0.0], "qf": [1.0, -1.0, 1.0, -1.5, -1.5, 7.0], "t_f": 4.0},
                constraints={"joint_limits": True, "velocity_limits": True})
    cfg = tmp_path / "ws" / "c.yaml"
    cfg.write_text(yaml.safe_dump({"name": "cont", "robot": {"urdf": "src/my_ur_description/urdf/ur5.urdf"}, **data}))
    assert cli.main(["check", str(cfg)]) == 0, capsys.readouterr().err
    assert "wrist_3_joint continuous: unbounded angles" in capsys.readouterr().out
    out = tmp_path / "run"
    assert cli.main(["run", str(cfg), "--out", str(out), "--quiet", "--no-plots", "--no-html"]) == 0, capsys.readouterr().err
    result = json.loads((out / "result.json").read_text())
    assert result["status"] == "Solve_Succeeded"
    assert cli.main(["export", str(out), "--rate", "125", "--format", "json", "--out", str(tmp_path / "t.json")]) == 0
    traj = json.loads((tmp_path / "t.json").read_text())
    assert traj["joint_names"][-1] == "wrist_3_joint"
    assert traj["points"][-1]["positions"][-1] == pytest.approx(7.0, abs=1e-12)
    assert max(p["positions"][-1] for p in traj["points"]) > 2 * math.pi
    # With the revolute joint's +-2 pi limit the same goal is refused.
    plain = make_package(tmp_path / "plain" / "src")
    cfg2 = tmp_path / "plain" / "c.yaml"
    cfg2.write_text(yaml.safe_dump({"name": "rev", "robot": {"urdf": "src/my_ur_description/urdf/ur5.urdf"}, **data}))
    assert cli.main(["check", str(cfg2)]) != 0
    err = capsys.readouterr().err
    assert "task.qf[5]" in err and "'wrist_3_joint' is outside its limits" in err


def test_a_run_folders_config_keeps_the_package_dirs_and_srdf_from_anywhere(tmp_path) -> None:
    """run_folder_config makes robot.package_dirs and a self-collision SRDF path absolute, so a run
    folder's config.yaml rebuilds the same robot wherever it is read from."""
    from chaosplan.config import parse_config
    from chaosplan.runner import run_folder_config
    from chaosplan.scenario import build_scenario

    make_package(tmp_path / "shared" / "src")
    robot_dir = tmp_path / "project" / "robots"
    robot_dir.mkdir(parents=True)
    shutil.move(str(tmp_path / "shared" / "src" / PKG / "urdf" / "ur5.urdf"), robot_dir / "ur5.urdf")
    srdf = resolve_robot("erd:ur5")[0].parents[1] / "srdf" / "ur5.srdf"
    shutil.copy(srdf, tmp_path / "project" / "ur5.srdf")
    cfg = write_config(tmp_path / "project" / "c.yaml", "robots/ur5.urdf", package_dirs=["../shared/src"])
    d = yaml.safe_load(cfg.read_text())
    d["constraints"] = {"self_collision": {"enabled": True, "srdf": "ur5.srdf"}}
    scn = build_scenario(parse_config(d), tmp_path / "project")
    data = run_folder_config(scn)
    assert data["robot"]["package_dirs"] == [str((tmp_path / "shared" / "src").resolve())]
    assert data["constraints"]["self_collision"]["srdf"] == str((tmp_path / "project" / "ur5.srdf").resolve())
    elsewhere = tmp_path / "run"
    elsewhere.mkdir()
    again = build_scenario(parse_config(data), elsewhere)
    assert again.self_collision is not None and again.self_collision.kept == scn.self_collision.kept
    assert again.robot.collision_model.ngeoms == scn.robot.collision_model.ngeoms
