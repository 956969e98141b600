"""The CasADi dynamics transcription against Pinocchio's own numeric algorithms.

Every function is compared with ``pin.rnea``, ``pin.aba``, ``pin.crba``,
``pin.nonLinearEffects``, ``pin.computeJointTorqueRegressor`` and
``pin.framesForwardKinematics`` at random states, with the model's inertias and
with randomly perturbed (physically consistent) inertias given as ``pi``.
"""

from __future__ import annotations

import importlib.metadata
from pathlib import Path

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest

from chaosplan.dynamics import (
    SUPPORTED_JOINTS,
    CasadiDynamics,
    dynamic_parameters,
    inertias_from_parameters,
    model_with_parameters,
)
from chaosplan.errors import RobotError, UnsupportedJointError

ROBOTS_DIR = Path(__file__).resolve().parents[1] / "robots"
TOL = 1e-12  # relative to max(1, |reference|)
N_SAMPLES = 5

# Continuous, unaligned revolute/prismatic/continuous axes, a branch, and fixed links.
MIXED_URDF = """<?xml version="1.0"?>
<robot name="mixed">
  <link name="base"/>
  <link name="l1"><inertial><origin xyz="0.1 0.2 0.3" rpy="0.1 0.2 0.3"/><mass value="1.5"/>
    <inertia ixx="0.1" ixy="0.01" ixz="0.02" iyy="0.2" iyz="0.03" izz="0.3"/></inertial></link>
  <link name="l2"><inertial><origin xyz="0.0 0.1 0.4" rpy="0.3 0.2 0.1"/><mass value="0.7"/>
    <inertia ixx="0.05" ixy="0.0" ixz="0.01" iyy="0.06" iyz="0.0" izz="0.02"/></inertial></link>
  <link name="l3"><inertial><origin xyz="0.2 0.0 0.1" rpy="0 0 0"/><mass value="0.4"/>
    <inertia ixx="0.01" ixy="0.0" ixz="0.0" iyy="0.02" iyz="0.0" izz="0.02"/></inertial></link>
  <link name="l4"><inertial><origin xyz="0.0 0.0 0.2" rpy="0 0.5 0"/><mass value="0.3"/>
    <inertia ixx="0.004" ixy="0.0" ixz="0.0" iyy="0.005" iyz="0.0" izz="0.003"/></inertial></link>
  <link name="l5"><inertial><origin xyz="0.1 0.1 0.0" rpy="0 0 0"/><mass value="0.2"/>
    <inertia ixx="0.002" ixy="0.0" ixz="0.0" iyy="0.002" iyz="0.0" izz="0.003"/></inertial></link>
  <link name="tool"><inertial><origin xyz="0 0 0.05"/><mass value="0.1"/>
    <inertia ixx="0.001" ixy="0.0" ixz="0.0" iyy="0.001" iyz="0.0" izz="0.001"/></inertial></link>
  <joint name="j1" type="continuous"><parent link="base"/><child link="l1"/>
    <origin xyz="0 0 1" rpy="0 0.3 0"/><axis xyz="0 0.6 0.8"/></joint>
  <joint name="j2" type="continuous"><parent link="l1"/><child link="l2"/>
    <origin xyz="0 0.2 1" rpy="0.2 0.3 0.1"/><axis xyz="1 0 0"/></joint>
  <joint name="j3" type="prismatic"><parent link="l2"/><child link="l3"/>
    <origin xyz="0 0 1" rpy="0 0.3 0"/><axis xyz="0 0.6 0.8"/>
    <limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
  <joint name="j4" type="revolute"><parent link="l3"/><child link="l4"/>
    <origin xyz="0.1 0 0.5" rpy="0 0.3 -0.4"/><axis xyz="0 0.6 -0.8"/>
    <limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
  <joint name="j5" type="prismatic"><parent link="l1"/><child link="l5"/>
    <origin xyz="0.3 0 0.2" rpy="0.5 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
  <joint name="j_tool" type="fixed"><parent link="l4"/><child link="tool"/>
    <origin xyz="0 0 0.3" rpy="0.1 0 0"/></joint>
</robot>
"""


# --------------------------------------------------------------------------- models


def _erd_urdf(*candidates: str) -> Path:
    """An example-robot-data URDF, found from the installed distribution's file list."""
    files = importlib.metadata.files("example-robot-data") or []
    by_suffix = {str(f).replace("\\", "/"): f for f in files}
    for rel in candidates:
        key = f"cmeel.prefix/share/example-robot-data/robots/{rel}"
        if key in by_suffix:
            return Path(by_suffix[key].locate())
    pytest.skip(f"none of {candidates} in example-robot-data")


