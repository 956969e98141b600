"""Names that resolve (issue 23, item 1): every frame, link and joint key of a config goes through one rule.

Every joint, link and frame name of every fixed-base arm of example-robot-data (found from
the URDFs: a serial chain of at least 3 moving joints, at most 2 joints off it) is put through
each key that takes a name, and the answer is checked against Pinocchio's own lookups
(``getFrameId(name, type)``, ``getJointId``) and forward kinematics, never against what
chaosplan prints. A few whole ``chaosplan check`` runs go through ``cli.main``.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import yaml

from chaosplan import cli
from chaosplan.config import parse_config
from chaosplan.dynamics import CasadiDynamics
from chaosplan.errors import ChaosplanError, ConfigError, RobotError
from chaosplan.robot import FRAME_TYPES, _lock_joints, erd_robots, frame_key, load_robot, resolve_frame, resolve_joint, resolve_link
from chaosplan.scenario import _check_against_robot, _hybrid_split, _resolve_names
from chaosplan.uncertainty import UncertainInertia, parameter_from_dict, payload_from_dict

MOVABLE = ("revolute", "continuous", "prismatic")

#: The frame keys and the link and joint keys of a config, by key path (one index / name each).
FRAME_KEYS = ("robot.payloads[0].frame", "uncertainty.parameters[0].frame", "constraints.half_spaces[0].frames[0]", "terminal.frame")
LINK_KEYS = ("uncertainty.parameters[0].link",)
JOINT_KEYS = ("hybrid.actuated[0]", "hybrid.unactuated[0]", "hybrid.passive.{name}", "robot.locked_joints.{name}")


def _serial_arm(urdf: Path) -> bool:
    """A fixed-base arm by its URDF: the longest chain of moving (not mimic) joints has >= 3, at most 2 are off it.

    A URDF does not say whether its root is free (Pinocchio adds a free-flyer only on request, and
    chaosplan never does); quadrupeds, humanoids and hands branch into several chains.
    """
    root = ET.parse(urdf).getroot()
    joints = [j for j in root.findall("joint") if j.find("parent") is not None and j.find("child") is not None]
    parent_of = {j.find("child").get("link"): j for j in joints}
    moving = [j for j in joints if j.get("type") in MOVABLE and j.find("mimic") is None]
    chains = []
    for j in moving:
        chain, link = [], j.find("child").get("link")
        while link in parent_of:
            jj = parent_of[link]
            if jj in moving:
                chain.append(jj.get("name"))
            link = jj.find("parent").get("link")
        chains.append(chain)
    if not chains:
        return False
    longest = max(chains, key=len)
    off = [j for j in moving if j.get("name") not in longest]
    return len(longest) >= 3 and len(off) <= 2 and len(moving) <= 9


def _arms() -> list[str]:
    """Every fixed-base arm of example-robot-data, one name per URDF file (the alias where there is one)."""
    seen: dict[Path, str] = {}
    for name, path in erd_robots().items():  # the aliases come first
        if path not in seen and _serial_arm(path):
            seen[path] = name
    return sorted(seen.values())


ARMS = _arms() if erd_robots() else []
pytestmark = pytest.mark.skipif(not ARMS, reason="example-robot-data is not installed")


def test_the_arms_are_found() -> None:
    for name in ("ur3", "ur5", "ur10", "panda", "kinova", "z1", "xarm7", "so100", "so101"):
        assert name in ARMS, f"{name} is not found as a fixed-base arm: {ARMS}"
    for name in ("solo12", "go1", "talos_full_v2", "allegro_left_hand", "anymal"):
        assert name not in ARMS


# --------------------------------------------------------------------------- the oracle
def _expected_frame(model: pin.Model, key: str) -> int | None:
    """The frame the documented rule gives for ``key``, from Pinocchio's typed lookups; None: must be refused."""
    def unique(name: str, ftype: pin.FrameType | None) -> int | None:
        n = sum(f.name == name and (ftype is None or f.type == ftype) for f in model.frames)
        if n != 1:
            return None
        return model.getFrameId(name, ftype) if ftype is not None else model.getFrameId(name)

    if model.existFrame(key):
        fid = unique(key, None)
        return fid if fid is not None else unique(key, pin.FrameType.BODY)
    prefix, _, rest = key.partition(":")
    if rest and prefix in FRAME_TYPES:
        return unique(rest, FRAME_TYPES[prefix])
    return None


