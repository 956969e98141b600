r"""CasADi (SX) transcription of Pinocchio's RNEA, ABA and CRBA with the inertias as an input.

The planner evaluates the dynamics at every (time node, collocation point), each
point with its own inertial parameters (Eq. 34-36). This module builds, once per
``pin.Model``, named ``casadi.Function``\ s that take the stacked dynamic
parameters ``pi`` of all bodies as an *input*, so one function serves every
collocation point.

Why own code and not ``pinocchio.casadi``:
    The PyPI ``pin`` wheel ships no ``pinocchio.casadi`` module (only conda-forge
    builds have it), and even where it exists its algorithms read the inertias
    from a ``ModelTpl<SX>``, not from a function input. The transcription below
    walks the ``pin.Model`` tree (``parents``, ``jointPlacements``, joint types and
    axes, ``armature``, ``gravity``) and reproduces ``pin.rnea``, ``pin.aba``,
    ``pin.crba``, ``pin.nonLinearEffects`` and frame placements to about 1e-13
    (``tests/test_dynamics.py``). No ``pinocchio.casadi`` code path is written:
    it could not be tested here, and the transcription is what takes ``pi``.

Supported joints (one degree of freedom, constant motion subspace):
    * revolute: ``JointModelRX/RY/RZ``, ``JointModelRevoluteUnaligned``;
    * continuous (revolute unbounded, nq = 2, nv = 1): ``JointModelRUBX/RUBY/RUBZ``,
      ``JointModelRevoluteUnboundedUnaligned``. Their configuration entries are
      :math:`(\cos\theta, \sin\theta)` and are used as given, exactly as Pinocchio
      does (no normalisation), so keep them on the unit circle;
      :attr:`CasadiDynamics.to_configuration` maps joint angles to such a ``q``;
    * prismatic: ``JointModelPX/PY/PZ``, ``JointModelPrismaticUnaligned``.

    Any other joint (free-flyer, spherical, planar, translation, helical,
    composite, mimic, ...) raises :class:`~chaosplan.errors.UnsupportedJointError`.

Conventions (Pinocchio's):
    * Spatial vectors are 6-vectors ``(linear; angular)``: a motion
      :math:`m = (v, \omega)`, a force :math:`f = (f, n)`, both expressed in a
      body's local frame at its origin.
    * A placement ``aMb = (R, p)``: ``R`` rotates b-coordinates into a-coordinates
      and ``p`` is b's origin in a-coordinates. ``_motion_to_child`` applies
      :math:`{}^bX_a`, ``_force_to_parent`` applies :math:`{}^aX_b^*`.
    * Cross products: :math:`m_1 \times m_2 = (\omega_1\times v_2 + v_1\times\omega_2,
      \omega_1\times\omega_2)` and :math:`m \times^* f = (\omega\times f,
      \omega\times n + v\times f)`.
    * The dynamic parameters of one body (``pin.Inertia.toDynamicParameters()``)
      are :math:`\pi_k = (m, m c_x, m c_y, m c_z, I_{xx}, I_{xy}, I_{yy}, I_{xz},
      I_{yz}, I_{zz})` with the rotational inertia about the body frame's origin,
      :math:`I_O = I_C - m [c]_\times^2`. The spatial inertia
      :math:`\begin{pmatrix} m 1_3 & -[h]_\times \\ [h]_\times & I_O\end{pmatrix}`
      with :math:`h = m c` is linear in :math:`\pi_k`, hence RNEA is linear in
      :math:`\pi`. ``pi`` stacks bodies ``1 .. njoints-1`` (body ``k`` is the one
      carried by joint ``k``; ``model.inertias[0]``, the universe, is excluded).

Regressor and armature:
    :math:`\tau = Y(q, \dot q, \ddot q)\,\pi + \mathrm{armature}\odot\ddot q`.
    ``Y`` is the Jacobian of RNEA in ``pi`` without the armature term, which is
    also the convention of ``pin.computeJointTorqueRegressor`` (it leaves the
    armature out; checked in the tests).
"""

