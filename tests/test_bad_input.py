"""Bad values stop where the scenario is resolved: non-finite numbers in configs, broken robots.

Configs: every numeric leaf of every bundled config, set to NaN, +inf and -inf, is
refused by :func:`chaosplan.config.parse_config` with a
:class:`~chaosplan.errors.ConfigError` naming its key path (``task.qf[1]``), except
an infinity where one is meaningful (a torque bound on its own side: no bound).
Parse only, no robot and no NLP: hundreds of cases in a few seconds. A few go
through ``chaosplan check``: exit 2 and one line ``chaosplan: error: <key path>: ...``.

Robots: broken copies of ``robots/planar_2link.urdf`` (a negative, NaN, infinite or
non-numeric mass, a negative, indefinite, non-finite or triangle-violating inertia,
rotational inertia without mass, a missing collision or visual mesh) each give a
:class:`~chaosplan.errors.RobotError` naming the link (and the mesh file) before
Pinocchio reads the URDF, and ``chaosplan check`` of a config using one returns 2
with one line and no traceback.
"""

from __future__ import annotations

import copy
import json
import math
import sys
from pathlib import Path
from typing import Any, Iterator

import numpy as np
import pinocchio as pin
import pytest
import yaml
from pydantic import ValidationError

from chaosplan import cli
from chaosplan.config import INFINITY_ALLOWED, TaskConfig, TorqueBounds, is_number, key_path, load_config, parse_config
from chaosplan.errors import ConfigError, RobotError
from chaosplan.robot import check_model_inertias, inertia_problem, load_robot

from conftest import CONFIGS, ROBOTS, UNCERTAIN_CONFIG, config_dict

CONFIG_FILES = sorted(CONFIGS.glob("*.yaml"))
NON_FINITE = {"nan": math.nan, "inf": math.inf, "-inf": -math.inf}




def numeric_leaves(data: Any, loc: tuple[Any, ...] = ()) -> Iterator[tuple[Any, ...]]:
    """The locations (keys and list indices) of every numeric leaf of a config mapping."""
    if isinstance(data, dict):
        for key, value in data.items():
            yield from numeric_leaves(value, (*loc, key))
    elif isinstance(data, list):
        for i, value in enumerate(data):
            yield from numeric_leaves(value, (*loc, i))
    elif is_number(data):
        yield loc




def with_value(d: dict[str, Any], loc: tuple[Any, ...], value: Any) -> dict[str, Any]:
    d = copy.deepcopy(d)
    node = d
    for part in loc[:-1]:
        node = node[part]
    node[loc[-1]] = value
    return d


def infinity_meant(loc: tuple[Any, ...], value: float) -> bool:
    """Whether ``value`` (an infinity) is meaningful at ``loc``: a torque bound on its own side."""
    return INFINITY_ALLOWED.get(tuple(p for p in loc if not isinstance(p, int))) == value


LEAVES = [(path, loc) for path in CONFIG_FILES for loc in numeric_leaves(config_dict(path))]


def test_every_config_has_numeric_leaves_of_every_section() -> None:
    by_config = {path: {loc[0] for p, loc in LEAVES if p == path} for path in CONFIG_FILES}
    for path, sections in by_config.items():
        assert {"task", "trajectory", "objective", "constraints", "uncertainty"} <= sections, (path.name, sections)
    paths = {key_path(loc) for _, loc in LEAVES}
    # the cases of the mutation campaign that were accepted, among others
    for wanted in ("task.qf[1]", "constraints.torque.lower[0]", "constraints.torque.upper[1]", "constraints.half_spaces[0].normal[0]",
                   "constraints.half_spaces[0].offset", "objective.terms.effort", "solver.initial_guess.offset[1]",
                   "solver.initial_guess.cycles", "uncertainty.parameters[0].distribution.std", "constraints.obstacles[0].position[1]"):
        assert wanted in paths, wanted
    assert len(LEAVES) > 250


@pytest.mark.parametrize(("path", "loc"), LEAVES, ids=[f"{p.stem}:{key_path(loc)}" for p, loc in LEAVES])
def test_non_finite_value_is_refused_by_its_key_path(path: Path, loc: tuple[Any, ...]) -> None:
    d = config_dict(path)
    parse_config(d)  # the config itself is fine
    for label, value in NON_FINITE.items():
        bad = with_value(d, loc, value)
        if not math.isnan(value) and infinity_meant(loc, value):
            cfg = parse_config(bad)  # no bound on this joint
            assert cfg.model_dump()["constraints"]["torque"][loc[2]][loc[3]] == value
            continue
        with pytest.raises(ConfigError) as err:
            parse_config(bad)
        assert err.value.path == key_path(loc), (label, str(err.value))
        assert "finite" in str(err.value), (label, str(err.value))
        assert str(err.value).startswith(f"{key_path(loc)}: ")


