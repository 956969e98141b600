"""Tests of chaosplan.viewer: the meshcat scene of a run, its HTML export and the live viewer.

Run folders are synthetic (no NLP is solved): the paper's planar arm on a
minimum-jerk-like motion, ``scene.json`` from the case study's own scenario, and
for the forward/hybrid case a ``trajectories.npz`` with per-collocation-point
configurations ``q_points``. What the scene holds is read back from the
commands embedded in the HTML (decoded with msgpack) and from the scene tree the
page builds in headless Chromium; what it shows, from Chromium's screenshot.
Robot placements in the animation are checked against Pinocchio's own
``updateGeometryPlacements``.
"""

from __future__ import annotations

import base64
import json
import os
import re
import select
import signal
import subprocess
import sys
import time
import urllib.request
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any, Callable

import matplotlib.image
import numpy as np
import pinocchio as pin
import pytest

from chaosplan.cli import main
from chaosplan.config import load_config
from chaosplan.output import write_json, write_npz
from chaosplan.plan import Plan
from chaosplan.robot import load_robot
from chaosplan.scenario import build_scenario
from chaosplan.trajectories import TipPath, Trajectories
from chaosplan.viewer import (
    MeshNotFoundError,
    RunFolderError,
    ViewerError,
    ViewerOptions,
    _tube,
    choose_samples,
    end_effector_frame,
    load_run_folder,
    robot_geometry,
    scene_dict,
)

REPO = Path(__file__).resolve().parents[1]
CONFIG = REPO / "configs" / "pick_place_inverse_time.yaml"
ROBOTS = REPO / "robots"
CHROMIUM = Path("/usr/bin/chromium")
needs_chromium = pytest.mark.skipif(not CHROMIUM.is_file(), reason="needs Debian's chromium (.ci/run installs it)")

Q0, QF = np.array([np.pi / 6, np.pi / 6]), np.array([-np.pi / 6, -np.pi / 6])
T_F = 1.5  # [s]
N_T = 161
N_CP = 9
# The planar arm's links with a <visual>, read from its URDF (not from the viewer).
ARM_VISUAL_LINKS = [link.get("name") for link in ET.parse(ROBOTS / "planar_2link.urdf").getroot().iter("link")
                    if link.find("visual") is not None]


# --------------------------------------------------------------------------- #
# Synthetic run folders
# --------------------------------------------------------------------------- #
@pytest.fixture(scope="module")
def scene() -> dict[str, Any]:
    """scene.json of the Sec. 5.2 case study (the post and the wall), from its scenario."""
    cfg, base = load_config(CONFIG)
    return scene_dict(build_scenario(cfg, base))


def _plan(robot: str = "planar_2link", formulation: str = "inverse") -> Plan:
    """An inverse plan of the arm: q0 -> qf with the elbow folded on the way.

    With ``formulation="forward"`` the same spline labelled as a forward plan's (the
    viewer reads its motion from trajectories.npz, never the spline of such a plan).
    """
    n_ctrl = 10
    s = np.linspace(0.0, 1.0, n_ctrl)[:, None]
    control = Q0 + (QF - Q0) * s + np.array([-0.5, 1.5]) * np.sin(np.pi * s) ** 2
    return Plan(formulation=formulation, mode="uncertain", quantity="q" if formulation == "inverse" else "tau",
                joint_names=["joint1", "joint2"], degree=5, control_points=control, t_f=T_F, robot=robot)


def _tip(q: np.ndarray) -> np.ndarray:
    """The arm's tip [m] along q (n, 2), in closed form (links of 1 m in the x-y plane)."""
    return np.stack([np.cos(q[:, 0]) + np.cos(q.sum(axis=1)), np.sin(q[:, 0]) + np.sin(q.sum(axis=1)),
                     np.zeros(len(q))], axis=1)


def _theta() -> np.ndarray:
    """Payload masses [kg] of the collocation points, deliberately not sorted: (n_cp, 1)."""
    masses = 1.0 + 0.5 * np.sqrt(3.0) * np.linspace(-1.0, 1.0, N_CP)
    return masses[np.random.default_rng(0).permutation(N_CP)][:, None]


def make_trajectories(kind: str = "inverse") -> Trajectories:
    """The arm's trajectories: ``inverse`` (q deterministic), ``forward`` (with q_points and the tip's
    statistics) or ``band`` (q_std only: an inverse run's arrays with a spread in q, the viewer's
    surface between mu_q +/- alpha sigma_q)."""
    inverse = _plan()
    t = np.linspace(0.0, T_F, N_T)
    q, v, a = (inverse.evaluate(t, k) for k in range(3))
    zeros = np.zeros_like(q)
    fields: dict[str, Any] = dict(
        formulation="inverse", mode="uncertain", t=t, q=q, qdot=v, q_mean=q, q_std=zeros, qdot_mean=v, qdot_std=zeros,
        tau_nominal=zeros, tau_mean=zeros, tau_std=zeros, tau_points=np.zeros((0, N_T, 2)), theta_points=np.zeros((0, 0)),
        parameter_names=(), alpha=1.0, tau_lower=np.full(2, -10.0), tau_upper=np.full(2, 10.0),
        joint_names=tuple(inverse.joint_names), q_goal=QF,
    )
    if kind == "inverse":
        return Trajectories(**fields, qddot=a)
    theta = _theta()
    growth = ((t / T_F) ** 2)[:, None] * np.array([0.3, -0.4])  # the spread grows with time
    q_points = np.stack([q + (m - 1.0) * growth for m in theta[:, 0]])  # (n_cp, n_t, nq)
    fields.update(q_mean=q_points.mean(axis=0), q_std=q_points.std(axis=0), theta_points=theta,
                  parameter_names=("payload_mass",))
    if kind == "band":
        return Trajectories(**fields, qddot=a)
    tip = np.stack([_tip(qs) for qs in q_points])  # (n_cp, n_t, 3)
    fields["formulation"] = "forward"
    return Trajectories(**fields, tau=zeros, q_points=q_points, qdot_points=np.zeros_like(q_points),
                        tip=TipPath("tip", _tip(q), tip.mean(axis=0), tip.std(axis=0), tip))


