"""``payload``: a body of uncertain mass [kg] attached at a frame.

A point mass, or a rigid body with a fixed rotational inertia about its own COM (``com`` in the
frame, ``inertia`` about the COM); its inertia is added (``pin.Inertia`` addition) to the joint
body the frame belongs to.
"""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np

from chaosplan.errors import DistributionError
from chaosplan.uncertainty.base import Body, FrameKind, is_physically_consistent, read_inertia, read_vector


class PayloadMass(FrameKind):
    """The mass of a payload at ``frame`` (its COM and rotational inertia kept)."""

    name = "payload"
    keys = ("frame", "com", "inertia")
    attaches_payload = True
    positive = "mass"

    @classmethod
    def parse(cls, d: Mapping[str, Any], path: str, default_frame: str | None) -> dict[str, Any]:
        return {**super().parse(d, path, default_frame), "com": read_vector(d.get("com", [0, 0, 0]), f"{path}.com"),
                "inertia": read_inertia(d.get("inertia", [0, 0, 0]), f"{path}.inertia")}

    @classmethod
    def to_dict(cls, p: Any) -> dict[str, Any]:
        return {"frame": p.frame, "com": list(p.com), "inertia": [list(r) for r in p.inertia]}

    @classmethod
    def payload(cls, p: Any, value: float) -> tuple[str, float, Any, Any] | None:
        return (p.frame, value, p.com, p.inertia)

    @classmethod
    def check_consistent(cls, p: Any, bodies: list[Body], where: int | None, values: Mapping[str, Any]) -> None:
        if not is_physically_consistent(1.0, np.asarray(p.inertia)):
            raise DistributionError(f"uncertain parameter {p.name!r}: payload inertia is not physically consistent")
