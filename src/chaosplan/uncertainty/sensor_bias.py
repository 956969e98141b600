"""``sensor_bias``: a constant offset [rad or m] of the position a joint's encoder reports to the controller.

The controller of a closed loop reads :math:`q + \\delta` (an encoder mounted a few milliradians off,
a calibration that drifted): it drives the joint to where it believes the reference is, so the robot
ends :math:`\\delta` away from it. Only for closed-loop plans: the other formulations have no controller.
"""

from __future__ import annotations

from typing import Any

from chaosplan.uncertainty.base import JointKind
from chaosplan.uncertainty.effects import JointEffects


class SensorBias(JointKind):
    """The offset the controller reads at ``joint`` (added to the other offsets of the joint)."""

    name = "sensor_bias"

    @classmethod
    def change_effects(cls, p: Any, value: float, effects: JointEffects, where: int | None) -> None:
        assert where is not None and effects.encoder is not None
        effects.encoder[where] += float(value)
