"""Every shipped config and robot loads; bad input is refused with a clear, located message.

``chaosplan check`` validates a config, loads the robot, builds the uncertainty
model, the gPC collocation and the NLP without solving. A bad config gives a
:class:`~chaosplan.errors.ConfigError` carrying the dotted key path (names that do
not exist give a :class:`~chaosplan.errors.RobotError` listing those that do, an
unphysical distribution a :class:`~chaosplan.errors.DistributionError` naming the
parameter), and the command line prints one line ``chaosplan: error: ...`` and
returns 2, never a traceback.
"""

from __future__ import annotations

import json
import math
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from chaosplan import cli
from chaosplan.config import load_config, parse_config
from chaosplan.errors import ChaosplanError, ConfigError, DistributionError, RobotError
from chaosplan.formulations import get_formulation
from chaosplan.robot import load_robot
from chaosplan.scenario import build_scenario

from conftest import CONFIGS, ROBOTS, UNCERTAIN_CONFIG, config_dict

CONFIG_FILES = sorted(CONFIGS.glob("*.yaml"))
ROBOT_FILES = sorted(ROBOTS.glob("*.urdf"))


def test_there_are_configs_and_robots() -> None:
    assert len(CONFIG_FILES) >= 2 and len(ROBOT_FILES) >= 2


# --------------------------------------------------------------------------- shipped files
def _limited_joints(model: Any, cfg: Any, joints: list[int]) -> tuple[int, int]:
    """How many of ``joints`` have a position limit and a velocity limit the config keeps."""
    lo, hi, vmax = (np.asarray(a, dtype=float) for a in (model.lowerPositionLimit, model.upperPositionLimit, model.velocityLimit))
    n_q = sum(1 for i in joints if np.isfinite(lo[i]) and np.isfinite(hi[i]) and lo[i] < hi[i]) if cfg.constraints.joint_limits else 0
    n_v = sum(1 for i in joints if np.isfinite(vmax[i]) and vmax[i] > 0) if cfg.constraints.velocity_limits else 0
    return n_q, n_v


