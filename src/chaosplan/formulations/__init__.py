"""The planning formulations of Sec. 3 and 5, and the one registry they are looked up in.

* ``inverse`` (Eq. 18, 50): the joints' B-spline; torques by the regressor form of RNEA.
* ``forward`` (Eq. 17, 43): the torques' B-spline; every collocation point's states through ABA.
* ``hybrid`` (Eq. 19, 55-56): the actuated joints' B-spline; the partitioned equations of motion.
* ``closed_loop``: a reference, feed-forward and gains; every collocation point's robot under the controller.

Each is one :class:`~chaosplan.formulations.base.Formulation` object (build, solve, evaluation,
replayer, NLP policy) whose declaration of what it supports is in
:mod:`chaosplan.formulations.support`. The runner, the CLI, validation and the tests all go
through :func:`get_formulation`.

The names below are loaded when first used (PEP 562): importing the package, or its
``support`` module from the config's validation, loads no formulation, so that the config
sits below the formulations with no import circle.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "FORMULATIONS": "registry",
    "get_formulation": "registry",
    "Formulation": "base",
    "PlanResult": "base",
    "Start": "base",
    "solve_starts": "base",
    "ClosedLoop": "closed_loop",
    "ClosedLoopNLP": "closed_loop",
    "build_closed_loop": "closed_loop",
    "solve_closed_loop": "closed_loop",
    "Forward": "forward",
    "ForwardNLP": "forward",
    "ForwardStates": "forward",
    "build_forward": "forward",
    "guess_torques": "forward",
    "solve_forward": "forward",
    "Hybrid": "hybrid",
    "HybridNLP": "hybrid",
    "HybridStates": "hybrid",
    "build_hybrid": "hybrid",
    "hybrid_dynamics_function": "hybrid",
    "solve_hybrid": "hybrid",
    "Inverse": "inverse",
    "InverseNLP": "inverse",
    "build_inverse": "inverse",
    "solve_inverse": "inverse",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name not in _EXPORTS:
        raise AttributeError(f"module 'chaosplan.formulations' has no attribute {name!r}")
    return getattr(importlib.import_module(f"chaosplan.formulations.{_EXPORTS[name]}"), name)


def __dir__() -> list[str]:
    return __all__
