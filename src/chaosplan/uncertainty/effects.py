r"""What the non-inertial kinds change: a robot's joint effects (:class:`JointEffects`).

The inertial kinds change the bodies' dynamic parameters; the kinds of this family change
what acts at the joints, and the start:

* friction: viscous :math:`b_i \dot q_i` and Coulomb :math:`f_{c,i}\tanh(\dot q_i/\varepsilon_i)`
  (the sign function smoothed over :math:`\varepsilon_i` [rad/s] or [m/s], ``smoothing``), torque
  the motors must add (inverse dynamics) and lose (forward dynamics);
* armature (rotor inertia reflected at the joint): on the diagonal of the mass matrix;
* actuators: the motor delivers :math:`k_i \tau_{cmd,i} + \beta_i` for the command :math:`\tau_{cmd}`;
* external wrenches: a constant force and torque at a frame, in the world's axes or the frame's,
  acting through :math:`J(q)^T w` (the frame's Jacobian in the same axes);
* the start: offsets of :math:`q_0` and :math:`\dot q_0`;
* the encoders: a constant offset of the position a closed loop's controller reads;
* actuator noise: a random torque disturbance :math:`d(t)` at the joint, a zero-mean process of
  squared-exponential covariance :math:`\sigma^2 \exp(-(t - s)^2 / (2 T_c^2))` over the motion,
  expanded in its first Karhunen-Loeve modes (:class:`NoiseModes`), each mode's weight one standard
  normal random dimension.

Together, with :math:`\tau_{del} = k \odot \tau_{cmd} + \beta` the torque the motors deliver,

.. math::  M(q)\ddot q + h(q, \dot q) = \tau_{del} - b\odot\dot q - f_c\odot\tanh(\dot q/\varepsilon) + \sum_w J_w(q)^T w,

with the armature in :math:`M`. The numeric side here uses Pinocchio (the armature is the
model's, ``model.armature``; the Jacobians ``pin.computeFrameJacobian``); the CasADi side
(:mod:`chaosplan.dynamics.effects`) reads the same quantities as the per-point vector
:meth:`EffectLayout.vector`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property, lru_cache
from typing import Any

import numpy as np
import pinocchio as pin

__all__ = ["EffectLayout", "JointEffects", "NoiseModes", "Wrench", "noise_modes", "start_of"]


@dataclass(frozen=True)
class NoiseModes:
    r"""The Karhunen-Loeve modes of a unit-variance squared-exponential process on ``[0, duration]``.

    The covariance :math:`C(t, s) = \exp(-(t - s)^2 / (2 T_c^2))` is discretised on ``n_nodes`` Gauss-Legendre
    nodes (Nystrom): the eigenpairs of :math:`W^{1/2} C W^{1/2}` give :math:`\lambda_k` and
    :math:`\phi_k(t_j)`, and :math:`\phi_k(t) = \lambda_k^{-1} \sum_j w_j C(t, t_j) \phi_k(t_j)` between them
    (smooth, exact at the nodes). The process is
    :math:`\sum_k \sqrt{\lambda_k}\,\phi_k(t)\,\xi_k` with :math:`\xi_k` independent standard normals; its
    first ``n_modes`` modes carry :attr:`captured` of its variance.
    """

    duration: float
    correlation_time: float
    n_modes: int
    n_nodes: int = 200

    @cached_property
    def _nystrom(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        x, w = np.polynomial.legendre.leggauss(self.n_nodes)
        t, w = 0.5 * self.duration * (x + 1.0), 0.5 * self.duration * w
        C = self._kernel(t, t)
        sw = np.sqrt(w)
        lam, psi = np.linalg.eigh(sw[:, None] * C * sw[None, :])
        order = np.argsort(lam)[::-1][: self.n_modes]
        lam, phi = lam[order], psi[:, order] / sw[:, None]  # phi_k at the nodes, orthonormal in L2(0, T)
        return t, w, np.maximum(lam, 0.0), phi

    def _kernel(self, t: np.ndarray, s: np.ndarray) -> np.ndarray:
        return np.exp(-((np.asarray(t)[:, None] - np.asarray(s)[None, :]) ** 2) / (2.0 * self.correlation_time**2))

    def modes(self, t: np.ndarray) -> np.ndarray:
        r""":math:`\sqrt{\lambda_k}\,\phi_k(t)` at times ``t`` [s]: ``(len(t), n_modes)`` (unit-variance process)."""
        nodes, w, lam, phi = self._nystrom
        t = np.clip(np.atleast_1d(np.asarray(t, dtype=float)), 0.0, self.duration)
        values = self._kernel(t, nodes) @ (w[:, None] * phi) / np.where(lam > 0, lam, 1.0)[None, :]
        return values * np.sqrt(lam)[None, :]

    @property
    def captured(self) -> float:
        """The share of the process's variance (integrated over the duration) its modes carry."""
        return float(np.sum(self._nystrom[2]) / self.duration)


