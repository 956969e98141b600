"""The planning formulations of Sec. 3 and 5: inverse dynamics (Eq. 18, 50)."""

from chaosplan.formulations.inverse import InverseNLP, build_inverse, solve_inverse

__all__ = ["InverseNLP", "build_inverse", "solve_inverse"]