def expected_nlp_size(cfg: Any, scn: Any) -> tuple[int, dict[str, int]]:
    """``(n_x, {constraint group: size})`` of the NLP of a config, from the config and the robot.

    Written from the formulations (inverse: the free control points of q, the
    node constraints and the joint and velocity bounds on the control points; forward and hybrid: Hermite-Simpson states of every
    collocation point's robot at the N nodes and N - 1 midpoints), with N =
    ``trajectory.n_nodes``, n_cp the collocation points of an uncertain plan (1 if
    deterministic), nv the robot's joints. The variable names are left out: only
    their total counts.
    """
    tr = cfg.trajectory
    N, n_ctrl, M = tr.n_nodes, tr.n_ctrl, tr.n_nodes - 1
    model = scn.robot.model
    nv = model.nv
    uncertain = cfg.mode == "uncertain"
    n_cp = (cfg.gpc.n_points or scn.gpc.n_cp) if uncertain else 1
    alpha = cfg.constraints.alpha
    n_free = n_ctrl - 2 * (3 if tr.zero_end_acceleration else 2)  # control points fixed by q0, v0 (a0), qf, vf (af)
    geometries = cfg.constraints.collision.geometries
    # The configured obstacles and those of constraints.scene (its links' collision elements, tested in test_scene.py).
    n_pairs = len(scn.obstacles) * (len(geometries) if geometries is not None else scn.robot.collision_model.ngeoms)
    if scn.self_collision is not None:  # the robot's own pairs (the SRDF's rule, tested in test_self_collision.py)
        n_pairs += len(scn.self_collision.kept)
    kernels = get_formulation(cfg.formulation).kernels(scn)  # per-node kernels: node values lifted into variables
    frames = [(i, f) for i, hs in enumerate(cfg.constraints.half_spaces) for f in hs.frames]
    n_x = 1 if not isinstance(cfg.task.t_f, float) else 0  # a free t_f
    g: dict[str, int] = {}

    def terminal(n_j: int) -> dict[str, int]:
        """The terminal groups of ``n_j`` integrated joints: the mean end state (``hard_mean: error``: the mean
        terminal error, 3 for a frame of a spatial arm) and the variance bound."""
        out = {}
        term = cfg.terminal
        if term.hard_mean:
            out["terminal_mean"] = {"q": n_j, "q_qdot": 2 * n_j, "frame": 3}[term.error] if term.hard_mean == "error" else 2 * n_j
        if term.variance_max is not None and uncertain:
            out["terminal_variance"] = 1
        return out

    def geometry(groups: dict[str, int]) -> int:
        """Add the half-space and collision groups of a plan whose states are integrated; returns their variables."""
        extra = 0
        for i, f in frames:  # nodes 1 .. N-1, on mu - alpha sigma when uncertain
            if uncertain and alpha > 0:
                extra += M
                groups[f"sigma_half_space_{i}_{f}:epigraph"] = M
            groups[f"half_space[{i}]:{f}"] = M
        if n_pairs and not uncertain:
            groups["collision"] = n_pairs * M
        elif n_pairs and (cfg.constraints.collision.form == "configuration" or alpha == 0):
            k = 2 if alpha > 0 else 1  # the configurations mu_q + alpha sigma_q and mu_q - alpha sigma_q
            extra += nv * k * M
            groups.update({"q_collision:definition": nv * k * M, "collision": n_pairs * k * M})
        elif n_pairs:
            raise NotImplementedError("collision.form 'distance': extend expected_nlp_size")
        return extra
    if cfg.formulation == "inverse":
        n_x += n_free * nv
        if kernels:  # q, v, a at the nodes in normalised time
            n_x += 3 * N * nv
            g.update({f"lift:{k}_nodes": N * nv for k in "qva"})
        if uncertain:  # mu +/- alpha sigma of tau at every node, sigma an epigraph variable
            n_x += nv * N
            g.update(sigma_epigraph=nv * N, torque_upper=nv * N, torque_lower=nv * N)
        else:
            g["torque"] = nv * N
        n_q, n_v = _limited_joints(model, cfg, list(range(nv)))
        # On the control points (convex hull): every one of q; the n_ctrl - 1 of dq/ds, above and below.
        g.update({k: n for k, n in (("joint_limits", n_q * n_ctrl), ("velocity_limits", 2 * n_v * (n_ctrl - 1))) if n})
        g.update({f"half_space[{i}]:{f}": N for i, f in frames})
        if n_pairs:
            g["collision"] = n_pairs * N
    elif cfg.formulation == "forward":
        n_x += n_ctrl * nv + 2 * nv * n_cp * (N + M)  # torque control points; states at nodes and midpoints
        g.update(dynamics_midpoint=2 * nv * n_cp * M, dynamics_simpson=2 * nv * n_cp * M, torque=n_ctrl * nv)
        g.update(terminal(nv))
        n_x += geometry(g)
    elif cfg.formulation == "closed_loop":
        c = cfg.controller
        h = cfg.hybrid
        n_a = nv if h is None else (len(h.actuated) if h.actuated is not None else nv - len(h.unactuated))
        n_x += n_free * nv + 2 * nv * n_cp * (N + M)  # the reference's free control points; every point's states
        n_x += n_ctrl * n_a if c.feedforward == "spline" else 0
        if c.optimize_gains:  # the free entries (diagonal: one per actuated joint; a matrix: every entry) per gain point
            n_x += sum((n_a if not isinstance(k[0], list) else n_a * nv) * c.gain_points for k in (c.kp, c.kd))
        g.update(dynamics_midpoint=2 * nv * n_cp * M, dynamics_simpson=2 * nv * n_cp * M)
        if kernels:  # the controller law's torques, which ABA's kernel takes
            n_x += n_a * n_cp * (N + M)
            g.update({f"lift:tau_{w}_{k}": n * n_a for k in range(n_cp) for w, n in (("nodes", N), ("mid", M))})
        T = n_a * (2 * N - 1)  # the applied torques at the nodes and midpoints
        if uncertain and alpha > 0:
            n_x += T
            g.update({"sigma_tau:epigraph": T, "torque_upper": T, "torque_lower": T})
        else:
            g["torque"] = T
        g.update(terminal(nv))
        n_x += geometry(g)
    else:
        h = cfg.hybrid
        n_a = len(h.actuated) if h.actuated is not None else nv - len(h.unactuated)
        n_u = nv - n_a
        n_x += n_free * n_a + 2 * n_u * n_cp * (N + M)  # actuated control points; unactuated states
        g.update(dynamics_midpoint=2 * n_u * n_cp * M, dynamics_simpson=2 * n_u * n_cp * M)
        T = n_a * (2 * N - 1)  # actuated torques at the nodes and midpoints
        if uncertain and alpha > 0:
            n_x += T
            g.update({"sigma_tau:epigraph": T, "torque_upper": T, "torque_lower": T})
        else:
            g["torque"] = T
        actuated = [i for i, n in enumerate(scn.robot.joint_names) if (n in h.actuated if h.actuated is not None else n not in h.unactuated)]
        n_q, n_v = _limited_joints(model, cfg, actuated)
        g.update({k: n * N for k, n in (("actuated_joint_limits", n_q), ("actuated_velocity_limits", n_v)) if n})
        g.update(terminal(n_u))
        if "power" in cfg.objective.terms:  # |p| = slack >= +-p at every quadrature point
            n_quad = cfg.gpc.quadrature_points ** len(cfg.uncertainty.parameters) if uncertain else 1
            n_x += n_quad * T
            g.update({"power_slack:upper": n_quad * T, "power_slack:lower": n_quad * T})
    return n_x, g