from __future__ import annotations

import re
from types import SimpleNamespace
from dataclasses import dataclass
from functools import cached_property
from typing import Sequence

import casadi as ca
import numpy as np
import pinocchio as pin

from chaosplan.errors import RobotError, UnsupportedJointError
from chaosplan.robot import resolve_frame

__all__ = [
    "N_PARAMS_PER_BODY",
    "SUPPORTED_JOINTS",
    "CasadiDynamics",
    "dynamic_parameters",
    "inertias_from_parameters",
    "model_with_parameters",
]

#: Number of dynamic parameters per body (``pin.Inertia.toDynamicParameters()``).
N_PARAMS_PER_BODY = 10

_REVOLUTE = ("JointModelRX", "JointModelRY", "JointModelRZ", "JointModelRevoluteUnaligned")
_CONTINUOUS = ("JointModelRUBX", "JointModelRUBY", "JointModelRUBZ", "JointModelRevoluteUnboundedUnaligned")
_PRISMATIC = ("JointModelPX", "JointModelPY", "JointModelPZ", "JointModelPrismaticUnaligned")

#: Pinocchio joint types (``JointModel.shortname()``) the transcription supports.
SUPPORTED_JOINTS: tuple[str, ...] = _REVOLUTE + _CONTINUOUS + _PRISMATIC


# --------------------------------------------------------------------------- numeric helpers


def dynamic_parameters(model: pin.Model) -> np.ndarray:
    """Stacked dynamic parameters of the model's current inertias.

    Args:
        model: A Pinocchio model.

    Returns:
        ``pi`` of shape ``(10 * (njoints - 1),)``: ``model.inertias[k].toDynamicParameters()``
        for ``k = 1 .. njoints-1``, in Pinocchio's order (see the module docstring).
    """
    if model.njoints <= 1:
        return np.zeros(0)
    params = [np.asarray(model.inertias[k].toDynamicParameters()).ravel() for k in range(1, model.njoints)]
    return np.concatenate(params)


def inertias_from_parameters(pi: np.ndarray | Sequence[float]) -> list[pin.Inertia]:
    """Inverse of :func:`dynamic_parameters`: one ``pin.Inertia`` per body.

    Args:
        pi: Stacked dynamic parameters, length a multiple of 10.

    Returns:
        The inertias of bodies ``1 .. len(pi) / 10`` (the universe is not included).

    Raises:
        ValueError: If the length of ``pi`` is not a multiple of 10.
    """
    pi = np.asarray(pi, dtype=float).ravel()
    if pi.size % N_PARAMS_PER_BODY:
        raise ValueError(f"pi has {pi.size} entries, not a multiple of {N_PARAMS_PER_BODY}")
    return [pin.Inertia.FromDynamicParameters(p) for p in pi.reshape(-1, N_PARAMS_PER_BODY)]


def model_with_parameters(model: pin.Model, pi: np.ndarray | Sequence[float]) -> pin.Model:
    """A copy of ``model`` whose body inertias are replaced by ``pi``.

    The given model is not modified. Useful as Pinocchio's numeric reference for
    one collocation point or Monte Carlo sample.

    Args:
        model: A Pinocchio model.
        pi: Stacked dynamic parameters, shape ``(10 * (njoints - 1),)``.

    Returns:
        The modified copy.

    Raises:
        ValueError: If ``pi`` does not have ``10 * (njoints - 1)`` entries.
    """
    inertias = inertias_from_parameters(pi)
    if len(inertias) != model.njoints - 1:
        raise ValueError(f"pi has {len(inertias)} bodies, the model has {model.njoints - 1}")
    out = pin.Model(model)
    for k, inertia in enumerate(inertias, start=1):
        out.inertias[k] = inertia
    return out


# --------------------------------------------------------------------------- spatial algebra (SX)


def _skew(x: ca.SX) -> ca.SX:
    """:math:`[x]_\\times` with :math:`[x]_\\times y = x \\times y`."""
    return ca.vertcat(
        ca.horzcat(0, -x[2], x[1]),
        ca.horzcat(x[2], 0, -x[0]),
        ca.horzcat(-x[1], x[0], 0),
    )


