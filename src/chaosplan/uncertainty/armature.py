"""``armature``: a joint's armature (the rotor inertia reflected at the joint, gear ratio squared) [kg m^2].

It adds to the diagonal of the joint-space mass matrix, as Pinocchio's ``model.armature`` does; the
value is the armature added to the model's own (zero for a URDF, which has no armature).
"""

from __future__ import annotations

from typing import Any

from chaosplan.uncertainty.base import JointKind
from chaosplan.uncertainty.effects import JointEffects


class Armature(JointKind):
    """The armature [kg m^2] (or reflected mass [kg], prismatic) added at ``joint``."""

    name = "armature"
    non_negative = "armature"

    @classmethod
    def change_effects(cls, p: Any, value: float, effects: JointEffects, where: int | None) -> None:
        assert where is not None
        effects.armature_delta[where] += float(value)
