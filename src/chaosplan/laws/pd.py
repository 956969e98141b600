r"""``pd``: :math:`\tau_a = \tau_{ff}(t) + K_p(t)\,(q_{ref} - q) + K_d(t)\,(\dot q_{ref} - \dot q)`.

:math:`K_p, K_d \in \mathbb{R}^{n_a \times n_v}` (N m/rad, N m s/rad): a diagonal gain per
actuated joint, or full-state feedback (LQR-style stabilisation of an underactuated robot).
"""

from __future__ import annotations

from typing import Any, Callable, Sequence

import casadi as ca
import numpy as np

from chaosplan.laws.base import Law


class PD(Law):
    """Proportional-derivative feedback on every joint's error (no model)."""

    name = "pd"

    @classmethod
    def torque(cls, q: np.ndarray, v: np.ndarray, ref: tuple[np.ndarray, ...], ff: np.ndarray, kp: np.ndarray,
               kd: np.ndarray, actuated: np.ndarray, nominal: tuple[Any, Any] | None) -> np.ndarray:
        e, de = ref[0] - q, ref[1] - v
        return ff + kp @ e + kd @ de

    @classmethod
    def torque_batch(cls, Q: np.ndarray, V: np.ndarray, ref: tuple[np.ndarray, ...], ff: np.ndarray, kp: np.ndarray,
                     kd: np.ndarray, actuated: np.ndarray, nominal: tuple[Any, Any] | None) -> np.ndarray:
        return ff + (ref[0] - Q) @ kp.T + (ref[1] - V) @ kd.T

    @classmethod
    def symbolic(cls, q: ca.SX, v: ca.SX, ref: tuple[ca.SX, ca.SX, ca.SX], ff: ca.SX, kp: ca.SX, kd: ca.SX,
                 actuated: Sequence[int], dynamics: Any, pi_nominal: np.ndarray) -> ca.SX:
        e, de = ref[0] - q, ref[1] - v
        return ff + ca.mtimes(kp, e) + ca.mtimes(kd, de)

    @classmethod
    def derivatives(cls, q: np.ndarray, v: np.ndarray, ref: tuple[np.ndarray, ...], kp: np.ndarray, kd: np.ndarray,
                    actuated: np.ndarray, nominal: tuple[Any, Any] | None) -> tuple[np.ndarray, np.ndarray]:
        return -kp, -kd

    @classmethod
    def feedforward_guess(cls, nominal_fit: Callable[[], np.ndarray], shape: tuple[int, int]) -> np.ndarray:
        # the nominal robot's torques along the reference: the nominal robot then starts on it
        return nominal_fit()