def test_infinity_is_meaningful_only_as_a_torque_bound_on_its_own_side() -> None:
    assert INFINITY_ALLOWED == {("constraints", "torque", "upper"): math.inf, ("constraints", "torque", "lower"): -math.inf}
    d = config_dict(CONFIGS / "double_pendulum_hybrid_power_deterministic.yaml")
    assert parse_config(d).constraints.torque.upper == [10.0, math.inf]  # as bundled: joint2 is unactuated
    for side, wrong in (("upper", -math.inf), ("lower", math.inf)):
        with pytest.raises(ConfigError) as err:
            parse_config(with_value(d, ("constraints", "torque", side, 0), wrong))
        assert err.value.path == f"constraints.torque.{side}[0]" and "infinity (no bound)" in str(err.value)
    # the schema says the same for models built from Python
    assert TorqueBounds(upper=[math.inf], lower=[-math.inf]).upper == [math.inf]
    for kwargs in ({"upper": [-math.inf]}, {"lower": [math.inf]}, {"upper": [math.nan]}):
        with pytest.raises(ValidationError):
            TorqueBounds(**kwargs)


def test_the_schema_refuses_non_finite_numbers_for_models_built_from_python() -> None:
    for qf in ([math.nan, 0.0], [0.0, math.inf]):
        with pytest.raises(ValidationError, match="finite"):
            TaskConfig(q0=[0.0, 0.0], qf=qf, t_f=1.0)
    with pytest.raises(ValidationError, match="finite"):
        TaskConfig(q0=[0.0, 0.0], qf=[0.0, 0.0], t_f=math.inf)


@pytest.mark.parametrize(
    ("text", "words"),
    [("1e400", "not a finite real number"), ("1e200*1e200", "not a finite real number"), ("10.0**400", "overflows"),
     ("(-1)**0.5", "not a finite real number"), ("pi/0", "divides by zero")],
)
def test_expressions_with_a_non_finite_value_are_refused(text: str, words: str) -> None:
    d = config_dict(UNCERTAIN_CONFIG)
    d["task"]["qf"][1] = text
    with pytest.raises(ConfigError) as err:
        parse_config(d)
    assert err.value.path == "task.qf[1]" and "finite" in str(err.value) and words in str(err.value)


def test_a_zero_half_space_normal_is_refused_by_name(tmp_path: Path, capsys) -> None:
    d = config_dict(UNCERTAIN_CONFIG)
    for normal in ([0, 0, 0], [1, 0]):
        with pytest.raises(ConfigError) as err:
            parse_config(with_value(d, ("constraints", "half_spaces", 0, "normal"), normal))
        assert err.value.path == "constraints.half_spaces[0].normal" and "non-zero 3-vector" in str(err.value)
    path = tmp_path / "zero_normal.yaml"
    path.write_text(yaml.safe_dump(with_value(d, ("constraints", "half_spaces", 0, "normal"), [0.0, 0.0, 0.0])))
    assert cli.main(["check", str(path)]) == cli.EXIT_ERROR
    assert _one_error_line(capsys.readouterr()).startswith("chaosplan: error: constraints.half_spaces[0].normal: ")


def _one_error_line(captured: Any) -> str:
    assert "Traceback" not in captured.err and captured.out == ""
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1, lines
    assert lines[0].startswith("chaosplan: error: ")
    return lines[0]


CLI_CASES = [
    ("pick_place_inverse_time.yaml", ("task", "qf", 1), math.nan),  # reached IPOPT: Invalid_Number_Detected, exit 3
    ("pick_place_inverse_time.yaml", ("constraints", "torque", "upper", 0), math.nan),  # became the URDF limit
    ("pick_place_forward_effort.yaml", ("constraints", "half_spaces", 0, "normal", 0), math.inf),
    ("pick_place_forward_effort.yaml", ("constraints", "half_spaces", 0, "offset"), math.nan),
    ("pick_place_forward_variance.yaml", ("objective", "terms", "terminal_variance"), math.nan),
    ("double_pendulum_hybrid_power_deterministic.yaml", ("solver", "initial_guess", "cycles"), math.inf),
    ("double_pendulum_hybrid_power_deterministic.yaml", ("constraints", "torque", "lower", 0), math.inf),  # -inf is meaningful there
    ("pick_place_inverse_time.yaml", ("uncertainty", "parameters", 0, "distribution", "std"), math.nan),
]


