"""What a formulation hands the objective terms: its per-point quantities, in one typed object.

Every formulation produces the same few quantities in its own way (the torques' gPC
coefficients from the regressor, a deterministic torque spline, every point's velocities
from its states); an objective term reads the ones it needs, and the formulation's build is
one loop, :func:`apply_objective`, over the configured terms.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from chaosplan.bspline import ClampedBSpline

__all__ = ["JerkInputs", "Quantities", "coefficients"]


@dataclass(frozen=True)
class JerkInputs:
    """The torques as a function of the kinematics, for the jerk's chain rule (inverse plans).

    Attributes:
        coeff_fn: ``coeff_fn(q, v, a) -> C (n, n_b)``: the torques' gPC coefficients at one node.
        kinematics: ``(Q, V, A, J)``, each ``(N, n)``, at the nodes.
        normalised: The kinematics are in normalised time ``s = t / t_f`` (a kernel's arguments).
    """

    coeff_fn: Any
    kinematics: tuple[Any, Any, Any, Any]
    normalised: bool = False


@dataclass(frozen=True)
class Quantities:
    """A formulation's quantities at ``m`` times of quadrature weights ``w_time`` on [0, 1].

    A quantity is either the list of its ``n_b`` gPC coefficients (``(n, m)`` each) or, when it
    is deterministic, one ``(n, m)`` expression.

    Attributes:
        t_f: The final time (variable or constant).
        z: Weights of the torques' joints, ``(n,)`` (Eq. 51-53).
        w_time: Quadrature weights of the ``m`` times, ``(m,)``.
        torque: The torques of the ``n`` joints they act on.
        velocity: Those joints' velocities (for the power).
        quadrature: The basis at the quadrature points ``(n_q, n_b)`` and their weights ``(n_q,)``
            (``[[1]], [1]`` for one robot), for the nonlinear statistics.
        torque_spline: ``(P, spline)`` of a deterministic torque spline (forward plans): the effort
            and jerk are then exact quadratic forms; None otherwise.
        jerk: The chain rule's inputs for a torque that depends on the kinematics (inverse plans).
        tracking_error: The joints' distance from their reference, ``q - q_ref`` (closed loop).
    """

    t_f: Any
    z: np.ndarray
    w_time: np.ndarray
    torque: Sequence[Any] | Any
    velocity: Sequence[Any] | Any | None
    quadrature: tuple[np.ndarray, np.ndarray]
    torque_spline: tuple[Any, ClampedBSpline] | None = None
    jerk: JerkInputs | None = None
    tracking_error: Sequence[Any] | None = None


def coefficients(quantity: Sequence[Any] | Any) -> list[Any]:
    """A quantity as the list of its gPC coefficients (a deterministic one is its own single coefficient)."""
    return list(quantity) if isinstance(quantity, (list, tuple)) else [quantity]