def _motion_to_child(R: ca.SX, p: ca.SX, m: ca.SX) -> ca.SX:
    """Motion in parent coordinates -> child coordinates, :math:`{}^bX_a m` for ``aMb = (R, p)``."""
    v, w = m[:3], m[3:]
    return ca.vertcat(R.T @ (v - ca.cross(p, w)), R.T @ w)


def _force_to_parent(R: ca.SX, p: ca.SX, f: ca.SX) -> ca.SX:
    """Force in child coordinates -> parent coordinates, :math:`{}^aX_b^* f` for ``aMb = (R, p)``."""
    f_a = R @ f[:3]
    return ca.vertcat(f_a, R @ f[3:] + ca.cross(p, f_a))


def _force_transform(R: ca.SX, p: ca.SX) -> ca.SX:
    """6x6 matrix of :func:`_force_to_parent`: ``[[R, 0], [[p]x R, R]]``."""
    return ca.vertcat(ca.horzcat(R, ca.SX.zeros(3, 3)), ca.horzcat(_skew(p) @ R, R))


def _motion_cross(m1: ca.SX, m2: ca.SX) -> ca.SX:
    """:math:`m_1 \\times m_2` (motion on motion)."""
    v1, w1, v2, w2 = m1[:3], m1[3:], m2[:3], m2[3:]
    return ca.vertcat(ca.cross(w1, v2) + ca.cross(v1, w2), ca.cross(w1, w2))


def _force_cross(m: ca.SX, f: ca.SX) -> ca.SX:
    """:math:`m \\times^* f` (motion on force)."""
    v, w, fl, n = m[:3], m[3:], f[:3], f[3:]
    return ca.vertcat(ca.cross(w, fl), ca.cross(w, n) + ca.cross(v, fl))


def _spatial_inertia(pi_k: ca.SX) -> ca.SX:
    """6x6 spatial inertia at the body origin from its 10 dynamic parameters (linear in ``pi_k``)."""
    m, h = pi_k[0], pi_k[1:4]
    I_O = ca.vertcat(
        ca.horzcat(pi_k[4], pi_k[5], pi_k[7]),
        ca.horzcat(pi_k[5], pi_k[6], pi_k[8]),
        ca.horzcat(pi_k[7], pi_k[8], pi_k[9]),
    )
    return ca.vertcat(
        ca.horzcat(m * ca.SX.eye(3), -_skew(h)),
        ca.horzcat(_skew(h), I_O),
    )


def _axis_rotation(axis: np.ndarray, c: ca.SX, s: ca.SX) -> ca.SX:
    """Rotation by the angle with cosine ``c`` and sine ``s`` about a unit ``axis`` (Rodrigues).

    Axis-aligned joints get the explicit matrix, so no ``c + (1 - c)`` appears.
    """
    for k in range(3):
        if np.array_equal(axis, np.eye(3)[k]):
            i, j = (k + 1) % 3, (k + 2) % 3
            R = ca.SX.eye(3)
            R[i, i], R[i, j], R[j, i], R[j, j] = c, -s, s, c
            return R
    k = ca.DM(axis)
    return c * ca.SX.eye(3) + s * _skew(k) + (1 - c) * (k @ k.T)


def _sparse_dm(x: np.ndarray) -> ca.DM:
    """``ca.DM`` without the structural zeros that ``ca.DM(numpy_array)`` keeps."""
    return ca.sparsify(ca.DM(np.asarray(x, dtype=float)))


# --------------------------------------------------------------------------- the model tree


@dataclass(frozen=True)
class _Joint:
    """What the transcription needs of one supported joint ``i >= 1``."""

    name: str
    kind: str  # "revolute", "continuous" or "prismatic"
    parent: int
    idx_q: int
    idx_v: int
    axis: np.ndarray  # (3,) unit axis in the joint frame
    S: ca.DM  # (6, 1) motion subspace in the child frame, (linear; angular)
    R0: ca.DM  # (3, 3) jointPlacements[i].rotation
    p0: ca.DM  # (3, 1) jointPlacements[i].translation
    armature: float


