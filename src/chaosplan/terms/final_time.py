"""The time objective (Eq. 20): the final time itself, for a free :math:`t_f`."""

from __future__ import annotations

from typing import Any

from chaosplan.nlp import NLPBuilder


def minimize_time(b: NLPBuilder, t_f: Any, weight: float) -> None:
    """Add ``weight * t_f`` [s]."""
    b.minimize("time", t_f, weight)


class Time:
    """``objective.terms.time``: :func:`minimize_time` of the quantities' ``t_f``."""

    name = "time"

    def apply(self, b: NLPBuilder, q: Any, weight: float) -> None:
        minimize_time(b, q.t_f, weight)
