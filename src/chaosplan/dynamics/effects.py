r"""The CasADi dynamics with the joint effects: friction, armature, actuators and external wrenches.

Every collocation point carries, after its dynamic parameters ``pi``, the effect vector ``e`` of
:class:`~chaosplan.uncertainty.effects.EffectLayout` (armature added, viscous and Coulomb friction,
actuator gain and bias, the wrenches' components): the functions here take ``p = (pi, e)`` where
:class:`~chaosplan.dynamics.casadi_model.CasadiDynamics` takes ``pi``, with the same names, so a
formulation swaps one for the other (:func:`point_dynamics`). With :math:`f(\dot q) = b\odot\dot q +
f_c\odot\tanh(\dot q/\varepsilon)` and :math:`Q_w(q) = \sum_w J_w(q)^T w`:

* ``aba(q, v, tau_cmd, p)``: :math:`\ddot q = \mathrm{ABA}_{arm + \delta}(q, \dot q, k\odot\tau_{cmd} + \beta - f(\dot q) + Q_w(q))`;
* ``rnea(q, v, a, p)``: the torque the motors deliver, :math:`\mathrm{RNEA}(q, \dot q, \ddot q) + \delta\odot\ddot q + f(\dot q) - Q_w(q)`;
* ``crba(q, p)``, ``nle(q, v, p)``: :math:`M + \mathrm{diag}(\delta)` and :math:`h + f(\dot q) - Q_w(q)`,
  so that :math:`M\ddot q + h = \tau_{del}` holds as before;
* ``effect_regressor(q, v, a)``: ``E`` with ``rnea = Y pi + arm a + E e`` (the torque is linear in the effects
  too, so the inverse formulation's torque coefficients stay exact: :math:`C = Y \pi_c^T + E e_c^T`).

The numeric twin is :class:`~chaosplan.uncertainty.effects.JointEffects` (Pinocchio); the tests compare
the two, and both with MuJoCo.
"""

from __future__ import annotations

from functools import cached_property
from typing import Any

import casadi as ca

from chaosplan.dynamics.casadi_model import CasadiDynamics
from chaosplan.uncertainty.effects import EffectLayout

__all__ = ["EffectDynamics", "point_dynamics"]


class EffectDynamics:
    """``aba``, ``rnea``, ``crba``, ``nle`` of :class:`CasadiDynamics` with ``p = (pi, e)`` for ``pi``."""

    def __init__(self, dynamics: CasadiDynamics, layout: EffectLayout) -> None:
        self.base = dynamics
        self.layout = layout

    @property
    def nv(self) -> int:
        return self.base.nv

    @property
    def n_params(self) -> int:
        """Length of ``p``: the dynamic parameters, then the effects."""
        return self.base.n_params + self.layout.n

    def __getattr__(self, name: str) -> Any:  # frame placements, to_configuration, joint names: the base's
        return getattr(self.base, name)

    def _symbols(self) -> tuple[ca.SX, ca.SX, ca.SX, ca.SX]:
        nv = self.nv
        return ca.SX.sym("q", self.base.nq), ca.SX.sym("v", nv), ca.SX.sym("u", nv), ca.SX.sym("p", self.n_params)

    def _split(self, p: ca.SX) -> tuple[ca.SX, dict[str, ca.SX], ca.SX]:
        pi, e = p[: self.base.n_params], p[self.base.n_params :]
        return pi, self.layout.blocks(e), e

    def _friction(self, v: ca.SX, blocks: dict[str, ca.SX]) -> ca.SX:
        return blocks["viscous"] * v + blocks["coulomb"] * ca.tanh(v / ca.DM(self.layout.smoothing))

    def _wrenches(self, q: ca.SX, e: ca.SX) -> ca.SX:
        if not self.layout.slots:
            return ca.SX.zeros(self.nv)
        slots = [(s.frame_id, s.world, e[self.layout.wrench(k)]) for k, s in enumerate(self.layout.slots)]
        return self.base.wrench_torque_expr(q, slots)

    @cached_property
    def aba(self) -> ca.Function:
        """``Function('aba', [q, v, tau, p], [a])`` with ``tau`` the command."""
        q, v, tau, p = self._symbols()
        pi, blk, e = self._split(p)
        applied = blk["gain"] * tau + blk["bias"] - self._friction(v, blk) + self._wrenches(q, e)
        a = self.base.aba_expr(q, v, applied, pi, ca.DM(self.base.armature) + blk["armature_delta"])
        return ca.Function("aba_effects", [q, v, tau, p], [a], ["q", "v", "tau", "pi"], ["a"])

    @cached_property
    def rnea(self) -> ca.Function:
        """``Function('rnea', [q, v, a, p], [tau])``: the torque the motors deliver."""
        q, v, a, p = self._symbols()
        pi, blk, e = self._split(p)
        tau = self.base.rnea(q, v, a, pi) + blk["armature_delta"] * a + self._friction(v, blk) - self._wrenches(q, e)
        return ca.Function("rnea_effects", [q, v, a, p], [tau], ["q", "v", "a", "pi"], ["tau"])

    @cached_property
    def crba(self) -> ca.Function:
        """``Function('crba', [q, p], [M])`` with the armature added."""
        q, _, _, p = self._symbols()
        _, blk, _ = self._split(p)
        M = self.base.crba(q, p[: self.base.n_params]) + ca.diag(blk["armature_delta"])
        return ca.Function("crba_effects", [q, p], [M], ["q", "pi"], ["M"])

    @cached_property
    def nle(self) -> ca.Function:
        """``Function('nle', [q, v, p], [h])`` with the friction and the wrenches (:math:`M\\ddot q + h = \\tau_{del}`)."""
        q, v, _, p = self._symbols()
        pi, blk, e = self._split(p)
        h = self.base.nle(q, v, pi) + self._friction(v, blk) - self._wrenches(q, e)
        return ca.Function("nle_effects", [q, v, p], [h], ["q", "v", "pi"], ["h"])

    @cached_property
    def effect_regressor(self) -> ca.Function:
        """``Function('effect_regressor', [q, v, a], [E])``: ``E e`` is what the effects add to ``rnea`` (``(nv, layout.n)``)."""
        q, v, a, _ = self._symbols()
        e = ca.SX.sym("e", self.layout.n)
        p = ca.vertcat(ca.SX.zeros(self.base.n_params), e)
        _, blk, _ = self._split(p)
        extra = blk["armature_delta"] * a + self._friction(v, blk) - self._wrenches(q, e)
        return ca.Function("effect_regressor", [q, v, a], [ca.jacobian(extra, e)], ["q", "v", "a"], ["E"])


def point_dynamics(dynamics: CasadiDynamics, layout: EffectLayout | None) -> CasadiDynamics | EffectDynamics:
    """The dynamics a formulation evaluates at every point: the plain ones without effect kinds, else with them."""
    return dynamics if layout is None else EffectDynamics(dynamics, layout)
