r"""The tracking objective of a closed loop: :math:`\int_0^{t_f} E\|q - q_{ref}\|^2\,dt`.

It keeps the reference the motion, not a second input: without it a closed-loop plan may
move its reference far from where the robot goes and let the feedback make up the rest.
The same second-moment integral as the effort (:func:`chaosplan.terms.effort.expected_effort`),
of the tracking error's gPC coefficients, every joint weighted one.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from chaosplan.nlp import NLPBuilder
from chaosplan.terms.effort import expected_effort

__all__ = ["Tracking"]


class Tracking:
    """``objective.terms.tracking`` (formulation ``closed_loop``)."""

    name = "tracking"

    def apply(self, b: NLPBuilder, q: Any, weight: float) -> None:
        err = list(q.tracking_error)
        expected_effort(b, q.t_f, err, np.ones(int(err[0].shape[0])), q.w_time, weight, name="tracking")
