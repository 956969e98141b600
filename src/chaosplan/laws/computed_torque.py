r"""``computed_torque`` (every joint actuated):
:math:`\tau = \tau_{ff}(t) + \mathrm{RNEA}_{\hat\pi}(q, \dot q,\ \ddot q_{ref} + K_p e + K_d \dot e)`.

The **nominal** model's inverse dynamics :math:`\hat\pi` (what the controller knows; gains in
1/s^2, 1/s): only the nominal robot tracks exactly, the family's error is what the gains must keep small.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any, Sequence

import casadi as ca
import numpy as np
import pinocchio as pin

from chaosplan.errors import ConfigError
from chaosplan.laws.base import Law


class ComputedTorque(Law):
    """Feedback linearisation with the nominal model's ``pin.rnea`` (its feed-forward guess: zero, the inverse dynamics are built in)."""

    name = "computed_torque"
    needs_nominal = True

    @classmethod
    def check(cls, feedforward: str, n_a: int, nv: int) -> None:
        if n_a != nv:
            raise ConfigError("controller.law", "computed_torque needs every joint actuated (remove the hybrid section, or use law pd)")
        if feedforward == "nominal":
            raise ConfigError("controller.feedforward", "computed_torque has the nominal inverse dynamics built in; use zero or spline")

    @classmethod
    def torque(cls, q: np.ndarray, v: np.ndarray, ref: tuple[np.ndarray, ...], ff: np.ndarray, kp: np.ndarray,
               kd: np.ndarray, actuated: np.ndarray, nominal: tuple[Any, Any] | None) -> np.ndarray:
        assert nominal is not None
        e, de = ref[0] - q, ref[1] - v
        model, data = nominal
        return ff + pin.rnea(model, data, q, v, ref[2] + kp @ e + kd @ de)[actuated]

    @classmethod
    def torque_batch(cls, Q: np.ndarray, V: np.ndarray, ref: tuple[np.ndarray, ...], ff: np.ndarray, kp: np.ndarray,
                     kd: np.ndarray, actuated: np.ndarray, nominal: tuple[Any, Any] | None) -> np.ndarray:
        """The commanded accelerations in one numpy pass, the nominal ``pin.rnea`` per robot."""
        return np.stack(list(cls.torque_rows(Q, V, ref, ff, kp, kd, actuated, nominal))).reshape(Q.shape[0], actuated.size)

    @classmethod
    def torque_rows(cls, Q: np.ndarray, V: np.ndarray, ref: tuple[np.ndarray, ...], ff: np.ndarray, kp: np.ndarray,
                    kd: np.ndarray, actuated: np.ndarray, nominal: tuple[Any, Any] | None) -> Iterator[np.ndarray]:
        """The commanded accelerations of the batch in one numpy pass; each robot's ``pin.rnea`` when its row is read."""
        assert nominal is not None
        model, data = nominal
        a_cmd = ref[2] + (ref[0] - Q) @ kp.T + (ref[1] - V) @ kd.T
        every = actuated.size == Q.shape[1] and bool(np.all(np.diff(actuated) > 0))  # increasing, nv of them: every joint, in order
        if every and not ff.any():  # the law's usual case (feed-forward zero): no copies
            for q, v, a in zip(Q, V, a_cmd):
                yield pin.rnea(model, data, q, v, a)
            return
        for q, v, a in zip(Q, V, a_cmd):
            tau = pin.rnea(model, data, q, v, a)
            yield ff + (tau if every else tau[actuated])

    @classmethod
    def symbolic(cls, q: ca.SX, v: ca.SX, ref: tuple[ca.SX, ca.SX, ca.SX], ff: ca.SX, kp: ca.SX, kd: ca.SX,
                 actuated: Sequence[int], dynamics: Any, pi_nominal: np.ndarray) -> ca.SX:
        e, de = ref[0] - q, ref[1] - v
        a_cmd = ref[2] + ca.mtimes(kp, e) + ca.mtimes(kd, de)
        return ff + dynamics.rnea(q, v, a_cmd, ca.DM(pi_nominal))[list(actuated)]

    @classmethod
    def derivatives(cls, q: np.ndarray, v: np.ndarray, ref: tuple[np.ndarray, ...], kp: np.ndarray, kd: np.ndarray,
                    actuated: np.ndarray, nominal: tuple[Any, Any] | None) -> tuple[np.ndarray, np.ndarray]:
        """``pin.computeRNEADerivatives`` of the nominal model at the commanded acceleration, chained through it."""
        assert nominal is not None
        model, data = nominal
        a_cmd = ref[2] + kp @ (ref[0] - q) + kd @ (ref[1] - v)
        dr_dq, dr_dv, dr_da = (np.array(m) for m in pin.computeRNEADerivatives(model, data, q, v, a_cmd))
        dr_da = np.triu(dr_da) + np.triu(dr_da, 1).T  # Pinocchio fills the upper triangle of M
        return (dr_dq - dr_da @ kp)[actuated], (dr_dv - dr_da @ kd)[actuated]
