"""Exceptions raised by chaosplan.

Every error the package raises on purpose derives from :class:`ChaosplanError`, so
a caller can catch the package's errors without catching programming errors.
"""

from __future__ import annotations

from typing import Sequence


class ChaosplanError(Exception):
    """Base class of every error chaosplan raises on purpose."""


class ConfigError(ChaosplanError):
    """A configuration value is missing, unknown or wrong.

    Attributes:
        path: Dotted path of the offending key, e.g. ``"uncertainty.payload.mass"``.
    """

    def __init__(self, path: str, message: str) -> None:
        self.path = path
        super().__init__(f"{path}: {message}" if path else message)


class RobotError(ChaosplanError):
    """A robot, link, frame or joint cannot be loaded or found."""


class UnsupportedJointError(RobotError):
    """The robot has a joint type the CasADi transcription does not support."""


class DistributionError(ChaosplanError):
    """A probability distribution is ill-defined or physically impossible."""


class PolynomialChaosError(ChaosplanError):
    """A polynomial-chaos set-up is inconsistent (for example n_cp < n_b)."""


class PlanningError(ChaosplanError):
    """The NLP solver did not find a plan.

    Attributes:
        status: IPOPT's return status (e.g. ``"Infeasible_Problem_Detected"``).
        iterations: Number of IPOPT iterations.
        max_violation: Worst constraint violation at the returned point.
        violations: The constraint groups worst violated at IPOPT's last iterate, one
            line each (group, node, joint or pair, amount); also in the message.
    """

    def __init__(self, status: str, iterations: int, max_violation: float, detail: str = "",
                 violations: Sequence[str] = ()) -> None:
        self.status = status
        self.iterations = iterations
        self.max_violation = max_violation
        self.violations = list(violations)
        msg = (
            f"IPOPT failed: status {status} after {iterations} iterations, "
            f"worst constraint violation {max_violation:.3g}"
        )
        if detail:
            msg += f" ({detail})"
        super().__init__(msg)


class CheckFailedError(ChaosplanError):
    """IPOPT found a plan, but the plan fails one of the run's own independent checks.

    For example a forward or hybrid plan whose adaptive replay departs from the states
    the NLP believed by more than ``transcription.tolerance``: "Solve_Succeeded" is not
    success when the plan is wrong.

    Attributes:
        failed: One line per failed check, naming the quantity and its tolerance.
    """

    def __init__(self, failed: Sequence[str]) -> None:
        self.failed = list(failed)
        super().__init__("the plan fails its checks: " + "; ".join(self.failed))


def not_found(kind: str, name: str, available: Sequence[str]) -> str:
    """Message for a name that is not found, listing the names that exist.

    Args:
        kind: What was looked for ("frame", "robot", ...).
        name: The name asked for.
        available: The names that do exist.

    Returns:
        A one-line message such as ``frame 'tool_0' not found; did you mean 'tool0'?; available: a, b``
        (the close names by :func:`difflib.get_close_matches`).
    """
    import difflib

    names = ", ".join(sorted(set(available))) if available else "(none)"
    close = difflib.get_close_matches(name, sorted(set(available)), n=3, cutoff=0.6)
    hint = f"; did you mean {' or '.join(repr(c) for c in close)}?" if close else ""
    return f"{kind} {name!r} not found{hint}; available: {names}"
