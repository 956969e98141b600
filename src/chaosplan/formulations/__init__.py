"""The planning formulations of Sec. 3 and 5: inverse dynamics (Eq. 18, 50) and forward dynamics (Eq. 17, 43)."""

from chaosplan.formulations.forward import (
    ForwardEvaluation,
    ForwardNLP,
    ForwardStates,
    build_forward,
    evaluate_forward,
    solve_forward,
)
from chaosplan.formulations.inverse import InverseNLP, build_inverse, solve_inverse

__all__ = [
    "ForwardEvaluation",
    "ForwardNLP",
    "ForwardStates",
    "InverseNLP",
    "build_forward",
    "build_inverse",
    "evaluate_forward",
    "solve_forward",
    "solve_inverse",
]