def _keys(model: pin.Model) -> list[str]:
    """Every frame and joint name, every ``TYPE:NAME`` of them, and names that are not there."""
    names = sorted({f.name for f in model.frames} | {str(n) for n in model.names})
    typed = [f"{t}:{n}" for n in names for t in FRAME_TYPES]
    return names + typed + ["", "no_such_frame", "body:no_such_link", "tool:x", names[-1] + "_", names[0].upper()]


def _assert_refused(exc: BaseException, path: str, key: str, candidates: list[str]) -> None:
    """One line: the key path, the name as written, and some of the names that do exist."""
    msg = str(exc)
    assert "\n" not in msg
    assert isinstance(exc, ConfigError) and exc.path == path, (type(exc), msg)
    assert msg.startswith(f"{path}: ")
    assert repr(key) in msg
    if key:
        rest = msg[len(path):].replace(repr(key), "")
        assert any(c in rest for c in candidates if c), msg


@pytest.fixture(scope="module", params=ARMS)
def arm(request: pytest.FixtureRequest):
    return load_robot(f"erd:{request.param}")


def test_every_frame_key(arm) -> None:
    model = arm.model
    data = model.createData()
    q = pin.randomConfiguration(model, np.maximum(model.lowerPositionLimit, -3), np.minimum(model.upperPositionLimit, 3))
    pin.framesForwardKinematics(model, data, q)
    dyn = CasadiDynamics(model)
    for key in _keys(model):
        expected = _expected_frame(model, key)
        for path in FRAME_KEYS:
            if expected is None:
                with pytest.raises(ConfigError) as info:
                    arm.frame_id(key, path)
                _assert_refused(info.value, path, key, [f.name for f in model.frames])
            else:
                assert arm.frame_id(key, path) == expected
        if expected is None:
            with pytest.raises(RobotError):
                dyn.frame_placement(key)
            continue
        f = model.frames[expected]
        assert key in (f.name, f"{[t for t, v in FRAME_TYPES.items() if v == f.type][0]}:{f.name}")
        assert resolve_frame(model, frame_key(model, expected)) == expected
        if key == f.name and sum(g.name == key for g in model.frames) > 1:
            assert f.type == pin.FrameType.BODY  # a shared name means the link
        if ":" not in key or sum(g.name == f.name for g in model.frames) > 1:  # the CasADi model takes the same frame
            p, R = dyn.frame_placement(key)(q)
            np.testing.assert_allclose(np.asarray(p).ravel(), data.oMf[expected].translation, atol=1e-10)
            np.testing.assert_allclose(np.asarray(R), data.oMf[expected].rotation, atol=1e-10)


def test_every_link_key(arm) -> None:
    model = arm.model
    for key in _keys(model):
        name = key[len("body:"):] if key.startswith("body:") and not model.existFrame(key) else key
        ok = model.existFrame(name, pin.FrameType.BODY) and ":" not in key.replace("body:", "", 1)
        for path in LINK_KEYS:
            if ok:
                fid = resolve_link(model, key, path)
                assert fid == model.getFrameId(name, pin.FrameType.BODY)
            else:
                with pytest.raises(ConfigError) as info:
                    resolve_link(model, key, path)
                _assert_refused(info.value, path, key, [f.name for f in model.frames if f.type == pin.FrameType.BODY])


def test_every_joint_key(arm) -> None:
    model = arm.model
    joints = [str(n) for n in list(model.names)[1:]]
    for key in _keys(model):
        for template in JOINT_KEYS[:3]:
            path = template.format(name=key)
            if model.existJointName(key) and key != "universe":
                assert resolve_joint(model, key, path) == model.getJointId(key)
            else:
                with pytest.raises(ConfigError) as info:
                    resolve_joint(model, key, path)
                _assert_refused(info.value, path, key, joints)