@lru_cache(maxsize=64)
def noise_modes(duration: float, correlation_time: float, n_modes: int) -> NoiseModes:
    """The (cached) :class:`NoiseModes` of one process: every draw and point of it shares them."""
    return NoiseModes(float(duration), float(correlation_time), int(n_modes))


@dataclass(frozen=True)
class Wrench:
    """Where an external wrench acts: a frame and the axes its 6 components are in.

    Attributes:
        frame_id: Index into ``model.frames``; the wrench acts at the frame's origin.
        world: True: the components are along the world's axes (a force of fixed direction,
            as gravity); False: along the frame's own axes (a force that turns with the frame).
    """

    frame_id: int
    world: bool


@dataclass
class JointEffects:
    """The joint effects of one robot of the family (every array ``(nv,)``; wrenches ``(6,)``, force then torque).

    Attributes:
        viscous: Viscous friction coefficients [N m s/rad] or [N s/m].
        coulomb: Coulomb friction levels [N m] or [N].
        smoothing: The Coulomb smoothing velocities :math:`\\varepsilon` [rad/s] or [m/s].
        armature_delta: Armature added to the model's own [kg m^2] (the robot of a draw has
            ``model.armature + armature_delta``; :meth:`UncertainInertia.model_at` sets it).
        gain: Actuator gains (1: the motor delivers what it is commanded).
        bias: Actuator biases [N m] or [N].
        wrenches: Every external wrench's 6 components, by its :class:`Wrench` slot.
        dq0: Offset of the start position [rad] or [m].
        dv0: Offset of the start velocity [rad/s] or [m/s].
        encoder: Offset of the position the controller reads [rad] or [m] (a closed loop's).
        noise: The actuator noise's terms ``(joint, modes, k, weight)``: ``weight * modes.modes(t)[:, k]`` at the joint.
        duration: The motion's duration [s] (what the noise's modes span); None where the final time is free.
    """

    viscous: np.ndarray
    coulomb: np.ndarray
    smoothing: np.ndarray
    armature_delta: np.ndarray
    gain: np.ndarray
    bias: np.ndarray
    wrenches: dict[Wrench, np.ndarray] = field(default_factory=dict)
    dq0: np.ndarray | None = None
    dv0: np.ndarray | None = None
    encoder: np.ndarray | None = None
    noise: list[tuple[int, NoiseModes, int, float]] = field(default_factory=list)
    duration: float | None = None

    @classmethod
    def neutral(cls, nv: int, smoothing: np.ndarray, slots: list[Wrench], duration: float | None = None) -> "JointEffects":
        """The effects that change nothing (no friction, unit gains, zero wrenches, offsets and noise)."""
        z = np.zeros(nv)
        return cls(z.copy(), z.copy(), np.asarray(smoothing, dtype=float).copy(), z.copy(), np.ones(nv), z.copy(),
                   {s: np.zeros(6) for s in slots}, z.copy(), z.copy(), z.copy(), [], duration)

    def disturbance(self, t: np.ndarray) -> np.ndarray:
        """The actuator noise at times ``t`` [s]: ``(len(t), nv)`` [N m] (zeros without noise)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        out = np.zeros((t.size, self.gain.size))
        values: dict[int, np.ndarray] = {}  # every mode of one process from one kernel evaluation
        for joint, modes, k, weight in self.noise:
            if id(modes) not in values:
                values[id(modes)] = modes.modes(t)
            out[:, joint] += weight * values[id(modes)][:, k]
        return out

    def start(self, q0: np.ndarray, v0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The robot's start: the plan's ``(q0, v0)`` moved by the offsets."""
        q0, v0 = np.asarray(q0, dtype=float), np.asarray(v0, dtype=float)
        return (q0, v0) if self.dq0 is None or self.dv0 is None else (q0 + self.dq0, v0 + self.dv0)

    def friction(self, v: np.ndarray) -> np.ndarray:
        """The friction torque :math:`b\\odot\\dot q + f_c\\odot\\tanh(\\dot q/\\varepsilon)` at velocity ``v`` ``(nv,)``."""
        return self.viscous * v + self.coulomb * np.tanh(v / self.smoothing)

    def external(self, model: pin.Model, data: pin.Data, q: np.ndarray) -> np.ndarray:
        """The wrenches' generalized force :math:`\\sum_w J_w(q)^T w` ``(nv,)`` (Pinocchio's frame Jacobians)."""
        out = np.zeros(model.nv)
        if not any(np.any(w) for w in self.wrenches.values()):
            return out
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        for slot, w in self.wrenches.items():
            if np.any(w):
                ref = pin.LOCAL_WORLD_ALIGNED if slot.world else pin.LOCAL
                out += pin.getFrameJacobian(model, data, slot.frame_id, ref).T @ w
        return out

    def delivered(self, tau_cmd: np.ndarray) -> np.ndarray:
        """What the motors deliver for the command ``tau_cmd``: :math:`k\\odot\\tau_{cmd} + \\beta`."""
        return self.gain * tau_cmd + self.bias

    def applied(self, model: pin.Model, data: pin.Data, q: np.ndarray, v: np.ndarray, tau_cmd: np.ndarray,
                t: float | None = None) -> np.ndarray:
        """The generalized force that moves the robot (``pin.aba``'s ``tau``) under the command ``tau_cmd`` at time ``t``
        (with the actuator noise there; None: without it)."""
        out = self.delivered(tau_cmd) - self.friction(v) + self.external(model, data, q)
        return out + self.disturbance(np.array([t]))[0] if self.noise and t is not None else out

    def required(self, model: pin.Model, data: pin.Data, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
        """The torque the motors must deliver for the motion ``(q, v, a)``: ``pin.rnea`` + friction - wrenches."""
        return pin.rnea(model, data, q, v, a) + self.friction(v) - self.external(model, data, q)


def start_of(effects: JointEffects | None, q0: np.ndarray, v0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Where a robot with ``effects`` starts a plan that starts at ``(q0, v0)``: moved by its offsets (itself without effects)."""
    return (q0, v0) if effects is None else effects.start(q0, v0)


@dataclass(frozen=True)
class EffectLayout:
    """Where the joint effects sit in the per-point vector ``e`` the CasADi dynamics take after ``pi``.

    ``e = (armature_delta, viscous, coulomb, gain, bias, w_1, ..., w_W)``: five blocks of ``nv``, then 6
    per wrench slot; :attr:`smoothing` is a constant of the layout (one per joint), not an entry.
    """

    nv: int
    smoothing: np.ndarray
    slots: tuple[Wrench, ...]

    BLOCKS = ("armature_delta", "viscous", "coulomb", "gain", "bias")

    @property
    def n(self) -> int:
        """Length of ``e``."""
        return len(self.BLOCKS) * self.nv + 6 * len(self.slots)

    def block(self, name: str) -> slice:
        """The entries of block ``name`` (one of :attr:`BLOCKS`)."""
        k = self.BLOCKS.index(name)
        return slice(k * self.nv, (k + 1) * self.nv)

    def wrench(self, k: int) -> slice:
        """The 6 entries of wrench slot ``k``."""
        start = len(self.BLOCKS) * self.nv + 6 * k
        return slice(start, start + 6)

    def blocks(self, e: Any) -> dict[str, Any]:
        """Every block of an effect vector ``e`` (numbers or CasADi symbols), by name (:attr:`BLOCKS`)."""
        return {name: e[self.block(name)] for name in self.BLOCKS}

    def vector(self, eff: JointEffects) -> np.ndarray:
        """``e`` of one robot's effects."""
        blocks = [getattr(eff, name) for name in self.BLOCKS] + [eff.wrenches[s] for s in self.slots]
        return np.concatenate([np.asarray(b, dtype=float).reshape(-1) for b in blocks])
