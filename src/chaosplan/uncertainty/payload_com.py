"""``payload_com``: a displacement [m] of a payload's COM along an axis of its frame.

E.g. how far out along the tool axis the grasped object sits: the payload at ``frame``, an
uncertain ``payload`` parameter or a known ``robot.payloads`` entry, keeps its mass and
rotational inertia. Together with an uncertain payload mass the body's parameters are
bilinear in the two (m c), which the collocation points carry.
"""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np

from chaosplan.errors import RobotError
from chaosplan.uncertainty.base import FrameKind, Resolver, read_axis


class PayloadCom(FrameKind):
    """The COM offset of the payload(s) at ``frame`` along ``axis`` (a unit vector of the frame)."""

    name = "payload_com"
    keys = ("frame", "axis")

    @classmethod
    def parse(cls, d: Mapping[str, Any], path: str, default_frame: str | None) -> dict[str, Any]:
        return {**super().parse(d, path, default_frame), "axis": read_axis(d, path)}

    @classmethod
    def to_dict(cls, p: Any) -> dict[str, Any]:
        return {"frame": p.frame, "axis": list(p.axis)}

    @classmethod
    def resolve(cls, p: Any, ui: Resolver) -> int | None:
        fid = ui.frame_id(p.frame or "")
        frames = ui.payload_frames()
        if fid not in {ui.frame_id(str(f)) for f in frames}:
            raise RobotError(
                f"uncertain parameter {p.name!r} (payload_com) moves the COM of a payload at frame {p.frame!r}, "
                f"but no payload is attached there (payload frames: {sorted(set(map(str, frames)))}); declare "
                "the payload as an uncertain 'payload' parameter or in robot.payloads"
            )
        return fid

    @classmethod
    def payload_shift(cls, p: Any, value: float) -> np.ndarray | None:
        # a point moved: the payload's mass and inertia about its COM are kept (no consistency check)
        return float(value) * np.asarray(p.axis)
