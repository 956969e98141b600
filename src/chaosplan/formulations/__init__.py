"""The planning formulations of Sec. 3 and 5: inverse (Eq. 18, 50), forward (Eq. 17, 43) and hybrid dynamics (Eq. 19, 55)."""

from chaosplan.formulations.forward import (
    ForwardEvaluation,
    ForwardNLP,
    ForwardStates,
    build_forward,
    evaluate_forward,
    solve_forward,
)
from chaosplan.formulations.hybrid import (
    HybridEvaluation,
    HybridNLP,
    HybridStates,
    build_hybrid,
    evaluate_hybrid,
    hybrid_dynamics_function,
    solve_hybrid,
)
from chaosplan.formulations.inverse import InverseNLP, build_inverse, solve_inverse

__all__ = [
    "ForwardEvaluation",
    "ForwardNLP",
    "ForwardStates",
    "HybridEvaluation",
    "HybridNLP",
    "HybridStates",
    "InverseNLP",
    "build_forward",
    "build_hybrid",
    "build_inverse",
    "evaluate_forward",
    "evaluate_hybrid",
    "hybrid_dynamics_function",
    "solve_forward",
    "solve_hybrid",
    "solve_inverse",
]