def make_run(folder: Path, scene: dict[str, Any] | None, kind: str = "inverse", robot: str = "planar_2link") -> Path:
    """Write a run folder (plan.json, trajectories.npz, scene.json) of :func:`make_trajectories` ``kind``."""
    folder.mkdir(parents=True, exist_ok=True)
    make_trajectories(kind).to_npz(folder / "trajectories.npz")
    write_json(folder / "plan.json", _plan(robot, "forward" if kind == "forward" else "inverse").to_dict())
    if scene is not None:
        write_json(folder / "scene.json", scene)
    return folder


def _commands(html: str) -> list[dict[str, Any]]:
    """The meshcat commands embedded in an exported page, decoded."""
    umsgpack = pytest.importorskip("umsgpack")
    match = re.search(r"var commands = (\[.*?\]);", html, re.DOTALL)
    assert match, "no embedded commands"
    return [umsgpack.unpackb(base64.b64decode(c)) for c in json.loads(match.group(1))]


def _objects(commands: list[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    return {c["path"]: c["object"] for c in commands if c["type"] == "set_object"}


def _vertices(obj: dict[str, Any]) -> np.ndarray:
    """The vertices (n, 3) of a set_object's mesh (meshcat packs them as float32)."""
    packed = obj["geometries"][0]["data"]["attributes"]["position"]["array"]
    return np.frombuffer(packed.data, dtype=np.float32).reshape(-1, 3).astype(float)


def _animation(commands: list[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """``{node path: clip}`` of the (single) animation."""
    animations = [c for c in commands if c["type"] == "set_animation"]
    assert len(animations) == 1
    return {a["path"]: a["clip"] for a in animations[0]["animations"]}


def _last_position(clip: dict[str, Any]) -> np.ndarray:
    track = next(tr for tr in clip["tracks"] if tr["name"] == ".position")
    return np.array(track["keys"][-1]["value"])


def _geometry_position(robot_name: str, geometry: str, q: np.ndarray, collision: bool = False) -> np.ndarray:
    """World position [m] of a visual (or collision) shape at ``q``, by Pinocchio."""
    robot = load_robot(robot_name)
    geom = robot.collision_model if collision else robot.visual_model()
    data, gdata = robot.model.createData(), geom.createData()
    pin.forwardKinematics(robot.model, data, q)
    pin.updateGeometryPlacements(robot.model, data, geom, gdata)
    return gdata.oMg[geom.getGeometryId(geometry)].translation.copy()


# --------------------------------------------------------------------------- #
# scene.json and reading a run folder (no meshcat needed)
# --------------------------------------------------------------------------- #
def test_scene_json_is_the_configs_world(scene: dict[str, Any]) -> None:
    assert scene["format"] == "chaosplan.scene/1"
    assert scene["ee_frame"] == "tip"
    assert Path(scene["robot_urdf"]) == (ROBOTS / "planar_2link.urdf").resolve()
    assert scene["obstacles"] == [{"name": "post", "shape": "box", "size": [0.2, 0.2, 0.4],
                                   "position": [1.6, 0.0, 0.0], "rpy": [0.0, 0.0, 0.0]}]
    assert scene["half_spaces"] == [{"frames": ["joint2", "tip"], "normal": [1.0, 0.0, 0.0], "offset": 0.0}]
    json.dumps(scene)  # plain JSON


def test_end_effector_frame_is_the_end_of_the_chain() -> None:
    assert end_effector_frame(load_robot("planar_2link").model) == "tip"
    assert end_effector_frame(load_robot("erd:ur5").model) == "tool0"


def test_load_run_folder(tmp_path: Path, scene: dict[str, Any]) -> None:
    run = load_run_folder(make_run(tmp_path / "run", scene, "forward"))
    assert run.robot.joint_names == ["joint1", "joint2"]
    assert [o.name for o in run.obstacles] == ["post"] and run.ee_frame == "tip" and not run.notes
    assert run.motion.q_samples is not None and run.motion.q_samples.shape == (N_CP, N_T, 2)
    np.testing.assert_allclose(run.motion.sample_key, _theta()[:, 0])
    # Interpolation between grid points, against the plan's own spline.
    t = np.array([0.123, 0.77])
    np.testing.assert_allclose(load_run_folder(make_run(tmp_path / "inv", scene)).motion.mean_at(t),
                               _plan().evaluate(t), atol=1e-3)


def test_folder_without_scene_json_is_shown_without_obstacles(tmp_path: Path) -> None:
    run = load_run_folder(make_run(tmp_path / "run", None))
    assert run.obstacles == [] and run.half_spaces == [] and run.ee_frame == "tip"
    assert any("scene.json" in n for n in run.notes)


def test_bad_arrays_are_refused_by_name(tmp_path: Path, scene: dict[str, Any], capsys: pytest.CaptureFixture[str]) -> None:
    folder = make_run(tmp_path / "run", scene, "forward")
    good = dict(np.load(folder / "trajectories.npz"))
    npz = str(folder / "trajectories.npz")
    for edit, words in (
        (lambda a: a.update(q_points=a["q_points"][:, :-1]), ["q_points", "(9, 160, 2)", "n_t=161"]),
        (lambda a: a.pop("q_goal"), ["no array 'q_goal'"]),
        (lambda a: a.pop("tip_std"), ["'tip_std'"]),
        (lambda a: a.update(q_extra=a["q"]), ["unknown array 'q_extra'"]),
        (lambda a: a.update(joint_names=np.array(["a", "b"])), ["joint_names", "plan.json"]),
    ):
        arrays = dict(good)
        edit(arrays)
        write_npz(folder / "trajectories.npz", arrays)
        with pytest.raises(RunFolderError) as info:
            load_run_folder(folder)
        assert str(info.value).startswith(npz) and all(w in str(info.value) for w in words), str(info.value)
        # chaosplan view: the same as one line, exit status 2
        assert main(["view", str(folder), "--html", str(tmp_path / "v.html")]) == 2
        err = capsys.readouterr().err
        assert err.startswith(f"chaosplan: error: {npz}") and err.count("\n") == 1
    assert not (tmp_path / "v.html").exists()


def test_relative_robot_path_is_found_beside_the_plan_or_in_the_cwd(tmp_path: Path, scene: dict[str, Any],
                                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    urdf = (ROBOTS / "planar_2link.urdf").read_text()
    folder = make_run(tmp_path / "run", {**scene, "robot_urdf": "/nonexistent/x.urdf"}, robot="arm/arm.urdf")
    (folder / "arm").mkdir()
    (folder / "arm" / "arm.urdf").write_text(urdf)
    assert load_run_folder(folder).robot.urdf_path == (folder / "arm" / "arm.urdf").resolve()

    (folder / "arm" / "arm.urdf").unlink()
    cwd = tmp_path / "elsewhere"
    (cwd / "arm").mkdir(parents=True)
    (cwd / "arm" / "arm.urdf").write_text(urdf)
    monkeypatch.chdir(cwd)
    assert load_run_folder(folder).robot.urdf_path == (cwd / "arm" / "arm.urdf").resolve()

    monkeypatch.chdir(tmp_path)
    with pytest.raises(RunFolderError, match="arm/arm.urdf"):
        load_run_folder(folder)


def test_view_of_a_folder_without_a_plan_is_a_one_line_error(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["view", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("chaosplan: error: ") and "plan.json" in err and err.count("\n") == 1
    assert main(["view", str(tmp_path / "missing"), "--html", str(tmp_path / "x.html")]) == 2
    assert not (tmp_path / "x.html").exists()


def test_choose_samples_spreads_over_the_parameter() -> None:
    key = _theta()[:, 0]
    picked = choose_samples(N_CP, 3, key)
    assert picked == [int(np.argmin(key)), int(np.argsort(key)[N_CP // 2]), int(np.argmax(key))]
    assert choose_samples(N_CP, 0, key) == [] and choose_samples(0, 3) == []
    assert sorted(choose_samples(4, 10)) == [0, 1, 2, 3]


def test_tube_surrounds_the_path() -> None:
    s = np.linspace(0.0, 1.0, 30)
    path = np.stack([np.cos(3 * s), np.sin(3 * s), 0.2 * s], axis=1)
    radius = 0.02 + 0.05 * s  # [m], one per point
    tube = _tube(path, radius=radius, sides=8)
    assert tube is not None
    vertices, faces = tube
    assert vertices.shape == (30 * 8, 3) and faces.max() < len(vertices)
    # every ring lies at its radius from its path point, across the path
    rings = vertices.reshape(30, 8, 3) - path[:, None, :]
    np.testing.assert_allclose(np.linalg.norm(rings, axis=2), np.repeat(radius[:, None], 8, axis=1), rtol=1e-9)
    tangent = np.gradient(path, axis=0)
    assert np.max(np.abs(np.einsum("kij,kj->ki", rings, tangent))) < 1e-9
    assert _tube(np.zeros((5, 3)), 0.1) is None


# --------------------------------------------------------------------------- #
# Meshes (no meshcat needed)
# --------------------------------------------------------------------------- #
_STL = "solid t\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 0.1 0 0\nvertex 0 0.1 0\nendloop\nendfacet\nendsolid t\n"
_URDF = """<robot name="meshy">
  <link name="base"><visual><geometry><mesh filename="{base}"/></geometry></visual>
    <collision><geometry><box size="0.1 0.1 0.1"/></geometry></collision></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="arm"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="10" velocity="10"/></joint>
  <link name="arm"><inertial><mass value="1"/><inertia ixx="0.1" iyy="0.1" izz="0.1" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><geometry><mesh filename="{arm}"/></geometry></visual></link>
</robot>
"""


def _mesh_robot(tmp_path: Path, base: str, arm: str) -> Path:
    """``tmp/pkg/urdf/meshy.urdf`` with an STL at ``tmp/pkg/meshes/t.stl``."""
    (tmp_path / "pkg" / "meshes").mkdir(parents=True)
    (tmp_path / "pkg" / "urdf").mkdir()
    (tmp_path / "pkg" / "meshes" / "t.stl").write_text(_STL)
    urdf = tmp_path / "pkg" / "urdf" / "meshy.urdf"
    urdf.write_text(_URDF.format(base=base, arm=arm))
    return urdf


def _missing_mesh_run(tmp_path: Path) -> Path:
    """A run folder (plan.json alone) of a one-joint robot whose arm mesh does not exist."""
    urdf = _mesh_robot(tmp_path, "package://pkg/meshes/t.stl", "../meshes/gone.stl")
    folder = tmp_path / "run"
    folder.mkdir()
    plan = Plan(formulation="inverse", mode="deterministic", quantity="q", joint_names=["j1"], degree=3,
                control_points=np.linspace(0.0, 1.0, 5)[:, None], t_f=1.0, robot=str(urdf))
    write_json(folder / "plan.json", plan.to_dict())
    return folder


def test_package_and_relative_mesh_paths_resolve(tmp_path: Path) -> None:
    urdf = _mesh_robot(tmp_path, "package://pkg/meshes/t.stl", "../meshes/t.stl")
    geom = robot_geometry(load_robot(str(urdf)))
    assert len(geom.geometryObjects) == 2
    for obj in geom.geometryObjects:
        assert Path(obj.meshPath).resolve() == (tmp_path / "pkg" / "meshes" / "t.stl").resolve()


@pytest.mark.parametrize("missing", ["package://pkg/meshes/gone.stl", "../meshes/gone.stl"])
def test_missing_mesh_is_an_error_naming_the_file(tmp_path: Path, missing: str) -> None:
    urdf = _mesh_robot(tmp_path, "package://pkg/meshes/t.stl", missing)
    with pytest.raises(MeshNotFoundError, match="gone.stl") as info:
        robot_geometry(load_robot(str(urdf), check_visual_meshes=False))  # the viewer's own check, not load_robot's
    assert info.value.filename == missing and "'arm'" in str(info.value)


def test_example_robot_data_meshes_resolve() -> None:
    for name in ("erd:ur5", "erd:panda"):
        geom = robot_geometry(load_robot(name))
        meshes = [o.meshPath for o in geom.geometryObjects if o.meshPath]
        assert meshes and all(Path(m).is_file() for m in meshes)


def test_core_imports_no_meshcat_and_run_skips_the_html_without_it(tmp_path: Path, scene: dict[str, Any]) -> None:
    folder = make_run(tmp_path / "run", scene)
    code = f"""
import sys
import chaosplan, chaosplan.cli, chaosplan.runner, chaosplan.viewer, chaosplan.plots, chaosplan.evaluation
assert not [m for m in sys.modules if m.split(".")[0] == "meshcat"], "meshcat imported"
sys.modules["meshcat"] = None  # as if it were not installed
from chaosplan.run_writer import write_viewer_html
assert write_viewer_html({str(folder)!r}) is None
sys.exit(chaosplan.cli.main(["view", {str(folder)!r}, "--html", {str(tmp_path / "v.html")!r}]))
"""
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=False)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert lines[0].startswith("chaosplan: note: plan.html not written: meshcat is not installed")
    assert lines[-1].startswith("chaosplan: error: meshcat is not installed")
    assert not (folder / "plan.html").exists() and not (tmp_path / "v.html").exists()


def test_writing_the_page_does_not_import_trimesh_for_pinocchios_viser_viewer(tmp_path: Path, scene: dict[str, Any]) -> None:
    """pinocchio.visualize's viser visualizer imports trimesh (0.5-0.7 s) before it finds viser missing; the page
    does not need it, and trimesh stays importable afterwards."""
    from importlib.util import find_spec

    if find_spec("viser") is not None:
        pytest.skip("viser is installed: its visualizer needs trimesh")
    folder = make_run(tmp_path / "run", scene)
    code = f"""
import sys
from chaosplan.run_writer import write_viewer_html
assert write_viewer_html({str(folder)!r}) is not None
assert "trimesh" not in sys.modules, "trimesh imported"
import pinocchio.visualize, trimesh
assert trimesh.Trimesh and pinocchio.visualize.MeshcatVisualizer
"""
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=False)
    assert proc.returncode == 0, proc.stderr
    assert (folder / "plan.html").stat().st_size > 0


# --------------------------------------------------------------------------- #
# The scene, from the exported HTML's commands
# --------------------------------------------------------------------------- #
def test_html_scene_of_an_inverse_plan(tmp_path: Path, scene: dict[str, Any]) -> None:
    pytest.importorskip("meshcat")
    folder = make_run(tmp_path / "run", scene)
    assert main(["view", str(folder), "--html", str(tmp_path / "v.html")]) == 0
    page = (tmp_path / "v.html").read_text()
    assert not re.search(r"<(script|link|img)[^>]+(src|href)=", page), "the page must load nothing"
    commands = _commands(page)
    objects = _objects(commands)
    robot = [f"/meshcat/chaosplan/robot/visuals/{link}_0" for link in ARM_VISUAL_LINKS]
    assert set(robot) <= set(objects)
    assert {"/meshcat/chaosplan/obstacles/post", "/meshcat/chaosplan/half_spaces/0",
            "/meshcat/chaosplan/ee_path/mean"} <= set(objects)
    # q is deterministic: no ghosts, no per-sample paths, no band
    assert not [p for p in objects if "/ghosts/" in p or "/samples/" in p or "/band/" in p]
    # the post is where the config puts it
    post = next(c for c in commands if c["type"] == "set_transform" and c["path"] == "/meshcat/chaosplan/obstacles/post")
    np.testing.assert_allclose(np.array(post["matrix"]).reshape(4, 4).T[:3, 3], [1.6, 0.0, 0.0])
    # the animation ends with the arm at q_f, as Pinocchio places it
    clips = _animation(commands)
    assert set(robot) <= set(clips)
    np.testing.assert_allclose(_last_position(clips["/meshcat/chaosplan/robot/visuals/link2_0"]),
                               _geometry_position("planar_2link", "link2_0", QF), atol=1e-9)
    # the mean path ends at the tip at q_f
    tip_f = _tip(QF[None, :])[0]
    assert np.min(np.linalg.norm(_vertices(objects["/meshcat/chaosplan/ee_path/mean"]) - tip_f, axis=1)) < 0.02


def test_ghosts_follow_the_collocation_points(tmp_path: Path, scene: dict[str, Any]) -> None:
    """A forward/hybrid plan: the configuration is uncertain, ghosts show chosen collocation points."""
    pytest.importorskip("meshcat")
    from chaosplan.viewer import scene_html

    run = load_run_folder(make_run(tmp_path / "run", scene, "forward"))
    commands = _commands(scene_html(run, n_ghosts=3))
    objects = _objects(commands)
    key = _theta()[:, 0]
    chosen = [int(np.argmin(key)), int(np.argsort(key)[N_CP // 2]), int(np.argmax(key))]
    ghosts = {p.split("/")[4] for p in objects if p.startswith("/meshcat/chaosplan/ghosts/")}
    assert ghosts == {f"cp{i}" for i in chosen}
    for i in chosen:
        node = f"/meshcat/chaosplan/ghosts/cp{i}/collisions/link2_0"
        material = objects[node]["materials"][0]
        assert material["transparent"] and material["opacity"] < 0.5
        # each ghost ends where its own collocation point's robot ends, not the mean
        q_end = run.motion.q_samples[i, -1]
        np.testing.assert_allclose(_last_position(_animation(commands)[node]),
                                   _geometry_position("planar_2link", "link2_0", q_end, collision=True), atol=1e-9)
    assert not np.allclose(run.motion.q_samples[chosen[0], -1], run.motion.q_samples[chosen[-1], -1])
    assert {f"/meshcat/chaosplan/ee_path/samples/cp{i}" for i in range(N_CP)} <= set(objects)
    # the band around the tip's mean path: alpha sqrt(tr Sigma) wide, widest at t_f
    band = _vertices(objects["/meshcat/chaosplan/ee_path/band/surface"])
    tip_mean, tip_std = run.motion.frame_stats[1:]
    nearest = np.min(np.linalg.norm(band[:, None, :] - tip_mean[None, :, :], axis=2), axis=1)
    widest = run.motion.alpha * np.linalg.norm(tip_std[-1])
    assert widest > 0.1 and np.max(nearest) == pytest.approx(widest, rel=1e-4)
    assert not [p for p in objects if p.endswith(("/band/upper", "/band/lower"))]


def test_collision_shapes_instead_of_visuals(tmp_path: Path, scene: dict[str, Any]) -> None:
    pytest.importorskip("meshcat")
    from chaosplan.viewer import scene_html

    run = load_run_folder(make_run(tmp_path / "run", scene))
    # The options as a record, or (as callers written before it do) as keywords: the same scene.
    for page in (scene_html(run, ViewerOptions(collision=True)), scene_html(run, collision=True)):
        objects = _objects(_commands(page))
        robot = {p for p in objects if p.startswith("/meshcat/chaosplan/robot/")}
        assert robot == {"/meshcat/chaosplan/robot/collisions/link1_0", "/meshcat/chaosplan/robot/collisions/link2_0"}


def test_viewer_options_are_one_record(tmp_path: Path, scene: dict[str, Any]) -> None:
    """Keywords replace fields of the record; a keyword that is not a field is refused by name, before anything runs."""
    from chaosplan.viewer import LiveViewer, serve, write_html

    assert ViewerOptions.of() == ViewerOptions() and ViewerOptions().n_ghosts == 5 and not ViewerOptions().collision
    base = ViewerOptions(collision=True, t_display=0.5)
    assert ViewerOptions.of(base, n_ghosts=2) == ViewerOptions(collision=True, n_ghosts=2, t_display=0.5)
    assert ViewerOptions.of(base) is base
    with pytest.raises(TypeError, match="ghosts.*ViewerOptions has collision, n_ghosts"):
        ViewerOptions.of(base, ghosts=2)
    run = load_run_folder(make_run(tmp_path / "run", scene))
    for call in (lambda: write_html(run, tmp_path / "v.html", ghost=1), lambda: LiveViewer(run, colision=True),
                 lambda: serve(run, zmq_url="tcp://127.0.0.1:9", nghosts=0)):
        with pytest.raises(TypeError, match="unknown viewer option"):
            call()
    assert not (tmp_path / "v.html").exists()


def test_ghosts_are_the_hulls_of_the_collision_shapes() -> None:
    import coal

    from chaosplan.viewer import ghost_geometry

    robot = load_robot("erd:ur5")
    ghost = ghost_geometry(robot)
    assert [o.name for o in ghost.geometryObjects] == [o.name for o in robot.collision_model.geometryObjects]
    meshes = [i for i, o in enumerate(robot.collision_model.geometryObjects) if isinstance(o.geometry, coal.BVHModelBase)]
    assert len(meshes) == 7  # the UR5's links; its ee_link is a box, kept as it is
    for i, (obj, ghost_obj) in enumerate(zip(robot.collision_model.geometryObjects, ghost.geometryObjects, strict=True)):
        if i in meshes:
            assert isinstance(ghost_obj.geometry, coal.ConvexBase) and not ghost_obj.meshPath
            assert isinstance(obj.geometry, coal.BVHModelBase)  # the robot's own model is untouched
        else:
            assert type(ghost_obj.geometry) is type(obj.geometry)


def test_band_without_samples(tmp_path: Path, scene: dict[str, Any]) -> None:
    pytest.importorskip("meshcat")
    from chaosplan.viewer import scene_html

    objects = _objects(_commands(scene_html(load_run_folder(make_run(tmp_path / "run", scene, "band")))))
    assert {f"/meshcat/chaosplan/ee_path/band/{n}" for n in ("upper", "lower", "surface")} <= set(objects)
    assert not [p for p in objects if "/ghosts/" in p]


def test_missing_mesh_fails_the_view(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    pytest.importorskip("meshcat")
    folder = _missing_mesh_run(tmp_path)
    assert main(["view", str(folder), "--html", str(tmp_path / "v.html")]) == 2
    error = capsys.readouterr().err.strip().splitlines()[-1]  # after a note: no scene.json
    assert error.startswith("chaosplan: error: visual mesh '../meshes/gone.stl' of link 'arm'")
    assert not (tmp_path / "v.html").exists()


@pytest.mark.slow
def test_run_writes_scene_json_and_plan_html(uncertain_run: Any, tmp_path: Path) -> None:
    pytest.importorskip("meshcat")
    from chaosplan.run_writer import write_outputs

    written = {p.name for p in write_outputs(uncertain_run, tmp_path / "out", plots=False)}
    assert {"scene.json", "plan.html", "result.json"} <= written
    scene = json.loads((tmp_path / "out" / "scene.json").read_text())
    assert [o["name"] for o in scene["obstacles"]] == ["post"] and scene["ee_frame"] == "tip"
    assert "/meshcat/chaosplan/obstacles/post" in _objects(_commands((tmp_path / "out" / "plan.html").read_text()))
    written = {p.name for p in write_outputs(uncertain_run, tmp_path / "bare", plots=False, html=False)}
    assert "plan.html" not in written and not (tmp_path / "bare" / "plan.html").exists()


def test_plots_drawn_in_a_forked_child_are_the_files_drawn_in_turn(uncertain_run: Any, tmp_path: Path) -> None:
    """write_outputs' parallel plots: the same files, byte for byte, in the same order, as one after the other."""
    pytest.importorskip("meshcat")
    from chaosplan.run_writer import write_outputs

    if not hasattr(os, "fork"):
        pytest.skip("no fork")
    forked = write_outputs(uncertain_run, tmp_path / "forked", parallel=True)
    serial = write_outputs(uncertain_run, tmp_path / "serial", parallel=False)
    assert [p.name for p in forked] == [p.name for p in serial]
    pngs = [p.name for p in forked if p.suffix == ".png"]
    assert pngs == ["torques.png", "joints.png", "snapshots.png"] and [p.name for p in forked[-2:]] == ["plan.html", "result.json"]
    for name in pngs:
        assert (tmp_path / "forked" / name).read_bytes() == (tmp_path / "serial" / name).read_bytes(), name


def test_a_failing_or_killed_plots_child_is_an_error_and_no_result_json(uncertain_run: Any, tmp_path: Path,
                                                                        monkeypatch: pytest.MonkeyPatch) -> None:
    pytest.importorskip("meshcat")
    import chaosplan.run_writer as run_writer
    from chaosplan.errors import ChaosplanError

    if not hasattr(os, "fork"):
        pytest.skip("no fork")

    def fails(res: Any, out: Path) -> list[Path]:
        raise ValueError("no ink")

    monkeypatch.setattr(run_writer, "_write_plots", fails)
    with pytest.raises(ChaosplanError, match="writing the plots failed: ValueError: no ink"):
        run_writer.write_outputs(uncertain_run, tmp_path / "fails", parallel=True)
    assert (tmp_path / "fails" / "plan.html").exists() and not (tmp_path / "fails" / "result.json").exists()
    monkeypatch.setattr(run_writer, "_write_plots", lambda res, out: os.kill(os.getpid(), signal.SIGKILL))
    with pytest.raises(ChaosplanError, match="writing the plots failed: ended by signal 9"):
        run_writer.write_outputs(uncertain_run, tmp_path / "killed", parallel=True)
    assert not (tmp_path / "killed" / "result.json").exists()


def _forking(monkeypatch: pytest.MonkeyPatch) -> Any:
    """chaosplan.run_writer, forking whatever threads the earlier tests left (as ``parallel=True`` does), the kernels'
    builder stopped first (as ``chaosplan run`` stops it before it writes): idle threads only, none in a compiler's
    start-up."""
    import chaosplan.run_writer as run_writer
    from chaosplan.compiled import cancel_builds

    if not hasattr(os, "fork"):
        pytest.skip("no fork")
    cancel_builds()
    monkeypatch.setattr(run_writer, "forking_is_safe", lambda: True)
    return run_writer


def test_plots_drawn_by_the_child_forked_before_the_solve_are_the_files_drawn_in_turn(uncertain_run: Any, tmp_path: Path,
                                                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    """chaosplan run's PlotsChild (forked before the solve, sent the evaluation after it): the same files, byte for
    byte, as drawn in turn; and it is reaped."""
    pytest.importorskip("meshcat")
    run_writer = _forking(monkeypatch)
    child = run_writer.PlotsChild.start(uncertain_run.scenario)
    write_outputs = run_writer.write_outputs
    prepared = write_outputs(uncertain_run, tmp_path / "prepared", plots_child=child)
    serial = write_outputs(uncertain_run, tmp_path / "serial", parallel=False)
    assert [p.name for p in prepared] == [p.name for p in serial]
    for name in ("torques.png", "joints.png", "snapshots.png"):
        assert (tmp_path / "prepared" / name).read_bytes() == (tmp_path / "serial" / name).read_bytes(), name
    assert child.close() is None
    with pytest.raises(ChildProcessError):
        os.waitpid(child._pid, os.WNOHANG)


def test_a_plots_child_not_asked_to_draw_ends_cleanly_and_a_failing_one_is_an_error(uncertain_run: Any, tmp_path: Path,
                                                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    pytest.importorskip("meshcat")
    from chaosplan.errors import ChaosplanError

    run_writer = _forking(monkeypatch)
    with run_writer.prepared_plots(uncertain_run.scenario) as child:
        assert child is not None
    assert child.close() is None  # closed at the block's end: exit status 0 then, and not again
    with pytest.raises(ChildProcessError):
        os.waitpid(child._pid, os.WNOHANG)
    child = run_writer.PlotsChild.start(uncertain_run.scenario)
    assert child is not None and child.close() == 0 and not (tmp_path / "unused").exists()

    def fails(scn: Any, arrays: Any, out: Path) -> list[Path]:
        raise ValueError("no ink")

    monkeypatch.setattr(run_writer, "_draw_plots", fails)  # before the fork: the child has it
    child = run_writer.PlotsChild.start(uncertain_run.scenario)
    with pytest.raises(ChaosplanError, match="writing the plots failed: ValueError: no ink"):
        run_writer.write_outputs(uncertain_run, tmp_path / "fails", plots_child=child)
    assert (tmp_path / "fails" / "plan.html").exists() and not (tmp_path / "fails" / "result.json").exists()


def test_a_run_whose_solve_fails_ends_its_plots_child(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                      capsys: pytest.CaptureFixture[str]) -> None:
    import chaosplan.runner as runner
    from chaosplan.cli import EXIT_SOLVER
    from chaosplan.errors import PlanningError

    run_writer = _forking(monkeypatch)
    started, closed = [], []
    start, close = run_writer.PlotsChild.start, run_writer.PlotsChild.close
    monkeypatch.setattr(run_writer.PlotsChild, "start", classmethod(lambda cls, scn: started.append(start(scn)) or started[-1]))
    monkeypatch.setattr(run_writer.PlotsChild, "close", lambda self: closed.append(close(self)) or closed[-1])

    def fails(*args: Any, **kwargs: Any) -> Any:
        raise PlanningError("Infeasible_Problem_Detected", 12, 0.5)

    monkeypatch.setattr(runner, "run_scenario", fails)
    assert main(["run", str(CONFIG), "--out", str(tmp_path / "out"), "--quiet"]) == EXIT_SOLVER
    capsys.readouterr()
    assert started[0] is not None and closed == [0] and not (tmp_path / "out").exists()
    with pytest.raises(ChildProcessError):
        os.waitpid(started[0]._pid, os.WNOHANG)


def test_the_plots_are_forked_only_with_no_other_thread() -> None:
    import threading

    from chaosplan.run_writer import forking_is_safe

    before = forking_is_safe()
    assert before == (sys.platform.startswith("linux") and len(os.sched_getaffinity(0)) >= 2
                      and threading.active_count() == 1)
    done = threading.Event()
    other = threading.Thread(target=done.wait)
    other.start()
    try:
        assert not forking_is_safe()
    finally:
        done.set()
        other.join()


# --------------------------------------------------------------------------- #
# The exported HTML in headless Chromium
# --------------------------------------------------------------------------- #
def _chromium(tmp_path: Path, *args: str) -> subprocess.CompletedProcess[str]:
    """Headless Chromium with a fresh profile and no network.

    One retry, with a new profile, when Chromium does not exit in time: on a loaded 2-core
    machine a just-installed Chromium has hung past 180 s once, where it takes 6 s alone.
    """
    def run() -> subprocess.CompletedProcess[str]:
        profile = tmp_path / f"profile-{time.monotonic_ns()}"
        cmd = [str(CHROMIUM), "--headless", "--no-sandbox", "--disable-gpu", "--enable-unsafe-swiftshader",
               "--disable-quic", "--no-first-run", "--disable-background-networking", "--disable-component-update",
               "--disable-sync", f"--user-data-dir={profile}",
               "--proxy-server=127.0.0.1:9", "--host-resolver-rules=MAP * ~NOTFOUND",  # no network
               "--window-size=800,600", "--virtual-time-budget=5000", *args]
        return subprocess.run(cmd, capture_output=True, text=True, timeout=180, check=False)

    try:
        return run()
    except subprocess.TimeoutExpired:
        return run()


_SCENE_TREE_PROBE = """<script>
(function () {
  var out = [];
  function walk(node, path) {
    for (var name in node.children) {
      var child = node.children[name];
      out.push(path + "/" + name + " " + child.object.type + " " + child.object.visible);
      walk(child, path + "/" + name);
    }
  }
  walk(viewer.scene_tree, "");
  var pre = document.createElement("pre");
  pre.id = "scene-tree";
  pre.textContent = out.join("\\n");
  document.body.appendChild(pre);
})();
</script>
</body>"""


@needs_chromium
def test_exported_html_renders_in_headless_chromium(tmp_path: Path, scene: dict[str, Any]) -> None:
    pytest.importorskip("meshcat")
    folder = make_run(tmp_path / "run", scene)
    page = tmp_path / "view.html"
    assert main(["view", str(folder), "--html", str(page)]) == 0

    # The scene tree the page built (its JavaScript ran, from the file alone).
    probe = tmp_path / "probe.html"
    probe.write_text(page.read_text().replace("</body>", _SCENE_TREE_PROBE))
    dom = _chromium(tmp_path, "--dump-dom", probe.as_uri())
    match = re.search(r'<pre id="scene-tree">(.*?)</pre>', dom.stdout, re.DOTALL)
    assert match, dom.stderr[-2000:]
    tree = match.group(1).replace("&lt;", "<").replace("&gt;", ">")
    for link in ARM_VISUAL_LINKS:
        assert f"/meshcat/chaosplan/robot/visuals/{link}_0/<object> Mesh true" in tree
    assert "/meshcat/chaosplan/obstacles/post/<object> Mesh true" in tree
    assert "/meshcat/chaosplan/half_spaces/0/<object> Mesh true" in tree

    # What it shows: not blank, and the robot's and the post's colours are on screen.
    shot = tmp_path / "view.png"
    _chromium(tmp_path, f"--screenshot={shot}", page.as_uri())
    img = matplotlib.image.imread(shot)[..., :3]  # (600, 800, 3) in [0, 1]
    assert img.shape == (600, 800, 3)
    assert float(img.std()) > 0.05
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    background = np.median(img.reshape(-1, 3), axis=0)
    assert np.mean(np.abs(img - background).sum(axis=2) > 0.1) > 0.02
    link1 = (b > 0.5) & (b - r > 0.3) & (b - g > 0.15)  # URDF: blue 0.2 0.4 0.8
    link2 = (r > 0.6) & (r - b > 0.4) & (g > 0.3) & (g < 0.7)  # URDF: orange 0.9 0.5 0.1
    post = (r > 0.5) & (r - g > 0.3) & (r - b > 0.3) & (g < 0.35)  # the viewer's obstacle red
    assert link1.sum() > 300 and link2.sum() > 300 and post.sum() > 300, (link1.sum(), link2.sum(), post.sum())


# --------------------------------------------------------------------------- #
# The live viewer
# --------------------------------------------------------------------------- #
def _alive(pid: int) -> bool:
    """Whether a process exists and is not a zombie."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    stat = Path(f"/proc/{pid}/stat")
    return not (stat.is_file() and stat.read_text().rsplit(")", 1)[1].split()[0] == "Z")


def _children(pid: int) -> list[int]:
    out: list[int] = []
    for task in Path(f"/proc/{pid}/task").iterdir():
        out += [int(c) for c in (task / "children").read_text().split()]
    return out


def _wait_until(predicate: Callable[[], bool], timeout_s: float = 10.0) -> bool:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(0.05)
    return predicate()


def test_live_viewer_on_loopback_shuts_down_cleanly(tmp_path: Path, scene: dict[str, Any]) -> None:
    pytest.importorskip("meshcat")
    from chaosplan.viewer import LiveViewer

    run = load_run_folder(make_run(tmp_path / "run", scene, "forward"))
    with LiveViewer(run, n_ghosts=2) as viewer:
        pid = viewer.server_pid
        assert pid is not None and _alive(pid)
        assert viewer.url.startswith("http://127.0.0.1:")
        with urllib.request.urlopen(viewer.url, timeout=10) as response:
            assert b"MeshCat" in response.read()
        for q in ([0.0, 0.0], [0.4, -0.8], [-0.5, 1.2]):
            viewer.display(np.array(q))
        viewer.display_time(0.5 * T_F)
        with pytest.raises(ViewerError):
            viewer.display(np.zeros(3))
    assert _wait_until(lambda: not _alive(pid))
    viewer.close()  # idempotent


def test_live_viewer_that_fails_to_build_stops_its_server(tmp_path: Path) -> None:
    pytest.importorskip("meshcat")
    from chaosplan.viewer import LiveViewer

    folder = _missing_mesh_run(tmp_path)
    run = load_run_folder(folder)
    before = set(_children(os.getpid()))
    with pytest.raises(MeshNotFoundError):
        LiveViewer(run)
    assert _wait_until(lambda: not [c for c in set(_children(os.getpid())) - before if _alive(c)])


def test_view_command_serves_until_ctrl_c(tmp_path: Path, scene: dict[str, Any]) -> None:
    pytest.importorskip("meshcat")
    folder = make_run(tmp_path / "run", scene)
    proc = subprocess.Popen([sys.executable, "-m", "chaosplan.cli", "view", str(folder)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        ready, _, _ = select.select([proc.stdout], [], [], 120.0)
        assert ready, "no URL printed"
        line = proc.stdout.readline()
        match = re.search(r"at (http://127\.0\.0\.1:\d+/\S*) ", line)
        assert match, line + proc.stderr.read() if proc.poll() is not None else line
        with urllib.request.urlopen(match.group(1), timeout=10) as response:
            assert response.status == 200
        servers = _children(proc.pid)
        assert servers and all(_alive(s) for s in servers)
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, err
    assert "viewer stopped" in out and "Traceback" not in err
    assert _wait_until(lambda: not any(_alive(s) for s in servers))


def test_zmq_url_connects_to_a_running_server_and_leaves_it_running(tmp_path: Path, scene: dict[str, Any]) -> None:
    pytest.importorskip("meshcat")
    from meshcat.servers.zmqserver import start_zmq_server_as_subprocess

    from chaosplan.viewer import LiveViewer

    run = load_run_folder(make_run(tmp_path / "run", scene))
    server, zmq_url, web_url = start_zmq_server_as_subprocess()
    try:
        with LiveViewer(run, zmq_url=zmq_url) as viewer:
            assert viewer.server_pid is None and viewer.url == web_url
            viewer.display(np.array([0.3, 0.3]))
        assert server.poll() is None  # not ours to stop
    finally:
        server.kill()
        server.wait()
        for pipe in (server.stdout, server.stderr):
            pipe.close()
    # nothing answers there now: a clear error, not a hang
    with pytest.raises(ViewerError, match="no meshcat server"):
        LiveViewer(run, zmq_url=zmq_url)
