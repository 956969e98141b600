"""Tests of chaosplan.preflight: the ends of a move tested before any NLP is built, and of
the solver-failure report (chaosplan.nlp: the largest violations at IPOPT's last iterate).

Checked by independent means: the distance of a start in collision by Pinocchio's own
``computeDistance`` on a geometry model with the obstacle added here; a goal beyond a
half-space by ``framesForwardKinematics``; the static torques by
``pin.computeGeneralizedGravity`` on a model whose payload is added here by hand, with
the family's mu + sigma in closed form (the gravity torque is affine in the payload
mass). On the UR5 and Panda and on arms no bundled config uses (UR10, Kinova, Z1).
"""

from __future__ import annotations

import copy
import re
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import coal
import numpy as np
import pinocchio as pin
import pytest
import yaml
from conftest import CONFIGS, config_dict

from chaosplan.cli import main
from chaosplan.config import parse_config
from chaosplan.errors import ConfigError
from chaosplan.nlp import ViolationLabels
from chaosplan.robot import load_robot
from chaosplan.run_folder import end_effector_frame
from chaosplan.scenario import build_scenario

ARMS = ["erd:ur5", "erd:panda", "erd:ur10", "erd:kinova", "erd:z1"]


def _arm_config(urdf: str, **constraints: Any) -> tuple[dict[str, Any], Any]:
    """A deterministic time-optimal inverse config for an arm: q0 mid-range, qf moved on the first joints."""
    robot = load_robot(urdf)
    m = robot.model
    lo, hi = np.asarray(m.lowerPositionLimit), np.asarray(m.upperPositionLimit)
    fin = np.isfinite(lo) & np.isfinite(hi) & (hi - lo < 20)
    span = np.where(fin, hi - lo, 10.0)
    q0 = np.where(fin, lo + 0.45 * span, 0.1)
    qf = q0.copy()
    qf[: min(4, m.nv)] += np.minimum(0.3, 0.4 * span[: min(4, m.nv)])
    frame = end_effector_frame(m)
    d = {
        "name": "preflight",
        "robot": {"urdf": urdf},
        "formulation": "inverse",
        "mode": "deterministic",
        "uncertainty": {"parameters": [{"name": "payload_mass", "kind": "payload", "frame": frame,
                                        "distribution": {"type": "uniform", "mean": 1.0, "std": 0.2}}]},
        "gpc": {"order": 1, "rule": "roots"},
        "task": {"q0": q0.tolist(), "qf": qf.tolist(), "t_f": {"free": True, "initial": 2.0, "lower": 0.3, "upper": 5.0}},
        "trajectory": {"degree": 5, "n_ctrl": 8, "n_nodes": 21},
        "objective": {"terms": {"time": 1.0}},
        "constraints": {"alpha": 1.0, **constraints},
    }
    return d, robot


def _refused(d: dict[str, Any]) -> str:
    with pytest.raises(ConfigError) as exc:
        build_scenario(parse_config(d), CONFIGS)
    return str(exc.value)


def _worst_link_distance(robot: Any, q: np.ndarray, centre: np.ndarray, radius: float) -> tuple[str, float]:
    """The link nearest a sphere and its signed distance, by Pinocchio's computeDistance on a copy of the geometry model."""
    gm = robot.collision_model.copy()
    for go in gm.geometryObjects:  # meshes as their convex hulls (coal's own), the only meshes coal gives a depth for
        if isinstance(go.geometry, coal.BVHModelBase):
            go.geometry.buildConvexHull(True, "Qt")
            go.geometry = go.geometry.convex
    sid = gm.addGeometryObject(pin.GeometryObject("sphere_test", 0, pin.SE3(np.eye(3), centre), coal.Sphere(radius)))
    for g in range(gm.ngeoms - 1):
        gm.addCollisionPair(pin.CollisionPair(g, sid))
    gd = gm.createData()
    data = robot.model.createData()
    pin.updateGeometryPlacements(robot.model, data, gm, gd, q)
    best = (None, np.inf)
    for k in range(len(gm.collisionPairs)):
        r = pin.computeDistance(gm, gd, k)
        if r.min_distance < best[1]:
            go = gm.geometryObjects[gm.collisionPairs[k].first]
            best = (robot.model.frames[go.parentFrame].name, float(r.min_distance))
    return best


