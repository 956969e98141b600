"""Scene obstacles beyond primitives: ``shape: mesh`` obstacles and scene URDFs (``constraints.scene``)."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import coal
import numpy as np
import pinocchio as pin
import pytest
import trimesh
import yaml

from chaosplan import cli
from chaosplan.collision import Obstacle, SignedDistance, convex_hull, obstacles_from_config
from chaosplan.config import parse_config
from chaosplan.errors import ConfigError
from chaosplan.robot import load_robot
from chaosplan.scenario import build_scenario
from chaosplan.scene import load_scene

SCENES = Path(__file__).resolve().parents[1] / "robots" / "scenes"
# tool0 pointing down 0.25 m above the table at (0.45, -0.3), and 0.12 m up inside the bin (its walls are 0.15 m high)
UR5_Q0 = [-0.791, -1.373, 1.832, -2.029, -1.571, -2.362]
UR5_QF = [0.468, -1.13, 1.893, -2.334, -1.571, -1.102]
PANDA_LOCKED = {"panda_finger_joint1": 0.02, "panda_finger_joint2": 0.02}
PANDA_Q0 = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]
PANDA_QF = [0.0, -0.2, 0.0, -2.4, 0.0, 2.2, 0.785]  # the hand at (0.47, 0, 0.29), in front of the shelf


@pytest.fixture(scope="module")
def ur5():
    return load_robot("erd:ur5")


@pytest.fixture()
def meshes(tmp_path: Path) -> Path:
    trimesh.creation.annulus(0.1, 0.2, 0.15).export(tmp_path / "ring.stl")  # not convex
    trimesh.creation.box((0.2, 0.3, 0.4)).export(tmp_path / "box.obj")
    (tmp_path / "broken.stl").write_text("not a mesh")
    return tmp_path


def _mesh(**kw):
    return {"name": "m", "shape": "mesh", "file": "ring.stl", "position": [0.5, 0.1, 0.3], "rpy": [0.2, -0.3, 0.4]} | kw


# --------------------------------------------------------------------------- mesh obstacles
def test_mesh_obstacle_distances_equal_coals_on_the_hull(ur5, meshes: Path) -> None:
    with pytest.warns(UserWarning, match="not convex; its convex hull is used"):
        ob = Obstacle.from_dict(_mesh(scale=[1.5, 1.0, 2.0]), "constraints.obstacles[0]", meshes)
    # coal's own hull of the scaled mesh, placed at the obstacle's pose
    bvh = coal.MeshLoader().load(str(meshes / "ring.stl"), np.array([1.5, 1.0, 2.0]))
    bvh.buildConvexHull(True, "Qt")
    hull = bvh.convex
    assert np.allclose(np.sort(np.asarray(hull.points()), axis=0), np.sort(np.asarray(ob.geometry().points()), axis=0))
    sd = SignedDistance(ur5.model, ur5.collision_model, [ob])
    gdata, data = pin.GeometryData(ur5.collision_model), ur5.model.createData()
    req = coal.DistanceRequest()
    req.enable_signed_distance = True
    rng = np.random.default_rng(0)
    for _ in range(5):
        q = rng.uniform(-2.0, 2.0, ur5.model.nq)
        d = sd.distances(q)
        pin.forwardKinematics(ur5.model, data, q)
        pin.updateGeometryPlacements(ur5.model, data, ur5.collision_model, gdata)
        for k, name in enumerate(sd.robot_geometries):
            gid = ur5.collision_model.getGeometryId(name)
            g = ur5.collision_model.geometryObjects[gid].geometry
            g = convex_hull(g) if isinstance(g, coal.BVHModelBase) else g
            res = coal.DistanceResult()
            coal.distance(g, coal.Transform3s(gdata.oMg[gid]), hull, coal.Transform3s(ob.placement), req, res)
            assert d[k] == pytest.approx(res.min_distance, abs=1e-6)


def test_a_convex_mesh_does_not_warn_and_a_scalar_scale_is_every_axis(meshes: Path) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        ob = Obstacle.from_dict(_mesh(file="box.obj", scale=2.0), "constraints.obstacles[0]", meshes)
    assert ob.scale == (2.0, 2.0, 2.0)
    assert np.allclose(np.abs(np.asarray(ob.geometry().points())).max(axis=0), [0.2, 0.3, 0.4])
    again = Obstacle.from_dict(ob.to_dict(), "scene.json obstacles[0]")  # to_dict has the absolute file
    assert again == ob


@pytest.mark.parametrize(
    "change, key, message",
    [
        ({"file": "missing.stl"}, ".file", "not found"),
        ({"file": "broken.stl"}, ".file", "cannot read mesh"),
        ({"file": 3}, ".file", "expected a mesh file"),
        ({"scale": 0.0}, ".scale", "must be positive"),
        ({"scale": [1.0, float("nan"), 1.0]}, ".scale", "finite"),
        ({"scale": [1.0, -1.0, 1.0]}, ".scale", "positive"),
        ({"scale": [1.0, 1.0]}, ".scale", "3 numbers"),
        ({"size": [1, 1, 1]}, ".size", "not a parameter of shape 'mesh'"),
    ],
)
def test_bad_mesh_obstacles_are_refused_naming_the_key(meshes: Path, change, key, message) -> None:
    with pytest.raises(ConfigError, match=message) as err, warnings.catch_warnings():
        warnings.simplefilter("ignore")
        obstacles_from_config([_mesh(**{"file": "box.obj", **change})], "constraints.obstacles", meshes)
    assert err.value.path == "constraints.obstacles[0]" + key


def test_missing_mesh_file_is_refused() -> None:
    with pytest.raises(ConfigError, match="mesh file .*not found") as err:
        Obstacle.from_dict({"name": "m", "shape": "mesh", "position": [0, 0, 0]} | {"file": "nowhere.stl"}, "o", "/tmp")
    assert err.value.path == "o.file"
    with pytest.raises(ConfigError, match="missing"):
        Obstacle.from_dict({"name": "m", "shape": "mesh", "position": [0, 0, 0]}, "o")


# --------------------------------------------------------------------------- scene URDFs
TWO_LINK = """<?xml version="1.0"?>
<robot name="{name}">
  <link name="base">
    <collision><origin xyz="0.1 0 0.2" rpy="0 0 0.5"/><geometry><box size="0.2 0.3 0.4"/></geometry></collision>
  </link>
  <joint name="j" type="{joint}">
    <parent link="base"/><child link="post"/>
    <origin xyz="1 0 0" rpy="0 0 1.5707963267948966"/>
    {limit}
  </joint>
  <link name="post">
    <collision><origin xyz="0 0.5 0"/><geometry><cylinder radius="0.05" length="0.6"/></geometry></collision>
    <collision><geometry><sphere radius="0.1"/></geometry></collision>
    <collision><origin xyz="0 0 1"/><geometry><mesh filename="box.obj" scale="1 2 1"/></geometry></collision>
  </link>