@pytest.mark.parametrize("path", CONFIG_FILES, ids=[p.name for p in CONFIG_FILES])
def test_config_loads_validates_and_builds_its_nlp(path: Path, capsys) -> None:
    cfg, base = load_config(path)
    assert base == CONFIGS
    scn = build_scenario(cfg, base)
    problem = get_formulation(cfg.formulation).build(scn).problem
    # The NLP has exactly the constraint groups the config asks for, of the sizes the
    # transcription gives, and the variables' count (nodes, control points, n_cp, nv).
    n_x, groups = expected_nlp_size(cfg, scn)
    built = {name: sl.stop - sl.start for name, sl in problem.group_slices.items()}
    assert built == groups
    assert (problem.n_x, problem.n_g) == (n_x, sum(groups.values()))
    assert cli.main(["check", str(path)]) == 0
    out = capsys.readouterr().out
    assert out.startswith(f"{path}: ok")
    assert f"NLP {n_x} variables, {sum(groups.values())} constraints" in out


def _rpy_matrix(rpy: list[float]) -> np.ndarray:
    return Rotation.from_euler("xyz", rpy).as_matrix()  # URDF: R = Rz(yaw) Ry(pitch) Rx(roll)


def _floats(text: str | None, default: str = "0 0 0") -> list[float]:
    return [float(x) for x in (text or default).split()]


@pytest.mark.parametrize("path", ROBOT_FILES, ids=[p.name for p in ROBOT_FILES])
def test_robot_loads_with_a_massless_tip_at_the_end_of_the_last_link(path: Path) -> None:
    robot = load_robot(path.stem)
    assert robot.urdf_path == path.resolve()
    model = robot.model
    assert model.existFrame("tip")
    tip = model.frames[model.getFrameId("tip")]
    last_joint = model.njoints - 1
    assert tip.parentJoint == last_joint

    # Read the URDF ourselves: the tip link has no mass, the last moving link is a
    # cylinder whose far end is where the tip sits (in the last joint's frame).
    root = ET.parse(path).getroot()
    links = {link.get("name"): link for link in root.findall("link")}
    tip_inertial = links["tip"].find("inertial")
    assert tip_inertial is None or float(tip_inertial.find("mass").get("value")) == 0.0
    assert tip.inertia.mass == 0.0  # Pinocchio keeps a fixed link's own inertia on its frame

    joint_name = str(model.names[last_joint])
    joint = next(j for j in root.findall("joint") if j.get("name") == joint_name)
    last_link = links[joint.find("child").get("link")]
    collision = last_link.find("collision")
    origin = collision.find("origin")
    length = float(collision.find("geometry/cylinder").get("length"))
    R = _rpy_matrix(_floats(origin.get("rpy")))
    far_end = np.asarray(_floats(origin.get("xyz"))) + R @ np.array([0.0, 0.0, length / 2])
    np.testing.assert_allclose(tip.placement.translation, far_end, atol=1e-9)
    # A uniform rod: its COM halfway to the tip, the body's mass that of the URDF link.
    inertial = last_link.find("inertial")
    assert model.inertias[last_joint].mass == pytest.approx(float(inertial.find("mass").get("value")))
    np.testing.assert_allclose(model.inertias[last_joint].lever, far_end / 2, atol=1e-9)
    assert robot.collision_model.ngeoms == len(root.findall("link/collision"))


