"""``link_scale``: a factor multiplying a link's mass and its rotational inertia together
(a denser or lighter copy of the same shape)."""

from __future__ import annotations

from typing import Any

from chaosplan.uncertainty.base import Body, LinkKind


class LinkScale(LinkKind):
    """A factor on the mass and the inertia about the COM of ``link`` (applied after a ``link_mass``)."""

    name = "link_scale"
    positive = "scale factor"
    order = 1

    @classmethod
    def change_body(cls, p: Any, value: float, body: Body) -> None:
        body.mass *= float(value)
        body.inertia = body.inertia * float(value)