</robot>
"""


def _two_link(folder: Path, joint: str = "fixed", name: str = "cell") -> Path:
    limit = '<axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/>' if joint != "fixed" else ""
    path = folder / "cell.urdf"
    path.write_text(TWO_LINK.format(name=name, joint=joint, limit=limit))
    return path


def test_scene_obstacles_are_at_the_poses_the_urdf_gives(meshes: Path) -> None:
    pose = pin.SE3(pin.rpy.rpyToMatrix(0.0, 0.0, 0.5), np.array([0.3, -0.2, 0.1]))
    scene = load_scene(_two_link(meshes), pose.translation, [0.0, 0.0, 0.5])
    names = [o.name for o in scene.obstacles]
    assert names == ["cell/base", "cell/post/0", "cell/post/1", "cell/post/2"]
    shapes = [o.shape for o in scene.obstacles]
    assert shapes == ["box", "cylinder", "sphere", "mesh"]
    # by hand: T_world_post = pose * (x 1, yaw pi/2); the collision origins on top
    T_base = pose * pin.SE3(pin.rpy.rpyToMatrix(0, 0, 0.5), np.array([0.1, 0.0, 0.2]))
    T_post = pose * pin.SE3(pin.rpy.rpyToMatrix(0, 0, np.pi / 2), np.array([1.0, 0.0, 0.0]))
    expected = [T_base, T_post * pin.SE3(np.eye(3), np.array([0, 0.5, 0])), T_post,
                T_post * pin.SE3(np.eye(3), np.array([0, 0, 1.0]))]
    for ob, T in zip(scene.obstacles, expected):
        assert np.allclose(ob.placement.homogeneous, T.homogeneous, atol=1e-12), ob.name
    base, cyl, sph, mesh = scene.obstacles
    assert base.size == (0.2, 0.3, 0.4) and (cyl.radius, cyl.length) == (0.05, 0.6) and sph.radius == 0.1
    assert mesh.file == str((meshes / "box.obj").resolve()) and mesh.scale == (1.0, 2.0, 1.0)
    assert scene.to_dict()["obstacles"] == names


@pytest.mark.parametrize("name", ["table_bin", "shelf"])
def test_bundled_scenes_match_yourdfpy_transforms(name: str) -> None:
    import yourdfpy

    urdf = yourdfpy.URDF.load(str(SCENES / f"{name}.urdf"), build_scene_graph=True, load_meshes=False)
    scene = load_scene(SCENES / f"{name}.urdf", [0.1, 0.2, 0.0], [0.0, 0.0, 0.0])
    expected = []
    for link in urdf.robot.links:
        T = urdf.get_transform(link.name, urdf.base_link)
        expected += [T @ (c.origin if c.origin is not None else np.eye(4)) for c in link.collisions]
    assert len(scene.obstacles) == len(expected) == {"table_bin": 6, "shelf": 6}[name]
    for ob, T in zip(scene.obstacles, expected):
        assert np.allclose(ob.placement.homogeneous[:3, :3], T[:3, :3], atol=1e-12)
        assert np.allclose(ob.placement.translation, T[:3, 3] + [0.1, 0.2, 0.0], atol=1e-12)
    # visual geometry matches the collision geometry
    for link in urdf.robot.links:
        assert [v.geometry.box.size.tolist() for v in link.visuals] == [c.geometry.box.size.tolist() for c in link.collisions]


def test_moving_joints_are_refused(meshes: Path) -> None:
    with pytest.raises(ConfigError, match=r"not fixed: 'j' \(revolute\).*static") as err:
        load_scene(_two_link(meshes, joint="revolute"), path="constraints.scene")
    assert err.value.path == "constraints.scene.urdf"


def test_missing_scene_mesh_and_missing_urdf_are_refused(meshes: Path) -> None:
    (meshes / "box.obj").unlink()
    with pytest.raises(ConfigError, match="link 'post' collision 2: mesh 'box.obj' not found") as err:
        load_scene(_two_link(meshes))
    assert err.value.path == "constraints.scene.urdf"
    with pytest.raises(ConfigError, match="scene URDF .* not found"):
        load_scene(meshes / "nothing.urdf")


def _config(robot: str, scene: str, q0, qf, **robot_keys) -> dict:
    return {
        "name": f"{scene}_check", "robot": {"urdf": robot, **robot_keys}, "formulation": "inverse", "mode": "deterministic",
        "task": {"q0": q0, "qf": qf, "t_f": 2.0}, "trajectory": {"degree": 5, "n_ctrl": 8, "n_nodes": 21},
        "objective": {"terms": {"jerk": 1.0}},
        "constraints": {"scene": {"urdf": str(SCENES / f"{scene}.urdf")}, "collision": {"margin": 0.01},
                        "self_collision": {"enabled": True}},
    }


@pytest.mark.parametrize("case", ["ur5", "panda"])
def test_chaosplan_check_accepts_the_bundled_scenes(case: str, tmp_path: Path, capsys) -> None:
    if case == "ur5":
        d = _config("erd:ur5", "table_bin", UR5_Q0, UR5_QF)
    else:
        d = _config("erd:panda", "shelf", PANDA_Q0, PANDA_QF, locked_joints=PANDA_LOCKED)
    # a list, a path relative to the config's folder, and a name of its own
    d["constraints"]["scene"] = [{"urdf": f"scenes/{Path(d['constraints']['scene']['urdf']).name}", "name": "cell"}]
    (tmp_path / "scenes").symlink_to(SCENES)
    path = tmp_path / "cfg.yaml"
    path.write_text(yaml.safe_dump(d))
    assert cli.main(["check", str(path)]) == 0, capsys.readouterr().err
    scn = build_scenario(parse_config(d), tmp_path)
    assert len(scn.scenes) == 1 and all(o.name.startswith("cell/") for o in scn.obstacles)
    assert np.all(scn.distance.distances(scn.q0)[: scn.distance.n_obstacle_pairs] > 0.01)
    assert np.all(scn.distance.distances(scn.qf)[: scn.distance.n_obstacle_pairs] > 0.01)


def test_a_ur5_plan_around_the_table_ends_clear_on_a_fine_replay(tmp_path: Path) -> None:
    from chaosplan.run_folder import scene_dict
    from chaosplan.runner import run_scenario

    d = _config("erd:ur5", "table_bin", UR5_Q0, UR5_QF)
    d["constraints"]["self_collision"] = {"enabled": False}
    scn = build_scenario(parse_config(d), ".")
    sd = scn.distance
    line = np.linspace(scn.q0, scn.qf, 41)
    assert min(sd.distances(q).min() for q in line) < 0.0  # the straight line goes through the bin
    res = run_scenario(scn, n_grid=101)
    t = np.linspace(0.0, res.plan.t_f, 401)
    fresh = SignedDistance(scn.robot.model, scn.robot.collision_model, scn.obstacles)  # an independent object
    least = min(fresh.distances(q).min() for q in res.plan.evaluate(t))
    assert least > 0.0
    scene = json.loads(json.dumps(scene_dict(scn)))
    assert [o["name"] for o in scene["obstacles"]] == scene["scenes"][0]["obstacles"]
    assert scene["scenes"][0]["urdf"] == str((SCENES / "table_bin.urdf").resolve())


def test_a_run_folder_config_keeps_absolute_mesh_and_scene_paths(meshes: Path) -> None:
    from chaosplan.plots import obstacle_outline
    from chaosplan.runner import run_folder_config

    (meshes / "scenes").symlink_to(SCENES)
    d = _config("erd:ur5", "table_bin", UR5_Q0, UR5_QF)
    d["constraints"]["scene"] = {"urdf": "scenes/table_bin.urdf"}
    d["constraints"]["obstacles"] = [_mesh(file="box.obj", position=[0.0, -0.6, 0.5])]
    scn = build_scenario(parse_config(d), meshes)
    out = run_folder_config(scn)
    assert out["constraints"]["scene"]["urdf"] == str((meshes / "scenes" / "table_bin.urdf").resolve())
    assert out["constraints"]["obstacles"][0]["file"] == str((meshes / "box.obj").resolve())
    assert build_scenario(parse_config(out), "/").obstacles == scn.obstacles
    kind, poly, _ = obstacle_outline(scn.obstacles[0].to_dict(), (0, 2))  # snapshots.png draws the hull
    assert kind == "polygon" and len(poly) >= 4
