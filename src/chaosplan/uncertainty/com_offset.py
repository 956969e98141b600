"""``com_offset``: a displacement [m] of a link's COM along an axis of the link frame; mass and
rotational inertia about the COM are kept."""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np

from chaosplan.uncertainty.base import Body, LinkKind, read_axis


class ComOffset(LinkKind):
    """The COM of ``link`` moved along ``axis`` (applied after ``link_mass`` and ``link_scale``)."""

    name = "com_offset"
    keys = ("link", "axis")
    order = 2

    @classmethod
    def parse(cls, d: Mapping[str, Any], path: str, default_frame: str | None) -> dict[str, Any]:
        return {**super().parse(d, path, default_frame), "axis": read_axis(d, path)}

    @classmethod
    def to_dict(cls, p: Any) -> dict[str, Any]:
        return {"link": p.link, "axis": list(p.axis)}

    @classmethod
    def change_body(cls, p: Any, value: float, body: Body) -> None:
        body.com = body.com + float(value) * np.asarray(p.axis)
