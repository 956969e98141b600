"""Uncertain inertial parameters and their effect on Pinocchio's dynamic parameters.

Every uncertain quantity is a named scalar parameter with a distribution. What a
parameter changes is explicit (docs/design.md, item 2), one kind per module:

``payload`` (:mod:`~chaosplan.uncertainty.payload`)
    A body of uncertain mass attached at a frame: a point mass, or a rigid body
    with a fixed rotational inertia about its own COM. Its inertia is added
    (``pin.Inertia`` addition) to the joint body the frame belongs to.
``link_mass`` (:mod:`~chaosplan.uncertainty.link_mass`)
    A link's mass; the COM and the rotational inertia *about the COM* are kept.
``link_scale`` (:mod:`~chaosplan.uncertainty.link_scale`)
    A factor multiplying a link's mass and its rotational inertia together (a
    denser or lighter copy of the same shape).
``com_offset`` (:mod:`~chaosplan.uncertainty.com_offset`)
    A displacement [m] of a link's COM along an axis of the link frame; mass and
    rotational inertia about the COM are kept.
``payload_com`` (:mod:`~chaosplan.uncertainty.payload_com`)
    A displacement [m] of a payload's COM along an axis of its frame (e.g. how far
    out along the tool axis the grasped object sits): the payload at ``frame``, an
    uncertain ``payload`` parameter or a known ``robot.payloads`` entry, keeps its mass
    and rotational inertia. Together with an uncertain payload mass the body's
    parameters are bilinear in the two (m c), which the collocation points carry.

The dynamics take, for every body, the 10 dynamic parameters of
``pin.Inertia.toDynamicParameters()`` (m, m c, I about the body frame origin),
stacked body after body. :meth:`UncertainInertia.dynamic_parameters` gives that
vector for one value of the uncertain parameters; evaluated at every
collocation point it gives the per-point parameters of Eq. (34)-(36).

A declaration whose distribution lets a mass reach zero or below, or makes an
inertia physically inconsistent, is refused when it is loaded
(:class:`~chaosplan.errors.DistributionError` naming the parameter).

Adding a kind
-------------
A kind is one class, a subclass of :class:`~chaosplan.uncertainty.base.Kind` (or of
:class:`~chaosplan.uncertainty.base.LinkKind` for a change of a link's own body,
:class:`~chaosplan.uncertainty.base.FrameKind` for something at a frame), in a new file
``src/chaosplan/uncertainty/<kind>.py`` that imports only ``chaosplan.uncertainty.base``
of this package. It sets ``name`` (the config's ``kind``), ``keys`` (its own config keys),
and overrides the hooks of what it changes, each with a no-op default: ``required`` and
``parse`` (its keys; errors with their key path), ``to_dict`` (its ``plan.json`` entries),
``resolve`` (where on the model it acts, checked once), ``change_bodies`` /
``payload`` / ``payload_shift`` (its numeric effect on the joint bodies' inertias at a
value), ``check_support`` (via ``positive``) and ``check_consistent`` (refusals at the
support's corners). Register it with one import and one entry of the tuple in
:mod:`chaosplan.uncertainty.registry` (``KINDS``; its place there is its place in the
"must be one of" message), describe it in ``docs/config.md`` (tests/test_docs.py checks
every registered name is there) and test it in ``tests/test_uncertainty.py``. A config key
no kind had before (``joint``, say) is also a field of
:class:`~chaosplan.uncertainty.UncertainParameter` (``parameters.py``, default None), and a
``uncertainty.parameters[].<key>`` row of ``docs/config.md``. A kind
that changes something other than the inertias (friction, actuators, the initial
state) adds its hook to :class:`~chaosplan.uncertainty.base.Kind` with a default that
changes nothing, so the other kinds are untouched.
"""

from __future__ import annotations

from chaosplan.uncertainty.base import (
    Kind,
    Payload,
    is_physically_consistent,
    link_on_the_world,
    payload_from_dict,
    payload_on_the_world,
)
from chaosplan.uncertainty.inertia import UncertainInertia
from chaosplan.uncertainty.parameters import UncertainParameter, parameter_from_dict, parameters_from_dict
from chaosplan.uncertainty.registry import KINDS, kind_named

__all__ = [
    "KINDS",
    "Kind",
    "Payload",
    "UncertainInertia",
    "UncertainParameter",
    "is_physically_consistent",
    "kind_named",
    "link_on_the_world",
    "parameter_from_dict",
    "parameters_from_dict",
    "payload_from_dict",
    "payload_on_the_world",
]
