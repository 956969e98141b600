"""``chaosplan init``: the starter config of an arm passes ``check``, and its ends are checked by independent means.

The ends are checked with Pinocchio's own algorithms (joint limits of the URDF model,
``framesForwardKinematics`` for the floor, ``computeDistances`` on the raw collision
meshes for the sphere and self-collision, ``computeGeneralizedGravity`` with the
heaviest payload of the family), not with the starter's own code.
"""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import coal
import numpy as np
import pinocchio as pin
import pytest
import yaml

from chaosplan import cli
from conftest import sphere_clearance
from chaosplan.robot import erd_share_dir, load_robot, resolve_frame

pytestmark = pytest.mark.skipif(erd_share_dir() is None, reason="example-robot-data is not installed")

ARMS = ["erd:panda", "erd:ur10", "erd:kinova", "erd:xarm7", "erd:ur3", "erd:talos_left_arm"]  # talos: an arm that hangs


def _init(robot: str, path: Path, *extra: str) -> int:
    return cli.main(["init", robot, "--out", str(path), *extra])


def _frame(model: pin.Model, name: str) -> int:
    return resolve_frame(model, name)


@pytest.fixture(scope="module")
def written(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    folder = tmp_path_factory.mktemp("init")
    out = {}
    for arm in ARMS:
        path = folder / f"{arm.split(':')[1]}.yaml"
        assert _init(arm, path) == 0
        out[arm] = path
    return out


@pytest.mark.parametrize("arm", ARMS)
def test_starter_passes_check(arm: str, written: dict[str, Path], capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["check", str(written[arm])]) == 0
    assert ": ok (inverse, uncertain" in capsys.readouterr().out


@pytest.mark.parametrize("arm", ARMS)
def test_starter_ends_independently(arm: str, written: dict[str, Path]) -> None:
    cfg = yaml.safe_load(written[arm].read_text())
    locked = cfg["robot"].get("locked_joints", {})
    full = load_robot(arm).model
    for name, value in locked.items():  # locked inside their limits
        j = full.joints[full.getJointId(name)]
        assert full.lowerPositionLimit[j.idx_q] <= value <= full.upperPositionLimit[j.idx_q]
    robot = load_robot(arm, locked_joints=locked)
    model, gm = robot.model, robot.collision_model.copy()
    q0, qf = (np.array(cfg["task"][k], dtype=float) for k in ("q0", "qf"))
    assert q0.shape == qf.shape == (model.nq,)
    assert np.sum(np.abs(qf - q0) >= 0.3) >= 4  # a move of four or more joints
    hs = cfg["constraints"]["half_spaces"][0]
    payload = cfg["uncertainty"]["parameters"][0]
    ee = _frame(model, payload["frame"])
    dist = payload["distribution"]
    heaviest = dist["mean"] + math.sqrt(3.0) * dist["std"]
    sphere = cfg["constraints"]["obstacles"][0]
    gm.addGeometryObject(pin.GeometryObject("sphere", 0, 0, pin.SE3(np.eye(3), np.array(sphere["position"])),
                                            coal.Sphere(sphere["radius"])))
    sid = gm.getGeometryId("sphere")
    for i in range(gm.ngeoms - 1):
        gm.addCollisionPair(pin.CollisionPair(i, sid))
    margin = cfg["constraints"]["collision"]["margin"]
    heavy = model.copy()
    f = heavy.frames[ee]
    heavy.inertias[f.parentJoint] += pin.Inertia(heaviest, f.placement.translation, np.zeros((3, 3)))
    for q in (q0, qf):
        assert np.all(q >= model.lowerPositionLimit) and np.all(q <= model.upperPositionLimit)
        data, gdata = model.createData(), pin.GeometryData(gm)
        pin.framesForwardKinematics(model, data, q)
        for name in hs["frames"]:
            assert data.oMf[_frame(model, name)].translation[2] > hs["offset"]
        pin.computeDistances(model, data, gm, gdata, q)
        assert min(r.min_distance for r in gdata.distanceResults) > margin  # the sphere, the raw meshes
        tau = pin.computeGeneralizedGravity(heavy, heavy.createData(), q)
        assert np.all(np.abs(tau) <= model.effortLimit)  # the heaviest robot of the family holds itself


def test_starter_ends_clear_of_self_collision(written: dict[str, Path]) -> None:
    """The SRDF's pairs (Pinocchio's removeCollisionPairs), on joints not adjacent, apart at both ends (raw meshes)."""
    from chaosplan.robot import find_srdf

    for arm in ("erd:panda", "erd:xarm7", "erd:kinova"):
        cfg = yaml.safe_load(written[arm].read_text())
        robot = load_robot(arm, locked_joints=cfg["robot"].get("locked_joints", {}))
        model, gm = robot.model, robot.collision_model.copy()
        gm.addAllCollisionPairs()
        pin.removeCollisionPairs(model, gm, str(find_srdf(robot.urdf_path)))
        for k in range(len(gm.collisionPairs) - 1, -1, -1):
            p = gm.collisionPairs[k]
            ja, jb = gm.geometryObjects[p.first].parentJoint, gm.geometryObjects[p.second].parentJoint
            if model.parents[ja] == jb or model.parents[jb] == ja:
                gm.removeCollisionPair(p)
        for key in ("q0", "qf"):
            data, gdata = model.createData(), pin.GeometryData(gm)
            pin.computeDistances(model, data, gm, gdata, np.array(cfg["task"][key], dtype=float))
            assert min(r.min_distance for r in gdata.distanceResults) > 0.0, (arm, key)


def test_panda_fingers_locked_and_srdf_start(written: dict[str, Path]) -> None:
    cfg = yaml.safe_load(written["erd:panda"].read_text())
    assert set(cfg["robot"]["locked_joints"]) == {"panda_finger_joint1", "panda_finger_joint2"}
    assert np.allclose(cfg["task"]["q0"], [0.0, -0.785398, 0.0, -2.356194, 0.0, 1.570796, 0.785398], atol=1e-3)  # SRDF "default"
    text = written["erd:panda"].read_text()
    assert "# Joints in planning order" in text and "panda_joint7" in text


def test_refuses_to_overwrite(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "c.yaml"
    path.write_text("mine\n")
    assert _init("erd:ur5", path) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("chaosplan: error: --out:") and "--force" in err[0]
    assert path.read_text() == "mine\n"
    assert _init("erd:ur5", path, "--force") == 0
    assert "urdf: erd:ur5" in path.read_text()
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]  # the temporary file was renamed


def test_deterministic_seeded_and_bad_input(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    a, b, c = tmp_path / "a.yaml", tmp_path / "b.yaml", tmp_path / "c.yaml"
    assert _init("erd:ur5", a, "--mode", "deterministic", "--seed", "3") == 0
    assert _init("erd:ur5", b, "--mode", "deterministic", "--seed", "3") == 0
    assert _init("erd:ur5", c, "--seed", "4") == 0
    assert a.read_text() == b.read_text()  # reproducible
    assert yaml.safe_load(a.read_text())["task"]["q0"] != yaml.safe_load(c.read_text())["task"]["q0"]
    assert yaml.safe_load(a.read_text())["mode"] == "deterministic"
    assert cli.main(["check", str(a)]) == 0
    capsys.readouterr()
    assert _init("erd:ur5", tmp_path / "d.yaml", "--locked-joints", "wrist_3_joint=nan") == 2
    assert _init("erd:solo12", tmp_path / "e.yaml") == 2  # a quadruped is not a fixed-base arm
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and all(line.startswith("chaosplan: error:") for line in err)
    assert _init("erd:ur5", tmp_path / "f.yaml", "--locked-joints", "wrist_3_joint=0.5") == 0
    cfg = yaml.safe_load((tmp_path / "f.yaml").read_text())
    assert cfg["robot"]["locked_joints"] == {"wrist_3_joint": 0.5} and len(cfg["task"]["q0"]) == 5


def test_broken_pipe_is_quiet() -> None:
    """``chaosplan robots | head``: the reader closes the pipe; no traceback, SIGPIPE's status."""
    proc = subprocess.Popen([sys.executable, "-m", "chaosplan.cli", "robots"], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    proc.stdout.close()  # type: ignore[union-attr]
    err = proc.stderr.read().decode()  # type: ignore[union-attr]
    assert proc.wait(timeout=120) == cli.EXIT_BROKEN_PIPE
    assert "Traceback" not in err and "Exception ignored" not in err


@pytest.mark.slow
def test_starter_runs_end_to_end(tmp_path: Path) -> None:
    path = tmp_path / "kinova.yaml"
    assert _init("erd:kinova", path) == 0
    assert cli.main(["run", str(path), "--out", str(tmp_path / "out"), "--quiet", "--no-plots", "--no-html"]) == 0
    assert (tmp_path / "out" / "result.json").is_file()


@pytest.mark.parametrize("arm", ["erd:ur10", "erd:xarm7", "erd:so101", "erd:ur3", "erd:talos_left_arm", "erd:kinova",
                                 "erd:ur5_gripper"])
def test_init_can_put_the_sphere_in_the_way(arm: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """--obstacle in-the-way: the straight joint-space line passes through the sphere and both ends are clear of it
    by 3 cm beyond the margin (Pinocchio's computeDistance on the convex hulls, as the planner sees the meshes)."""
    path = tmp_path / "c.yaml"
    assert _init(arm, path, "--obstacle", "in-the-way") == 0
    assert "one sphere on the hand's straight path" in capsys.readouterr().err
    cfg = yaml.safe_load(path.read_text())
    robot = load_robot(arm, locked_joints=cfg["robot"].get("locked_joints") or None)
    sphere = cfg["constraints"]["obstacles"][0]
    clearance = sphere_clearance(robot, sphere["position"], sphere["radius"])
    q0, qf = (np.array(cfg["task"][k], dtype=float) for k in ("q0", "qf"))
    margin = cfg["constraints"]["collision"]["margin"]
    assert min(clearance(q0), clearance(qf)) >= margin + 0.02 - 1e-4
    assert min(clearance(q0 + s * (qf - q0)) for s in np.linspace(0.0, 1.0, 41)) < -0.2 * sphere["radius"]
    assert cli.main(["check", str(path)]) == 0
    assert "obstacle sphere: the joint-space line from task.q0 to task.qf " in capsys.readouterr().out


def test_a_python_warning_prints_as_one_chaosplan_warning_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Kinova's SRDF keeps pairs of adjacent links that touch at the start: the pairs dropped are said on one
    'chaosplan: warning:' line, not as a Python UserWarning with its source file."""
    path = tmp_path / "kinova.yaml"
    assert _init("erd:kinova", path) == 0
    cfg = yaml.safe_load(path.read_text())
    cfg["constraints"]["self_collision"] = {"enabled": True}
    path.write_text(yaml.safe_dump(cfg))
    capsys.readouterr()
    assert cli.main(["check", str(path)]) == 0
    err = capsys.readouterr().err
    assert "chaosplan: warning: self-collision: not checking " in err
    assert "UserWarning" not in err and ".py:" not in err
