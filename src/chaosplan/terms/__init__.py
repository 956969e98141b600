r"""Objective and constraint terms: one concept each, shared by every formulation.

A formulation declares its decision variables and produces the per-collocation-point
expressions (torques, states, configurations); the terms turn them into constraint
groups and objective terms of one :class:`~chaosplan.nlp.NLPBuilder`, taking their
moments from :mod:`chaosplan.pce.projection` (Eq. 41, 48). Where the paper's
equations live:

========================================  ===============================================
Eq. 20, time                              :func:`~chaosplan.terms.final_time.minimize_time`
Eq. 21, 51, effort                        :mod:`chaosplan.terms.effort`
Eq. 22, 52, power (J_S4)                  :func:`~chaosplan.terms.power.expected_power`
Eq. 23, 53, jerk                          :mod:`chaosplan.terms.jerk`
closed-loop tracking, int E|q - q_ref|^2  :class:`~chaosplan.terms.tracking.Tracking`
Eq. 43-45, 55-56, terminal mean, J_S1,    :class:`~chaosplan.terms.terminal.TerminalConditions`
J_S2, variance bound                      and :func:`~chaosplan.terms.terminal.terminal_errors`
Eq. 46, 48, 54, torque bounds             :class:`~chaosplan.terms.torque.TorqueBounds`
Eq. 46, 48, 54, half-spaces               :class:`~chaosplan.terms.half_space.HalfSpace`
Eq. 49, 54, collision                     :class:`~chaosplan.terms.collision.Collision`
joint and velocity limits                 :class:`~chaosplan.terms.limits.JointBox`
the epigraph of sigma                     :meth:`chaosplan.nlp.NLPBuilder.epigraph_sigma`
========================================  ===============================================

An objective term is a class with a ``name`` and ``apply(builder, quantities, weight)``
(:class:`~chaosplan.terms.quantities.Quantities`: what every formulation hands its terms); a
formulation's build applies the configured ones in the order of :data:`OBJECTIVES`
(:func:`apply_objective`). A new term is one new module here, its line in :data:`OBJECTIVES`,
in this table and in ``__all__``, and its name in the declarations of the formulations that
take it (:mod:`chaosplan.formulations.support`).
"""

from typing import Mapping

from chaosplan.nlp import NLPBuilder
from chaosplan.terms.collision import Collision
from chaosplan.terms.effort import Effort, expected_effort, spline_effort
from chaosplan.terms.final_time import Time, minimize_time
from chaosplan.terms.half_space import HalfSpace
from chaosplan.terms.jerk import Jerk, expected_jerk, spline_jerk
from chaosplan.terms.limits import JointBox
from chaosplan.terms.power import Power, expected_power
from chaosplan.terms.quantities import JerkInputs, Quantities
from chaosplan.terms.terminal import TerminalConditions, terminal_errors
from chaosplan.terms.torque import TorqueBounds
from chaosplan.terms.tracking import Tracking

#: The objective terms by their ``objective.terms`` key, in the order a build adds them. The terminal
#: terms (``terminal_error``, ``terminal_variance``) are added with the terminal conditions.
OBJECTIVES = {t.name: t for t in (Time(), Effort(), Tracking(), Power(), Jerk())}


def apply_objective(b: NLPBuilder, quantities: Quantities, terms: Mapping[str, float]) -> None:
    """Add every configured objective term (``terms``: name -> weight) that :data:`OBJECTIVES` holds."""
    for name, term in OBJECTIVES.items():
        if name in terms:
            term.apply(b, quantities, float(terms[name]))

__all__ = [
    "OBJECTIVES",
    "Collision",
    "Effort",
    "JerkInputs",
    "Jerk",
    "Power",
    "Quantities",
    "Time",
    "Tracking",
    "apply_objective",
    "HalfSpace",
    "JointBox",
    "TerminalConditions",
    "TorqueBounds",
    "expected_effort",
    "expected_jerk",
    "expected_power",
    "minimize_time",
    "spline_effort",
    "spline_jerk",
    "terminal_errors",
]
