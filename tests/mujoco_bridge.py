"""A Pinocchio model as a MuJoCo one, for the tests that check chaosplan's joint effects against MuJoCo.

MuJoCo models what the effect kinds model, each its own way: joint ``damping`` (viscous friction),
``frictionloss`` (dry friction, a constraint, not a smoothed sign), ``armature``, an actuator's affine
gain and bias (``<general gainprm biasprm biastype="affine">``), body wrenches (``xfrc_applied``, at the
body's COM along the world's axes) and the initial state (``qpos``, ``qvel``). The model written here has
the same kinematic tree and inertias as the Pinocchio model (no geometry, so no contact), one body per
joint at ``jointPlacements[i]`` with its hinge or slide at the body's origin.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

mujoco = __import__("pytest").importorskip("mujoco")


def _vec(x: np.ndarray) -> str:
    return " ".join(f"{float(v):.17g}" for v in np.asarray(x).ravel())


def to_mujoco(model: pin.Model, damping=None, frictionloss=None, armature=None, gain=None, bias=None, timestep: float = 1e-4):
    """``(mujoco.MjModel, body_of_joint)``: the fixed-base ``model`` (revolute and prismatic joints) in MuJoCo.

    ``damping``, ``frictionloss``, ``armature`` ``(nv,)`` go to the joints; ``gain`` and ``bias`` ``(nv,)`` make one
    affine actuator per joint (force = gain * ctrl + bias). RK4 at ``timestep``.
    """
    nv = model.nv
    z = np.zeros(nv)
    damping, frictionloss, armature = (z if x is None else np.asarray(x, dtype=float) for x in (damping, frictionloss, armature))
    gain = np.ones(nv) if gain is None else np.asarray(gain, dtype=float)
    bias = z if bias is None else np.asarray(bias, dtype=float)
    children: dict[int, list[int]] = {}
    for i in range(1, model.njoints):
        children.setdefault(int(model.parents[i]), []).append(i)

    def body(i: int) -> str:
        jm, M, I = model.joints[i], model.jointPlacements[i], model.inertias[i]
        S = _motion_subspace(model, i)
        kind = "slide" if np.linalg.norm(S[:3]) > 0.5 else "hinge"
        axis = S[:3] if kind == "slide" else S[3:]
        C = np.asarray(I.inertia)
        k = jm.idx_v
        quat = pin.Quaternion(M.rotation).coeffs()  # (x, y, z, w)
        inner = "".join(body(c) for c in children.get(i, []))
        return (f'<body name="b{i}" pos="{_vec(M.translation)}" quat="{_vec([quat[3], quat[0], quat[1], quat[2]])}">'
                f'<inertial pos="{_vec(I.lever)}" mass="{I.mass:.17g}" fullinertia="{_vec([C[0, 0], C[1, 1], C[2, 2], C[0, 1], C[0, 2], C[1, 2]])}"/>'
                f'<joint name="j{i}" type="{kind}" axis="{_vec(axis)}" damping="{damping[k]:.17g}" frictionloss="{frictionloss[k]:.17g}" '
                f'armature="{armature[k] + model.armature[k]:.17g}" limited="false"/>{inner}</body>')

    actuators = "".join(
        f'<general joint="j{i}" gainprm="{gain[model.joints[i].idx_v]:.17g}" biastype="affine" '
        f'biasprm="{bias[model.joints[i].idx_v]:.17g} 0 0" ctrllimited="false"/>' for i in range(1, model.njoints))
    xml = (f'<mujoco><option gravity="{_vec(model.gravity.linear)}" timestep="{timestep}" integrator="RK4"/>'
           f'<worldbody>{"".join(body(c) for c in children.get(0, []))}</worldbody><actuator>{actuators}</actuator></mujoco>')
    m = mujoco.MjModel.from_xml_string(xml)
    # MuJoCo's dry friction is a soft constraint (by default it lets a light wrist slide at 6 % less than the
    # friction level): make it nearly hard, as the smoothed sign chaosplan models is at |v| >> eps.
    m.dof_solimp[:] = [0.9999, 0.99999, 1e-4, 0.5, 2.0]
    m.dof_solref[:] = [2 * timestep, 1.0]
    return m, {i: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f"b{i}") for i in range(1, model.njoints)}


def _motion_subspace(model: pin.Model, i: int) -> np.ndarray:
    jm = model.joints[i]
    jd = jm.createData()
    jm.calc(jd, pin.neutral(model))
    return np.asarray(jd.S).ravel()


def body_wrench(model: pin.Model, q: np.ndarray, frame_id: int, world: bool, w: np.ndarray) -> np.ndarray:
    """MuJoCo's ``xfrc_applied`` row (force, torque about the body's COM, world axes) of a wrench at a frame's origin."""
    data = model.createData()
    pin.forwardKinematics(model, data, q)
    pin.updateFramePlacements(model, data)
    oMf = data.oMf[frame_id]
    f, n = (np.asarray(w[:3]), np.asarray(w[3:])) if world else (oMf.rotation @ w[:3], oMf.rotation @ w[3:])
    j = model.frames[frame_id].parentJoint
    com = data.oMi[j].act(model.inertias[j].lever)
    return np.concatenate([f, n + np.cross(oMf.translation - com, f)])