@pytest.mark.parametrize(("name", "loc", "value"), CLI_CASES, ids=[f"{n[:-5]}:{key_path(loc)}={v}" for n, loc, v in CLI_CASES])
def test_cli_check_of_a_non_finite_value_prints_its_key_path_and_returns_2(name: str, loc: tuple[Any, ...], value: float,
                                                                          tmp_path: Path, capsys) -> None:
    path = tmp_path / name
    path.write_text(yaml.safe_dump(with_value(config_dict(CONFIGS / name), loc, value)))  # written as .nan / .inf
    assert (".nan" if math.isnan(value) else ".inf") in path.read_text()
    assert cli.main(["check", str(path)]) == cli.EXIT_ERROR
    line = _one_error_line(capsys.readouterr())
    assert line.startswith(f"chaosplan: error: {key_path(loc)}: must be a finite number")


@pytest.mark.parametrize(("loc", "limit"), [(("trajectory", "n_nodes"), 10001), (("trajectory", "n_ctrl"), 1000),
                                           (("gpc", "n_points"), 10000), (("gpc", "quadrature_points"), 100)])
def test_sizes_whose_arrays_would_not_fit_in_memory_are_refused_by_name(loc: tuple[Any, ...], limit: int) -> None:
    d = config_dict(UNCERTAIN_CONFIG)
    with pytest.raises(ConfigError) as err:
        parse_config(with_value(d, loc, 10**9))  # was a MemoryError traceback in build_scenario
    assert err.value.path == key_path(loc) and f"less than or equal to {limit}" in str(err.value)


def test_the_mutation_campaign_passes_on_a_config(capsys, monkeypatch) -> None:
    import importlib.util

    spec = importlib.util.spec_from_file_location("mutate_configs", CONFIGS.parent / "scripts" / "mutate_configs.py")
    assert spec is not None and spec.loader is not None
    script = importlib.util.module_from_spec(spec)
    monkeypatch.setitem(sys.modules, "mutate_configs", script)  # its dataclasses look their module up
    spec.loader.exec_module(script)
    assert script.main(["--check", "--config", "pick_place_inverse_time_deterministic.yaml"]) == 0
    out = capsys.readouterr().out
    assert "accepted with a non-finite value: 0" in out and "crashes (not a ChaosplanError): 0" in out


# --------------------------------------------------------------------------- load_config of a mapping
@pytest.mark.parametrize("path", CONFIG_FILES, ids=[p.name for p in CONFIG_FILES])
def test_load_config_of_a_mapping_gives_what_the_file_gives(path: Path) -> None:
    from_file = load_config(path)
    assert load_config(yaml.safe_load(path.read_text()), base_dir=path.parent) == from_file
    assert load_config(str(path)) == from_file  # str and Path, as before


