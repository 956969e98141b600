"""``link_mass``: a link's mass [kg]; the COM and the rotational inertia *about the COM* are kept."""

from __future__ import annotations

from typing import Any

from chaosplan.uncertainty.base import Body, LinkKind


class LinkMass(LinkKind):
    """The mass of ``link`` (COM and inertia about the COM kept)."""

    name = "link_mass"
    positive = "mass"
    order = 0

    @classmethod
    def change_body(cls, p: Any, value: float, body: Body) -> None:
        body.mass = float(value)
