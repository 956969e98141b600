"""Pinocchio's numeric algorithms along a trajectory (numpy in, numpy out).

The NLP's dynamics are CasADi functions (:mod:`chaosplan.dynamics.casadi_model`);
what checks a plan afterwards (:mod:`chaosplan.evaluation`, the formulations'
starts, the viewer's frame paths) runs Pinocchio itself, time by time, with these.
They sit at the bottom of the package, beside the robot model, so that any layer
may use them without importing the layers above it.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

__all__ = ["frame_path", "rnea_trajectory"]


def rnea_trajectory(model: pin.Model, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
    """``pin.rnea`` along a trajectory: (n_t, nv) each -> torques (n_t, nv) [N m]."""
    data = model.createData()
    return np.stack([pin.rnea(model, data, q[k], v[k], a[k]).copy() for k in range(q.shape[0])])


def frame_path(model: pin.Model, frame_id: int, q: np.ndarray) -> np.ndarray:
    """World positions ``(n_t, 3)`` [m] of a frame along configurations ``q`` ``(n_t, nq)``."""
    data = model.createData()
    out = np.empty((q.shape[0], 3))
    for i, qi in enumerate(q):
        pin.framesForwardKinematics(model, data, qi)
        out[i] = data.oMf[frame_id].translation
    return out
