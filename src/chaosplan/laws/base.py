r"""What every tracking-controller law provides (:class:`Law`): its numeric torque, its
symbolic (CasADi) torque, their derivatives w.r.t. the state, whether it needs the nominal
model, its config checks and its feed-forward start.

A law's module (``pd.py``, ``computed_torque.py``) imports this one and nothing else of
:mod:`chaosplan.laws`; :mod:`chaosplan.laws` (its ``__init__``) registers the laws.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any, Callable, ClassVar, Sequence

import casadi as ca
import numpy as np


class Law:
    r"""One controller law :math:`\tau_a = \tau_{ff} + u(q, \dot q;\ q_{ref}, \dot q_{ref}, \ddot q_{ref}, K_p, K_d)`
    on the actuated joints (the feed-forward, a spline or the nominal one, is added by the caller).

    A law is a class (never instantiated) of class methods. ``ref`` is ``(q_ref, v_ref, a_ref)``,
    ``kp`` and ``kd`` are ``(n_a, nv)``, ``actuated`` the indices of the actuated joints and
    ``nominal`` the nominal robot's ``(model, data)`` (read only by a law that :attr:`needs_nominal`).

    Attributes:
        name: The ``controller.law`` value of the config and of ``plan.json``.
        needs_nominal: Whether the law uses the nominal model (what the controller knows).
    """

    name: ClassVar[str] = ""
    needs_nominal: ClassVar[bool] = False

    @classmethod
    def check(cls, feedforward: str, n_a: int, nv: int) -> None:
        """Refuse a ``controller`` section the law cannot run (``ConfigError`` with its key path).

        Args:
            feedforward: ``controller.feedforward`` (``spline``, ``zero`` or ``nominal``).
            n_a, nv: The number of actuated joints and of joints.
        """

    @classmethod
    def torque(cls, q: np.ndarray, v: np.ndarray, ref: tuple[np.ndarray, ...], ff: np.ndarray, kp: np.ndarray,
               kd: np.ndarray, actuated: np.ndarray, nominal: tuple[Any, Any] | None) -> np.ndarray:
        """The actuated torques ``(n_a,)`` [N m] in state ``(q, v)``, ``ff`` ``(n_a,)`` the whole feed-forward."""
        raise NotImplementedError

    @classmethod
    def torque_batch(cls, Q: np.ndarray, V: np.ndarray, ref: tuple[np.ndarray, ...], ff: np.ndarray, kp: np.ndarray,
                     kd: np.ndarray, actuated: np.ndarray, nominal: tuple[Any, Any] | None) -> np.ndarray:
        """:meth:`torque` for a batch of states ``Q``, ``V`` ``(n, nv)`` at one instant (one reference): ``(n, n_a)``.

        This default calls :meth:`torque` per robot; a law overrides it with one numpy pass
        (the batched Monte Carlo replay, :mod:`chaosplan.integrate_batch`, calls it at every stage).
        """
        return np.stack([cls.torque(q, v, ref, ff, kp, kd, actuated, nominal) for q, v in zip(Q, V)]).reshape(len(Q), -1)

    @classmethod
    def torque_rows(cls, Q: np.ndarray, V: np.ndarray, ref: tuple[np.ndarray, ...], ff: np.ndarray, kp: np.ndarray,
                    kd: np.ndarray, actuated: np.ndarray, nominal: tuple[Any, Any] | None) -> Iterable[np.ndarray]:
        """:meth:`torque_batch` robot by robot: an iterable of ``(n_a,)`` rows, which a law whose torque needs
        Pinocchio per robot computes as each is read (the batched replay reads them in its ``pin.aba`` loop: one
        Python loop over the batch instead of two). This default: the rows of :meth:`torque_batch`."""
        return iter(cls.torque_batch(Q, V, ref, ff, kp, kd, actuated, nominal))

    @classmethod
    def symbolic(cls, q: ca.SX, v: ca.SX, ref: tuple[ca.SX, ca.SX, ca.SX], ff: ca.SX, kp: ca.SX, kd: ca.SX,
                 actuated: Sequence[int], dynamics: Any, pi_nominal: np.ndarray) -> ca.SX:
        """:meth:`torque` in CasADi: ``dynamics`` the symbolic model (``rnea(q, v, a, pi)``), ``pi_nominal`` its nominal parameters."""
        raise NotImplementedError

    @classmethod
    def derivatives(cls, q: np.ndarray, v: np.ndarray, ref: tuple[np.ndarray, ...], kp: np.ndarray, kd: np.ndarray,
                    actuated: np.ndarray, nominal: tuple[Any, Any] | None) -> tuple[np.ndarray, np.ndarray]:
        r""":math:`\partial\tau_a/\partial q`, :math:`\partial\tau_a/\partial\dot q` of :meth:`torque`, ``(n_a, nv)`` each
        (the feed-forward does not depend on the state)."""
        raise NotImplementedError

    @classmethod
    def feedforward_guess(cls, nominal_fit: Callable[[], np.ndarray], shape: tuple[int, int]) -> np.ndarray:
        """The start of a spline feed-forward's control points ``shape = (n_ctrl, n_a)``: zeros, or
        ``nominal_fit()`` (the nominal robot's torques along the start reference, fitted on the spline)."""
        return np.zeros(shape)