def test_every_locked_joint(arm) -> None:
    """robot.locked_joints: each joint locked alone gives the model Pinocchio's kinematics give, every frame kept."""
    model, collision = arm.model, arm.collision_model
    rng = np.random.default_rng(0)
    for jid in range(1, model.njoints):
        name = str(model.names[jid])
        jm = model.joints[jid]
        lo, hi = model.lowerPositionLimit[jm.idx_q], model.upperPositionLimit[jm.idx_q]
        value = float(np.clip(0.3, lo, hi)) if np.isfinite(lo) and np.isfinite(hi) else 0.3
        reduced, reduced_collision = _lock_joints(model, collision, {name: value}, arm.name)
        assert reduced.nq == model.nq - 1 and name not in list(reduced.names)
        assert len(reduced_collision.geometryObjects) == len(collision.geometryObjects)
        q_red = rng.uniform(np.maximum(reduced.lowerPositionLimit, -2), np.minimum(reduced.upperPositionLimit, 2))
        q = np.insert(q_red, jm.idx_q, value)
        d, dr = model.createData(), reduced.createData()
        pin.framesForwardKinematics(model, d, q)
        pin.framesForwardKinematics(reduced, dr, q_red)
        locked_type = {pin.FrameType.JOINT: pin.FrameType.FIXED_JOINT}
        for i, f in enumerate(model.frames):
            t = locked_type.get(f.type, f.type) if f.name == name else f.type
            j = reduced.getFrameId(f.name, t)
            assert j < reduced.nframes, (f.name, t)
            np.testing.assert_allclose(dr.oMf[j].homogeneous, d.oMf[i].homogeneous, atol=1e-10)
        for bad in (name + "_", "", "body:" + name):
            with pytest.raises(ConfigError) as info:
                _lock_joints(model, collision, {bad: 0.0}, arm.name)
            _assert_refused(info.value, f"robot.locked_joints.{bad}", bad, [str(n) for n in list(model.names)[1:]])


# --------------------------------------------------------------------------- the scenario's own functions
def _config(robot: str, nv: int, frame: str, **extra) -> dict:
    return {
        "name": "names", "robot": {"urdf": robot, "payloads": [{"frame": frame, "mass": 0.5}]}, "mode": "deterministic",
        "formulation": "forward",
        "task": {"q0": [0.0] * nv, "qf": [0.1] * nv, "t_f": 1.0},
        "objective": {"terms": {"effort": 1.0}},
        "constraints": {"half_spaces": [{"frames": [frame], "normal": [0, 0, 1], "offset": 0.0}]},
        "terminal": {"error": "frame", "frame": frame, "hard_mean": "error"},
        **extra,
    }


@pytest.mark.parametrize("name", ["z1", "so100", "panda", "ur5"])
def test_scenario_resolves_every_frame_key_the_same(name: str) -> None:
    """_resolve_names and _check_against_robot (what build_scenario calls) take each frame name as the rule says."""
    robot = load_robot(f"erd:{name}")
    model = robot.model
    for key in _keys(model)[::3]:
        expected = _expected_frame(model, key)
        cfg = parse_config(_config(f"erd:{name}", model.nv, key or "x"))
        payloads = [payload_from_dict(p, f"robot.payloads[{i}]") for i, p in enumerate(cfg.robot.payloads)]
        if expected is None:
            with pytest.raises(ConfigError) as info:
                _resolve_names(cfg, robot, payloads, [])
            assert info.value.path == "robot.payloads[0].frame"
            with pytest.raises(ConfigError) as info:
                _check_against_robot(cfg, robot)
            assert info.value.path == "constraints.half_spaces[0].frames[0]"
            continue
        _check_against_robot(cfg, robot)
        if model.frames[expected].parentJoint == 0:  # fixed to the world: no joint carries a payload there
            with pytest.raises(ConfigError, match="fixed to the world") as info:
                _resolve_names(cfg, robot, payloads, [])
            assert info.value.path == "robot.payloads[0].frame"
            continue
        _resolve_names(cfg, robot, payloads, [])
        # the payload's 0.5 kg lands on the body of the frame the rule chose, at its placement
        ui = UncertainInertia(model, [], payloads)
        f = model.frames[expected]
        added = ui.body_inertias([])[f.parentJoint - 1] - model.inertias[f.parentJoint]
        assert added.mass == pytest.approx(0.5)
        np.testing.assert_allclose(added.lever, f.placement.translation, atol=1e-12)


