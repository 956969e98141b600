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
Eq. 43-45, 55-56, terminal mean, J_S1,    :class:`~chaosplan.terms.terminal.TerminalConditions`
J_S2, variance bound                      and :func:`~chaosplan.terms.terminal.terminal_errors`
Eq. 46, 48, 54, torque bounds             :class:`~chaosplan.terms.torque.TorqueBounds`
Eq. 46, 48, 54, half-spaces               :class:`~chaosplan.terms.half_space.HalfSpace`
Eq. 49, 54, collision                     :class:`~chaosplan.terms.collision.Collision`
joint and velocity limits                 :class:`~chaosplan.terms.limits.JointBox`
the epigraph of sigma                     :meth:`chaosplan.nlp.NLPBuilder.epigraph_sigma`
========================================  ===============================================

A new term is one new module here plus its line in this table and in ``__all__``;
the formulations that support it call it.
"""

from chaosplan.terms.collision import Collision
from chaosplan.terms.effort import expected_effort, spline_effort
from chaosplan.terms.final_time import minimize_time
from chaosplan.terms.half_space import HalfSpace
from chaosplan.terms.jerk import expected_jerk, spline_jerk
from chaosplan.terms.limits import JointBox
from chaosplan.terms.power import expected_power
from chaosplan.terms.terminal import TerminalConditions, terminal_errors
from chaosplan.terms.torque import TorqueBounds

__all__ = [
    "Collision",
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
