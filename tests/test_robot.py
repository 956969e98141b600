"""Loading robots: the project's URDFs, example-robot-data arms, paths, locked joints, errors."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from chaosplan import cli
from chaosplan.errors import RobotError
from chaosplan.robot import ROBOT_PATH_ENV, available_robots, erd_robots, erd_share_dir, load_robot

from conftest import ROBOTS

FINGERS = {"panda_finger_joint1": 0.02, "panda_finger_joint2": 0.03}


@pytest.fixture(scope="module")
def panda():
    return load_robot("erd:panda")


def test_erd_data_is_found_from_the_installed_distribution() -> None:
    share = erd_share_dir()
    assert share is not None and (share / "example-robot-data" / "robots").is_dir()
    robots = erd_robots()
    assert {"ur5", "panda"} <= set(robots)
    for path in robots.values():
        assert path.is_file() and share in path.parents


def test_ur5_loads_with_its_meshes() -> None:
    robot = load_robot("erd:ur5")
    reference = pin.buildModelFromUrdf(str(robot.urdf_path))
    assert robot.model.nq == robot.model.nv == 6 == reference.nq
    assert robot.joint_names == [str(n) for n in list(reference.names)[1:]]
    assert robot.joint_names[0] == "shoulder_pan_joint" and robot.joint_names[-1] == "wrist_3_joint"
    assert robot.model.existFrame("tool0")
    assert robot.collision_model.ngeoms >= 6  # package:// meshes resolved through the share folder
    assert robot.package_dirs == [str(erd_share_dir())]
    for i in range(1, reference.njoints):
        np.testing.assert_allclose(robot.model.inertias[i].toDynamicParameters(), reference.inertias[i].toDynamicParameters())


def test_panda_loads(panda) -> None:
    assert panda.model.nq == 9  # 7 arm joints and 2 fingers
    assert panda.joint_names[:7] == [f"panda_joint{i}" for i in range(1, 8)]
    assert panda.collision_model.ngeoms > 0


def test_locked_joints_reduce_the_model(panda) -> None:
    reduced = load_robot("erd:panda", locked_joints=FINGERS)
    assert reduced.model.nq == panda.model.nq - 2 == 7
    assert not set(FINGERS) & set(reduced.joint_names)
    # The reduced model at q equals the full model at (q, fingers) for every frame.
    q = np.random.default_rng(3).uniform(-1.0, 1.0, 7)
    full, red = panda.model, reduced.model
    fdata, rdata = full.createData(), red.createData()
    pin.framesForwardKinematics(full, fdata, np.concatenate([q, list(FINGERS.values())]))
    pin.framesForwardKinematics(red, rdata, q)
    for name in ("panda_hand", "panda_leftfinger", "panda_rightfinger"):
        np.testing.assert_allclose(rdata.oMf[red.getFrameId(name)].homogeneous, fdata.oMf[full.getFrameId(name)].homogeneous, atol=1e-12)
    # The collision shapes follow the reduced kinematics.
    assert reduced.collision_model.ngeoms == panda.collision_model.ngeoms
    assert all(go.parentJoint < red.njoints for go in reduced.collision_model.geometryObjects)


def test_project_robots_load_by_name_and_by_path() -> None:
    for path in sorted(ROBOTS.glob("*.urdf")):
        by_name = load_robot(path.stem)
        by_path = load_robot(str(path))
        by_relative = load_robot(path.name, base_dir=path.parent)  # a path relative to a config's folder
        for robot in (by_path, by_relative):
            assert robot.urdf_path == by_name.urdf_path == path.resolve()
            assert robot.model.nq == by_name.model.nq == 2
    assert {"planar_2link", "double_pendulum", "erd:ur5", "erd:panda"} <= set(available_robots())


def test_robot_path_environment_adds_folders(tmp_path: Path, monkeypatch) -> None:
    shutil.copy(ROBOTS / "planar_2link.urdf", tmp_path / "my_arm.urdf")
    monkeypatch.setenv(ROBOT_PATH_ENV, str(tmp_path))
    assert "my_arm" in available_robots()
    assert load_robot("my_arm").model.nq == 2


def test_cli_lists_robots(capsys) -> None:
    assert cli.main(["robots"]) == 0
    names = capsys.readouterr().out.split()
    assert {"planar_2link", "double_pendulum", "erd:ur5", "erd:panda"} <= set(names)


# --------------------------------------------------------------------------- unknown names
def _raises_listing(fn, wanted: str, listed: list[str]) -> str:
    with pytest.raises(RobotError) as err:
        fn()
    msg = str(err.value)
    assert repr(wanted) in msg, msg
    assert "available" in msg
    for name in listed:
        assert name in msg, (name, msg)
    return msg


def test_unknown_robot_lists_the_available_ones() -> None:
    _raises_listing(lambda: load_robot("robby"), "robby", ["planar_2link", "double_pendulum", "erd:ur5", "erd:panda"])


def test_unknown_erd_robot_lists_the_erd_ones() -> None:
    _raises_listing(lambda: load_robot("erd:robby"), "robby", ["erd:ur5", "erd:panda"])


def test_unknown_locked_joint_lists_the_joints() -> None:
    _raises_listing(lambda: load_robot("erd:panda", locked_joints={"panda_joint9": 0.0}), "panda_joint9", ["panda_joint1", "panda_finger_joint2"])


def test_unknown_frame_joint_and_link_list_the_names() -> None:
    robot = load_robot("planar_2link")
    _raises_listing(lambda: robot.frame_id("hand"), "hand", ["tip", "joint2", "link1"])
    _raises_listing(lambda: robot.joint_id("elbow"), "elbow", ["joint1", "joint2"])
    _raises_listing(lambda: robot.body_frame_of_link("link3"), "link3", ["link1", "link2", "tip"])
    assert robot.frame_id("tip") == robot.model.getFrameId("tip")
    assert robot.joint_id("joint2") == 2


def test_missing_urdf_path_is_a_robot_error(tmp_path: Path) -> None:
    with pytest.raises(RobotError, match="not found"):
        load_robot(str(tmp_path / "nothere.urdf"))


# --------------------------------------------------------------------------- checks on load
def test_erd_robots_go_through_the_same_checks(tmp_path: Path, monkeypatch) -> None:
    """A copy of UR5's URDF: its meshes are found only in the share folder; a broken mass is named."""
    text = erd_robots()["ur5"].read_text()
    copy = tmp_path / "ur5_copy.urdf"
    copy.write_text(text)
    with pytest.raises(RobotError) as err:
        load_robot(str(copy))  # package folder: tmp_path, where package://example-robot-data/... is not
    assert "collision mesh 'package://example-robot-data/robots/ur_description/meshes/ur5/collision/base.stl' of link 'base_link'" in str(err.value)
    monkeypatch.setenv("ROS_PACKAGE_PATH", str(erd_share_dir()))  # where Pinocchio looks too
    assert load_robot(str(copy)).model.nq == 6
    copy.write_text(text.replace('<mass value="2.275"/>', '<mass value="-2.275"/>'))
    with pytest.raises(RobotError, match="link 'forearm_link' in .*ur5_copy.urdf: mass -2.275 kg is negative"):
        load_robot(str(copy))
