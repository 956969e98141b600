"""``joint_friction``: a joint's viscous coefficient or Coulomb level (``component``).

Friction is torque the motors must add to move the joint (inverse dynamics) and torque they lose
(forward dynamics): :math:`b\\,\\dot q + f_c \\tanh(\\dot q / \\varepsilon)`. The Coulomb term's sign
function is smoothed over ``smoothing`` :math:`\\varepsilon` (default :data:`DEFAULT_SMOOTHING` rad/s or m/s;
at :math:`\\dot q = 2\\varepsilon` it reaches 96 % of :math:`f_c`), which keeps the dynamics smooth for
the NLP and the integrators; a smaller one is closer to dry friction and stiffer to integrate.
"""

from __future__ import annotations

from typing import Any, Mapping

from chaosplan.errors import ConfigError
from chaosplan.uncertainty.base import JointComponentKind, read_positive
from chaosplan.uncertainty.effects import JointEffects

#: The Coulomb smoothing velocity :math:`\varepsilon` [rad/s] where ``smoothing`` is left out.
DEFAULT_SMOOTHING = 0.05


class JointFriction(JointComponentKind):
    """Viscous [N m s/rad] or Coulomb [N m] friction at ``joint`` (added to the other friction parameters of the joint)."""

    name = "joint_friction"
    keys = ("joint", "component", "smoothing")
    components = ("viscous", "coulomb")
    non_negative = "friction"

    @classmethod
    def parse(cls, d: Mapping[str, Any], path: str, default_frame: str | None) -> dict[str, Any]:
        out = super().parse(d, path, default_frame)
        if out["component"] == "viscous" and "smoothing" in d:
            raise ConfigError(f"{path}.smoothing", "only for component: coulomb (viscous friction has no sign function to smooth)")
        smoothing = read_positive(d, "smoothing", path, DEFAULT_SMOOTHING, "rad/s or m/s") if out["component"] == "coulomb" else None
        return {**out, "smoothing": smoothing}

    @classmethod
    def to_dict(cls, p: Any) -> dict[str, Any]:
        out = super().to_dict(p)
        return {**out, "smoothing": p.smoothing} if p.component == "coulomb" else out

    @classmethod
    def smoothing(cls, p: Any) -> float | None:
        return p.smoothing

    @classmethod
    def change_effects(cls, p: Any, value: float, effects: JointEffects, where: int | None) -> None:
        assert where is not None
        (effects.viscous if p.component == "viscous" else effects.coulomb)[where] += float(value)
