"""Uncertain inertial parameters against inertias built by hand from the URDF numbers.

Every expected body inertia here is assembled with numpy from the URDF's own
values (rotations from ``rpy``, the parallel-axis theorem for combined bodies,
the 10 dynamic parameters written out), not with chaosplan; Pinocchio is used
only to run ``rnea`` on the result.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from scipy.spatial.transform import Rotation

from chaosplan.errors import ConfigError, DistributionError, RobotError
from chaosplan.pce import distribution_from_dict
from chaosplan.robot import load_robot
from chaosplan.uncertainty import (
    UncertainInertia,
    UncertainParameter,
    is_physically_consistent,
    parameter_from_dict,
    payload_from_dict,
)

# A 2-joint arm with off-diagonal, rotated link inertias and a rotated, offset tool frame.
L1 = dict(mass=2.0, xyz=(0.1, 0.05, 0.3), rpy=(0.2, -0.1, 0.4), I=(0.05, 0.04, 0.02, 0.001, -0.002, 0.003))
L2 = dict(mass=1.5, xyz=(0.0, 0.1, 0.25), rpy=(-0.3, 0.2, 0.1), I=(0.03, 0.025, 0.01, 0.0, 0.001, -0.001))
TOOL = dict(xyz=(0.1, 0.2, 0.4), rpy=(0.3, -0.2, 0.5))


def _inertial(link: dict) -> str:
    ixx, iyy, izz, ixy, ixz, iyz = link["I"]
    return (
        f'<inertial><origin xyz="{" ".join(map(str, link["xyz"]))}" rpy="{" ".join(map(str, link["rpy"]))}"/>'
        f'<mass value="{link["mass"]}"/><inertia ixx="{ixx}" iyy="{iyy}" izz="{izz}" ixy="{ixy}" ixz="{ixz}" iyz="{iyz}"/></inertial>'
    )


ARM_URDF = f"""<?xml version="1.0"?>
<robot name="arm3">
  <link name="base"/>
  <link name="l1">{_inertial(L1)}</link>
  <link name="l2">{_inertial(L2)}</link>
  <link name="tool"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <origin xyz="0 0 0.1" rpy="0 0 0"/><axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="50" velocity="5"/></joint>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/>
    <origin xyz="0 0 0.6" rpy="0.1 0 0"/><axis xyz="0 1 0"/><limit lower="-3" upper="3" effort="20" velocity="5"/></joint>
  <joint name="tool_joint" type="fixed"><parent link="l2"/><child link="tool"/>
    <origin xyz="{" ".join(map(str, TOOL["xyz"]))}" rpy="{" ".join(map(str, TOOL["rpy"]))}"/></joint>