def _tree_model() -> pin.Model:
    """A branching tree with every programmatically constructible supported joint type and armature."""
    rng = np.random.default_rng(7)
    model = pin.Model()
    model.gravity = pin.Motion(np.array([0.3, -0.2, -9.81, 0.0, 0.0, 0.0]))
    axis = np.array([0.48, -0.6, 0.64])
    joint_types = [
        pin.JointModelRX(), pin.JointModelRY(), pin.JointModelRZ(), pin.JointModelRevoluteUnaligned(axis),
        pin.JointModelRUBX(), pin.JointModelRUBY(), pin.JointModelRUBZ(),
        pin.JointModelPX(), pin.JointModelPY(), pin.JointModelPZ(), pin.JointModelPrismaticUnaligned(axis),
    ]  # fmt: skip
    path = [0]  # the last joint added and its ancestors
    for k, jmodel in enumerate(joint_types):
        # A tree, not a chain, in depth-first order (Pinocchio needs each subtree's v contiguous):
        # the parent is the last joint added or one of its ancestors.
        path = path[: int(rng.integers(1, len(path) + 1))]
        parent = path[-1]
        placement = pin.SE3(pin.exp3(rng.normal(size=3)), rng.normal(scale=0.3, size=3))
        jid = model.addJoint(parent, jmodel, placement, f"joint_{k}_{jmodel.shortname()}")
        path.append(jid)
        model.appendBodyToJoint(jid, _random_inertia(rng), pin.SE3.Identity())
        model.addJointFrame(jid)
        model.addBodyFrame(f"body_{k}", jid, pin.SE3(pin.exp3(rng.normal(size=3)), rng.normal(size=3)), -1)
    model.armature = rng.uniform(0.05, 0.5, size=model.nv)
    return model


def _random_inertia(rng: np.random.Generator, mass: float = 1.0) -> pin.Inertia:
    """A physically consistent inertia: a cloud of point masses about a random centre."""
    points = rng.normal(scale=0.1, size=(4, 3))
    masses = rng.uniform(0.1, 1.0, size=4) * mass / 2.0
    inertia = pin.Inertia.Zero()
    for m, r in zip(masses, points):
        inertia += pin.Inertia(float(m), r, np.zeros((3, 3)))
    return inertia


def _load(name: str) -> pin.Model:
    if name == "ur5":
        return pin.buildModelFromUrdf(str(_erd_urdf("ur_description/urdf/ur5_robot.urdf")))
    if name == "panda":
        return pin.buildModelFromUrdf(
            str(_erd_urdf("panda_description/urdf/panda.urdf", "franka_description/robots/panda/panda.urdf"))
        )
    if name == "ur5_armature":
        model = _load("ur5")
        model.armature = np.linspace(0.1, 0.6, model.nv)
        return model
    if name == "sample_manipulator":
        return pin.buildSampleModelManipulator()
    if name == "mixed_urdf":
        model = pin.buildModelFromXML(MIXED_URDF)
        model.armature = np.full(model.nv, 0.02)
        return model
    if name == "tree":
        return _tree_model()
    if name in ("planar_2link", "double_pendulum"):
        path = ROBOTS_DIR / f"{name}.urdf"
        if not path.exists():
            pytest.skip(f"{path} does not exist yet")
        return pin.buildModelFromUrdf(str(path))
    raise KeyError(name)


MODEL_NAMES = [
    "ur5",
    "panda",
    "ur5_armature",
    "sample_manipulator",
    "mixed_urdf",
    "tree",
    "planar_2link",
    "double_pendulum",
]


@pytest.fixture(scope="module")
def built() -> dict[str, tuple[pin.Model, CasadiDynamics]]:
    """Cache of (model, dynamics) per model name, so each model's SX functions are built once."""
    return {}


@pytest.fixture(params=MODEL_NAMES)
def case(request, built) -> tuple[pin.Model, CasadiDynamics]:
    name = request.param
    if name not in built:
        model = _load(name)
        built[name] = (model, CasadiDynamics(model))
    return built[name]


# --------------------------------------------------------------------------- helpers


def _assert_close(actual, desired, tol: float = TOL) -> None:
    actual = np.asarray(ca.DM(actual) if isinstance(actual, (ca.DM, ca.SX)) else actual, dtype=float)
    desired = np.asarray(desired, dtype=float)
    actual = actual.reshape(desired.shape)
    scale = max(1.0, float(np.abs(desired).max(initial=0.0)))
    err = float(np.abs(actual - desired).max(initial=0.0))
    assert err <= tol * scale, f"max error {err:.3g} > {tol:g} * {scale:.3g}"