@pytest.mark.parametrize("urdf", ARMS)
def test_start_in_collision_is_refused_naming_the_link_the_obstacle_and_the_depth(urdf: str) -> None:
    d, robot = _arm_config(urdf, collision={"margin": 0.01})
    m = robot.model
    data = m.createData()
    q0 = np.asarray(d["task"]["q0"])
    pin.forwardKinematics(m, data, q0)
    centre = np.array(data.oMi[m.njoints // 2].translation)  # on a middle joint of the chain: inside its links
    d["constraints"]["obstacles"] = [{"name": "sphere", "shape": "sphere", "radius": 0.05, "position": centre.tolist()}]
    msg = _refused(d)
    link, dist = _worst_link_distance(robot, q0, centre, 0.05)
    assert dist < 0
    assert msg.startswith("task.q0: link ") and "obstacle sphere (collision margin 10 mm): the start is in collision" in msg, msg
    depth = float(re.search(r"is ([0-9.]+) mm inside", msg).group(1))
    assert depth == pytest.approx(-1e3 * dist, abs=0.06), (msg, link, dist)
    assert f"link {link} " in msg, (msg, link)


@pytest.mark.parametrize("urdf", ARMS)
def test_goal_beyond_a_half_space_is_refused_with_the_amount(urdf: str) -> None:
    d, robot = _arm_config(urdf)
    frame = d["uncertainty"]["parameters"][0]["frame"]
    m = robot.model
    data = m.createData()
    pin.framesForwardKinematics(m, data, np.asarray(d["task"]["qf"]))
    z_goal = float(data.oMf[m.getFrameId(frame, pin.FrameType.BODY)].translation[2])
    pin.framesForwardKinematics(m, data, np.asarray(d["task"]["q0"]))
    z_start = float(data.oMf[m.getFrameId(frame, pin.FrameType.BODY)].translation[2])
    mid = 0.5 * (z_start + z_goal)
    if abs(z_start - z_goal) > 0.01:  # a plane between the ends: the start inside, the goal beyond
        end, z = "task.qf", z_goal
        normal, off = ([0, 0, 1], mid) if z_goal < z_start else ([0, 0, -1], -mid)
    else:  # both ends at one height: a floor just above them refuses the start (tested first)
        end, z = "task.q0", z_start
        normal, off = [0, 0, 1], z_start + 0.02
    d["constraints"]["half_spaces"] = [{"frames": [frame], "normal": normal, "offset": off}]
    msg = _refused(d)
    expected = -(np.dot(normal, [0, 0, z]) - off)
    assert msg.startswith(f"{end}: frame {frame} is ") and "beyond constraints.half_spaces[0]" in msg, msg
    assert float(re.search(r"is ([0-9.]+) mm beyond", msg).group(1)) == pytest.approx(1e3 * expected, abs=0.06)


def _gravity_with_payload(robot: Any, frame: str, mass: float, q: np.ndarray) -> np.ndarray:
    """Gravity torques with a point mass at a frame's origin, the payload added here by hand."""
    m = robot.model.copy()
    f = m.frames[m.getFrameId(frame, pin.FrameType.BODY)]
    m.inertias[f.parentJoint] = m.inertias[f.parentJoint] + f.placement.act(pin.Inertia(mass, np.zeros(3), np.zeros((3, 3))))
    return np.array(pin.computeGeneralizedGravity(m, m.createData(), q))


@pytest.mark.parametrize("urdf", ARMS)
@pytest.mark.parametrize("mode", ["deterministic", "uncertain"])
def test_static_torque_beyond_the_bounds_is_refused_against_pinocchio_gravity(urdf: str, mode: str) -> None:
    d, robot = _arm_config(urdf)
    frame = d["uncertainty"]["parameters"][0]["frame"]
    q0 = np.asarray(d["task"]["q0"])
    mean, std = 20.0, 5.0
    d["mode"] = mode
    d["uncertainty"]["parameters"][0]["distribution"] = {"type": "uniform", "mean": mean, "std": std}
    g_mean = _gravity_with_payload(robot, frame, mean, q0)
    g_unit = _gravity_with_payload(robot, frame, mean + 1.0, q0) - g_mean  # affine in the mass: exact sigma
    need = np.abs(g_mean) + (std * np.abs(g_unit) if mode == "uncertain" else 0.0)
    j = int(np.argmax(need))
    bound = 0.5 * float(need[j])
    d["constraints"]["torque"] = {"upper": [max(bound, 1e-3)] * robot.model.nv}
    msg = _refused(d)
    name = robot.joint_names[j]
    assert msg.startswith(f"task.q0: joint {name} needs "), (msg, need)
    got = float(re.search(r"needs (-?[0-9.e+-]+) N m", msg).group(1))
    assert abs(got) == pytest.approx(need[j], rel=1e-3), (msg, need[j])
    assert ("mu +/- 1 sigma over the family" if mode == "uncertain" else "the nominal robot") in msg


def test_every_bundled_config_passes_and_a_feasible_arm_config_builds() -> None:
    for path in sorted(CONFIGS.glob("*.yaml")):
        build_scenario(parse_config(config_dict(path)), CONFIGS)  # no bundled config is refused
    for urdf in ARMS:
        d, _ = _arm_config(urdf)
        build_scenario(parse_config(d), CONFIGS)


def _ur5_in_collision(tmp_path: Path) -> Path:
    d = copy.deepcopy(config_dict(CONFIGS / "ur5_pick_place_deterministic.yaml"))
    robot = load_robot("erd:ur5")
    q0 = np.array([-np.pi / 4, -np.pi / 2, np.pi / 2, -np.pi / 2, -np.pi / 2, 0.0])
    data = robot.model.createData()
    pin.forwardKinematics(robot.model, data, q0)
    centre = data.oMi[robot.model.getJointId("elbow_joint")].translation + np.array([0.0, 0.0, 0.0])
    d["constraints"]["obstacles"].append({"name": "sphere", "shape": "sphere", "radius": 0.08, "position": centre.tolist()})
    path = tmp_path / "ur5_start_in_collision.yaml"
    path.write_text(yaml.safe_dump(d))
    return path


@pytest.mark.parametrize("command", ["check", "run"])
def test_cli_refuses_a_ur5_start_in_collision_quickly_with_one_line(command: str, tmp_path: Path) -> None:
    path = _ur5_in_collision(tmp_path)
    args = [sys.executable, "-m", "chaosplan.cli", command, str(path)] + (["--out", str(tmp_path / "out"), "--quiet"] if command == "run" else [])
    t0 = time.perf_counter()
    proc = subprocess.run(args, capture_output=True, text=True, timeout=60)
    wall = time.perf_counter() - t0
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2, proc.stderr
    assert lines[-1].startswith("chaosplan: error: task.q0: link ") and "inside obstacle sphere" in lines[-1], proc.stderr
    assert "Traceback" not in proc.stderr and wall < 10.0, (wall, proc.stderr)
    assert not (tmp_path / "out").exists()


# --------------------------------------------------------------------------- solver failure report
def test_violation_labels_map_an_element_to_its_node_time_and_joint() -> None:
    labels = ViolationLabels(np.linspace(0.0, 1.0, 5), None, ["a", "b", "c"], ["l1~sphere", "l2~sphere"])
    # (nodes, joints) column-major: element k = row k % 5 (node), column k // 5 (joint)
    assert labels.where("torque_upper", (5, 3), 7, 2.0) == "[b] at node 2 (t = 1 s)"
    # (joints, nodes): row = joint, column = node
    assert labels.where("torque", (3, 5), 7, 2.0) == "[b] at node 2 (t = 1 s)"
    assert labels.where("collision", (2, 5), 9, 4.0) == "[l2~sphere] at node 4 (t = 4 s)"
    assert labels.where("dynamics_midpoint", (3, 4), 5, 1.0) == "[c] in interval 1 (nodes 1-2)"
    assert labels.where("velocity_limits", (34, 1), 3, 1.0) == ""


@pytest.mark.slow
def test_an_infeasible_plan_names_the_largest_violations(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """The planar 2-link in at most 0.4 s under |tau| <= 10 N m: impossible, found only while solving."""
    d = copy.deepcopy(config_dict(CONFIGS / "pick_place_inverse_time_deterministic.yaml"))
    d["task"]["t_f"] = {"free": True, "initial": 0.4, "lower": 0.3, "upper": 0.4}
    d["trajectory"].update(n_nodes=31, n_ctrl=10)
    path = tmp_path / "infeasible.yaml"
    path.write_text(yaml.safe_dump(d))
    rc = main(["run", str(path), "--out", str(tmp_path / "out"), "--quiet", "--no-plots", "--no-html"])
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert rc == 3 and err.startswith("chaosplan: error: IPOPT failed"), err
    m = re.search(r"largest violations at IPOPT's last iterate: (\w+)\[(joint[12])\] at node (\d+) \(t = ([0-9.e+-]+) s\) ([0-9.e+-]+)", err)
    assert m is not None, err
    group, joint, node, t, amount = m.group(1), m.group(2), int(m.group(3)), float(m.group(4)), float(m.group(5))
    assert group.startswith("torque") and 0 <= node < 31 and 0.0 <= t <= 0.4 + 1e-9 and amount > 1e-3, err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("urdf", ["erd:ur10", "erd:xarm7"])
def test_check_says_how_near_the_straight_line_comes_to_each_obstacle(urdf: str, tmp_path: Path,
                                                                      capsys: pytest.CaptureFixture[str]) -> None:
    """A sphere on the line's middle (the end effector there) is passed through, one 0.5 m above the base's
    reach clears it; the distances checked against Pinocchio's computeDistance at the reported point."""
    from chaosplan.preflight import line_clearance

    d, robot = _arm_config(urdf, collision={"margin": 0.01})
    m, data = robot.model, robot.model.createData()
    q0, qf = np.asarray(d["task"]["q0"]), np.asarray(d["task"]["qf"])
    pin.framesForwardKinematics(m, data, 0.5 * (q0 + qf))
    on = np.array(data.oMf[m.getFrameId(end_effector_frame(m), pin.FrameType.BODY)].translation)
    far = np.array([0.0, 0.0, 3.0])
    d["constraints"]["obstacles"] = [{"name": "on_line", "shape": "sphere", "radius": 0.04, "position": on.tolist()},
                                     {"name": "far", "shape": "sphere", "radius": 0.04, "position": far.tolist()}]
    entries = {c["obstacle"]: c for c in line_clearance(build_scenario(parse_config(d), CONFIGS))}
    for name, centre in (("on_line", on), ("far", far)):
        c = entries[name]
        link, dist = _worst_link_distance(robot, q0 + c["s"] * (qf - q0), centre, 0.04)
        assert c["distance"] == pytest.approx(dist, abs=1e-4) and c["link"] == link, (c, link, dist)
    assert entries["on_line"]["distance"] < 0 and entries["far"]["distance"] > 1.0
    path = tmp_path / "c.yaml"
    path.write_text(yaml.safe_dump(d))
    assert main(["check", str(path)]) == 0
    out = capsys.readouterr().out
    assert "obstacle on_line: the joint-space line from task.q0 to task.qf passes " in out and "must go around it" in out
    assert "obstacle far: the joint-space line from task.q0 to task.qf clears it by " in out