# --------------------------------------------------------------------------- bad configs
def _set(d: dict[str, Any], dotted: str, value: Any) -> None:
    keys = dotted.split(".")
    for k in keys[:-1]:
        d = d[int(k)] if isinstance(d, list) else d[k]
    last = keys[-1]
    if isinstance(d, list):
        d[int(last)] = value
    else:
        d[last] = value


def _load_check(d: dict[str, Any]) -> None:
    """What ``chaosplan check`` does with a config."""
    get_formulation("inverse").build(build_scenario(parse_config(d), CONFIGS))


# (edit, value, expected error type, expected key path or None, words the message must contain)
BAD_CONFIGS = {
    "unknown top-level key": ("foo", 1, ConfigError, "foo", ["unknown key"]),
    "unknown nested key": ("task.foo", 1, ConfigError, "task.foo", ["unknown key"]),
    "wrong type": ("trajectory.n_ctrl", "many", ConfigError, "trajectory.n_ctrl", ["integer"]),
    "wrong type of a list": ("task.q0", "up", ConfigError, "task.q0", ["list"]),
    "not a number": ("constraints.alpha", [1], ConfigError, "constraints.alpha", ["number"]),
    "bad mode": ("mode", "robust", ConfigError, "mode", ["deterministic", "uncertain"]),
    "q0 of the wrong length": ("task.q0", [0.1, 0.2, 0.3], ConfigError, "task.q0", ["2", "3"]),
    "qf of the wrong length": ("task.qf", [0.1], ConfigError, "task.qf", ["2", "1"]),
    "torque bounds of the wrong length": ("constraints.torque.upper", [10], ConfigError, "constraints.torque.upper", ["2"]),
    "unknown robot": ("robot.urdf", "no_such_robot", RobotError, None, ["no_such_robot", "planar_2link", "double_pendulum", "erd:ur5"]),
    "unknown frame in half_spaces": ("constraints.half_spaces.0.frames", ["joint2", "elbow"], ConfigError, "constraints.half_spaces[0].frames[1]", ["elbow", "joint2", "tip", "link1"]),
    "unknown frame of a payload": ("uncertainty.parameters.0.frame", "hand", RobotError, None, ["hand", "tip"]),
    "unknown objective term": ("objective.terms", {"speed": 1.0}, ConfigError, "objective.terms.speed", ["time", "effort", "power", "jerk"]),
    "time objective with fixed t_f": ("task.t_f", 1.5, ConfigError, "objective.terms.time", ["free"]),
    "unknown parameter key": ("uncertainty.parameters.0.mass", 1.0, ConfigError, "uncertainty.parameters[0].mass", ["unknown key"]),
    "normal distribution on a mass": (
        "uncertainty.parameters.0.distribution", {"type": "normal", "mean": 1.0, "std": 0.5},
        DistributionError, None, ["payload_mass", "normal", "mass <= 0"],
    ),
    # The paper's "variance 0.5" read literally: U with mean 1, std sqrt(0.5) reaches 1 - sqrt(1.5) < 0.
    "uniform reaching a mass <= 0": (
        "uncertainty.parameters.0.distribution", {"type": "uniform", "mean": 1.0, "std": math.sqrt(0.5)},
        DistributionError, None, ["payload_mass", "mass <= 0", f"{1 - math.sqrt(1.5):g}"],
    ),
}  # fmt: skip


@pytest.mark.parametrize("case", list(BAD_CONFIGS), ids=list(BAD_CONFIGS))
def test_bad_config_is_refused_with_its_key_path(case: str) -> None:
    key, value, kind, path, words = BAD_CONFIGS[case]
    d = config_dict(UNCERTAIN_CONFIG)
    _set(d, key, value)
    with pytest.raises(kind) as err:
        _load_check(d)
    if path is not None:
        assert err.value.path == path
        assert str(err.value).startswith(f"{err.value.path}: ")
    for word in words:
        assert word in str(err.value), (word, str(err.value))


def _assert_one_error_line(err: str) -> str:
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1, lines
    assert lines[0].startswith("chaosplan: error: ")
    return lines[0]


@pytest.mark.parametrize("case", list(BAD_CONFIGS), ids=list(BAD_CONFIGS))
def test_cli_check_of_a_bad_config_prints_one_line_and_returns_2(case: str, tmp_path: Path, capsys) -> None:
    key, value, _, _, words = BAD_CONFIGS[case]
    d = config_dict(UNCERTAIN_CONFIG)
    _set(d, key, value)
    path = tmp_path / "bad.yaml"
    path.write_text(json.dumps(d))  # JSON is YAML
    assert cli.main(["check", str(path)]) == cli.EXIT_ERROR
    captured = capsys.readouterr()
    line = _assert_one_error_line(captured.err)
    assert words[0] in line
    assert captured.out == ""


