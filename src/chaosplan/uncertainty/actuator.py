"""``actuator``: a joint motor's torque gain or bias (``component``).

The motor delivers :math:`k\\,\\tau_{cmd} + \\beta` for the command :math:`\\tau_{cmd}` (a torque constant
off by a few percent, a current-sensor offset). The plan commands :math:`\\tau_{cmd}`; every torque
bound is on what the motor delivers. Only where the plan commands torques (forward, closed loop):
an inverse or hybrid plan's torques are what each robot needs, not a command.
"""

from __future__ import annotations

from typing import Any

from chaosplan.errors import DistributionError
from chaosplan.uncertainty.base import JointComponentKind
from chaosplan.uncertainty.effects import JointEffects


class Actuator(JointComponentKind):
    """The gain :math:`k` (dimensionless, > 0; several multiply) or bias :math:`\\beta` [N m] (several add) at ``joint``."""

    name = "actuator"
    components = ("gain", "bias")

    @classmethod
    def check_support(cls, p: Any, lo: float, hi: float) -> None:
        if p.component == "gain" and not lo > 0:
            raise DistributionError(
                f"uncertain parameter {p.name!r}: its {p.distribution.to_dict()['type']} distribution allows a gain <= 0 "
                f"(support [{lo:g}, {hi:g}]); use a distribution with positive support (uniform or beta with low > 0)"
            )

    @classmethod
    def change_effects(cls, p: Any, value: float, effects: JointEffects, where: int | None) -> None:
        assert where is not None
        if p.component == "gain":
            effects.gain[where] *= float(value)
        else:
            effects.bias[where] += float(value)