def _read_joints(model: pin.Model) -> list[_Joint]:
    """Joints ``1 .. njoints-1`` of ``model``; refuses unsupported joint types."""
    joints = []
    for i in range(1, model.njoints):
        jmodel = model.joints[i]
        kind_name = jmodel.shortname()
        if kind_name not in SUPPORTED_JOINTS or jmodel.nv != 1:
            raise UnsupportedJointError(
                f"joint {model.names[i]!r} (index {i}) has type {kind_name}, which the CasADi "
                f"transcription does not support; supported types: {', '.join(SUPPORTED_JOINTS)}"
            )
        kind = "revolute" if kind_name in _REVOLUTE else "continuous" if kind_name in _CONTINUOUS else "prismatic"
        # The motion subspace of these joints is constant; read it (and so the axis) from Pinocchio.
        jdata = jmodel.createData()
        jmodel.calc(jdata, pin.neutral(model))
        S = np.asarray(jdata.S).ravel()  # (6,)
        axis = S[3:] if kind in ("revolute", "continuous") else S[:3]
        placement = model.jointPlacements[i]
        joints.append(
            _Joint(
                name=model.names[i],
                kind=kind,
                parent=int(model.parents[i]),
                idx_q=jmodel.idx_q,
                idx_v=jmodel.idx_v,
                axis=axis.copy(),
                S=_sparse_dm(S),
                R0=_sparse_dm(placement.rotation),
                p0=_sparse_dm(placement.translation),
                armature=float(model.armature[jmodel.idx_v]),
            )
        )
    return joints


def _function_name(prefix: str, name: str) -> str:
    """A valid CasADi function name (letters, digits, single underscores) from a frame name."""
    body = re.sub(r"_+", "_", re.sub(r"[^0-9A-Za-z]", "_", name)).strip("_")
    return f"{prefix}_{body}" if body else prefix


# --------------------------------------------------------------------------- the dynamics