def test_payload_com_follows_its_payload_by_frame_not_spelling() -> None:
    """A payload_com at ``body:gripperStator`` moves the payload declared at ``gripperStator``: the same frame."""
    robot = load_robot("erd:z1")
    payload = payload_from_dict({"frame": "gripperStator", "mass": 1.0}, "robot.payloads[0]")
    shift = parameter_from_dict({"name": "c", "kind": "payload_com", "frame": "body:gripperStator", "axis": "z",
                                 "distribution": {"type": "uniform", "low": 0.0, "high": 0.1}}, "uncertainty.parameters[0]")
    ui = UncertainInertia(robot.model, [shift], [payload])
    fid = robot.model.getFrameId("gripperStator", pin.FrameType.BODY)
    f = robot.model.frames[fid]
    a, b = ui.body_inertias([0.0])[f.parentJoint - 1], ui.body_inertias([0.1])[f.parentJoint - 1]
    # the 1 kg payload's COM moved 0.1 m along the frame's z: the body's first moment moves by 0.1 kg m along it
    np.testing.assert_allclose(b.mass * b.lever - a.mass * a.lever, 0.1 * f.placement.rotation[:, 2], atol=1e-12)


def test_hybrid_keys_are_joint_keys() -> None:
    robot = load_robot("erd:so100")  # 'gripper' is a joint and a link: a joint key means the joint
    names = list(robot.joint_names)
    hybrid_config = {**_config("erd:so100", 6, "gripper"), "formulation": "hybrid", "constraints": {}}  # a hybrid plan takes no half-space
    cfg = parse_config({**hybrid_config, "hybrid": {"unactuated": ["gripper"], "passive": {"gripper": {"damping": 0.1}}}})
    split = _hybrid_split(cfg, names, robot)
    assert split is not None and split.unactuated_names == ["gripper"]
    for hybrid, path in (({"unactuated": ["jaw"]}, "hybrid.unactuated[0]"), ({"actuated": ["wrist"]}, "hybrid.actuated[0]"),
                         ({"unactuated": ["gripper"], "passive": {"jaw": {"damping": 0.1}}}, "hybrid.passive.jaw")):
        cfg = parse_config({**hybrid_config, "hybrid": hybrid})
        with pytest.raises(ConfigError) as info:
            _hybrid_split(cfg, names, robot)
        assert info.value.path == path and "shoulder_pan" in str(info.value)


def test_ambiguous_frames_name_the_candidates() -> None:
    """Two frames of a name, none a body: refused with the TYPE:NAME that tell them apart; two of one type: rename."""
    model = pin.buildSampleModelManipulator()
    j = model.njoints - 1
    model.addFrame(pin.Frame("tcp", j, pin.SE3.Identity(), pin.FrameType.OP_FRAME))
    model.addFrame(pin.Frame("tcp", j, pin.SE3(np.eye(3), np.array([0, 0, 0.1])), pin.FrameType.FIXED_JOINT))
    model.addFrame(pin.Frame("cam", j, pin.SE3.Identity(), pin.FrameType.SENSOR))
    model.frames[model.addFrame(pin.Frame("cam2", j, pin.SE3.Identity(), pin.FrameType.SENSOR))].name = "cam"  # addFrame refuses a twin
    with pytest.raises(ConfigError) as info:
        resolve_frame(model, "tcp", "robot.payloads[0].frame")
    assert str(info.value) == ("robot.payloads[0].frame: 'tcp' names 2 frames (op_frame, fixed_joint): "
                               "write op_frame:tcp or fixed_joint:tcp")
    assert model.frames[resolve_frame(model, "op_frame:tcp")].type == pin.FrameType.OP_FRAME
    assert model.frames[resolve_frame(model, "fixed_joint:tcp")].type == pin.FrameType.FIXED_JOINT
    assert frame_key(model, resolve_frame(model, "op_frame:tcp")) == "op_frame:tcp"
    for key in ("cam", "sensor:cam"):
        with pytest.raises(ConfigError, match="rename one in the URDF"):
            resolve_frame(model, key, "terminal.frame")
    # an exact name holding ':' wins over TYPE:NAME
    model.addFrame(pin.Frame("body:tcp", j, pin.SE3.Identity(), pin.FrameType.OP_FRAME))
    assert model.frames[resolve_frame(model, "body:tcp")].name == "body:tcp"
    dyn = CasadiDynamics(model)
    data = model.createData()
    q = pin.randomConfiguration(model)
    pin.framesForwardKinematics(model, data, q)
    fid = resolve_frame(model, "fixed_joint:tcp")
    np.testing.assert_allclose(np.asarray(dyn.frame_placement("fixed_joint:tcp")(q)[0]).ravel(), data.oMf[fid].translation, atol=1e-12)
    with pytest.raises(RobotError, match="write op_frame:tcp or fixed_joint:tcp"):
        dyn.frame_placement("tcp")


