"""``chaosplan inspect``, ``chaosplan robots --arms``, the suggested end-effector frame and the robot-data warnings.

The inspect report is checked against Pinocchio's own model built here from the URDF
(not against what the report printed); the gravity need against closed forms; the
warnings on small synthetic URDFs written by the tests and on real example-robot-data arms.
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import yaml

from chaosplan import cli
from chaosplan.inspection import (
    EFFORT_FAR_ABOVE,
    classify_robot,
    gravity_need,
    inspect_robot,
    list_robots,
    parse_locked_joints,
    robot_warnings,
)
from chaosplan.errors import ConfigError
from chaosplan.robot import erd_robots, load_robot, resolve_frame, suggested_end_effector_frame

REPO = Path(__file__).resolve().parents[1]

ARMS_NOT_BUNDLED = ["erd:ur10", "erd:kinova", "erd:z1", "erd:xarm7", "erd:so100"]


def _chain_urdf(path: Path, efforts: list[float], masses: list[float], length: float = 0.5, velocity: str = "2",
                collision: bool = True, vertical_first: bool = False) -> Path:
    """A serial arm of len(efforts) revolute joints about y (horizontal: gravity loads them), rods along x.

    Each link is a point-like mass ``masses[i]`` at its far end, ``length`` from its joint;
    the limits are +/- pi so the arm can lie horizontal. ``velocity=""`` leaves the attribute out.
    """
    links = ['<link name="base"/>']
    joints = []
    for i, (e, m) in enumerate(zip(efforts, masses)):
        coll = (f'<collision><origin xyz="{length / 2} 0 0"/><geometry><box size="{length} 0.05 0.05"/></geometry></collision>'
                if collision else "")
        links.append(f'<link name="link{i + 1}"><inertial><origin xyz="{length} 0 0"/><mass value="{m}"/>'
                     f'<inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/></inertial>{coll}</link>')
        parent = "base" if i == 0 else f"link{i}"
        xyz = "0 0 0" if i == 0 else f"{length} 0 0"
        axis = "0 0 1" if (vertical_first and i == 0) else "0 1 0"
        vel = f' velocity="{velocity}"' if velocity else ""
        joints.append(f'<joint name="j{i + 1}" type="revolute"><parent link="{parent}"/><child link="link{i + 1}"/>'
                      f'<origin xyz="{xyz}"/><axis xyz="{axis}"/><limit lower="-3.14159" upper="3.14159" effort="{e}"{vel}/></joint>')
    links.append(f'<link name="tool0"/>')
    joints.append(f'<joint name="tool_joint" type="fixed"><parent link="link{len(efforts)}"/><child link="tool0"/>'
                  f'<origin xyz="{length} 0 0"/></joint>')
    path.write_text(f'<?xml version="1.0"?>\n<robot name="chain">{"".join(links)}{"".join(joints)}</robot>\n')
    return path


# --------------------------------------------------------------------------- #
# The report against Pinocchio's model
# --------------------------------------------------------------------------- #


@pytest.mark.parametrize("name", ["erd:ur5", "erd:panda", "erd:ur10", "erd:kinova"])
def test_inspect_json_agrees_with_pinocchio(name: str, capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["inspect", name, "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    urdf = Path(rep["urdf"])
    model = pin.buildModelFromUrdf(str(urdf))  # continuous joints: (cos, sin), one velocity each
    names = [str(n) for n in list(model.names)[1:]]
    assert [j["name"] for j in rep["joints"]] == names
    assert rep["dof"] == model.nv
    for row, jid in zip(rep["joints"], range(1, model.njoints)):
        jm = model.joints[jid]
        assert row["effort"] == pytest.approx(model.effortLimit[jm.idx_v])
        assert row["velocity"] == pytest.approx(model.velocityLimit[jm.idx_v])
        if jm.nq == 1:
            assert row["lower"] == pytest.approx(model.lowerPositionLimit[jm.idx_q])
            assert row["upper"] == pytest.approx(model.upperPositionLimit[jm.idx_q])
            assert not row["continuous"]
        else:  # a continuous joint: unbounded, reported so
            assert row["continuous"] and row["lower"] is None and row["upper"] is None
    import xml.etree.ElementTree as ET

    masses = [float(m.get("value")) for m in ET.parse(urdf).getroot().findall("link/inertial/mass")]
    assert rep["total_mass"] == pytest.approx(sum(masses))  # every link of the URDF
    assert rep["moving_mass"] == pytest.approx(sum(model.inertias[j].mass for j in range(1, model.njoints)))
    types = {pin.FrameType.BODY: "body", pin.FrameType.JOINT: "joint", pin.FrameType.FIXED_JOINT: "fixed_joint",
             pin.FrameType.OP_FRAME: "op_frame", pin.FrameType.SENSOR: "sensor"}
    assert [(f["name"], f["type"]) for f in rep["frames"]] == [(f.name, types[f.type]) for f in model.frames]
    all_names = [f.name for f in model.frames]
    assert [f["shared"] for f in rep["frames"]] == [all_names.count(f.name) > 1 for f in model.frames]
    from chaosplan.robot import erd_share_dir

    geom = pin.buildGeomFromUrdf(model, str(urdf), pin.COLLISION, package_dirs=[str(erd_share_dir())])
    with_geom = {model.frames[g.parentFrame].name for g in geom.geometryObjects}
    bodies = [f.name for f in model.frames if f.type == pin.FrameType.BODY]
    assert [x["name"] for x in rep["links"]["with_collision"]] == [b for b in bodies if b in with_geom]
    assert rep["links"]["without_collision"] == [b for b in bodies if b not in with_geom]
    assert sum(x["shapes"] for x in rep["links"]["with_collision"]) == len(geom.geometryObjects)
    assert rep["fixed_base_arm"] is True
    assert rep["suggested_end_effector_frame"] in bodies


def test_inspect_self_collision_pairs_follow_the_srdf() -> None:
    rep = inspect_robot("erd:panda", {"panda_finger_joint1": 0.0, "panda_finger_joint2": 0.0})
    sc = rep["self_collision"]
    assert sc["rule"] == "srdf" and sc["srdf"].endswith(".srdf")
    # the SRDF's disabled pairs are gone: adjacent links never appear together
    pairs = {tuple(sorted((a.rsplit("_", 1)[0], b.rsplit("_", 1)[0]))) for a, b in sc["pairs"]}
    assert ("panda_link0", "panda_link1") not in pairs and ("panda_link6", "panda_link7") not in pairs
    assert 0 < len(sc["pairs"]) < sc["n_candidates"]
    locked = [j for j in rep["joints"] if j["locked"]]
    assert [j["name"] for j in locked] == ["panda_finger_joint1", "panda_finger_joint2"]
    assert locked[1]["mimic"]["joint"] == "panda_finger_joint1" and rep["dof"] == 7


def test_inspect_text_report_and_bad_input(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["inspect", "erd:z1"]) == 0
    out = capsys.readouterr().out
    assert "joints in planning order" in out and "jointGripper" in out
    assert "* gripperStator" in out  # a name a link and a fixed joint share is marked
    assert "suggested end-effector frame: gripperStator" in out
    assert cli.main(["inspect", "erd:no_such_arm"]) == 2
    assert cli.main(["inspect", "erd:panda", "--locked-joints", "panda_finger_joint1=inf"]) == 2
    err = capsys.readouterr().err
    assert "chaosplan: error: --locked-joints:" in err and "Traceback" not in err
    with pytest.raises(ConfigError):
        parse_locked_joints("a=1,b")
    assert parse_locked_joints("a=1, b=-0.5") == {"a": 1.0, "b": -0.5}


# --------------------------------------------------------------------------- #
# The suggested end-effector frame and the arms
# --------------------------------------------------------------------------- #


@pytest.mark.parametrize("name, locked, expected", [
    ("erd:ur5", None, "tool0"), ("erd:ur10", None, "tool0"), ("erd:panda", None, "panda_hand_tcp"),
    ("erd:panda", {"panda_finger_joint1": 0.0, "panda_finger_joint2": 0.0}, "panda_hand_tcp"),
    ("erd:kinova", None, "j2s6s200_end_effector"), ("erd:xarm7", None, "link_eef"),
    ("erd:z1", None, "gripperStator"), ("erd:so100", None, "gripper"), ("planar_2link", None, "tip"),
])
def test_suggested_end_effector_frame(name: str, locked: dict | None, expected: str) -> None:
    assert suggested_end_effector_frame(load_robot(name, locked_joints=locked).model) == expected


def test_every_arm_gets_a_body_frame_at_the_end_of_its_arm() -> None:
    """On every fixed-base arm: the frame is the one link (BODY) frame its key resolves to (a link wins a
    shared name), not a finger's, a jaw's or a camera's, and on a joint at least 3 joints from the root."""
    arms = [c for c in (classify_robot(f"erd:{n}") for n in erd_robots()) if c.arm]
    assert len(arms) >= 10
    for c in arms:
        model = load_robot(c.name).model
        ee = c.end_effector
        name = ee.split(":", 1)[1] if ee.startswith("body:") else ee
        bodies = [f for f in model.frames if f.name == name and f.type == pin.FrameType.BODY]
        assert len(bodies) == 1, c.name
        assert model.frames[resolve_frame(model, ee)].type == pin.FrameType.BODY, c.name
        if c.name != "erd:finger_edu":  # a finger robot: every link of it is a finger's
            assert not any(w in name.lower() for w in ("finger", "jaw", "camera")), c.name
        # the frame's joint has at least 3 joints between it and the root: it is at the end of the arm
        depth, j = 0, bodies[0].parentJoint
        while j > 0:
            depth, j = depth + 1, model.parents[j]
        assert depth >= 3, c.name


