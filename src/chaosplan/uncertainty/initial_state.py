"""``initial_state``: an offset of a joint's start position [rad or m] or velocity [rad/s or m/s] (``component``).

The robot starts at :math:`q_0 + \\delta q_0`, :math:`\\dot q_0 + \\delta \\dot q_0` (where the last motion
left it): every collocation point starts from its own state, and the terminal claims account for the
spread. Only for plans that integrate states (forward, hybrid, closed loop): an inverse plan prescribes
q(t) from its start.
"""

from __future__ import annotations

from typing import Any

from chaosplan.uncertainty.base import JointComponentKind
from chaosplan.uncertainty.effects import JointEffects


class InitialState(JointComponentKind):
    """The offset of ``joint``'s start position (``component: q``) or velocity (``component: v``)."""

    name = "initial_state"
    components = ("q", "v")

    @classmethod
    def change_effects(cls, p: Any, value: float, effects: JointEffects, where: int | None) -> None:
        assert where is not None and effects.dq0 is not None and effects.dv0 is not None
        (effects.dq0 if p.component == "q" else effects.dv0)[where] += float(value)