# --------------------------------------------------------------------------- whole runs of chaosplan check
def _write(tmp_path: Path, name: str, cfg: dict) -> str:
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(cfg))
    return str(path)


def _inverse(robot: str, q0: list[float], qf: list[float], frame: str, **robot_keys) -> dict:
    return {
        "name": "names", "robot": {"urdf": robot, "payloads": [{"frame": frame, "mass": 0.3}], **robot_keys},
        "mode": "uncertain",
        "uncertainty": {"parameters": [{"name": "m", "kind": "payload", "frame": frame,
                                        "distribution": {"type": "uniform", "mean": 0.5, "std": 0.1}}]},
        "task": {"q0": q0, "qf": qf, "t_f": {"free": True, "initial": 2.0, "lower": 0.3, "upper": 5.0}},
        "trajectory": {"n_ctrl": 8, "n_nodes": 21},
        "objective": {"terms": {"time": 1.0}},
        "constraints": {"half_spaces": [{"frames": [frame], "normal": [0, 0, 1], "offset": 0.02}]},
    }


Z1 = ([0.0, 0.5, -0.5, 0.0, 0.0, 0.0, 0.0], [0.8, 0.9, -0.9, 0.3, 0.2, 0.1, 0.0])
SO100 = ([0.0, 0.5, -0.5, 0.0, 0.0], [0.8, 0.9, -0.9, 0.3, 0.2])


def test_z1_and_so100_configs_pass_check(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    """The issue's two tracebacks: z1's payload and half-space at gripperStator, so100 with its gripper locked."""
    z1 = _write(tmp_path, "z1", _inverse("erd:z1", *Z1, "gripperStator"))
    so100 = _write(tmp_path, "so100", _inverse("erd:so100", *SO100, "gripper", locked_joints={"gripper": 0.0}))
    assert cli.main(["check", z1, so100]) == 0, capsys.readouterr().err
    out = capsys.readouterr().out
    assert "erd:z1 with 7 joints" in out and "erd:so100 with 5 joints" in out


@pytest.mark.parametrize("where, key, path", [
    ("payload", "op_frame:gripperStator", "robot.payloads[0].frame"),
    ("parameter", "gripperstator", "uncertainty.parameters[0].frame"),
    ("half_space", "joint:gripperStator", "constraints.half_spaces[0].frames[0]"),
    ("locked", "gripperStator", "robot.locked_joints.gripperStator"),
    ("name_list", ["m"], "uncertainty.parameters[0].name"),
    ("axis_mapping", [{"x": 1}, 0, 0], "uncertainty.parameters[1].axis"),
])
def test_bad_names_exit_2_with_one_line(tmp_path: Path, capsys: pytest.CaptureFixture, where: str, key, path: str) -> None:
    cfg = _inverse("erd:z1", *Z1, "gripperStator")
    if where == "payload":
        cfg["robot"]["payloads"][0]["frame"] = key
    elif where == "parameter":
        cfg["uncertainty"]["parameters"][0]["frame"] = key
    elif where == "half_space":
        cfg["constraints"]["half_spaces"][0]["frames"][0] = key
    elif where == "locked":
        cfg["robot"]["locked_joints"] = {key: 0.0}
    elif where == "name_list":
        cfg["uncertainty"]["parameters"][0]["name"] = key
    else:
        cfg["uncertainty"]["parameters"].append({"name": "c", "kind": "payload_com", "frame": "gripperStator", "axis": key,
                                                 "distribution": {"type": "uniform", "low": 0.0, "high": 0.01}})
    assert cli.main(["check", _write(tmp_path, where, cfg)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith(f"chaosplan: error: {path}: "), err
    assert "Traceback" not in err


def test_errors_without_a_key_path_are_robot_errors() -> None:
    robot = load_robot("erd:z1")
    with pytest.raises(RobotError, match="op_frame frame 'gripperStator' not found|no op_frame frame"):
        robot.frame_id("op_frame:gripperStator")
    with pytest.raises(ChaosplanError):
        UncertainInertia(robot.model, [], [payload_from_dict({"frame": "nope", "mass": 1.0}, "p")])