def _states(model: pin.Model, seed: int, n: int = N_SAMPLES):
    """Random (theta, q, v, a, tau); q from joint coordinates theta (continuous joints get (cos, sin))."""
    rng = np.random.default_rng(seed)
    for _ in range(n):
        theta = rng.uniform(-np.pi, np.pi, size=model.nv)
        q = pin.integrate(model, pin.neutral(model), theta)
        yield theta, q, rng.normal(size=model.nv), rng.normal(size=model.nv), rng.normal(scale=5.0, size=model.nv)


def _perturbed(model: pin.Model, seed: int) -> tuple[pin.Model, np.ndarray]:
    """Model copy with scaled inertias plus a random physically consistent inertia on each body."""
    rng = np.random.default_rng(seed)
    inertias = []
    for k in range(1, model.njoints):
        old = model.inertias[k]
        s = float(rng.uniform(0.5, 1.5))
        inertias.append(pin.Inertia(old.mass * s, old.lever, old.inertia * s) + _random_inertia(rng, 0.5))
    pi = np.concatenate([I.toDynamicParameters() for I in inertias])
    return model_with_parameters(model, pi), pi


def _crba_reference(model: pin.Model, data: pin.Data, q: np.ndarray) -> np.ndarray:
    M = pin.crba(model, data, q)
    return np.triu(M) + np.triu(M, 1).T  # Pinocchio guarantees the upper triangle


def _check_dynamics(model: pin.Model, dyn: CasadiDynamics, pi: np.ndarray, seed: int) -> None:
    data = model.createData()
    for theta, q, v, a, tau in _states(model, seed):
        _assert_close(dyn.to_configuration(theta), q)
        _assert_close(dyn.rnea(q, v, a, pi), pin.rnea(model, data, q, v, a))
        _assert_close(dyn.nle(q, v, pi), pin.nonLinearEffects(model, data, q, v))
        _assert_close(dyn.crba(q, pi), _crba_reference(model, data, q))
        _assert_close(dyn.aba(q, v, tau, pi), pin.aba(model, data, q, v, tau))
        Y = np.asarray(dyn.regressor(q, v, a))
        _assert_close(Y @ pi + model.armature * a, pin.rnea(model, data, q, v, a))


# --------------------------------------------------------------------------- tests


def test_nominal_parameters_match_pinocchio(case) -> None:
    model, dyn = case
    assert (dyn.nq, dyn.nv, dyn.n_params) == (model.nq, model.nv, 10 * (model.njoints - 1))
    np.testing.assert_array_equal(dyn.default_pi, dynamic_parameters(model))
    _check_dynamics(model, dyn, dyn.default_pi, seed=0)


def test_modified_parameters_match_pinocchio(case) -> None:
    """pi is an input: the same functions serve a model with other inertias."""
    model, dyn = case
    for seed in (1, 2):
        perturbed, pi = _perturbed(model, seed)
        assert not np.allclose(pi, dyn.default_pi)
        _check_dynamics(perturbed, dyn, pi, seed=seed)


def test_regressor_matches_pinocchio(case) -> None:
    """Same parameter order as computeJointTorqueRegressor, which also leaves the armature out."""
    model, dyn = case
    data = model.createData()
    for _, q, v, a, _ in _states(model, seed=3):
        Y_pin = pin.computeJointTorqueRegressor(model, data, q, v, a)
        _assert_close(dyn.regressor(q, v, a), Y_pin)
        tau = pin.rnea(model, data, q, v, a)
        _assert_close(Y_pin @ dyn.default_pi + model.armature * a, tau)


def test_frame_placements_match_pinocchio(case) -> None:
    model, dyn = case
    data = model.createData()
    names = [f.name for f in model.frames]
    assert sorted(dyn.frame_names) == sorted(set(names))
    for _, q, *_ in _states(model, seed=4, n=3):
        pin.framesForwardKinematics(model, data, q)
        for name in names:
            p, R = dyn.frame_placement(name)(q)
            oMf = data.oMf[model.getFrameId(name)]
            _assert_close(p, oMf.translation)
            _assert_close(R, oMf.rotation)


def test_function_names_and_io() -> None:
    dyn = CasadiDynamics(pin.buildSampleModelManipulator())
    expected = {
        "rnea": (["q", "v", "a", "pi"], ["tau"]),
        "aba": (["q", "v", "tau", "pi"], ["a"]),
        "crba": (["q", "pi"], ["M"]),
        "nle": (["q", "v", "pi"], ["h"]),
        "regressor": (["q", "v", "a"], ["Y"]),
        "to_configuration": (["theta"], ["q"]),
    }
    for attr, (ins, outs) in expected.items():
        f = getattr(dyn, attr)
        assert (f.name(), f.name_in(), f.name_out()) == (attr, ins, outs)
    fk = dyn.frame_placement("effector_body")
    assert (fk.name(), fk.name_in(), fk.name_out()) == ("fk_effector_body", ["q"], ["p_world", "R_world"])
    assert fk.size_out(0) == (3, 1) and fk.size_out(1) == (3, 3)
    assert dyn.frame_placement("effector_body") is fk  # cached


