r"""Correlated normal parameters: a covariance through a linear map of independent germs.

``uncertainty.correlation`` lists groups ``{parameters: [a, b, ...], matrix: R}`` of normal parameters with their
correlation matrix :math:`R` (symmetric, positive definite, unit diagonal). The gPC stays on independent standard
germs :math:`\xi` (Hermite): a group's parameters are :math:`\theta = \mu + \mathrm{diag}(\sigma)\,L\,\xi` with
:math:`L L^T = R` (Cholesky), so their covariance is :math:`\mathrm{diag}(\sigma) R\,\mathrm{diag}(\sigma)` and each
keeps its own normal marginal. :func:`mixing_matrix` returns the map on the standard variables (the identity
outside the groups), which the basis (:class:`chaosplan.pce.PolynomialChaosBasis` ``mixing``) and the Monte Carlo
draws (:meth:`chaosplan.uncertainty.UncertainInertia.draw`) apply alike.
"""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from chaosplan.errors import ConfigError
from chaosplan.pce import Normal


def mixing_matrix(groups: Sequence[Any], names: Sequence[str], distributions: Sequence[Any], path: str = "uncertainty.correlation",
                  independent: Sequence[str] = ()) -> np.ndarray | None:
    """The standard-variable map ``(n, n)`` of the correlation groups (None without any).

    Raises:
        ConfigError: An unknown or repeated name, a parameter that is not normal or is ``independent`` (an actuator noise's
            Karhunen-Loeve modes, uncorrelated by construction), a matrix that is not a symmetric
            positive-definite correlation matrix of the group's size (finite, unit diagonal).
    """
    if not groups:
        return None
    n = len(names)
    M = np.eye(n)
    seen: set[str] = set()
    for g, group in enumerate(groups):
        gp = f"{path}[{g}]"
        if not isinstance(group, dict) or set(group) != {"parameters", "matrix"}:
            raise ConfigError(gp, f"expected a mapping with the keys parameters and matrix, got {group!r}")
        members = group["parameters"]
        if not isinstance(members, list) or len(members) < 2:
            raise ConfigError(f"{gp}.parameters", "expected a list of at least two parameter names")
        idx = []
        for name in members:
            if name not in names:
                raise ConfigError(f"{gp}.parameters", f"unknown parameter {name!r}; declared: {', '.join(names)}")
            if name in independent:
                raise ConfigError(f"{gp}.parameters", f"parameter {name!r} is a Karhunen-Loeve mode of an actuator noise: its weights are "
                                  "independent by construction (the process's correlation in time is its correlation_time)")
            if name in seen:
                raise ConfigError(f"{gp}.parameters", f"parameter {name!r} is in two correlation groups (or twice in one)")
            seen.add(name)
            if not isinstance(distributions[names.index(name)], Normal):
                raise ConfigError(f"{gp}.parameters", f"parameter {name!r} is not normal: correlation is for normal parameters")
            idx.append(names.index(name))
        try:
            R = np.asarray(group["matrix"], dtype=float)
        except (TypeError, ValueError):
            raise ConfigError(f"{gp}.matrix", f"expected a {len(idx)} x {len(idx)} matrix of numbers") from None
        if R.shape != (len(idx), len(idx)) or not np.all(np.isfinite(R)):
            raise ConfigError(f"{gp}.matrix", f"expected a {len(idx)} x {len(idx)} matrix of finite numbers, got shape {R.shape}")
        if not np.allclose(R, R.T, atol=1e-12) or not np.allclose(np.diag(R), 1.0, atol=1e-12):
            raise ConfigError(f"{gp}.matrix", "a correlation matrix is symmetric with a unit diagonal")
        try:
            L = np.linalg.cholesky(R)
        except np.linalg.LinAlgError:
            raise ConfigError(f"{gp}.matrix", "is not positive definite (a correlation of +/-1 makes two parameters one: declare one)") from None
        M[np.ix_(idx, idx)] = L
    return M
