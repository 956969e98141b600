"""``external_wrench``: a constant force [N] or torque [N m] at a frame, along an axis (``component``, ``axis``).

A cable, a hose or a tool pushing with a force nobody measured. It acts at the frame's origin,
through the frame's Jacobian, :math:`J(q)^T w`; ``reference: world`` (the default) keeps its
direction in the world's axes (as a weight would), ``local`` in the frame's own (it turns with the
frame). Parameters at the same frame and reference add up into one wrench.
"""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np

from chaosplan.uncertainty.base import FrameKind, read_axis, read_choice
from chaosplan.uncertainty.effects import JointEffects, Wrench


class ExternalWrench(FrameKind):
    """The force (``component: force``, [N]) or torque (``torque``, [N m]) along ``axis`` at ``frame``."""

    name = "external_wrench"
    keys = ("frame", "component", "axis", "reference")
    effect = True

    @classmethod
    def required(cls, default_frame: str | None) -> list[str]:
        return [*super().required(default_frame), "component"]

    @classmethod
    def parse(cls, d: Mapping[str, Any], path: str, default_frame: str | None) -> dict[str, Any]:
        return {**super().parse(d, path, default_frame), "component": read_choice(d, "component", path, ("force", "torque")),
                "axis": read_axis(d, path), "reference": read_choice(d, "reference", path, ("world", "local"), "world")}

    @classmethod
    def to_dict(cls, p: Any) -> dict[str, Any]:
        return {"frame": p.frame, "component": p.component, "axis": list(p.axis), "reference": p.reference}

    @classmethod
    def wrench_slot(cls, p: Any, where: int | None) -> Wrench | None:
        assert where is not None
        return Wrench(int(where), p.reference == "world")

    @classmethod
    def change_effects(cls, p: Any, value: float, effects: JointEffects, where: int | None) -> None:
        slot = cls.wrench_slot(p, where)
        assert slot is not None
        part = slice(0, 3) if p.component == "force" else slice(3, 6)
        effects.wrenches[slot][part] += float(value) * np.asarray(p.axis)