def test_robots_arms_lists_arms_only_and_fast(capsys: pytest.CaptureFixture[str]) -> None:
    t0 = time.perf_counter()
    assert cli.main(["robots", "--arms"]) == 0
    elapsed = time.perf_counter() - t0
    out = capsys.readouterr().out
    names = {line.split()[0] for line in out.splitlines()}
    assert {"erd:ur5", "erd:panda", "erd:ur10", "erd:kinova", "erd:z1", "erd:xarm7", "erd:so100"} <= names
    for not_arm in ("erd:a1", "erd:solo12", "erd:allegro_right_hand", "erd:talos_reduced", "erd:baxter", "erd:tiago",
                    "erd:double_pendulum", "erd:anymal-kinova", "erd:alex_nub_hands", "planar_2link"):
        assert not_arm not in names
    assert "erd:ur10                         arm, 6 DOF, end effector tool0; the file of erd:ur10_robot" in out
    # The gripper's joints are counted and named: locking them leaves the arm's own DOF (Pinocchio's reduced model)
    for arm, arm_dof in (("erd:z1", 6), ("erd:panda", 7), ("erd:so101", 5)):
        line = next(x for x in out.splitlines() if x.startswith(arm + " "))
        joints = line.split("gripper: ", 1)[1].split(")", 1)[0].split(", ")
        full = load_robot(arm).model
        assert f"{full.nv} DOF ({arm_dof} arm + {len(joints)} gripper: " in line
        assert load_robot(arm, locked_joints={j: 0.0 for j in joints}).model.nv == arm_dof
    assert elapsed < 15.0  # a URDF parse per robot, no meshes
    assert cli.main(["robots"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert "planar_2link" in lines and "erd:a1" in lines  # every name still listed, arms marked
    assert any(line.startswith("erd:ur5 ") and "arm, 6 DOF" in line for line in lines)


def test_classify_synthetic(tmp_path: Path) -> None:
    two = _chain_urdf(tmp_path / "two.urdf", [10, 10], [1, 1])
    three = _chain_urdf(tmp_path / "three.urdf", [10, 10, 10], [1, 1, 1])
    assert not classify_robot(str(two)).arm
    c = classify_robot(str(three))
    assert c.arm and c.dof == 3 and c.end_effector == "tool0"


# --------------------------------------------------------------------------- #
# Warnings
# --------------------------------------------------------------------------- #


def test_gravity_need_closed_form(tmp_path: Path) -> None:
    """A horizontal two-link arm of point masses: the worst static torques are g (m1 l + m2 2l) and g m2 l."""
    urdf = _chain_urdf(tmp_path / "two.urdf", [100, 100], [2.0, 1.0], length=0.5)
    model = load_robot(str(urdf)).model
    need = gravity_need(model, samples=4000, seed=1)
    g = 9.81
    assert need[0] == pytest.approx(g * (2.0 * 0.5 + 1.0 * 1.0), rel=2e-3)
    assert need[1] == pytest.approx(g * 1.0 * 0.5, rel=2e-3)
    assert np.all(need <= np.array([g * 2.0, g * 0.5]) + 1e-9)  # never above the horizontal arm's


def test_warnings_on_synthetic_urdfs(tmp_path: Path) -> None:
    # every joint the same effort: copied; and far above what 0.02 kg links need (35 vs g 0.02 (0.5 + 1 + 1.5) = 0.59 N m)
    copied = load_robot(str(_chain_urdf(tmp_path / "copied.urdf", [35, 35, 35], [0.02, 0.02, 0.02])))
    w = robot_warnings(copied)
    assert any("same effort limit, 35 N m" in x for x in w)
    assert any("far above" in x and "j1" in x for x in w)
    # plausible data: no warning (efforts 2-5x the static need, varied)
    need = gravity_need(load_robot(str(_chain_urdf(tmp_path / "probe.urdf", [1, 2, 3], [1, 1, 1]))).model)
    ok = load_robot(str(_chain_urdf(tmp_path / "ok.urdf", list(np.round(need * [3, 4, 5] + [0, 0, 1], 3)), [1, 1, 1])))
    assert robot_warnings(ok) == []
    # below the need: the arm cannot hold itself horizontal
    weak = load_robot(str(_chain_urdf(tmp_path / "weak.urdf", [1.0, 2.0, 3.0], [1, 1, 1])))
    assert any("below the static torque" in x and "j1" in x for x in robot_warnings(weak))
    # a payload counts: limits that hold the arm, not the arm and 20 kg at its tool
    model = ok.model
    pi = np.concatenate([model.inertias[j].toDynamicParameters() for j in range(1, model.njoints)])
    heavy = model.copy()
    heavy.inertias[3] = heavy.inertias[3] + pin.Inertia(20.0, np.array([0.5, 0, 0]), np.eye(3) * 1e-6)
    pi_heavy = np.concatenate([heavy.inertias[j].toDynamicParameters() for j in range(1, heavy.njoints)])
    assert robot_warnings(ok, pi) == []
    assert any("and its payloads" in x for x in robot_warnings(ok, pi_heavy, with_payload=True))
    # zero velocity limits (urdfdom refuses a missing one), a link without collision geometry
    novel = load_robot(str(_chain_urdf(tmp_path / "novel.urdf", [40, 20, 9], [1, 1, 1], velocity="0", collision=False)))
    w = robot_warnings(novel, collision_needed=True)
    assert any("velocity limit" in x and "j1" in x for x in w)
    assert any("no collision geometry" in x and "link1" in x for x in w)
    assert not any("collision" in x for x in robot_warnings(novel, collision_needed=False))


def test_far_above_factor_is_the_documented_one(tmp_path: Path) -> None:
    need = gravity_need(load_robot(str(_chain_urdf(tmp_path / "p.urdf", [1, 1, 1], [1, 1, 1]))).model)
    just_below = load_robot(str(_chain_urdf(tmp_path / "a.urdf", list(need * (EFFORT_FAR_ABOVE * 0.95) + [0, 0.01, 0.02]), [1, 1, 1])))
    just_above = load_robot(str(_chain_urdf(tmp_path / "b.urdf", list(need * (EFFORT_FAR_ABOVE * 1.05) + [0, 0.01, 0.02]), [1, 1, 1])))
    assert not any("far above" in x for x in robot_warnings(just_below))
    assert any("far above" in x for x in robot_warnings(just_above))


def test_warnings_on_real_arms() -> None:
    so100 = robot_warnings(load_robot("erd:so100"))
    assert any("same effort limit, 35 N m" in x for x in so100)
    assert any("far above" in x for x in so100)
    assert any("jaw" in x and "no collision geometry" in x for x in so100)
    for name in ("erd:ur5", "erd:ur10", "erd:panda", "erd:kinova", "erd:xarm7"):
        assert robot_warnings(load_robot(name)) == [], name


# --------------------------------------------------------------------------- #
# check / run: the warnings and the omitted payload frame
# --------------------------------------------------------------------------- #


def test_check_prints_warnings_and_where_an_omitted_payload_frame_goes(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cfg = yaml.safe_load((REPO / "configs" / "ur5_pick_place.yaml").read_text())
    cfg["robot"]["urdf"] = "erd:ur10"
    cfg["constraints"]["obstacles"] = []  # UR5's crate: the longer UR10's upper arm starts inside it (preflight)
    for p in cfg["uncertainty"]["parameters"]:
        p.pop("frame")
    cfg["robot"]["payloads"] = [{"mass": 0.5}]
    path = tmp_path / "ur10.yaml"
    path.write_text(yaml.safe_dump(cfg))
    from chaosplan.config import load_config
    from chaosplan.scenario import build_scenario

    scn = build_scenario(*load_config(path))
    assert [p.frame for p in scn.inertia.parameters] == ["tool0", "tool0"]
    assert [p.frame for p in scn.inertia.payloads] == ["tool0"]
    assert cli.main(["check", str(path)]) == 0
    err = capsys.readouterr().err
    assert ("chaosplan: uncertainty.parameters[0]: no frame given: the payload is at tool0, the suggested "
            "end-effector frame (chaosplan inspect erd:ur10)") in err
    assert "chaosplan: robot.payloads[0]: no frame given" in err
    # so100: the copied effort limit is warned about, the exit status unchanged
    cfg["robot"]["urdf"] = "erd:so100"
    cfg["robot"]["payloads"] = []
    cfg["task"]["q0"], cfg["task"]["qf"] = [0.0, 1.0, -1.0, 0.0, 0.0, 0.0], [0.5, 1.5, -1.5, 0.3, 0.0, 0.0]
    cfg["constraints"]["obstacles"] = []
    cfg["constraints"]["half_spaces"] = []
    cfg["constraints"].pop("torque", None)
    cfg["constraints"]["self_collision"] = {"enabled": False}
    for p in cfg["uncertainty"]["parameters"]:
        if p["kind"] == "payload":
            p["distribution"] = {"type": "uniform", "mean": 0.05, "std": 0.01}
    path.write_text(yaml.safe_dump(cfg))
    assert cli.main(["check", str(path)]) == 0
    err = capsys.readouterr().err
    assert "chaosplan: warning: robot erd:so100: every joint has the same effort limit, 35 N m" in err
    assert "no collision geometry" not in err  # no scene and no self-collision use it


def test_a_hybrid_plans_passive_joint_needs_no_effort_limit(tmp_path: Path) -> None:
    robot = load_robot(str(_chain_urdf(tmp_path / "p.urdf", [40, 0, 9], [1, 1, 1])))
    assert any("effort limit" in x and "j2 (0)" in x for x in robot_warnings(robot))
    assert not any("j2 (0)" in x for x in robot_warnings(robot, passive=["j2"]))
