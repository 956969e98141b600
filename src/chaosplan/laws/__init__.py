r"""The tracking-controller laws of closed-loop plans, one class per law, and their registry :data:`LAWS`.

Each law (:class:`~chaosplan.laws.base.Law`) holds everything that depends on it: the numeric
torque (:meth:`~chaosplan.laws.base.Law.torque`, used by
:meth:`chaosplan.controller.Controller.torque` in replays, export and validation), the
symbolic one of the NLP (:meth:`~chaosplan.laws.base.Law.symbolic`, in
:func:`chaosplan.controller.torque_function`), its derivatives w.r.t. ``(q, v)``
(:meth:`~chaosplan.laws.base.Law.derivatives`, the closed-loop replay's Jacobian in
:mod:`chaosplan.integrate`), whether it needs the nominal model, its config checks
(:meth:`~chaosplan.laws.base.Law.check`, in :func:`chaosplan.controller.controller_from_config`)
and the start of a spline feed-forward (:meth:`~chaosplan.laws.base.Law.feedforward_guess`,
in :mod:`chaosplan.formulations.closed_loop`).

``pd`` (:mod:`~chaosplan.laws.pd`)
    :math:`\tau_a = \tau_{ff} + K_p e + K_d \dot e`.
``computed_torque`` (:mod:`~chaosplan.laws.computed_torque`)
    :math:`\tau = \tau_{ff} + \mathrm{RNEA}_{\hat\pi}(q, \dot q, \ddot q_{ref} + K_p e + K_d \dot e)`, every joint actuated.

Adding a law
------------
Write one file ``src/chaosplan/laws/<law>.py`` with a subclass of
:class:`~chaosplan.laws.base.Law` (it imports only ``chaosplan.laws.base`` of this package):
set ``name`` (the ``controller.law`` value) and ``needs_nominal``, and implement
``torque``, ``symbolic`` and ``derivatives`` (the same law three times; override ``check``
and ``feedforward_guess`` where the defaults, no checks and a zero start, do not fit).
Register it with one import and one entry of the tuple below, and add its name to
``controller.law``'s ``Literal`` in :class:`chaosplan.config.ControllerConfig` (the schema
module stays free of CasADi and Pinocchio; tests/test_closed_loop.py checks the two lists
agree). tests/test_closed_loop.py's ``test_symbolic_law_is_the_numeric_one`` and
``test_each_laws_derivatives_are_central_differences_of_its_torque`` run over every
registered law; describe it in ``docs/config.md``.
"""

from __future__ import annotations

from chaosplan.laws.base import Law
from chaosplan.laws.computed_torque import ComputedTorque
from chaosplan.laws.pd import PD

__all__ = ["LAWS", "Law"]

LAWS: dict[str, type[Law]] = {law.name: law for law in (PD, ComputedTorque)}