def test_symbolic_call_is_linear_in_pi() -> None:
    """Called with SX, rnea inlines into an expression that is affine in pi."""
    dyn = CasadiDynamics(pin.buildSampleModelManipulator())
    q, v, a = (ca.SX.sym(n, dyn.nv) for n in "qva")
    pi = ca.SX.sym("pi", dyn.n_params)
    tau = dyn.rnea(q, v, a, pi)
    assert isinstance(tau, ca.SX)
    assert not ca.depends_on(ca.jacobian(tau, pi), pi)


def test_frame_name_with_odd_characters() -> None:
    model = pin.buildSampleModelManipulator()
    placement = pin.SE3(pin.exp3(np.array([0.1, 0.2, 0.3])), np.array([0.0, 0.0, 0.1]))
    model.addFrame(pin.Frame("tool-0.tip", model.njoints - 1, placement, pin.FrameType.OP_FRAME))
    dyn = CasadiDynamics(model)
    fk = dyn.frame_placement("tool-0.tip")
    assert fk.name() == "fk_tool_0_tip"
    data = model.createData()
    q = pin.randomConfiguration(model)
    pin.framesForwardKinematics(model, data, q)
    _assert_close(fk(q)[0], data.oMf[model.getFrameId("tool-0.tip")].translation)


def test_unknown_frame_lists_frames() -> None:
    dyn = CasadiDynamics(pin.buildSampleModelManipulator())
    with pytest.raises(RobotError, match="frame 'no_such_frame' not found; available: .*effector_body"):
        dyn.frame_placement("no_such_frame")


@pytest.mark.parametrize(
    "jmodel",
    [
        pin.JointModelFreeFlyer(),
        pin.JointModelSpherical(),
        pin.JointModelSphericalZYX(),
        pin.JointModelPlanar(),
        pin.JointModelTranslation(),
        pin.JointModelUniversal(np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])),
        pin.JointModelHZ(0.1),
    ],
    ids=lambda j: j.shortname(),
)
def test_unsupported_joint_is_refused(jmodel) -> None:
    model = pin.buildSampleModelManipulator()
    jid = model.addJoint(model.njoints - 1, jmodel, pin.SE3.Identity(), "odd_joint")
    model.appendBodyToJoint(jid, pin.Inertia.Random(), pin.SE3.Identity())
    with pytest.raises(UnsupportedJointError, match=f"'odd_joint'.*{jmodel.shortname()}"):
        CasadiDynamics(model)


def test_free_flyer_robot_is_refused() -> None:
    with pytest.raises(UnsupportedJointError, match="JointModelFreeFlyer"):
        CasadiDynamics(pin.buildSampleModelHumanoidRandom())


def test_supported_joint_list_is_covered() -> None:
    """Every supported type appears in the test models (tree model + URDF's RevoluteUnboundedUnaligned)."""
    seen = {j.shortname() for j in _tree_model().joints[1:]}
    seen |= {j.shortname() for j in pin.buildModelFromXML(MIXED_URDF).joints[1:]}
    assert set(SUPPORTED_JOINTS) <= seen


def test_parameter_helpers_round_trip() -> None:
    model = pin.buildSampleModelManipulator()
    pi = dynamic_parameters(model)
    assert pi.shape == (10 * (model.njoints - 1),)
    for k, inertia in enumerate(inertias_from_parameters(pi), start=1):
        assert inertia.isApprox(model.inertias[k], 1e-14)
    # Pinocchio's order: m, m c, then the rotational inertia about the body origin.
    inertia = model.inertias[1]
    I_O = inertia.inertia - inertia.mass * pin.skew(inertia.lever) @ pin.skew(inertia.lever)
    np.testing.assert_allclose(pi[:4], np.r_[inertia.mass, inertia.mass * inertia.lever], atol=1e-15)
    np.testing.assert_allclose(pi[4:10], I_O[[0, 0, 1, 0, 1, 2], [0, 1, 1, 2, 2, 2]], atol=1e-15)

    original = model.inertias[1].copy()
    modified = model_with_parameters(model, 2.0 * pi)
    assert model.inertias[1] == original  # the given model is not modified
    np.testing.assert_allclose(dynamic_parameters(modified), 2.0 * pi, rtol=1e-14)
    with pytest.raises(ValueError):
        model_with_parameters(model, pi[:-10])
    with pytest.raises(ValueError):
        inertias_from_parameters(pi[:-1])
