"""The planning formulations of Sec. 3 and 5, and the one registry they are looked up in.

* ``inverse`` (Eq. 18, 50): the joints' B-spline; torques by the regressor form of RNEA.
* ``forward`` (Eq. 17, 43): the torques' B-spline; every collocation point's states through ABA.
* ``hybrid`` (Eq. 19, 55-56): the actuated joints' B-spline; the partitioned equations of motion.
* ``closed_loop``: a reference, feed-forward and gains; every collocation point's robot under the controller.

The runner, the CLI, validation and the tests all go through :func:`get_formulation`.
"""

from chaosplan.errors import ConfigError
from chaosplan.evaluation import Evaluation, evaluate_closed_loop, evaluate_forward, evaluate_hybrid, evaluate_plan
from chaosplan.formulations.base import Formulation, PlanResult
from chaosplan.formulations.closed_loop import ClosedLoopNLP, build_closed_loop, solve_closed_loop
from chaosplan.formulations.forward import ForwardNLP, ForwardStates, build_forward, guess_torques, solve_forward
from chaosplan.formulations.hybrid import HybridNLP, HybridStart, HybridStates, build_hybrid, hybrid_dynamics_function, solve_hybrid
from chaosplan.formulations.inverse import InverseNLP, build_inverse, solve_inverse
from chaosplan.replay import closed_loop_replayer, forward_replayer, hybrid_replayer, inverse_replayer
from chaosplan.scenario import Scenario

__all__ = [
    "FORMULATIONS",
    "ClosedLoopNLP",
    "Formulation",
    "ForwardNLP",
    "ForwardStates",
    "HybridNLP",
    "HybridStart",
    "HybridStates",
    "InverseNLP",
    "PlanResult",
    "build_closed_loop",
    "build_forward",
    "build_hybrid",
    "build_inverse",
    "get_formulation",
    "guess_torques",
    "hybrid_dynamics_function",
    "solve_closed_loop",
    "solve_forward",
    "solve_hybrid",
    "solve_inverse",
]


def _evaluate_inverse(scn: Scenario, result: PlanResult, n_grid: int = 401) -> Evaluation:
    return evaluate_plan(scn, result.plan, n_grid)


def _evaluate_forward(scn: Scenario, result: PlanResult, n_grid: int = 401) -> Evaluation:
    return evaluate_forward(scn, result.plan, result.states, n_grid)


def _evaluate_hybrid(scn: Scenario, result: PlanResult, n_grid: int = 401) -> Evaluation:
    return evaluate_hybrid(scn, result.plan, result.states, n_grid)


def _evaluate_closed_loop(scn: Scenario, result: PlanResult, n_grid: int = 401) -> Evaluation:
    return evaluate_closed_loop(scn, result.plan, result.states, n_grid)


#: Every formulation by its config name.
FORMULATIONS: dict[str, Formulation] = {
    "inverse": Formulation("inverse", build_inverse, solve_inverse, _evaluate_inverse, inverse_replayer),
    "forward": Formulation("forward", build_forward, solve_forward, _evaluate_forward, forward_replayer),
    "hybrid": Formulation("hybrid", build_hybrid, solve_hybrid, _evaluate_hybrid, hybrid_replayer),
    "closed_loop": Formulation("closed_loop", build_closed_loop, solve_closed_loop, _evaluate_closed_loop, closed_loop_replayer),
}


def get_formulation(name: str) -> Formulation:
    """The formulation of a config's ``formulation`` or a plan's ``formulation``.

    Raises:
        ConfigError: No formulation of that name (the message lists those there are).
    """
    try:
        return FORMULATIONS[name]
    except KeyError:
        raise ConfigError("formulation", f"unknown formulation {name!r}; available: {', '.join(FORMULATIONS)}") from None