def test_missing_config_file(tmp_path: Path, capsys) -> None:
    missing = tmp_path / "nothere.yaml"
    with pytest.raises(ConfigError, match="not found"):
        load_config(missing)
    assert cli.main(["check", str(missing)]) == cli.EXIT_ERROR
    assert "nothere.yaml" in _assert_one_error_line(capsys.readouterr().err)
    assert cli.main(["run", str(missing), "--out", str(tmp_path / "out")]) == cli.EXIT_ERROR
    _assert_one_error_line(capsys.readouterr().err)
    assert not (tmp_path / "out").exists()


BROKEN_YAML = "name: broken\nrobot: {urdf: planar_2link\ntask: [\n"


def test_yaml_syntax_error_is_a_config_error(tmp_path: Path) -> None:
    path = tmp_path / "broken.yaml"
    path.write_text(BROKEN_YAML)
    with pytest.raises(ConfigError, match="not valid YAML"):
        load_config(path)


def test_cli_yaml_syntax_error_prints_one_line(tmp_path: Path, capsys) -> None:
    path = tmp_path / "broken.yaml"
    path.write_text(BROKEN_YAML)
    assert cli.main(["check", str(path)]) == cli.EXIT_ERROR
    line = _assert_one_error_line(capsys.readouterr().err)
    assert "line 2" in line or "line 3" in line


def test_top_level_must_be_a_mapping(tmp_path: Path, capsys) -> None:
    path = tmp_path / "list.yaml"
    path.write_text("- 1\n- 2\n")
    with pytest.raises(ConfigError, match="mapping"):
        load_config(path)
    assert cli.main(["check", str(path)]) == cli.EXIT_ERROR
    _assert_one_error_line(capsys.readouterr().err)


def test_free_time_out_of_order_names_the_problem() -> None:
    d = config_dict(UNCERTAIN_CONFIG)
    d["task"]["t_f"] = {"free": True, "initial": 0.1, "lower": 0.3}
    with pytest.raises(ConfigError) as err:
        parse_config(d)
    assert err.value.path == "task.t_f"
    assert "lower <= initial <= upper" in str(err.value)


def test_negative_fixed_time_is_refused() -> None:
    d = config_dict(UNCERTAIN_CONFIG)
    d["task"]["t_f"] = -1.0
    with pytest.raises(ConfigError) as err:
        parse_config(d)
    assert err.value.path == "task.t_f" and "greater than 0" in str(err.value)


def test_angles_as_expressions_in_pi() -> None:
    cfg = parse_config(config_dict(UNCERTAIN_CONFIG))
    assert cfg.task.q0 == [pytest.approx(math.pi / 6)] * 2
    d = config_dict(UNCERTAIN_CONFIG)
    d["task"]["q0"] = ["__import__('os')", 0]
    with pytest.raises(ConfigError) as err:
        parse_config(d)
    assert err.value.path == "task.q0[0]"


# --------------------------------------------------------------------------- bad URDF
BROKEN_URDF = '<?xml version="1.0"?>\n<robot name="broken"><link name="a"><joint name="j" type="revolute">\n'


@pytest.fixture
def broken_urdf(tmp_path: Path) -> Path:
    path = tmp_path / "broken.urdf"
    path.write_text(BROKEN_URDF)
    return path


def test_broken_urdf_is_a_robot_error(broken_urdf: Path) -> None:
    with pytest.raises(RobotError, match="broken.urdf"):
        load_robot(str(broken_urdf))


def test_cli_check_with_a_broken_urdf_returns_2(broken_urdf: Path, capsys) -> None:
    d = config_dict(UNCERTAIN_CONFIG)
    d["robot"]["urdf"] = broken_urdf.name  # relative to the config's folder
    path = broken_urdf.parent / "uses_broken.yaml"
    path.write_text(json.dumps(d))
    assert cli.main(["check", str(path)]) == cli.EXIT_ERROR
    line = _assert_one_error_line(capsys.readouterr().err)
    assert "broken.urdf" in line


def test_errors_are_chaosplan_errors() -> None:
    for kind in (ConfigError, RobotError, DistributionError):
        assert issubclass(kind, ChaosplanError)
