r"""Torque bounds on :math:`\mu \pm \alpha\sigma` (Eq. 46, 48, 54), or on the torques of one robot."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from chaosplan.nlp import NLPBuilder, symbolic


@dataclass(frozen=True)
class TorqueBounds:
    r"""``lower <= tau <= upper`` per joint, for a robot or for the family.

    With a variance, the family's torques keep
    :math:`\mu + \alpha\sigma \le \tau_{max}` and :math:`\mu - \alpha\sigma \ge \tau_{min}`
    (Eq. 48, 54), with :math:`\sigma` an epigraph variable
    (:meth:`~chaosplan.nlp.NLPBuilder.epigraph_sigma`). Without one (a deterministic
    robot, or :math:`\alpha = 0`) the group ``torque`` bounds the expression itself.

    Attributes:
        lower: Lower bound of every joint [N m], ``(n,)``.
        upper: Upper bound [N m], ``(n,)``.
        alpha: The number of standard deviations.
    """

    lower: np.ndarray
    upper: np.ndarray
    alpha: float

    def bounds(self, shape: tuple[int, int], joint_axis: int) -> tuple[np.ndarray, np.ndarray]:
        """The per-joint bounds tiled over an expression of ``shape`` whose ``joint_axis`` runs over joints."""
        reps = (1, shape[1]) if joint_axis == 0 else (shape[0], 1)
        lo = self.lower[:, None] if joint_axis == 0 else self.lower[None, :]
        hi = self.upper[:, None] if joint_axis == 0 else self.upper[None, :]
        return np.tile(lo, reps), np.tile(hi, reps)

    def apply(
        self,
        b: NLPBuilder,
        mean: Any,
        var: Any = None,
        *,
        joint_axis: int = 0,
        sigma_name: str = "sigma_tau",
        epigraph_group: str | None = None,
        sigma_x0: Any = None,
    ) -> None:
        """Add the bounds on ``mean`` (and ``var``, the family's variance, of the same shape).

        Args:
            b: The NLP.
            mean: Torques (one robot) or their mean, with joints along ``joint_axis``.
            var: Their variance, or None for one robot.
            sigma_name: The epigraph variable's name; ``epigraph_group`` its constraint group.
            sigma_x0: A constant start of the epigraph variable (default: from the primary start).
        """
        mean = symbolic(mean)
        lb, ub = self.bounds(mean.shape, joint_axis)
        if var is None or self.alpha <= 0:
            b.constrain("torque", mean, lb=lb, ub=ub)
            return
        sig = b.epigraph_sigma(sigma_name, var, x0=sigma_x0, group=epigraph_group)
        b.constrain("torque_upper", mean + self.alpha * sig, ub=ub)
        b.constrain("torque_lower", mean - self.alpha * sig, lb=lb)