class CasadiDynamics:
    """CasADi functions of a fixed-base ``pin.Model``'s dynamics with the inertias as an input.

    Build once per model; every function is an expanded SX ``casadi.Function`` built on
    first use. Calling a function with SX symbols inlines it; calling it with DM or
    numbers evaluates it.

    Shapes: ``q`` ``(nq, 1)``, ``v``, ``a``, ``tau`` ``(nv, 1)``, ``pi`` ``(n_params, 1)``.
    Units are SI: ``q`` in [rad] / [m] (continuous joints: ``(cos, sin)``), ``tau`` in
    [N m] / [N], ``pi`` in [kg], [kg m], [kg m^2].

    Args:
        model: A Pinocchio model whose joints are all in :data:`SUPPORTED_JOINTS`.
            It is read, not modified or kept.

    Raises:
        UnsupportedJointError: A joint type outside :data:`SUPPORTED_JOINTS`; the
            message names the joint and its type.
    """

    def __init__(self, model: pin.Model) -> None:
        self._joints = _read_joints(model)
        self._nq = int(model.nq)
        self._nv = int(model.nv)
        self._armature = np.asarray(model.armature, dtype=float).copy()  # (nv,)
        self._gravity = np.asarray(model.gravity.vector, dtype=float).copy()  # (6,) (linear; angular)
        self._default_pi = dynamic_parameters(model)
        # Every frame (copied), looked up by chaosplan.robot.resolve_frame: the same rule as every other consumer.
        self._frame_table = SimpleNamespace(frames=[pin.Frame(f) for f in model.frames])
        self._frame_functions: dict[int, ca.Function] = {}

    # ------------------------------------------------------------------ sizes and data

    @property
    def nq(self) -> int:
        """Dimension of the configuration ``q``."""
        return self._nq

    @property
    def nv(self) -> int:
        """Dimension of the velocity ``v`` (= number of joints)."""
        return self._nv

    @property
    def n_params(self) -> int:
        """Length of ``pi``: ``10 * (njoints - 1)``."""
        return N_PARAMS_PER_BODY * len(self._joints)

    @property
    def default_pi(self) -> np.ndarray:
        """The model's own dynamic parameters, shape ``(n_params,)`` (a copy)."""
        return self._default_pi.copy()

    @property
    def armature(self) -> np.ndarray:
        """``model.armature``, shape ``(nv,)`` (a copy)."""
        return self._armature.copy()

    @property
    def joint_names(self) -> list[str]:
        """Names of joints ``1 .. njoints-1``."""
        return [j.name for j in self._joints]

    @property
    def frame_names(self) -> list[str]:
        """Names of the model's frames (each once, in model order)."""
        return list(dict.fromkeys(f.name for f in self._frame_table.frames))

    # ------------------------------------------------------------------ symbols and kinematics

    def _symbols(self) -> dict[str, ca.SX]:
        return {
            "q": ca.SX.sym("q", self._nq),
            "v": ca.SX.sym("v", self._nv),
            "a": ca.SX.sym("a", self._nv),
            "tau": ca.SX.sym("tau", self._nv),
            "pi": ca.SX.sym("pi", self.n_params),
        }

    def _placements(self, q: ca.SX) -> list[tuple[ca.SX, ca.SX]]:
        """``parentMi = jointPlacements[i] * M_J(q_i)`` as ``(R, p)`` for every joint (index ``i - 1``)."""
        out = []
        for j in self._joints:
            if j.kind == "prismatic":
                R, p = j.R0, j.p0 + j.R0 @ (ca.DM(j.axis) * q[j.idx_q])
            else:
                if j.kind == "revolute":
                    c, s = ca.cos(q[j.idx_q]), ca.sin(q[j.idx_q])
                else:  # continuous: q holds (cos, sin), used as given like Pinocchio does
                    c, s = q[j.idx_q], q[j.idx_q + 1]
                R, p = j.R0 @ _axis_rotation(j.axis, c, s), j.p0
            out.append((ca.SX(R), ca.SX(p)))
        return out

    def _body_inertias(self, pi: ca.SX) -> list[ca.SX]:
        n = N_PARAMS_PER_BODY
        return [_spatial_inertia(pi[n * k : n * (k + 1)]) for k in range(len(self._joints))]

    def rnea_expr(self, q: ca.SX, v: ca.SX, a: ca.SX, pi: ca.SX, with_armature: bool = True) -> ca.SX:
        r"""RNEA: :math:`\tau = M(q)\ddot q + C(q,\dot q)\dot q + g(q)` (Featherstone's, local frames), as an expression.

        ``pi`` may be numeric (a sparse ``DM`` as ``SX``): its structural zeros fold away, so a body whose parameters
        are all zero costs nothing (what :func:`chaosplan.formulations.inverse.torque_coefficient_function` uses).
        """
        X = self._placements(q)
        inertias = self._body_inertias(pi)
        vel: dict[int, ca.SX] = {0: ca.SX.zeros(6)}
        acc: dict[int, ca.SX] = {0: ca.SX(-self._gravity)}  # gravity as a base acceleration
        forces: list[ca.SX] = []
        for i, (j, (R, p)) in enumerate(zip(self._joints, X), start=1):
            v_J = j.S * v[j.idx_v]
            vel[i] = _motion_to_child(R, p, vel[j.parent]) + v_J
            acc[i] = _motion_to_child(R, p, acc[j.parent]) + j.S * a[j.idx_v] + _motion_cross(vel[i], v_J)
            I = inertias[i - 1]
            forces.append(I @ acc[i] + _force_cross(vel[i], I @ vel[i]))
        tau = [ca.SX(0)] * self._nv
        for i in range(len(self._joints), 0, -1):
            j, (R, p) = self._joints[i - 1], X[i - 1]
            tau[j.idx_v] = ca.dot(j.S, forces[i - 1])
            if with_armature and j.armature != 0.0:
                tau[j.idx_v] += j.armature * a[j.idx_v]
            if j.parent > 0:
                forces[j.parent - 1] += _force_to_parent(R, p, forces[i - 1])
        return ca.vertcat(*tau)

    # ------------------------------------------------------------------ the functions

    @cached_property
    def rnea(self) -> ca.Function:
        r"""``Function('rnea', [q, v, a, pi], [tau])``: inverse dynamics like ``pin.rnea``.

        :math:`\tau = M(q, \pi)\ddot q + h(q, \dot q, \pi)`, armature and ``model.gravity`` included.
        """
        s = self._symbols()
        tau = self.rnea_expr(s["q"], s["v"], s["a"], s["pi"])
        return ca.Function("rnea", [s["q"], s["v"], s["a"], s["pi"]], [tau], ["q", "v", "a", "pi"], ["tau"])

    @cached_property
    def nle(self) -> ca.Function:
        r"""``Function('nle', [q, v, pi], [h])``: :math:`h = C(q,\dot q)\dot q + g(q)` like ``pin.nonLinearEffects``."""
        s = self._symbols()
        h = self.rnea_expr(s["q"], s["v"], ca.SX.zeros(self._nv), s["pi"])
        return ca.Function("nle", [s["q"], s["v"], s["pi"]], [h], ["q", "v", "pi"], ["h"])

    @cached_property
    def regressor(self) -> ca.Function:
        r"""``Function('regressor', [q, v, a], [Y])`` with :math:`\tau = Y\pi + \mathrm{armature}\odot\ddot q`.

        ``Y`` (``(nv, n_params)``) is the exact Jacobian of RNEA (armature excluded) in
        ``pi``; it equals ``pin.computeJointTorqueRegressor``, which also leaves the
        armature out.
        """
        s = self._symbols()
        tau = self.rnea_expr(s["q"], s["v"], s["a"], s["pi"], with_armature=False)
        Y = ca.jacobian(tau, s["pi"])
        if ca.depends_on(Y, s["pi"]):  # pragma: no cover - RNEA is linear in pi
            raise RuntimeError("internal error: the RNEA regressor depends on pi")
        return ca.Function("regressor", [s["q"], s["v"], s["a"]], [Y], ["q", "v", "a"], ["Y"])

    @cached_property
    def crba(self) -> ca.Function:
        r"""``Function('crba', [q, pi], [M])``: the full symmetric joint-space inertia matrix.

        Composite-rigid-body algorithm, armature added on the diagonal, like ``pin.crba``
        (whose upper triangle is the reference).
        """
        s = self._symbols()
        X = self._placements(s["q"])
        Xf = [_force_transform(R, p) for R, p in X]
        composite = self._body_inertias(s["pi"])
        for i in range(len(self._joints), 0, -1):
            parent = self._joints[i - 1].parent
            if parent > 0:
                composite[parent - 1] += Xf[i - 1] @ composite[i - 1] @ Xf[i - 1].T
        M = ca.SX.zeros(self._nv, self._nv)
        for i, j in enumerate(self._joints, start=1):
            F = composite[i - 1] @ j.S  # (6, 1) force in frame i
            M[j.idx_v, j.idx_v] = ca.dot(j.S, F) + j.armature
            k = i
            while self._joints[k - 1].parent > 0:
                F = Xf[k - 1] @ F
                k = self._joints[k - 1].parent
                jk = self._joints[k - 1]
                M[jk.idx_v, j.idx_v] = M[j.idx_v, jk.idx_v] = ca.dot(jk.S, F)
        return ca.Function("crba", [s["q"], s["pi"]], [M], ["q", "pi"], ["M"])

    @cached_property
    def aba(self) -> ca.Function:
        r"""``Function('aba', [q, v, tau, pi], [a])``: forward dynamics like ``pin.aba``.

        Featherstone's articulated-body algorithm (three passes, articulated inertias
        :math:`I^A_i`, joint inertia :math:`D_i = S_i^T I^A_i S_i + \mathrm{armature}_i`),
        i.e. :math:`\ddot q = M^{-1}(\tau - h)` without forming or factorising :math:`M`.
        As in Pinocchio, a joint whose whole subtree is massless and has no armature
        gives :math:`D_i = 0` and a non-finite result.
        """
        s = self._symbols()
        q, v, tau, pi = s["q"], s["v"], s["tau"], s["pi"]
        a = self.aba_expr(q, v, tau, pi)
        return ca.Function("aba", [q, v, tau, pi], [a], ["q", "v", "tau", "pi"], ["a"])

    def aba_expr(self, q: ca.SX, v: ca.SX, tau: ca.SX, pi: ca.SX, armature: ca.SX | None = None) -> ca.SX:
        """The expression of :attr:`aba` with the armature ``(nv,)`` an argument (default: the model's)."""
        joints = self._joints
        arm = [j.armature for j in joints] if armature is None else [armature[j.idx_v] for j in joints]
        X = self._placements(q)
        n = len(joints)
        # Pass 1: velocities, velocity-product accelerations c_i, bias forces p_i.
        vel: dict[int, ca.SX] = {0: ca.SX.zeros(6)}
        c: list[ca.SX] = []
        IA = self._body_inertias(pi)
        pA: list[ca.SX] = []
        for i, (j, (R, p)) in enumerate(zip(joints, X), start=1):
            v_J = j.S * v[j.idx_v]
            vel[i] = _motion_to_child(R, p, vel[j.parent]) + v_J
            c.append(_motion_cross(vel[i], v_J))
            pA.append(_force_cross(vel[i], IA[i - 1] @ vel[i]))
        # Pass 2 (leaves to root): articulated inertias and bias forces.
        U: list[ca.SX] = [ca.SX()] * n
        D_inv: list[ca.SX] = [ca.SX()] * n
        u: list[ca.SX] = [ca.SX()] * n
        for i in range(n, 0, -1):
            j, k = joints[i - 1], i - 1
            U[k] = IA[k] @ j.S
            D_inv[k] = 1 / (ca.dot(j.S, U[k]) + arm[k])
            u[k] = tau[j.idx_v] - ca.dot(j.S, pA[k])
            if j.parent > 0:
                Ia = IA[k] - D_inv[k] * (U[k] @ U[k].T)
                pa = pA[k] + Ia @ c[k] + D_inv[k] * u[k] * U[k]
                R, p = X[k]
                Xf = _force_transform(R, p)
                IA[j.parent - 1] += Xf @ Ia @ Xf.T
                pA[j.parent - 1] += _force_to_parent(R, p, pa)
        # Pass 3 (root to leaves): accelerations.
        acc: dict[int, ca.SX] = {0: ca.SX(-self._gravity)}
        qdd = [ca.SX(0)] * self._nv
        for i, (j, (R, p)) in enumerate(zip(joints, X), start=1):
            k = i - 1
            a_i = _motion_to_child(R, p, acc[j.parent]) + c[k]
            qdd[j.idx_v] = D_inv[k] * (u[k] - ca.dot(U[k], a_i))
            acc[i] = a_i + j.S * qdd[j.idx_v]
        return ca.vertcat(*qdd)

    def wrench_torque_expr(self, q: ca.SX, wrenches: Sequence[tuple[int, bool, ca.SX]]) -> ca.SX:
        r"""The generalized force :math:`\sum_w J_w(q)^T w` ``(nv,)`` of wrenches at frames.

        Each wrench is ``(frame index, world, w)`` with ``w`` ``(6,)`` (force; torque) at the frame's
        origin, along the world's axes (``world``) or the frame's. The force is carried to its parent
        joint's frame and down the chain to the root (the backward pass of RNEA), each joint taking
        :math:`S_i^T F_i`: :math:`J^T w` without forming :math:`J`.
        """
        X = self._placements(q)
        frames = self._frame_table.frames
        forces: list[ca.SX] = [ca.SX.zeros(6) for _ in self._joints]
        for fid, world, w in wrenches:
            f = frames[fid]
            w = ca.SX(w)
            if world:  # world axes -> the frame's axes (both at the frame's origin)
                R_world = self.frame_placement(fid)(q)[1]
                w = ca.vertcat(R_world.T @ w[:3], R_world.T @ w[3:])
            forces[int(f.parentJoint) - 1] += _force_to_parent(_sparse_dm(f.placement.rotation), _sparse_dm(f.placement.translation), w)
        tau = [ca.SX(0)] * self._nv
        for i in range(len(self._joints), 0, -1):
            j, (R, p) = self._joints[i - 1], X[i - 1]
            tau[j.idx_v] = ca.dot(j.S, forces[i - 1])
            if j.parent > 0:
                forces[j.parent - 1] += _force_to_parent(R, p, forces[i - 1])
        return ca.vertcat(*tau)

    @cached_property
    def to_configuration(self) -> ca.Function:
        r"""``Function('to_configuration', [theta], [q])``: joint coordinates (``nv``) to ``q`` (``nq``).

        Continuous joints map :math:`\theta \mapsto (\cos\theta, \sin\theta)`; the other
        joints copy :math:`\theta`. Equals ``pin.integrate(model, pin.neutral(model), theta)``.
        """
        theta = ca.SX.sym("theta", self._nv)
        q = [ca.SX(0)] * self._nq
        for j in self._joints:
            if j.kind == "continuous":
                q[j.idx_q], q[j.idx_q + 1] = ca.cos(theta[j.idx_v]), ca.sin(theta[j.idx_v])
            else:
                q[j.idx_q] = theta[j.idx_v]
        return ca.Function("to_configuration", [theta], [ca.vertcat(*q)], ["theta"], ["q"])

    def frame_placement(self, frame: str | int) -> ca.Function:
        r"""``Function('fk_<frame>', [q], [p_world, R_world])``: world placement of a frame.

        :math:`{}^oM_f = {}^oM_{\mathrm{parent}}(q)\,{}^{\mathrm{parent}}M_f`, like
        ``pin.updateFramePlacements``: ``p_world`` ``(3, 1)`` is the frame origin in world
        coordinates [m], ``R_world`` ``(3, 3)`` rotates frame coordinates into world ones.
        A name is resolved by :func:`chaosplan.robot.resolve_frame` (a link's body frame where a
        joint or another frame shares its name; ``TYPE:NAME`` for another type), the frame every
        other part of chaosplan takes for the same name. Functions are cached per frame.

        Args:
            frame: A frame key, or a frame index into ``model.frames``.

        Raises:
            RobotError: If no frame has that name, or the name is ambiguous; the message lists the candidates.
        """
        frames = self._frame_table.frames
        if isinstance(frame, (int, np.integer)) and not isinstance(frame, bool):
            if not 0 <= int(frame) < len(frames):
                raise RobotError(f"frame index {int(frame)} out of range (the model has {len(frames)} frames)")
            fid = int(frame)
        else:
            fid = resolve_frame(self._frame_table, str(frame))
        if fid in self._frame_functions:
            return self._frame_functions[fid]
        f = frames[fid]
        parent, R_f, p_f, frame_name = int(f.parentJoint), f.placement.rotation.copy(), f.placement.translation.copy(), f.name
        q = ca.SX.sym("q", self._nq)
        X = self._placements(q)
        chain = []
        i = parent
        while i > 0:
            chain.append(i)
            i = self._joints[i - 1].parent
        R_o, p_o = ca.SX.eye(3), ca.SX.zeros(3)
        for i in reversed(chain):  # root to the frame's joint
            R, p = X[i - 1]
            R_o, p_o = R_o @ R, p_o + R_o @ p
        R_world, p_world = R_o @ _sparse_dm(R_f), p_o + R_o @ _sparse_dm(p_f)
        fun = ca.Function(_function_name("fk", frame_name), [q], [p_world, R_world], ["q"], ["p_world", "R_world"])
        self._frame_functions[fid] = fun
        return fun
