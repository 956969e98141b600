"""Joint position and velocity limits (the model's, as configured) on a joint trajectory."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from chaosplan.nlp import NLPBuilder


@dataclass(frozen=True)
class JointBox:
    """``lower <= expr <= upper`` on the joints whose limits are finite.

    Attributes:
        name: The constraint group (``joint_limits``, ``velocity_limits``, ...).
        lower: Per-joint lower limit, ``(n,)`` (``-inf``: none).
        upper: Per-joint upper limit, ``(n,)`` (``inf``: none).
    """

    name: str
    lower: np.ndarray
    upper: np.ndarray

    @property
    def limited(self) -> list[int]:
        """The joints with finite limits."""
        return [i for i in range(self.lower.size) if np.isfinite(self.lower[i]) and np.isfinite(self.upper[i])]

    def apply(self, b: NLPBuilder, expr: Any) -> None:
        """Bound ``expr`` ``(n_t, n)`` (times along rows, joints along columns) on the limited joints."""
        keep = self.limited
        if keep:
            n_t = int(expr.shape[0])
            b.constrain(self.name, expr[:, keep], lb=np.tile(self.lower[keep], (n_t, 1)), ub=np.tile(self.upper[keep], (n_t, 1)))
