"""The registry of uncertain-parameter kinds: ``kind`` name -> :class:`~chaosplan.uncertainty.base.Kind`.

Parsing (:func:`chaosplan.uncertainty.parameter_from_dict`, its "must be one of" message),
the records and :class:`~chaosplan.uncertainty.UncertainInertia` read the kinds from here
only; the order is that of the message and of ``docs/config.md``.
"""

from __future__ import annotations

from typing import Any

from chaosplan.uncertainty.actuator import Actuator
from chaosplan.uncertainty.actuator_noise import ActuatorNoise
from chaosplan.uncertainty.armature import Armature
from chaosplan.uncertainty.base import Kind
from chaosplan.uncertainty.com_offset import ComOffset
from chaosplan.uncertainty.external_wrench import ExternalWrench
from chaosplan.uncertainty.initial_state import InitialState
from chaosplan.uncertainty.joint_friction import JointFriction
from chaosplan.uncertainty.link_mass import LinkMass
from chaosplan.uncertainty.link_scale import LinkScale
from chaosplan.uncertainty.payload import PayloadMass
from chaosplan.uncertainty.payload_com import PayloadCom
from chaosplan.uncertainty.sensor_bias import SensorBias

KINDS: dict[str, type[Kind]] = {k.name: k for k in (PayloadMass, LinkMass, LinkScale, ComOffset, PayloadCom, JointFriction,
                                                    Armature, Actuator, InitialState, ExternalWrench, SensorBias, ActuatorNoise)}
#: The kinds that change the joint effects (friction, armature, actuators, start, wrenches), not the inertias.
EFFECT_KINDS: tuple[str, ...] = tuple(name for name, k in KINDS.items() if k.effect)


def kind_named(value: Any) -> type[Kind]:
    """The kind a config's ``kind`` value names; :class:`Kind` (which changes nothing) for any other value."""
    return KINDS[value] if isinstance(value, str) and value in KINDS else Kind
