r"""Half-spaces on frame positions: :math:`\mu_y - \alpha\sigma_y \ge 0` of :math:`y = n \cdot p - o` (Eq. 46, 48, 54)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

import casadi as ca
import numpy as np

from chaosplan.nlp import NLPBuilder
from chaosplan.pce.projection import mean_variance


@dataclass(frozen=True)
class HalfSpace:
    """One configured half-space, resolved: a unit normal, an offset and the frames it holds.

    Attributes:
        index: Its position in ``constraints.half_spaces`` (the group is ``half_space[i]:frame``).
        normal: Unit normal, ``(3,)`` (normalised once, by the scenario).
        offset: ``o`` [m]: the frames keep ``n . p >= o``.
        frames: Names of the frames it constrains.
    """

    index: int
    normal: np.ndarray
    offset: float
    frames: tuple[str, ...]

    def group(self, frame: str) -> str:
        return f"half_space[{self.index}]:{frame}"

    def value(self, p: Any) -> Any:
        """:math:`y = n \\cdot p - o` of positions ``p`` ``(3, m)`` (numpy ``(m, 3)`` works too, by ``@``)."""
        if isinstance(p, np.ndarray):
            return p @ self.normal - self.offset
        return ca.mtimes(ca.DM(self.normal[None, :]), p) - self.offset

    def apply(self, b: NLPBuilder, frame: str, positions: Sequence[Any], projector: np.ndarray, alpha: float) -> None:
        """Constrain one frame, from its positions ``(3, m)`` at every collocation point (one entry: one robot)."""
        y = [self.value(p) for p in positions]
        if len(y) == 1:
            b.constrain(self.group(frame), y[0], lb=0.0)
            return
        mu, var = mean_variance(projector, y)
        if alpha > 0:
            mu = mu - alpha * b.epigraph_sigma(f"sigma_half_space_{self.index}_{frame}", var)
        b.constrain(self.group(frame), mu, lb=0.0)
