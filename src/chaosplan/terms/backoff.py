r"""Back-offs: how far inside its claimed bound the NLP imposes a constraint at its nodes.

The NLP imposes its constraints at its time nodes; between them a spline's torques,
distances and frame positions may cross the bound (the run measures them on a dense
grid, :mod:`chaosplan.evaluation`). Where they do, :func:`chaosplan.runner.run_scenario`
tightens the bound the NLP sees by the measured excess (times a safety factor) and
solves again from the plan. The claims are never changed: the scenario keeps the
claimed bounds (``tau_lower``, ``half_spaces``, ``constraints.collision.margin``, the
state bounds), and :class:`Backoffs` holds the tightening, per joint, collision pair and
half-space frame. The helpers here give the formulations' builds the tightened bounds
(with no back-off, the claimed ones, bit for bit).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from chaosplan.terms.collision import Collision
from chaosplan.terms.half_space import HalfSpace


@dataclass(frozen=True)
class Backoffs:
    """The tightening of every constraint the dense-grid refinement moved (all non-negative).

    Attributes:
        torque_upper: Joint name -> N m taken off the upper torque bound.
        torque_lower: Joint name -> N m added to the lower torque bound.
        collision: Collision pair name (``robot_shape|obstacle``) -> m added to the margin.
        half_space: Half-space group (``half_space[i]:frame``) -> m added to its offset.
        joint_limits: Joint name -> rad taken off both ends of its position range.
        velocity_limits: Joint name -> rad/s taken off both ends of its velocity range.
    """

    torque_upper: dict[str, float] = field(default_factory=dict)
    torque_lower: dict[str, float] = field(default_factory=dict)
    collision: dict[str, float] = field(default_factory=dict)
    half_space: dict[str, float] = field(default_factory=dict)
    joint_limits: dict[str, float] = field(default_factory=dict)
    velocity_limits: dict[str, float] = field(default_factory=dict)

    GROUPS = ("torque_upper", "torque_lower", "collision", "half_space", "joint_limits", "velocity_limits")

    def __bool__(self) -> bool:
        return any(getattr(self, g) for g in self.GROUPS)

    def added(self, group: str, name: str, amount: float) -> "Backoffs":
        """A copy with ``amount`` more back-off on ``name`` of ``group`` (``half_space[i]:frame`` groups go to ``half_space``)."""
        key = "half_space" if group.startswith("half_space[") else group
        name = group if key == "half_space" else name  # kept by group: a frame may be in several half-spaces
        entries = dict(getattr(self, key))
        entries[name] = entries.get(name, 0.0) + float(amount)
        return dataclasses.replace(self, **{key: entries})

    def to_list(self) -> list[dict[str, Any]]:
        """``result.json`` ``refinement.backoffs``: ``{constraint, name, amount}`` per backed-off entry."""
        return [{"constraint": n if g == "half_space" else g, "name": n.split(":", 1)[1] if g == "half_space" else n, "amount": float(v)}
                for g in self.GROUPS for n, v in getattr(self, g).items()]


#: The back-offs that change only numbers in the NLP's bounds (``lbg``/``ubg``, ``lbx``/``ubx``), never an
#: expression: a refinement round that moves only these solves the same NLP with other bounds
#: (:func:`only_bounds_differ`). A half-space's back-off moves the offset inside its expression, and may split
#: its group by frame (:func:`half_spaces`).
BOUND_GROUPS = ("torque_upper", "torque_lower", "collision", "joint_limits", "velocity_limits")


def only_bounds_differ(a: Any, b: Any) -> bool:
    """Whether scenario ``b``'s NLP is scenario ``a``'s with other bounds: every field of the two is the same object
    but the back-offs, and those differ in :data:`BOUND_GROUPS` alone (a group not named there counts as one that
    changes the NLP)."""
    if type(a) is not type(b):
        return False
    if any(getattr(a.backoffs, g) != getattr(b.backoffs, g) for g in Backoffs.GROUPS if g not in BOUND_GROUPS):
        return False
    return all(f.name == "backoffs" or getattr(a, f.name) is getattr(b, f.name) for f in dataclasses.fields(a))


def _per_joint(scn: Any, entries: dict[str, float]) -> np.ndarray:
    names = list(scn.robot.joint_names)
    out = np.zeros(scn.nv)
    for name, value in entries.items():
        out[names.index(name)] = value
    return out


def torque_bounds(scn: Any) -> tuple[np.ndarray, np.ndarray]:
    """The per-joint torque bounds the NLP imposes, ``(lower, upper)`` ``(nv,)`` [N m]: the claimed ones, backed off."""
    bo: Backoffs = scn.backoffs
    if not (bo.torque_lower or bo.torque_upper):
        return scn.tau_lower, scn.tau_upper
    return scn.tau_lower + _per_joint(scn, bo.torque_lower), scn.tau_upper - _per_joint(scn, bo.torque_upper)


def command_bounds(scn: Any) -> tuple[np.ndarray, np.ndarray]:
    r"""Bounds on a deterministic torque command ``(nv,)`` each such that what every robot's motors deliver,
    :math:`k\,\tau_{cmd} + \beta`, stays within :func:`torque_bounds` for every gain and bias of the family
    (``UncertainInertia.actuator_ranges``): :func:`torque_bounds` itself without ``actuator`` parameters.

    With :math:`k > 0`, :math:`k\tau + \beta \le u` for every :math:`k \in [k_-, k_+]`, :math:`\beta \le \beta_+`
    is :math:`\tau \le (u - \beta_+)/k_+` where that is >= 0, else :math:`(u - \beta_+)/k_-`; the lower bound likewise.
    """
    lower, upper = torque_bounds(scn)
    if not any(p.kind == "actuator" for p in scn.inertia.parameters):
        return lower, upper
    k_lo, k_hi, b_lo, b_hi = scn.inertia.actuator_ranges(scn.uncertain, scn.planning_points[0])
    up, lo = upper - b_hi, lower - b_lo
    return np.where(lo <= 0, lo / k_hi, lo / k_lo), np.where(up >= 0, up / k_hi, up / k_lo)


def state_bounds(scn: Any) -> tuple[np.ndarray, np.ndarray]:
    """The bounds on ``x = (q, v)`` the NLP imposes, ``(2 nv,)`` each: the claimed ones, backed off."""
    bo: Backoffs = scn.backoffs
    if not (bo.joint_limits or bo.velocity_limits):
        return scn.state_lower, scn.state_upper
    shift = np.concatenate([_per_joint(scn, bo.joint_limits), _per_joint(scn, bo.velocity_limits)])
    return scn.state_lower + shift, scn.state_upper - shift


def half_spaces(scn: Any) -> list[HalfSpace]:
    """The half-spaces the NLP imposes, one per configured half-space and frame, their offsets backed off.

    A half-space holding several frames is split into one per frame only when a frame of
    it has a back-off (the constraint group of each frame keeps its name).
    """
    bo: Backoffs = scn.backoffs
    if not bo.half_space:
        return list(scn.half_spaces)
    out = []
    for h in scn.half_spaces:
        for frame in h.frames:
            out.append(dataclasses.replace(h, offset=h.offset + bo.half_space.get(h.group(frame), 0.0), frames=(frame,)))
    return out


def collision_term(scn: Any) -> Collision | None:
    """The collision term the NLP imposes: the configured margin plus each pair's back-off (the scenario's pairs)."""
    term = scn.collision
    bo: Backoffs = scn.backoffs
    if term is None or not bo.collision:
        return term
    extra = np.array([bo.collision.get(name, 0.0) for name in term.distance.pair_names])
    return dataclasses.replace(term, pair_backoff=extra)
