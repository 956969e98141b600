"""The one registry of formulation objects, by their config names."""

from __future__ import annotations

from chaosplan.errors import ConfigError
from chaosplan.formulations.base import Formulation
from chaosplan.formulations.closed_loop import ClosedLoop
from chaosplan.formulations.forward import Forward
from chaosplan.formulations.hybrid import Hybrid
from chaosplan.formulations.inverse import Inverse
from chaosplan.formulations.support import SUPPORT

__all__ = ["FORMULATIONS", "get_formulation"]

#: Every formulation by its config name (the order of :data:`chaosplan.formulations.support.SUPPORT`).
FORMULATIONS: dict[str, Formulation] = {f.name: f for f in (Inverse(), Forward(), Hybrid(), ClosedLoop())}
assert list(FORMULATIONS) == list(SUPPORT), "every formulation declares what it supports, in one order"


def get_formulation(name: str) -> Formulation:
    """The formulation of a config's ``formulation`` or a plan's ``formulation``.

    Raises:
        ConfigError: No formulation of that name (the message lists those there are).
    """
    try:
        return FORMULATIONS[name]
    except KeyError:
        raise ConfigError("formulation", f"unknown formulation {name!r}; available: {', '.join(FORMULATIONS)}") from None