</robot>
"""


@pytest.fixture(scope="module")
def arm(tmp_path_factory) -> pin.Model:
    path = Path(tmp_path_factory.mktemp("urdf")) / "arm3.urdf"
    path.write_text(ARM_URDF)
    return load_robot(str(path)).model


@pytest.fixture(scope="module")
def planar() -> pin.Model:
    return load_robot("planar_2link").model


# --------------------------------------------------------------------------- hand-built inertias
def rpy(angles) -> np.ndarray:
    return Rotation.from_euler("xyz", angles).as_matrix()  # URDF convention Rz Ry Rx


def inertia_matrix(ixx, iyy, izz, ixy, ixz, iyz) -> np.ndarray:
    return np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])


def link_body(link: dict) -> tuple[float, np.ndarray, np.ndarray]:
    """(m, c, I about the COM) of a URDF link, in its joint frame."""
    R = rpy(link["rpy"])
    return link["mass"], np.array(link["xyz"]), R @ inertia_matrix(*link["I"]) @ R.T


def combine(*bodies: tuple[float, np.ndarray, np.ndarray]) -> tuple[float, np.ndarray, np.ndarray]:
    """One rigid body from several (parallel-axis theorem about the common COM)."""
    m = sum(b[0] for b in bodies)
    c = sum(b[0] * np.asarray(b[1]) for b in bodies) / m
    inertia = np.zeros((3, 3))
    for mi, ci, Ii in bodies:
        d = np.asarray(ci) - c
        inertia += Ii + mi * (d @ d * np.eye(3) - np.outer(d, d))
    return m, c, inertia


def dynamic_parameters(m: float, c: np.ndarray, I_c: np.ndarray) -> np.ndarray:
    """[m, m c, Ixx, Ixy, Iyy, Ixz, Iyz, Izz] with I about the body frame origin."""
    I_o = I_c + m * (c @ c * np.eye(3) - np.outer(c, c))
    return np.array([m, *(m * c), I_o[0, 0], I_o[0, 1], I_o[1, 1], I_o[0, 2], I_o[1, 2], I_o[2, 2]])


def assert_body(actual: pin.Inertia, expected: tuple[float, np.ndarray, np.ndarray]) -> None:
    m, c, I_c = expected
    assert actual.mass == pytest.approx(m, rel=1e-12)
    np.testing.assert_allclose(actual.lever, c, atol=1e-12)
    np.testing.assert_allclose(actual.inertia, I_c, atol=1e-12)
    np.testing.assert_allclose(actual.toDynamicParameters(), dynamic_parameters(*expected), atol=1e-12)


def param(kind: str, dist: dict, **kw) -> UncertainParameter:
    return parameter_from_dict({"name": f"p_{kind}", "kind": kind, "distribution": dist, **kw}, "uncertainty.parameters[0]")


U_MASS = {"type": "uniform", "mean": 1.0, "std": 0.5}

def test_urdf_inertias_are_read_as_built_by_hand(arm) -> None:
    assert_body(arm.inertias[1], link_body(L1))
    assert_body(arm.inertias[2], link_body(L2))


# --------------------------------------------------------------------------- each kind
@pytest.mark.parametrize("mass", [1.0 - 0.5 * math.sqrt(3), 1.0, 1.0 + 0.5 * math.sqrt(3)])
def test_point_payload_at_the_planar_tip(planar, mass) -> None:
    ui = UncertainInertia(planar, [param("payload", U_MASS, frame="tip")])
    bodies = ui.body_inertias([mass])
    rod = (1.0, np.array([0.5, 0.0, 0.0]), np.diag([1e-4, 1 / 12, 1 / 12]))
    assert_body(bodies[0], rod)
    assert_body(bodies[1], combine(rod, (mass, np.array([1.0, 0.0, 0.0]), np.zeros((3, 3)))))
    # Closed form: total mass 1 + m with the COM at (0.5 + m) / (1 + m).
    assert bodies[1].lever[0] == pytest.approx((0.5 + mass) / (1.0 + mass))
    assert ui.nominal == pytest.approx([1.0])


def test_payload_with_inertia_and_com_on_a_rotated_frame(arm) -> None:
    com = np.array([0.01, 0.02, 0.05])
    I6 = [0.002, 0.003, 0.004, 0.0002, -0.0001, 0.0003]  # ixx iyy izz ixy ixz iyz
    p = param("payload", {"type": "uniform", "low": 0.5, "high": 1.5}, frame="tool", com=com.tolist(), inertia=I6)
    ui = UncertainInertia(arm, [p])
    R, t = rpy(TOOL["rpy"]), np.array(TOOL["xyz"])
    I_f = inertia_matrix(*I6)
    for mass in (0.5, 1.2):
        bodies = ui.body_inertias([mass])
        assert_body(bodies[0], link_body(L1))
        assert_body(bodies[1], combine(link_body(L2), (mass, t + R @ com, R @ I_f @ R.T)))


def test_payload_com_moves_the_payload_along_its_axis_with_its_mass(arm) -> None:
    """Mass and COM of one payload uncertain together: the body is the link plus a point of mass m at
    t + R (com + d axis), built by hand with the parallel-axis theorem."""
    com, axis = np.array([0.0, 0.0, 0.05]), np.array([0.0, 0.0, 1.0])
    mass = param("payload", {"type": "uniform", "low": 0.5, "high": 1.5}, frame="tool", com=com.tolist())
    shift = parameter_from_dict({"name": "p_com", "kind": "payload_com", "frame": "tool", "axis": "z",
                                 "distribution": {"type": "uniform", "low": -0.02, "high": 0.08}}, "uncertainty.parameters[1]")
    ui = UncertainInertia(arm, [mass, shift])
    R, t = rpy(TOOL["rpy"]), np.array(TOOL["xyz"])
    for m, d in ((0.5, -0.02), (1.2, 0.0), (1.5, 0.08)):
        bodies = ui.body_inertias([m, d])
        assert_body(bodies[0], link_body(L1))
        assert_body(bodies[1], combine(link_body(L2), (m, t + R @ (com + d * axis), np.zeros((3, 3)))))
    assert ui.to_dict()["parameters"][1] == {"name": "p_com", "kind": "payload_com", "frame": "tool", "axis": [0.0, 0.0, 1.0],
                                             "distribution": shift.distribution.to_dict()}


def test_payload_com_of_a_known_payload_and_without_one(arm) -> None:
    shift = param("payload_com", {"type": "uniform", "low": 0.0, "high": 0.1}, frame="tool", axis=[1, 0, 0])
    known = payload_from_dict({"frame": "tool", "mass": 2.0}, "robot.payloads[0]")
    ui = UncertainInertia(arm, [shift], [known])
    R, t = rpy(TOOL["rpy"]), np.array(TOOL["xyz"])
    assert_body(ui.body_inertias([0.1])[1], combine(link_body(L2), (2.0, t + R @ np.array([0.1, 0.0, 0.0]), np.zeros((3, 3)))))
    with pytest.raises(RobotError, match="no payload is attached there"):
        UncertainInertia(arm, [shift])


def test_link_mass_keeps_com_and_rotational_inertia(arm) -> None:
    ui = UncertainInertia(arm, [param("link_mass", {"type": "uniform", "low": 1.0, "high": 3.0}, link="l1")])
    m, c, I_c = link_body(L1)
    bodies = ui.body_inertias([2.7])
    assert_body(bodies[0], (2.7, c, I_c))
    assert_body(bodies[1], link_body(L2))
    assert ui.nominal == pytest.approx([2.0])


def test_link_scale_scales_mass_and_inertia(arm) -> None:
    ui = UncertainInertia(arm, [param("link_scale", {"type": "uniform", "low": 0.5, "high": 1.5}, link="l2")])
    m, c, I_c = link_body(L2)
    assert_body(ui.body_inertias([1.3])[1], (1.3 * m, c, 1.3 * I_c))


@pytest.mark.parametrize(
    "axis, unit",
    [("y", [0.0, 1.0, 0.0]), pytest.param([1.0, 1.0, 0.0], [2**-0.5, 2**-0.5, 0.0], id="vector")],
)
def test_com_offset_moves_the_com_only(arm, axis, unit) -> None:
    ui = UncertainInertia(arm, [param("com_offset", {"type": "normal", "mean": 0.0, "std": 0.01}, link="l1", axis=axis)])
    m, c, I_c = link_body(L1)
    assert_body(ui.body_inertias([0.03])[0], (m, c + 0.03 * np.array(unit), I_c))


def test_kinds_on_one_body_combine_in_the_documented_order(arm) -> None:
    """Mass, then scale, then COM offset on a link; payloads added afterwards."""
    params = [
        parameter_from_dict({"name": "s", "kind": "link_scale", "link": "l2", "distribution": {"type": "uniform", "low": 0.5, "high": 1.5}}, "p[0]"),
        parameter_from_dict({"name": "m", "kind": "link_mass", "link": "l2", "distribution": {"type": "uniform", "low": 1.0, "high": 2.0}}, "p[1]"),
        parameter_from_dict({"name": "dx", "kind": "com_offset", "link": "l2", "axis": "x", "distribution": {"type": "uniform", "low": -0.01, "high": 0.01}}, "p[2]"),
        parameter_from_dict({"name": "pl", "kind": "payload", "frame": "tool", "distribution": {"type": "uniform", "low": 0.1, "high": 0.3}}, "p[3]"),
    ]
    ui = UncertainInertia(arm, params)
    scale, mass, dx, payload = 1.2, 1.8, 0.005, 0.2
    _, c, I_c = link_body(L2)
    link = (mass * scale, c + np.array([dx, 0.0, 0.0]), scale * I_c)
    expected = combine(link, (payload, np.array(TOOL["xyz"]), np.zeros((3, 3))))
    assert_body(ui.body_inertias([scale, mass, dx, payload])[1], expected)
    assert ui.names == ["s", "m", "dx", "pl"]


def test_known_payload_is_always_attached(planar) -> None:
    known = payload_from_dict({"frame": "tip", "mass": 0.4}, "robot.payloads[0]")
    ui = UncertainInertia(planar, [], [known])
    rod = (1.0, np.array([0.5, 0.0, 0.0]), np.diag([1e-4, 1 / 12, 1 / 12]))
    assert_body(ui.body_inertias([])[1], combine(rod, (0.4, np.array([1.0, 0.0, 0.0]), np.zeros((3, 3)))))


def test_dynamic_parameters_and_model_at(arm) -> None:
    ui = UncertainInertia(arm, [param("link_mass", {"type": "uniform", "low": 1.0, "high": 3.0}, link="l1")])
    m, c, I_c = link_body(L1)
    pi = ui.dynamic_parameters([2.5])
    np.testing.assert_allclose(pi, np.concatenate([dynamic_parameters(2.5, c, I_c), dynamic_parameters(*link_body(L2))]), atol=1e-12)
    np.testing.assert_allclose(ui.dynamic_parameters_at(np.array([[2.5], [1.5]]))[0], pi, atol=0)

    hand = arm.copy()
    hand.inertias[1] = pin.Inertia(2.5, c, I_c)
    rng = np.random.default_rng(7)
    q, v, a = (rng.normal(size=arm.nv) for _ in range(3))
    tau_hand = pin.rnea(hand, hand.createData(), q, v, a)
    model = ui.model_at([2.5])
    np.testing.assert_allclose(pin.rnea(model, model.createData(), q, v, a), tau_hand, atol=1e-12)
    assert arm.inertias[1].mass == pytest.approx(2.0)  # the given model is not modified


# --------------------------------------------------------------------------- refusals
@pytest.mark.parametrize(
    "kind, dist, where, words",
    [
        ("link_mass", {"type": "normal", "mean": 2.0, "std": 0.3}, {"link": "l1"}, ["mass <= 0", "normal"]),
        ("link_mass", {"type": "uniform", "low": -0.5, "high": 2.0}, {"link": "l1"}, ["mass <= 0"]),
        ("link_scale", {"type": "uniform", "low": -0.5, "high": 1.5}, {"link": "l2"}, ["scale factor <= 0"]),
        ("payload", {"type": "normal", "mean": 1.0, "std": 0.5}, {"frame": "tool"}, ["mass <= 0"]),
        ("payload", {"type": "uniform", "mean": 1.0, "std": math.sqrt(0.5)}, {"frame": "tool"}, ["mass <= 0"]),
        ("payload", U_MASS, {"frame": "tool", "inertia": [1.0, 0.1, 0.1]}, ["not physically consistent"]),  # triangle inequality
        ("payload", U_MASS, {"frame": "tool", "inertia": [-0.1, 0.2, 0.2]}, ["not physically consistent"]),  # not PSD
    ],
    ids=["normal link mass", "uniform link mass below 0", "scale below 0", "normal payload", "variance-0.5 payload", "triangle", "negative inertia"],
)
def test_physically_impossible_declarations_are_refused(arm, kind, dist, where, words) -> None:
    p = parameter_from_dict({"name": "the_param", "kind": kind, "distribution": dist, **where}, "uncertainty.parameters[0]")
    with pytest.raises(DistributionError) as err:
        UncertainInertia(arm, [p])
    assert "'the_param'" in str(err.value)
    for word in words:
        assert word in str(err.value)


@pytest.mark.parametrize(
    "kind, dist, where",
    [
        ("link_mass", {"type": "gamma", "shape": 9.0, "scale": 0.2, "loc": 0.2}, {"link": "l1"}),
        ("link_mass", {"type": "beta", "alpha": 2.0, "beta": 2.0, "low": 1.0, "high": 3.0}, {"link": "l1"}),
        ("link_scale", {"type": "uniform", "low": 0.8, "high": 1.2}, {"link": "l2"}),
        ("payload", U_MASS, {"frame": "tool", "inertia": [0.01, 0.01, 0.02]}),  # a flat plate: equality is physical
    ],
)
def test_physical_declarations_are_accepted(arm, kind, dist, where) -> None:
    p = parameter_from_dict({"name": "ok", "kind": kind, "distribution": dist, **where}, "uncertainty.parameters[0]")
    assert UncertainInertia(arm, [p]).n_params == 1


def test_the_advice_of_a_refusal_is_accepted(arm) -> None:
    normal = parameter_from_dict({"name": "m", "kind": "link_mass", "link": "l1", "distribution": {"type": "normal", "mean": 2.0, "std": 0.3}}, "p[0]")
    with pytest.raises(DistributionError) as err:
        UncertainInertia(arm, [normal])
    advice = str(err.value)
    assert "gamma" in advice
    gamma = parameter_from_dict({"name": "m", "kind": "link_mass", "link": "l1", "distribution": {"type": "gamma", "shape": 9.0, "scale": 0.2}}, "p[0]")
    try:
        UncertainInertia(arm, [gamma])
    except DistributionError:
        assert "loc > 0" in advice, advice


def test_com_offset_with_unbounded_support_is_accepted(arm) -> None:
    """A COM offset keeps m and I_C, so even a normal law on it is physical."""
    params = [
        parameter_from_dict({"name": "m1", "kind": "link_mass", "link": "l1", "distribution": {"type": "uniform", "low": 0.5, "high": 1.0}}, "p[0]"),
        parameter_from_dict({"name": "dz", "kind": "com_offset", "link": "l1", "axis": "z", "distribution": {"type": "normal", "mean": 0.0, "std": 1.0}}, "p[1]"),
    ]
    assert UncertainInertia(arm, params).n_params == 2


def test_is_physically_consistent_closed_forms() -> None:
    assert is_physically_consistent(1.0, np.diag([1.0, 1.0, 2.0]))  # thin disc: Ixx + Iyy = Izz
    assert not is_physically_consistent(1.0, np.diag([1.0, 1.0, 2.1]))
    assert not is_physically_consistent(0.0, np.eye(3))
    assert not is_physically_consistent(-1.0, np.eye(3))
    assert is_physically_consistent(1.0, np.zeros((3, 3)))  # a point mass
    R = rpy([0.3, 0.2, 0.1])
    assert is_physically_consistent(2.0, R @ np.diag([1.0, 2.0, 2.5]) @ R.T)


@pytest.mark.parametrize(
    "d, path",
    [
        ({"name": "x", "kind": "mass", "distribution": U_MASS}, "uncertainty.parameters[0].kind"),
        ({"name": "x", "kind": "payload", "distribution": U_MASS}, "uncertainty.parameters[0].frame"),
        ({"name": "x", "kind": "link_mass", "distribution": U_MASS, "frame": "tool"}, "uncertainty.parameters[0].frame"),
        ({"name": "x", "kind": "payload", "frame": "tool", "distribution": U_MASS, "com": [0, 0]}, "uncertainty.parameters[0].com"),
        ({"name": "x", "kind": "payload", "frame": "tool", "distribution": U_MASS, "inertia": [[1, 0.1, 0], [0, 1, 0], [0, 0, 1]]}, "uncertainty.parameters[0].inertia"),
        ({"name": "x", "kind": "payload", "frame": "tool", "distribution": {"type": "uniform", "low": 2, "high": 1}}, "uncertainty.parameters[0].distribution"),
        ({"name": "x", "kind": "com_offset", "link": "l1", "axis": "w", "distribution": U_MASS}, "uncertainty.parameters[0].axis"),
        pytest.param(
            {"name": "x", "kind": "com_offset", "link": "l1", "axis": [0, 0, 0], "distribution": U_MASS},
            "uncertainty.parameters[0].axis", id="zero axis",
        ),
    ],
    ids=["unknown kind", "missing frame", "frame on a link kind", "short com", "asymmetric inertia", "bad distribution", "unknown axis name", "zero axis"],
)
def test_bad_parameter_declarations_name_their_key(d, path) -> None:
    with pytest.raises(ConfigError) as err:
        parameter_from_dict(d, "uncertainty.parameters[0]")
    assert err.value.path == path


def test_known_payload_needs_a_positive_mass() -> None:
    with pytest.raises(ConfigError) as err:
        payload_from_dict({"frame": "tip", "mass": 0.0}, "robot.payloads[0]")
    assert err.value.path == "robot.payloads[0].mass"


def test_duplicate_parameter_names_are_refused(arm) -> None:
    p = param("link_scale", {"type": "uniform", "low": 0.5, "high": 1.5}, link="l1")
    with pytest.raises(ConfigError):
        UncertainInertia(arm, [p, p])


# --------------------------------------------------------------------------- unknown names
def test_unknown_link_lists_the_links(arm) -> None:
    with pytest.raises(RobotError) as err:
        UncertainInertia(arm, [param("link_mass", U_MASS, link="l9")])
    msg = str(err.value)
    assert "'l9'" in msg and all(name in msg for name in ("l1", "l2", "tool"))


def test_unknown_payload_frame_lists_the_frames(arm) -> None:
    with pytest.raises(RobotError) as err:
        UncertainInertia(arm, [param("payload", U_MASS, frame="gripper")])
    msg = str(err.value)
    assert "'gripper'" in msg and all(name in msg for name in ("tool", "tool_joint", "j2", "l2"))


def test_unknown_frame_of_a_known_payload_lists_the_frames(planar) -> None:
    with pytest.raises(RobotError, match="tip"):
        UncertainInertia(planar, [], [payload_from_dict({"frame": "hand", "mass": 1.0}, "robot.payloads[0]")])


def test_link_merged_by_a_fixed_joint_is_refused(arm) -> None:
    with pytest.raises(RobotError, match="fixed joint"):
        UncertainInertia(arm, [param("link_mass", U_MASS, link="tool")])


def test_distribution_is_the_papers_payload() -> None:
    d = distribution_from_dict(U_MASS)
    lo, hi = d.support
    assert (lo, hi) == (pytest.approx(1 - 0.5 * math.sqrt(3)), pytest.approx(1 + 0.5 * math.sqrt(3)))


# --------------------------------------------------------------------------- the registry of kinds
def test_the_registry_names_each_kind_by_its_class_in_the_messages_order() -> None:
    from chaosplan.uncertainty import KINDS, Kind, kind_named

    from chaosplan.formulations.support import UNCERTAINTY_KINDS

    assert list(KINDS) == ["payload", "link_mass", "link_scale", "com_offset", "payload_com",
                           "joint_friction", "armature", "actuator", "initial_state", "external_wrench", "sensor_bias", "actuator_noise"]
    assert tuple(KINDS) == UNCERTAINTY_KINDS  # the support declarations name every kind, in the same order
    assert all(issubclass(k, Kind) and k.name == name for name, k in KINDS.items())
    assert [n for n, k in KINDS.items() if k.at_frame] == ["payload", "payload_com", "external_wrench"]
    assert [n for n, k in KINDS.items() if k.attaches_payload] == ["payload"]
    assert [n for n, k in KINDS.items() if k.effect] == ["joint_friction", "armature", "actuator", "initial_state", "external_wrench",
                                                         "sensor_bias", "actuator_noise"]
    assert kind_named("payload") is KINDS["payload"] and kind_named("nope") is Kind and kind_named(None) is Kind
    with pytest.raises(ConfigError, match="must be one of payload, link_mass, link_scale, com_offset, payload_com, joint_friction, .*, got 'nope'"):
        parameter_from_dict({"name": "x", "kind": "nope", "distribution": U_MASS}, "p[0]")


def test_a_new_kind_is_one_class_and_one_registry_entry(arm, monkeypatch) -> None:
    """A toy kind (a link's inertia about its COM times a factor, mass kept) registered in KINDS
    is parsed, recorded, applied and support-checked with no other change."""
    from chaosplan.uncertainty import KINDS
    from chaosplan.uncertainty.base import LinkKind

    class InertiaScale(LinkKind):
        name = "inertia_scale"
        positive = "inertia factor"
        order = 3

        @classmethod
        def change_body(cls, p, value, body) -> None:
            body.inertia = body.inertia * float(value)

    monkeypatch.setitem(KINDS, "inertia_scale", InertiaScale)
    p = param("inertia_scale", {"type": "uniform", "low": 0.5, "high": 1.5}, link="l2")
    ui = UncertainInertia(arm, [p])
    m, c, I_c = link_body(L2)
    assert_body(ui.body_inertias([1.4])[1], (m, c, 1.4 * I_c))
    assert ui.to_dict()["parameters"][0] == {"name": "p_inertia_scale", "kind": "inertia_scale",
                                             "distribution": p.distribution.to_dict(), "link": "l2"}
    with pytest.raises(ConfigError, match="frame: unknown key; allowed: name, kind, distribution, link"):
        param("inertia_scale", U_MASS, link="l2", frame="tool")
    with pytest.raises(DistributionError, match="allows a inertia factor <= 0"):
        UncertainInertia(arm, [param("inertia_scale", {"type": "uniform", "low": -0.5, "high": 1.5}, link="l2")])


# --------------------------------------------------------------------------- correlated normals
def test_correlated_normals_go_through_a_linear_map_of_independent_germs(arm) -> None:
    """Two correlated normal forces (rho = 0.6): the draws have the declared covariance, the collocation points
    are the map of independent germs, and the LSCM's variance of a linear function is the exact one."""
    from chaosplan.pce import Collocation, PolynomialChaosBasis
    from chaosplan.uncertainty import UncertainInertia

    ps = [parameter_from_dict({"name": n, "kind": "external_wrench", "frame": "tool", "component": "force", "axis": ax,
                               "distribution": {"type": "normal", "mean": 1.0, "std": s}}, n) for n, s, ax in (("a", 0.1, "x"), ("b", 0.2, "y"))]
    group = [{"parameters": ["a", "b"], "matrix": [[1.0, 0.6], [0.6, 1.0]]}]
    ui = UncertainInertia(arm, ps, correlation=group)
    x = ui.draw(200000, np.random.default_rng(0))
    cov = np.array([[0.01, 0.6 * 0.02], [0.6 * 0.02, 0.04]])
    np.testing.assert_allclose(np.cov(x.T), cov, atol=4e-4)
    basis = PolynomialChaosBasis(ui.distributions, 1, mixing=ui.mixing)
    coll = Collocation.from_rule(basis, "roots", 4)
    np.testing.assert_allclose(basis.to_standard(coll.physical_points), coll.standard_points, atol=1e-12)
    f = 3.0 * coll.physical_points[:, 0] - 2.0 * coll.physical_points[:, 1]
    c = np.asarray(coll.coefficients(f))
    w = np.array([3.0, -2.0])
    assert float(np.sum(c[1:] ** 2)) == pytest.approx(float(w @ cov @ w), rel=1e-10)
    assert ui.to_dict()["correlation"] == group and ui.to_dict()["dimension"] == 2
    for bad, match in [([{"parameters": ["a", "zz"], "matrix": [[1, 0], [0, 1]]}], "unknown parameter 'zz'"),
                       ([{"parameters": ["a", "b"], "matrix": [[1, 1], [1, 1]]}], "not positive definite"),
                       ([{"parameters": ["a", "b"], "matrix": [[1, 0.5], [0.4, 1]]}], "symmetric with a unit diagonal"),
                       ([{"parameters": ["a", "b"], "matrix": [[1, float("nan")], [float("nan"), 1]]}], "finite")]:
        with pytest.raises(ConfigError, match=match):
            UncertainInertia(arm, ps, correlation=bad)
    uniform = parameter_from_dict({"name": "u", "kind": "payload", "frame": "tool", "distribution": U_MASS}, "u")
    with pytest.raises(ConfigError, match="'u' is not normal"):
        UncertainInertia(arm, [ps[0], uniform], correlation=[{"parameters": ["a", "u"], "matrix": [[1, 0.5], [0.5, 1]]}])
