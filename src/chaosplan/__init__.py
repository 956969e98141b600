"""chaosplan: optimal motion planning of robots with uncertain dynamics.

Generalized polynomial chaos (least-squares collocation) over B-spline plans,
with Pinocchio dynamics, coal collision and CasADi/IPOPT.
"""

from chaosplan.errors import (
    ChaosplanError,
    ConfigError,
    DistributionError,
    PlanningError,
    PolynomialChaosError,
    RobotError,
    UnsupportedJointError,
)

__version__ = "0.1.0"

__all__ = [
    "ChaosplanError",
    "ConfigError",
    "DistributionError",
    "PlanningError",
    "PolynomialChaosError",
    "RobotError",
    "UnsupportedJointError",
    "__version__",
]