def test_load_config_of_a_mapping_defaults_to_the_current_folder(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    cfg, base = load_config(config_dict(UNCERTAIN_CONFIG))
    assert base == tmp_path.resolve() and cfg.name == "pick_place_inverse_time"
    with pytest.raises(ConfigError) as err:
        load_config(with_value(config_dict(UNCERTAIN_CONFIG), ("task", "qf", 0), math.nan))
    assert err.value.path == "task.qf[0]"
    with pytest.raises(ConfigError, match="mapping"):
        load_config(42)  # type: ignore[arg-type]


# --------------------------------------------------------------------------- broken robots
_LINK2_INERTIAL = """<inertial>
      <origin xyz="0.5 0 0" rpy="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="0.0001" ixy="0" ixz="0" iyy="0.0833333333333333" iyz="0" izz="0.0833333333333333"/>
    </inertial>"""
_LINK2_COLLISION = '<collision>\n      <origin xyz="0.5 0 0" rpy="0 1.5707963267948966 0"/>\n      <geometry><cylinder radius="0.05" length="1.0"/></geometry>'
_LINK2_VISUAL = '<visual>\n      <origin xyz="0.5 0 0" rpy="0 1.5707963267948966 0"/>\n      <geometry><cylinder radius="0.05" length="1.0"/></geometry>'


def _inertial(mass: str = "1.0", **inertia: str) -> str:
    values = {"ixx": "0.0001", "ixy": "0", "ixz": "0", "iyy": "0.0833333333333333", "iyz": "0", "izz": "0.0833333333333333", **inertia}
    attrs = " ".join(f'{k}="{v}"' for k, v in values.items())
    return f'<inertial>\n      <origin xyz="0.5 0 0" rpy="0 0 0"/>\n      <mass value="{mass}"/>\n      <inertia {attrs}/>\n    </inertial>'


def _mesh(kind_block: str, filename: str) -> str:
    return kind_block.replace('<cylinder radius="0.05" length="1.0"/>', f'<mesh filename="{filename}"/>')


# name: (the link2 text replaced, its replacement, words the message must contain)
BROKEN_ROBOTS = {
    "negative mass": (_LINK2_INERTIAL, _inertial(mass="-1.0"), ["mass -1 kg is negative"]),
    "NaN mass": (_LINK2_INERTIAL, _inertial(mass="nan"), ["mass nan", "not a finite number"]),
    "infinite mass": (_LINK2_INERTIAL, _inertial(mass="inf"), ["mass inf", "not a finite number"]),
    "mass not a number": (_LINK2_INERTIAL, _inertial(mass="heavy"), ["'heavy' is not a number"]),
    "negative inertia": (_LINK2_INERTIAL, _inertial(ixx="-0.0001"), ["not positive semi-definite", "-0.0001"]),
    "inertia not positive definite": (_LINK2_INERTIAL, _inertial(ixy="0.5"), ["not positive semi-definite"]),
    "triangle inequality violated": (_LINK2_INERTIAL, _inertial(izz="0.5"), ["triangle inequality", "0.0001, 0.0833333, 0.5"]),
    "NaN inertia": (_LINK2_INERTIAL, _inertial(iyy="nan"), ["non-finite"]),
    "inertia without mass": (_LINK2_INERTIAL, _inertial(mass="0"), ["mass 0 with rotational inertia"]),
    "missing collision mesh": (_LINK2_COLLISION, _mesh(_LINK2_COLLISION, "meshes/link2.stl"), ["collision mesh 'meshes/link2.stl'", "not found"]),
    "missing package collision mesh": (_LINK2_COLLISION, _mesh(_LINK2_COLLISION, "package://arm/meshes/link2.stl"),
                                       ["collision mesh 'package://arm/meshes/link2.stl'", "not found"]),
    "missing visual mesh": (_LINK2_VISUAL, _mesh(_LINK2_VISUAL, "package://arm/meshes/link2.dae"),
                            ["visual mesh 'package://arm/meshes/link2.dae'", "not found"]),
}  # fmt: skip


def _broken_copy(case: str, folder: Path) -> Path:
    old, new, _ = BROKEN_ROBOTS[case]
    text = (ROBOTS / "planar_2link.urdf").read_text()
    assert text.count(old) == 2  # link1 and link2 are alike: break link2 only
    i = text.rindex(old)
    path = folder / "broken_arm.urdf"
    path.write_text(text[:i] + new + text[i + len(old):])
    return path


@pytest.mark.parametrize("case", list(BROKEN_ROBOTS), ids=list(BROKEN_ROBOTS))
def test_broken_robot_is_a_robot_error_naming_the_link(case: str, tmp_path: Path) -> None:
    urdf = _broken_copy(case, tmp_path)
    with pytest.raises(RobotError) as err:
        load_robot(str(urdf))
    msg = str(err.value)
    assert "link 'link2'" in msg and str(urdf) in msg, msg
    for word in BROKEN_ROBOTS[case][2]:
        assert word in msg, (word, msg)


@pytest.mark.parametrize("case", list(BROKEN_ROBOTS), ids=list(BROKEN_ROBOTS))
def test_cli_check_with_a_broken_robot_returns_2_without_a_traceback(case: str, tmp_path: Path, capfd) -> None:
    urdf = _broken_copy(case, tmp_path)
    d = config_dict(UNCERTAIN_CONFIG)
    d["robot"]["urdf"] = urdf.name  # relative to the config's folder
    path = tmp_path / "uses_broken.yaml"
    path.write_text(json.dumps(d))
    assert cli.main(["check", str(path)]) == cli.EXIT_ERROR
    captured = capfd.readouterr()  # file descriptors: urdfdom's own complaints would show here
    line = _one_error_line(captured)
    assert "link 'link2'" in line and BROKEN_ROBOTS[case][2][0] in line


def test_a_mesh_that_exists_is_found_by_package_relative_and_file_paths(tmp_path: Path) -> None:
    stl = "solid t\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 0.1 0 0\nvertex 0 0.1 0\nendloop\nendfacet\nendsolid t\n"
    (tmp_path / "meshes").mkdir()
    (tmp_path / "meshes" / "link2.stl").write_text(stl)
    text = (ROBOTS / "planar_2link.urdf").read_text()
    i = text.rindex(_LINK2_COLLISION)
    # a URDF named by path has its own folder as package folder, as Pinocchio is told
    for filename in ("meshes/link2.stl", "package://meshes/link2.stl", f"file://{tmp_path}/meshes/link2.stl"):
        urdf = tmp_path / "meshy.urdf"
        urdf.write_text(text[:i] + _mesh(_LINK2_COLLISION, filename) + text[i + len(_LINK2_COLLISION):])
        robot = load_robot(str(urdf))
        assert robot.collision_model.ngeoms == 2
        assert any(Path(g.meshPath) == tmp_path / "meshes" / "link2.stl" for g in robot.collision_model.geometryObjects)


def test_visual_meshes_can_be_left_to_the_caller(tmp_path: Path) -> None:
    urdf = _broken_copy("missing visual mesh", tmp_path)
    robot = load_robot(str(urdf), check_visual_meshes=False)  # e.g. the viewer, which reports them itself
    assert robot.model.nq == 2
    with pytest.raises(RobotError, match="collision mesh"):
        load_robot(str(_broken_copy("missing collision mesh", tmp_path)), check_visual_meshes=False)


def test_the_model_inertias_are_checked_too(tmp_path: Path, monkeypatch) -> None:
    import chaosplan.robot as robot_module

    urdf = _broken_copy("negative mass", tmp_path)
    model = pin.buildModelFromUrdf(str(urdf))  # Pinocchio alone accepts it
    assert model.inertias[2].mass == -1.0
    with pytest.raises(RobotError) as err:
        check_model_inertias(model, "broken_arm")
    assert "joint 'joint2'" in str(err.value) and "link 'link2'" in str(err.value) and "negative" in str(err.value)
    monkeypatch.setattr(robot_module, "check_urdf", lambda *args, **kwargs: None)  # the second line alone
    with pytest.raises(RobotError, match="joint 'joint2'"):
        load_robot(str(urdf))


@pytest.mark.parametrize("name", ["planar_2link", "double_pendulum", "erd:ur5", "erd:panda"])
def test_good_robots_pass_both_checks(name: str) -> None:
    robot = load_robot(name)
    check_model_inertias(robot.model, name)
    for j in range(1, robot.model.njoints):
        assert robot.model.inertias[j].mass > 0


def test_inertia_problem() -> None:
    rod = np.diag([1e-4, 1 / 12, 1 / 12])
    assert inertia_problem(1.0, rod) is None
    assert inertia_problem(0.0, np.zeros((3, 3))) is None  # a massless frame link
    assert inertia_problem(1.0, np.diag([1e-20, 0.0, -5e-20])) is None  # CAD round-off
    assert inertia_problem(1.0, np.diag([0.5, 0.5, 1.0])) is None  # a thin disc: a + b = c
    assert "triangle" in inertia_problem(1.0, np.diag([0.4, 0.5, 1.0]))
    assert "negative" in inertia_problem(-1.0, rod)
    assert "not a finite" in inertia_problem(math.nan, rod)
    assert "non-finite" in inertia_problem(1.0, np.diag([math.inf, 1.0, 1.0]))
    assert "semi-definite" in inertia_problem(1.0, np.array([[1.0, 2.0, 0.0], [2.0, 1.0, 0.0], [0.0, 0.0, 1.0]]))


@pytest.mark.parametrize(("key", "value", "path"), [
    ("terms", {"effort": -1.0}, "objective.terms.effort"),
    ("joint_weights", [1.0, -0.5], "objective.joint_weights"),
])
def test_a_negative_objective_weight_is_refused(key: str, value: Any, path: str) -> None:
    """A negative weight would maximise its term: refused by name before anything is built."""
    d = config_dict(UNCERTAIN_CONFIG)
    d["objective"][key] = value
    with pytest.raises(ConfigError) as err:
        parse_config(d)
    assert err.value.path == path and ">= 0" in str(err.value)


def test_unquoted_yaml_switches_are_the_words_meant_and_other_values_refused() -> None:
    """YAML 1.1 reads ``compile: on`` as True: the auto / on / off settings take it as "on" (and off, no as "off")."""
    d = config_dict(UNCERTAIN_CONFIG)
    d["solver"] = yaml.safe_load("{compile: on, effort_start: off}")
    assert d["solver"] == {"compile": True, "effort_start": False}  # what the YAML parser hands over
    solver = parse_config(d).solver
    assert (solver.compile, solver.effort_start) == ("on", "off")
    d["solver"] = {"compile": 1}
    with pytest.raises(ConfigError, match="solver.compile"):
        parse_config(d)


# --------------------------------------------------------------------------- free-form mappings: wrong types
#: Values of the wrong type for any field of a free-form mapping (every field takes a string, a number or a list of numbers).
WRONG_TYPES = [["m"], {"x": 1}, True, None, [{"x": 1}, 0, 0], [[1, 2, 3]], [1, 2, {"a": 1}], ["a", "b", "c"]]


def _free_form_mappings() -> list[tuple[str, Any, dict[str, Any]]]:
    """Every payload, uncertain parameter and obstacle of the bundled configs, with the function build_scenario reads it by."""
    from chaosplan.collision import Obstacle
    from chaosplan.uncertainty import parameters_from_dict, payload_from_dict

    out = []
    for path in CONFIG_FILES:
        d = config_dict(path)
        for i, p in enumerate(d["robot"].get("payloads", [])):
            out.append((f"{path.stem}:robot.payloads[{i}]", payload_from_dict, p))
        for i, p in enumerate(d.get("uncertainty", {}).get("parameters", [])):
            out.append((f"{path.stem}:uncertainty.parameters[{i}]", parameters_from_dict, p))
        for i, o in enumerate(d.get("constraints", {}).get("obstacles", [])):
            out.append((f"{path.stem}:constraints.obstacles[{i}]", lambda o, p: Obstacle.from_dict(o, p, CONFIGS), o))
    return out


FREE_FORM = _free_form_mappings()


@pytest.mark.parametrize(("where", "read", "mapping"), FREE_FORM, ids=[w for w, _, _ in FREE_FORM])
def test_every_free_form_field_of_the_wrong_type_is_refused_by_its_key_path(where: str, read: Any, mapping: dict[str, Any]) -> None:
    """Issue 23: a parameter's name given as a list was accepted, an axis holding a mapping a TypeError traceback."""
    path = where.split(":", 1)[1]
    read(copy.deepcopy(mapping), path)  # the mapping as bundled is good
    fields = [(k,) for k in mapping] + [("distribution", k) for k in mapping.get("distribution", {}) if isinstance(mapping.get("distribution"), dict)]
    for loc in fields:
        for value in WRONG_TYPES:
            d = copy.deepcopy(mapping)
            (d if len(loc) == 1 else d[loc[0]])[loc[-1]] = value
            try:
                read(d, path)
            except ConfigError as exc:
                assert exc.path.startswith(path) and "\n" not in str(exc)
                continue
            except Exception as exc:  # noqa: BLE001 - anything else is a traceback for the user
                pytest.fail(f"{path}.{'.'.join(loc)} = {value!r}: {type(exc).__name__}: {exc}")
            pytest.fail(f"{path}.{'.'.join(loc)} = {value!r} was accepted")


def test_a_start_of_the_wrong_length_names_the_joints_and_the_gripper_rule() -> None:
    """z1 with its jaw not locked plans 7 joints: a 6-value q0 (the arm's) is refused naming all 7 in order."""
    from chaosplan.robot import erd_share_dir
    from chaosplan.scenario import build_scenario

    if erd_share_dir() is None:
        pytest.skip("example-robot-data is not installed")
    d = {"name": "z1", "robot": {"urdf": "erd:z1"}, "formulation": "inverse", "mode": "deterministic",
         "task": {"q0": [0.0] * 6, "qf": [0.3] * 6, "t_f": 2.0}, "objective": {"terms": {"effort": 1.0}}}
    names = list(load_robot("erd:z1").joint_names)
    with pytest.raises(ConfigError) as exc:
        build_scenario(parse_config(d))
    assert exc.value.path == "task.q0" and ", ".join(names) in str(exc.value) and "robot.locked_joints" in str(exc.value)
    assert names[-1] == "jointGripper" and "got 6" in str(exc.value)
