r"""Monte Carlo validation of a run folder (docs/design.md, ``chaosplan validate``).

A plan's gPC statistics are predictions made by a surrogate on a handful of
collocation points, and its constraints were imposed by the NLP at its own nodes
with its own transcription. Here the plan in a run folder is replayed over ``N``
independent draws of the **true** declared distribution
(:meth:`~chaosplan.pce.distributions.Distribution.sample`), one robot
(``UncertainInertia.model_at(theta)``) per draw, with Pinocchio's numeric
algorithms: ``pin.rnea`` along the deterministic joint trajectory of an inverse
plan, and the adaptive DOP853 integration of ``pin.aba``
(:func:`chaosplan.integrate.replay_forward`) under the torques of a forward plan.
Nothing here uses CasADi or the NLP's transcription.

Each formulation contributes one small *replayer* (:mod:`chaosplan.replay`, named by
the formulation registry and collected in :data:`REPLAYERS`): given a
draw's ``pin.Model`` it returns the draw's joint positions, velocities and torques
on the run's time grid (:class:`DrawReplay`). Everything else (frame positions,
half-space values and coal distances at every draw's configurations, statistics,
intervals, constraint rates) is shared.

**What is reported.** For every quantity the run predicts (``trajectories.npz``
bands ``X_mean``/``X_std`` for X in ``tau``, ``q``, ``qdot``, ``tip``;
``result.json``'s ``terminal.family``), the gPC prediction beside the Monte Carlo
estimate with its confidence interval, and whether the prediction lies inside:

* mean: Student-t interval :math:`\bar x \pm t_{n-1,1-a/2}\, s/\sqrt n`;
* standard deviation: Bonett's (2006) interval, the chi-square interval with the
  sample kurtosis in place of the normal one's (:func:`std_interval`). The plain
  chi-square interval assumes normal data and is wrong both ways here: far too wide
  for the uniform payload (kurtosis 1.8; the torques of an inverse plan are affine
  in it), too narrow for heavy-tailed terminal errors. Bonett's interval is
  distribution-free to first order, costs two moments (no resampling over 401 x nv
  grid points), and its coverage is checked in the tests;
* sum of variances (the terminal-variance bound of Eq. 56): the Student-t interval of
  the squared deviations :math:`\|e_k - \bar e\|^2` scaled by :math:`n/(n-1)`.

For every constraint of the config (torque bounds, joint and velocity limits,
half-spaces, collision by coal's signed distance): the fraction of draws that
satisfy it at every time instant, with its Clopper-Pearson (exact) interval, the
worst margin over the draws, and the statistical margin :math:`\mu \pm \alpha\sigma`
evaluated with the Monte Carlo statistics beside the gPC one of ``result.json``.
Statistical constraints (``terminal.hard_mean``, ``terminal.variance_max``) get the
Monte Carlo estimate, its interval and a verdict ``pass``/``fail``/``inconclusive``.

A deterministic plan is validated over the distribution its config declares (the
paper's Fig. 10-11 argument); a config without one is refused.
"""

from __future__ import annotations

import hashlib
import json
import math
import multiprocessing
import os
import sys
import threading
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field, replace
from functools import partial
from pathlib import Path
from typing import Any, TextIO

import numpy as np
import pinocchio as pin
import yaml
# scipy.special, not scipy.stats: the quantiles are the same functions (bit for bit: norm.ppf is ndtri, t.ppf
# stdtrit, beta.ppf betaincinv), and scipy.stats takes 0.6-1.0 s to import, a tenth of a validation's non-replay time
from scipy import special

from chaosplan.compiled import compiler
from chaosplan.distributed import Engine, SerialEngine
from chaosplan.errors import ChaosplanError
from chaosplan.evaluation import report_frame
from chaosplan.finished_run import FinishedRun, load_finished_run
from chaosplan.formulations import FORMULATIONS
from chaosplan.output import write_json, write_npz
from chaosplan.refine import unit as margin_unit
from chaosplan.replay import DrawReplay, Replayer, forward_replayer, hybrid_replayer, inverse_replayer
from chaosplan.run_folder import RunFolder, RunFolderError
from chaosplan.scenario import Scenario
from chaosplan.trajectories import Trajectories

__all__ = [
    "BATCH_CHECKS",
    "BATCH_CHUNKS",
    "BATCH_MIN_CHUNK",
    "BATCH_CHECK_FACTOR",
    "CHECK_TIGHTEN",
    "INTEGRATORS",
    "ProcessEngine",
    "REPLAYERS",
    "VALIDATION_FORMAT",
    "CHUNKS",
    "ChunkResult",
    "DrawChunk",
    "DrawReplay",
    "ReplaySpec",
    "Replayer",
    "RunFolder",
    "RunFolderError",
    "ValidationReport",
    "forward_replayer",
    "hybrid_replayer",
    "inverse_replayer",
    "auto_jobs",
    "check_arguments",
    "check_every",
    "chunk_size_for",
    "draw_chunks",
    "failed_claims",
    "inconclusive_claims",
    "load_run",
    "mean_interval",
    "print_summary",
    "rate_interval",
    "replay_chunk",
    "std_interval",
    "sum_variance_interval",
    "validate_run",
    "write_validation",
]

VALIDATION_FORMAT = "chaosplan.validation/1"
#: Fewest draws accepted: below this the intervals mean little (and Bonett's needs n > 4).
MIN_SAMPLES = 10
#: Default tolerances of the adaptive forward replay (those of the transcription check).
REPLAY_RTOL = 1e-10
REPLAY_ATOL = 1e-10
#: ``integrator`` values: ``batch`` integrates each chunk's draws together (:mod:`chaosplan.integrate_batch`) where the
#: formulation has a batched replay (forward, hybrid and closed-loop plans), ``adaptive`` each draw alone with scipy's DOP853.
INTEGRATORS = ("batch", "adaptive")
#: Draws of a batched validation also replayed adaptively, spread over the chunks (:func:`check_every`).
BATCH_CHECKS = 8
#: A checked draw is replayed adaptively twice: at the validation's tolerance (the replay of ``--integrator
#: adaptive``) and at a tolerance :data:`CHECK_TIGHTEN` times tighter, the reference both are measured against.
CHECK_TIGHTEN = 100.0
#: A checked draw's batched states must lie within this many times the validation's tolerance,
#: ``atol + rtol |x|`` (per component and grid time), of the reference; else every chunk is replayed adaptively.
#: The adaptive replay at the validation's tolerance is itself that far off or less where the dynamics are smooth
#: (the UR5 closed loop at 1e-10: 2e-10 off, about 0.5 of its tolerance; the batched replay 2e-13), further off
#: where they are stiff (a planar arm's Coulomb friction, tanh of qdot / 0.05 rad/s: 6e-8, against 3e-11 batched).
BATCH_CHECK_FACTOR = 100.0
#: Trajectory bands compared when the run predicts them: npz prefix -> per-draw array.
BANDS = ("tau", "q", "qdot", "tip")
#: The draws are split into chunks, each with its own random stream (:func:`draw_chunks`).
#: The chunk size follows from N alone, never from the number of workers, so that the
#: draws do not depend on where they run: about :data:`CHUNKS` chunks (enough to keep
#: any number of workers up to a few dozen busy to the end), of at least
#: :data:`MIN_CHUNK` draws (a task's overhead, about a millisecond, against 1-3 ms per
#: draw of an inverse plan) and at most :data:`MAX_CHUNK` (a hybrid plan's draws replayed adaptively cost
#: 0.1-0.3 s: a chunk reports progress every few seconds).
CHUNKS = 64
MIN_CHUNK = 4
MAX_CHUNK = 100
#: A plan whose draws integrate together (:attr:`Replayer.replay_batch`: forward, hybrid, closed-loop) has fewer, larger chunks,
#: about :data:`BATCH_CHUNKS` of at least :data:`BATCH_MIN_CHUNK` draws: a batch's steps cost the same Python for any
#: number of robots (about 0.2 s a chunk of the UR5 closed loop), so small chunks pay it often. Measured on
#: ``configs/ur5_closed_loop.yaml``, the replay of a draw took 38 ms in chunks of 16 draws, 29 ms in chunks of 64 and
#: 27 ms in chunks of 100. The rule depends on the plan alone, not on ``--integrator``, so that the batched and the
#: adaptive replays see the same draws.
BATCH_CHUNKS = 16
BATCH_MIN_CHUNK = 32


# --------------------------------------------------------------------------- #
# Intervals
# --------------------------------------------------------------------------- #
def _z(confidence: float) -> float:
    return float(special.ndtri(0.5 + 0.5 * confidence))


def mean_interval(x: np.ndarray, confidence: float = 0.95) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    r"""Sample mean and its Student-t interval along axis 0.

    :math:`\bar x \pm t_{n-1, (1+c)/2}\, s / \sqrt n`.

    Args:
        x: Draws, ``(n, ...)``.
        confidence: Coverage ``c`` of the interval, in (0, 1).

    Returns:
        ``(mean, low, high)``, each of shape ``x.shape[1:]``.
    """
    x = np.asarray(x, dtype=float)
    n = x.shape[0]
    m = x.mean(axis=0)
    half = special.stdtrit(n - 1, 0.5 + 0.5 * confidence) * x.std(axis=0, ddof=1) / math.sqrt(n)
    return m, m - half, m + half


def _trim_mean(x: np.ndarray, cut: float) -> np.ndarray:
    """``scipy.stats.trim_mean(x, cut, axis=0)``, by its own algorithm (the same numbers; see the import of scipy.special):
    the mean of what is left along axis 0 when ``int(cut * n)`` draws are cut at each end."""
    n = x.shape[0]
    low = int(cut * n)
    high = n - low
    if low >= high:
        raise ValueError(f"trimming {cut:g} at each end of {n} draws leaves none")
    return np.mean(np.partition(x, (low, high - 1), axis=0)[low:high], axis=0)


def std_interval(x: np.ndarray, confidence: float = 0.95) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    r"""Sample standard deviation and Bonett's (2006) interval along axis 0.

    D. G. Bonett, "Approximate confidence interval for standard deviation of
    nonnormal distributions", Comput. Stat. Data Anal. 50 (2006) 775-782:

    .. math::
        \hat\gamma_4 = \frac{n \sum (x_i - m)^4}{\left(\sum (x_i - \bar x)^2\right)^2},\quad
        c = \frac{n}{n - z},\quad
        \mathrm{se} = c \sqrt{\frac{\hat\gamma_4 - (n - 3)/n}{n - 1}},\quad
        \sigma^2 \in \exp\!\left(\ln(c s^2) \mp z\,\mathrm{se}\right),

    with :math:`m` the mean trimmed by :math:`1 / (2\sqrt{n - 4})` at each end and
    :math:`z` the normal quantile. For normal data it reduces (to first order) to
    the chi-square interval. A quantity with zero spread gets ``[0, 0]``.

    Args:
        x: Draws, ``(n, ...)`` with ``n > 4``.
        confidence: Coverage of the interval.

    Returns:
        ``(std, low, high)``, each of shape ``x.shape[1:]``.
    """
    x = np.asarray(x, dtype=float)
    n = x.shape[0]
    if n <= 4:
        raise ValueError(f"std_interval needs more than 4 draws, got {n}")
    z = _z(confidence)
    var = x.var(axis=0, ddof=1)
    s = np.sqrt(var)
    m = _trim_mean(x, 1.0 / (2.0 * math.sqrt(n - 4)))
    ss = np.sum((x - x.mean(axis=0)) ** 2, axis=0)
    # Zero spread up to round-off (a deterministic quantity: the sums leave variances of ~1e-32, and the
    # kurtosis of round-off, a ratio of two such sums, can be anything: std intervals of 1e6 were seen).
    spread = var > (1e-12 * np.maximum(1.0, np.abs(x.mean(axis=0)))) ** 2
    s = np.where(spread, s, 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        gamma4 = np.where(spread, n * np.sum((x - m) ** 4, axis=0) / np.where(spread, ss, 1.0) ** 2, 0.0)
        c = n / (n - z)
        se = c * np.sqrt(np.maximum(gamma4 - (n - 3) / n, 0.0) / (n - 1))
        centre = np.log(c * np.where(spread, var, 1.0))
        low = np.where(spread, np.sqrt(np.exp(centre - z * se)), 0.0)
        high = np.where(spread, np.sqrt(np.exp(centre + z * se)), 0.0)
    return s, low, high


def sum_variance_interval(e: np.ndarray, confidence: float = 0.95) -> tuple[float, float, float]:
    r"""Estimate and interval of :math:`\sum_i \mathrm{Var}[e_i]` from draws ``e`` ``(n, d)``.

    :math:`\hat S = \sum_i s_i^2 = \frac{1}{n-1}\sum_k \|e_k - \bar e\|^2` is the mean
    of :math:`w_k = \frac{n}{n-1}\|e_k - \bar e\|^2`; with :math:`s_w` their standard
    deviation the interval is :math:`\hat S \exp(\mp t_{n-1}\, s_w / (\sqrt n \hat S))`,
    the Student-t interval on the log scale (first-order valid whatever the
    distribution; the log follows the right skew of squared deviations, which keeps
    the coverage nearer the nominal one than the symmetric interval for small n).

    Returns:
        ``(estimate, low, high)``, the low end clipped at 0.
    """
    e = np.asarray(e, dtype=float).reshape(e.shape[0], -1)
    n = e.shape[0]
    w = n / (n - 1) * np.sum((e - e.mean(axis=0)) ** 2, axis=1)
    S = float(w.mean())
    if S <= 1e-300:
        return 0.0, 0.0, 0.0
    half = float(special.stdtrit(n - 1, 0.5 + 0.5 * confidence) * w.std(ddof=1) / (math.sqrt(n) * S))
    return S, S * math.exp(-half), S * math.exp(half)


def rate_interval(k: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    r"""Clopper-Pearson (exact) interval of a rate from ``k`` successes in ``n`` draws.

    :math:`[B^{-1}(a/2; k, n-k+1),\ B^{-1}(1-a/2; k+1, n-k)]` with ``a = 1 - confidence``
    and :math:`B^{-1}` the beta quantile; 0 and 1 at the ends. Its coverage is at least
    the nominal one for every true rate.
    """
    a = 1.0 - confidence
    lo = 0.0 if k == 0 else float(special.betaincinv(k, n - k + 1, a / 2))
    hi = 1.0 if k == n else float(special.betaincinv(k + 1, n - k, 1 - a / 2))
    return lo, hi


# --------------------------------------------------------------------------- #
# The run folder (read by chaosplan.run_folder)
# --------------------------------------------------------------------------- #
def load_run(folder: str | Path) -> FinishedRun:
    """Read a finished run folder, rebuild its scenario from ``config.yaml`` and check it declares a distribution.

    :func:`chaosplan.finished_run.load_finished_run`.

    Raises:
        RunFolderError: The folder or one of ``plan.json``, ``result.json``,
            ``trajectories.npz``, ``config.yaml`` is missing or unreadable, they
            do not fit together, or the config declares no distribution to draw
            robots from; the message names the file. ``config.yaml`` failing to
            validate (ConfigError, RobotError, DistributionError) is one too.
    """
    run = load_finished_run(folder)
    scn, _, _ = _finished(run)
    if not scn.inertia.n_params:
        raise RunFolderError(
            f"{run.path / 'config.yaml'}: the config declares no distribution (uncertainty.parameters is empty): "
            "there is nothing to draw robots from; declare the distribution to validate the plan over"
        )
    return run


def _finished(run: RunFolder) -> tuple[Scenario, dict[str, Any], Trajectories]:
    """The scenario, ``result.json`` and trajectories of a run folder read by :func:`load_run`."""
    if not isinstance(run, FinishedRun) or run.scenario is None or run.result is None or run.trajectories is None:
        raise RunFolderError(f"{run.path}: not read as a finished run folder (use chaosplan.validation.load_run)")
    return run.scenario, run.result, run.trajectories


# The replayers (one per formulation) live in chaosplan.replay and are named by the
# formulation registry: validation runs them over draws, evaluation over the collocation points.
#: Replayer factories by ``plan.formulation``: ``factory(scenario, plan, t, rtol, atol) -> Replayer``.
REPLAYERS: dict[str, Callable[..., Replayer]] = {name: f.replayer for name, f in FORMULATIONS.items()}


# --------------------------------------------------------------------------- #
# Per-draw geometry
# --------------------------------------------------------------------------- #
def _report_frame(run: RunFolder) -> str:
    """The frame of the ``tip_*`` bands (``trajectories.npz``'s ``tip_frame``), else the terminal or last frame."""
    scn, _, traj = _finished(run)
    return traj.tip.frame if traj.tip is not None else report_frame(scn)


def _half_space_keys(scn: Scenario) -> list[tuple[str, int, str]]:
    return [(f"half_space[{i}]:{frame}", i, frame) for i, hs in enumerate(scn.config.constraints.half_spaces) for frame in hs.frames]


def _geometry(scn: Scenario, q: np.ndarray, frame: str) -> dict[str, np.ndarray]:
    """Frame path ``tip`` (n_t, 3) [m], half-space values ``n . p - o`` (n_t, 1) [m] and coal distances (n_t, n_pairs) [m]."""
    model = scn.robot.model
    data = model.createData()
    fids = {name: scn.robot.frame_id(name) for name in {frame} | {f for _, _, f in _half_space_keys(scn)}}
    pos = {name: np.empty((q.shape[0], 3)) for name in fids}
    for k, qk in enumerate(q):
        pin.framesForwardKinematics(model, data, qk)
        for name, fid in fids.items():
            pos[name][k] = data.oMf[fid].translation
    out = {"tip": pos[frame]}
    for key, i, fr in _half_space_keys(scn):
        hs = scn.config.constraints.half_spaces[i]
        normal = np.asarray(hs.normal, dtype=float) / np.linalg.norm(hs.normal)
        out[key] = (pos[fr] @ normal - float(hs.offset))[:, None]
    if scn.distance is not None:
        out["distance"] = np.stack([scn.distance.distances(qk) for qk in q])
    return out


# --------------------------------------------------------------------------- #
# Progress
# --------------------------------------------------------------------------- #
class _Progress:
    """A one-line progress bar (``\\r``-updated, at most every 0.2 s) on a text stream.

    On a stream that is not a terminal (a log file, a pipe) carriage returns do not
    overwrite, so the bar is written as a new line at most every 10 s instead.
    """

    def __init__(self, stream: TextIO | None, total: int, label: str) -> None:
        self.stream, self.total, self.label = stream, total, label
        self.t0 = time.perf_counter()
        self.last = -1.0
        self.shown = -1
        is_tty = getattr(stream, "isatty", None)
        self.tty = bool(is_tty()) if callable(is_tty) else False
        self.every = 0.2 if self.tty else 10.0

    def update(self, done: int) -> None:
        if self.stream is None or done == self.shown:
            return
        now = time.perf_counter()
        if done < self.total and now - self.last < self.every:
            return
        self.shown = done
        self.last = now
        frac = done / self.total
        width = 30
        bar = "#" * int(round(width * frac)) + "." * (width - int(round(width * frac)))
        per = (now - self.t0) / max(done, 1)
        eta = per * (self.total - done)
        start, end = ("\r", " ") if self.tty else ("", "\n")
        self.stream.write(f"{start}{self.label} [{bar}] {done}/{self.total}  {1e3 * per:.1f} ms/draw  ETA {eta:4.0f} s{end}")
        self.stream.flush()

    def close(self) -> None:
        if self.stream is not None:
            self.update(self.total)
            if self.tty:
                self.stream.write("\n")
            self.stream.flush()


# --------------------------------------------------------------------------- #
# Statistics and comparisons
# --------------------------------------------------------------------------- #
def _mc_stats(x: np.ndarray, confidence: float) -> dict[str, np.ndarray]:
    m, mlo, mhi = mean_interval(x, confidence)
    s, slo, shi = std_interval(x, confidence)
    return {"mean": m, "mean_low": mlo, "mean_high": mhi, "std": s, "std_low": slo, "std_high": shi}


def _scalar_entry(predicted: float | None, mc: float, low: float, high: float, rel_tol: float = 1e-9) -> dict[str, Any]:
    """Prediction beside the MC estimate; ``inside`` allows round-off (``rel_tol`` of the scale)."""
    out: dict[str, Any] = {"predicted": predicted, "mc": float(mc), "ci": [float(low), float(high)]}
    if predicted is not None:
        slack = rel_tol * max(1.0, abs(mc), abs(predicted))
        out["inside"] = bool(low - slack <= predicted <= high + slack)
        out["diff"] = float(predicted - mc)
        out["rel_diff"] = float((predicted - mc) / abs(mc)) if abs(mc) > 1e-12 else None
    return out


def _band_summary(pred_mean: np.ndarray, pred_std: np.ndarray, st: dict[str, np.ndarray], t: np.ndarray) -> dict[str, Any]:
    """Agreement of a predicted band ``(n_t, k)`` with the MC statistics on the same grid."""
    scale = float(np.max(st["std"]))
    deterministic = bool(np.max(np.abs(pred_std)) <= 1e-12 and scale <= 1e-12)

    def part(pred: np.ndarray, key: str) -> dict[str, Any]:
        diff = np.abs(pred - st[key])
        slack = 1e-9 * np.maximum(1.0, np.abs(st[key]))
        inside = (st[f"{key}_low"] - slack <= pred) & (pred <= st[f"{key}_high"] + slack)
        i, j = np.unravel_index(int(np.argmax(diff)), diff.shape)
        return {
            "in_ci_fraction": float(np.mean(inside)),
            "max_abs_diff": float(diff[i, j]),
            "max_abs_diff_over_max_std": float(diff[i, j] / scale) if scale > 1e-12 else None,
            "worst": {"t": float(t[i]), "component": int(j), **_scalar_entry(float(pred[i, j]), st[key][i, j], st[f"{key}_low"][i, j], st[f"{key}_high"][i, j])},
        }

    return {"deterministic": deterministic, "max_mc_std": scale, "mean": part(pred_mean, "mean"), "std": part(pred_std, "std")}


def _verdict(pessimistic: float | None, optimistic: float | None, tol: float) -> str:
    """``pass`` if even the pessimistic end of the margin holds, ``fail`` if even the optimistic one does not."""
    if pessimistic is None or optimistic is None:
        return "inconclusive"
    if pessimistic >= -tol:
        return "pass"
    if optimistic < -tol:
        return "fail"
    return "inconclusive"


@dataclass
class _Bound:
    """A per-draw constraint ``lower <= values <= upper`` on a per-draw array ``(n, n_t, k)``."""

    name: str
    values: str
    lower: np.ndarray | float
    upper: np.ndarray | float
    nlp_form: str
    reference: str = ""


def _bounds(scn: Scenario) -> list[_Bound]:
    """The config's per-draw constraints, named as ``result.json``'s margins."""
    cfg = scn.config
    model = scn.robot.model
    forward = cfg.formulation != "inverse"
    uncertain = scn.uncertain
    nominal = "planned for the nominal robot only (deterministic plan); validated as mu +/- alpha sigma of the declared family"
    fixed_input = cfg.formulation == "forward"  # hybrid and closed-loop torques depend on the robot
    torque_ref = "constraints.torque (default: the URDF's effort limits) [N m]"
    out = [
        _Bound("torque_upper", "tau", -np.inf, scn.tau_upper,
               "deterministic input" if fixed_input else ("mu + alpha sigma (Eq. 54)" if uncertain else nominal), torque_ref),
        _Bound("torque_lower", "tau", scn.tau_lower, np.inf,
               "deterministic input" if fixed_input else ("mu - alpha sigma (Eq. 54)" if uncertain else nominal), torque_ref),
    ]
    state_form = ("every collocation point" if uncertain else nominal) if forward else "deterministic configuration"
    lo, hi = np.asarray(model.lowerPositionLimit, dtype=float), np.asarray(model.upperPositionLimit, dtype=float)
    keep = np.isfinite(lo) & np.isfinite(hi) & (lo < hi)
    if cfg.constraints.joint_limits and keep.any():
        out.append(_Bound("joint_limits", "q", np.where(keep, lo, -np.inf), np.where(keep, hi, np.inf), state_form,
                          "the URDF's joint limits, without constraints.joint_limit_margin [rad or m]"))
    vmax = np.asarray(model.velocityLimit, dtype=float)
    keep = np.isfinite(vmax) & (vmax > 0)
    if cfg.constraints.velocity_limits and keep.any():
        out.append(_Bound("velocity_limits", "qdot", np.where(keep, -vmax, -np.inf), np.where(keep, vmax, np.inf), state_form,
                          "the URDF's velocity limits, without constraints.velocity_limit_margin [rad/s or m/s]"))
    geo_form = ("mu - alpha sigma (Eq. 46, 48)" if uncertain else nominal) if forward else "deterministic configuration"
    for key, i, _ in _half_space_keys(scn):
        out.append(_Bound(key, key, 0.0, np.inf, geo_form, f"constraints.half_spaces[{i}]: normal . p - offset [m]"))
    if scn.distance is not None:
        form = cfg.constraints.collision.form
        col_form = (f"{form} form (Eq. 49)" if uncertain else nominal) if forward else "deterministic configuration"
        out.append(_Bound("collision", "distance", float(cfg.constraints.collision.margin), np.inf, col_form,
                          "signed distance less constraints.collision.margin [m]"))
    return out


def _margin(values: np.ndarray, lower: np.ndarray | float, upper: np.ndarray | float, axis: tuple[int, ...]) -> np.ndarray:
    return np.min(np.minimum(values - lower, upper - values), axis=axis)


def _alpha_margin(st: dict[str, np.ndarray], b: _Bound, alpha: float) -> tuple[float, float, float]:
    """``min(upper - (mu + alpha sigma), (mu - alpha sigma) - lower)`` with the MC statistics.

    Returns the point estimate and the pessimistic/optimistic ends from the pointwise
    intervals of mu and sigma (an envelope of pointwise intervals, not a simultaneous band).
    """

    def m(mu_up: np.ndarray, mu_lo: np.ndarray, sd: np.ndarray) -> float:
        return float(np.min(np.minimum(b.upper - (mu_up + alpha * sd), (mu_lo - alpha * sd) - b.lower)))

    est = m(st["mean"], st["mean"], st["std"])
    pess = m(st["mean_high"], st["mean_low"], st["std_high"])
    opt = m(st["mean_low"], st["mean_high"], st["std_low"])
    return est, pess, opt


# --------------------------------------------------------------------------- #
# The report
# --------------------------------------------------------------------------- #
@dataclass
class ValidationReport:
    """The outcome of :func:`validate_run`.

    Attributes:
        folder: The run folder.
        data: What ``validation.json`` holds (README, "validation.json").
        arrays: What ``validation.npz`` holds: the grid ``t``, the draws ``thetas``
            ``(n, n_params)``, the MC bands ``mc_<X>_<stat>`` ``(n_t, k)`` with stat in
            mean, mean_low, mean_high, std, std_low, std_high, min, max (over the draws),
            the predicted bands ``pred_<X>_mean``/``pred_<X>_std``, the per-draw worst margin
            of every constraint ``margin:<name>`` ``(n,)`` and the per-draw terminal
            states ``terminal_q``, ``terminal_qdot``, ``terminal_frame``, ``terminal_error``.
    """

    folder: Path
    data: dict[str, Any]
    arrays: dict[str, np.ndarray]

    @property
    def constraints(self) -> dict[str, Any]:
        return self.data["constraints"]

    @property
    def scalars(self) -> dict[str, Any]:
        return self.data["quantities"]["scalars"]

    @property
    def bands(self) -> dict[str, Any]:
        return self.data["quantities"]["bands"]


@dataclass(frozen=True)
class ReplaySpec:
    """What a worker needs to replay draws of a run: the validated config, the plan, the grid, the settings.

    Plain data (no robot, no scenario), so it travels to Dask workers as it is; each
    worker rebuilds the scenario and the replayer from it once (:func:`_setup`).
    """

    config: dict[str, Any]
    base_dir: str
    plan: dict[str, Any]
    t: np.ndarray
    frame: str
    rtol: float
    atol: float
    integrator: str = "batch"
    check_every: int = 0
    kernels: bool = False

    @property
    def token(self) -> str:
        """A digest of what the set-up depends on (not ``integrator``, ``check_every`` and ``kernels``): the key of a
        worker's cached set-up."""
        text = json.dumps([self.config, self.base_dir, self.plan, self.frame, self.rtol, self.atol], sort_keys=True, default=str)
        return hashlib.sha256(text.encode() + np.ascontiguousarray(self.t, dtype=float).tobytes()).hexdigest()


@dataclass(frozen=True)
class DrawChunk:
    """Draws ``start .. stop - 1`` of a validation, drawn from their own stream ``seed_sequence``.

    The streams are ``numpy.random.SeedSequence(seed).spawn(n_chunks)``, one per chunk of
    :func:`chunk_size_for` draws: the draws, and so the report, are the same whether the
    chunks run one after another here or on any number of workers.
    """

    index: int
    start: int
    stop: int
    seed_sequence: np.random.SeedSequence

    @property
    def size(self) -> int:
        return self.stop - self.start


def chunk_size_for(n: int, batched: bool = False) -> int:
    """The default chunk size of ``n`` draws: ``ceil(n / CHUNKS)`` within ``[MIN_CHUNK, MAX_CHUNK]``; for a plan whose
    draws integrate together (``batched``), ``ceil(n / BATCH_CHUNKS)`` within ``[BATCH_MIN_CHUNK, MAX_CHUNK]``."""
    count, least = (BATCH_CHUNKS, BATCH_MIN_CHUNK) if batched else (CHUNKS, MIN_CHUNK)
    return int(min(MAX_CHUNK, max(least, -(-int(n) // count))))


def draw_chunks(n: int, seed: int, chunk_size: int | None = None, batched: bool = False) -> list[DrawChunk]:
    """The chunks of ``n`` draws: ``ceil(n / chunk_size)`` of them, each with its child of ``SeedSequence(seed)``.

    ``chunk_size`` defaults to :func:`chunk_size_for` ``(n, batched)``.
    """
    size = int(chunk_size) if chunk_size is not None else chunk_size_for(n, batched)
    count = -(-int(n) // size)
    streams = np.random.SeedSequence(int(seed)).spawn(count)
    return [DrawChunk(i, i * size, min(n, (i + 1) * size), streams[i]) for i in range(count)]


def _draw_thetas(scn: Scenario, chunk: DrawChunk) -> np.ndarray:
    """The chunk's draws of the declared parameters, ``(size, n_params)``: each parameter in turn from the chunk's stream
    (correlated groups through their map, ``UncertainInertia.draw``)."""
    return scn.inertia.draw(chunk.size, np.random.default_rng(chunk.seed_sequence))


def check_arguments(n_samples: Any, confidence: float, grid_step: int) -> None:
    """Refuse too few draws, a confidence outside (0, 1) and a grid step below 1."""
    if isinstance(n_samples, bool) or not isinstance(n_samples, (int, np.integer)) or n_samples < MIN_SAMPLES:
        raise ChaosplanError(f"--samples must be an integer >= {MIN_SAMPLES}, got {n_samples!r}")
    if not 0.0 < confidence < 1.0:
        raise ChaosplanError(f"--confidence must lie in (0, 1), got {confidence!r}")
    if grid_step < 1:
        raise ChaosplanError(f"grid_step must be >= 1, got {grid_step!r}")


def _grid_indices(n_t: int, grid_step: int) -> np.ndarray:
    """Every ``grid_step``-th index of a grid of ``n_t`` times, and the last one."""
    return np.unique(np.concatenate([np.arange(0, n_t, grid_step), [n_t - 1]]))


@dataclass
class ChunkResult:
    """What the replays of one chunk's draws produced: per-draw arrays ``X`` ``(size, n_t, k)`` and the effort spent.

    ``error`` names the draw whose replay failed (then the arrays are empty). A batched chunk
    (``integrator == "batch"``) also says which draws had to be replayed adaptively (``adaptive_draws``,
    their indices among all draws), how many steps were halved, what computed the dynamics
    (``dynamics``: :attr:`chaosplan.replay.BatchOutcome.dynamics`), and, if it is one of the checked
    chunks, ``check``: its first draw's batched replay against the adaptive one (:func:`_check_entry`).
    """

    index: int
    thetas: np.ndarray
    X: dict[str, np.ndarray]
    n_rhs: int = 0
    seconds_replay: float = 0.0
    seconds_geometry: float = 0.0
    seconds_loop: float = 0.0
    error: str | None = None
    integrator: str = "adaptive"
    adaptive_draws: list[int] = field(default_factory=list)
    n_halved: int = 0
    check: dict[str, Any] | None = None
    seconds_check: float = 0.0
    dynamics: str | None = None


#: A worker's set-ups by :attr:`ReplaySpec.token` (a few at most). Dask keeps no state
#: of ours between tasks; a module-level cache per worker process is its usual idiom.
_SETUPS: dict[str, tuple[Scenario, Replayer]] = {}


def _setup(spec: ReplaySpec) -> tuple[Scenario, Replayer]:
    """The scenario rebuilt from ``spec.config`` and the plan's replayer, once per process and spec."""
    key = spec.token
    if key not in _SETUPS:
        from chaosplan.config import load_config
        from chaosplan.plan import Plan
        from chaosplan.scenario import build_scenario

        cfg, base = load_config(spec.config, base_dir=spec.base_dir)
        scn = build_scenario(cfg, base)
        plan = Plan.from_dict(spec.plan)
        while len(_SETUPS) >= 4:
            _SETUPS.pop(next(iter(_SETUPS)))
        _SETUPS[key] = (scn, REPLAYERS[plan.formulation](scn, plan, spec.t, spec.rtol, spec.atol))
    if spec.kernels:
        _SETUPS[key][1].prepare_batch()  # once per replayer; before ProcessEngine forks
    return _SETUPS[key]


def replay_chunk(spec: ReplaySpec, chunk: DrawChunk, on_draw: Callable[[int], None] | None = None) -> ChunkResult:
    """Draw a chunk's robots, replay the plan for each and evaluate the geometry along its configurations.

    The one function that replays draws, here (serially) and on Dask workers alike.
    With a deterministic configuration (an inverse plan) the geometry is evaluated
    once per chunk and shared. ``on_draw(k)`` is called after the chunk's ``k``-th draw.
    """
    scn, replayer = _setup(spec)
    thetas = _draw_thetas(scn, chunk)
    if spec.integrator == "batch" and replayer.replay_batch is not None:
        batched = _replay_chunk_batch(spec, scn, replayer, chunk, thetas, on_draw)
        if batched is not None:
            return batched
    per_draw: dict[str, list[np.ndarray]] = {}
    shared_geometry = None
    n_rhs = 0
    t_replay = t_geom = 0.0
    t_loop = time.perf_counter()
    for k, theta in enumerate(thetas):
        t0 = time.perf_counter()
        try:
            r = replayer.replay(*scn.inertia.robot_at(theta))
        except ChaosplanError as exc:
            draw = f"draw {chunk.start + k} ({dict(zip(scn.inertia.names, map(float, theta)))}): {exc}"
            return ChunkResult(chunk.index, thetas, {}, error=draw)
        t1 = time.perf_counter()
        if replayer.configuration_uncertain or shared_geometry is None:
            geo = _geometry(scn, r.q, spec.frame)
            if not replayer.configuration_uncertain:
                shared_geometry = geo
        else:
            geo = shared_geometry
        t_geom += time.perf_counter() - t1
        t_replay += t1 - t0
        n_rhs += r.n_rhs
        for key, val in {"q": r.q, "qdot": r.v, "tau": r.tau, **geo}.items():
            per_draw.setdefault(key, []).append(val)
        if on_draw is not None:
            on_draw(k + 1)
    X = {key: np.stack(vals) for key, vals in per_draw.items()}  # (size, n_t, k) each
    return ChunkResult(chunk.index, thetas, X, n_rhs, t_replay, t_geom, time.perf_counter() - t_loop)


def _replay_chunk_batch(spec: ReplaySpec, scn: Scenario, replayer: Replayer, chunk: DrawChunk, thetas: np.ndarray,
                        on_draw: Callable[[int], None] | None) -> ChunkResult | None:
    """The chunk's draws integrated together (:attr:`Replayer.replay_batch`), then each draw's geometry.

    None when the batch raises one of chaosplan's errors: the caller replays the draws one by
    one, which names the draw that fails. A checked chunk (index a multiple of
    ``spec.check_every``) replays its first draw adaptively too (:func:`_check_entry`).
    """
    assert replayer.replay_batch is not None
    t_loop = time.perf_counter()
    robots = [scn.inertia.robot_at(theta) for theta in thetas]
    try:
        out = replayer.replay_batch(robots, kernel=spec.kernels)
    except ChaosplanError:
        return None
    t_replay = time.perf_counter() - t_loop
    check, t_check = None, 0.0
    if spec.check_every > 0 and chunk.index % spec.check_every == 0:
        t0 = time.perf_counter()
        try:
            adaptive = replayer.replay(*robots[0])
            reference = _reference_replayer(spec).replay(*robots[0])
        except ChaosplanError:
            return None
        check = _check_entry(chunk.start, out.draws[0], adaptive, reference, spec.rtol, spec.atol)
        t_check = time.perf_counter() - t0
    per_draw: dict[str, list[np.ndarray]] = {}
    t_geom = 0.0
    for r in out.draws:
        t1 = time.perf_counter()
        geo = _geometry(scn, r.q, spec.frame)
        t_geom += time.perf_counter() - t1
        for key, val in {"q": r.q, "qdot": r.v, "tau": r.tau, **geo}.items():
            per_draw.setdefault(key, []).append(val)
    if on_draw is not None:  # the chunk's draws are done together: one tick (per draw, the first said a chunk's time)
        on_draw(len(out.draws))
    X = {key: np.stack(vals) for key, vals in per_draw.items()}
    return ChunkResult(chunk.index, thetas, X, sum(r.n_rhs for r in out.draws), t_replay, t_geom,
                       time.perf_counter() - t_loop, integrator="batch", adaptive_draws=[chunk.start + i for i in out.adaptive],
                       n_halved=out.n_halved, check=check, seconds_check=t_check, dynamics=out.dynamics)


def _check_entry(draw: int, batched: DrawReplay, adaptive: DrawReplay, reference: DrawReplay, rtol: float,
                 atol: float) -> dict[str, Any]:
    """How far a draw's batched replay, and its adaptive replay at the validation's tolerance, lie from the reference
    (the adaptive replay at a tolerance :data:`CHECK_TIGHTEN` times tighter): the largest differences of q, qdot and
    tau, and the largest of q's and qdot's in units of the validation's tolerance ``atol + rtol |x|``."""
    def scaled(r: DrawReplay) -> float:
        return max(float(np.max(np.abs(x - ref) / (atol + rtol * np.abs(ref)))) for x, ref in ((r.q, reference.q), (r.v, reference.v)))

    out: dict[str, Any] = {"draw": int(draw)}
    for prefix, r in (("", batched), ("adaptive_", adaptive)):
        out[f"{prefix}max_abs_diff_q"] = float(np.max(np.abs(r.q - reference.q)))
        out[f"{prefix}max_abs_diff_qdot"] = float(np.max(np.abs(r.v - reference.v)))
        out[f"{prefix}max_abs_diff_tau"] = float(np.max(np.abs(r.tau - reference.tau)))
        out[f"{prefix}max_scaled_diff"] = scaled(r)
    return out


_REFERENCES: dict[str, Replayer] = {}


def _reference_replayer(spec: ReplaySpec) -> Replayer:
    """The plan's adaptive replayer at a tolerance :data:`CHECK_TIGHTEN` times tighter than ``spec``'s, once per process."""
    key = spec.token
    if key not in _REFERENCES:
        from chaosplan.plan import Plan

        scn, _ = _setup(spec)
        plan = Plan.from_dict(spec.plan)
        while len(_REFERENCES) >= 4:
            _REFERENCES.pop(next(iter(_REFERENCES)))
        _REFERENCES[key] = REPLAYERS[plan.formulation](scn, plan, spec.t, spec.rtol / CHECK_TIGHTEN, spec.atol / CHECK_TIGHTEN)
    return _REFERENCES[key]


def check_every(n_chunks: int, checks: int = BATCH_CHECKS) -> int:
    """Check every how-many-th chunk (its first draw) so that about ``checks`` draws are checked (0: none)."""
    return 0 if checks <= 0 else max(1, -(-int(n_chunks) // int(checks)))


def _replay_task(spec: ReplaySpec, chunk: DrawChunk) -> ChunkResult:
    """:func:`replay_chunk` as an engine task (``fn(shared, item)``)."""
    return replay_chunk(spec, chunk)


@dataclass
class _Draws:
    """Every chunk's replays, in draw order, and how they were run."""

    thetas: np.ndarray
    X: dict[str, np.ndarray]
    n_rhs: int
    seconds_replay: float
    seconds_geometry: float
    seconds_loop: float
    seconds_wall: float
    rescheduled: list[dict[str, Any]]
    results: list[ChunkResult] = field(default_factory=list)


def _replay_draws(spec: ReplaySpec, chunks: list[DrawChunk], engine: Engine, bar: _Progress) -> _Draws:
    """Run every chunk on the engine (in this process: with per-draw progress) and join them in draw order."""
    results: list[ChunkResult | None] = [None] * len(chunks)
    done = 0
    t0 = time.perf_counter()

    def tick(k: int) -> None:
        bar.update(done + k)

    task = partial(_local_task, tick) if engine.local else _replay_task
    for i, res in engine.map(task, chunks, shared=spec, name="chaosplan-validate"):
        if res.error is not None:
            raise ChaosplanError(res.error)
        results[i] = res
        done += chunks[i].size
        bar.update(done)
    bar.close()
    wall = time.perf_counter() - t0
    ok = [r for r in results if r is not None]
    X = {key: np.concatenate([r.X[key] for r in ok]) for key in ok[0].X}  # (n, n_t, k) each, draw order
    rescheduled = [{"chunk": r.index, "draws": [chunks[r.index].start, chunks[r.index].stop - 1],
                    "attempts": r.attempts, "reason": r.reason} for r in engine.rescheduled()]
    return _Draws(np.concatenate([r.thetas for r in ok]), X, sum(r.n_rhs for r in ok), sum(r.seconds_replay for r in ok),
                  sum(r.seconds_geometry for r in ok), sum(r.seconds_loop for r in ok), wall, rescheduled, ok)


def _local_task(tick: Callable[[int], None], spec: ReplaySpec, chunk: DrawChunk) -> ChunkResult:
    return replay_chunk(spec, chunk, on_draw=tick)


def _check_integration_arguments(integrator: str, jobs: int | None) -> None:
    if integrator not in INTEGRATORS:
        raise ChaosplanError(f"integrator must be one of {', '.join(INTEGRATORS)}, got {integrator!r}")
    if jobs is not None and (isinstance(jobs, bool) or not isinstance(jobs, (int, np.integer)) or jobs < 1):
        raise ChaosplanError(f"jobs must be an integer >= 1 (or None: as many as pay), got {jobs!r}")


def _replay_checked(spec: ReplaySpec, chunks: list[DrawChunk], engine: Engine, progress: TextIO | None, n: int, label: str,
                    batched: bool) -> tuple[_Draws, dict[str, Any] | None]:
    """The draws replayed, and ``validation.json``'s ``replay.batch`` (None unless ``batched``): a batched replay whose
    checked draws lie too far from the reference is discarded and every draw replayed adaptively (its time counts)."""
    draws = _replay_draws(spec, chunks, engine, _Progress(progress, n, label))
    record = _batch_record(draws, n) if batched else None
    if record is None:
        return draws, None
    record["reference_tolerance"] = {"rtol": spec.rtol / CHECK_TIGHTEN, "atol": spec.atol / CHECK_TIGHTEN}
    if record["fell_back"]:
        if progress is not None:
            progress.write(f"chaosplan: note: {record['fell_back']}: every draw is replayed adaptively\n")
        first = draws
        draws = _replay_draws(replace(spec, integrator="adaptive", check_every=0), chunks, engine, _Progress(progress, n, label))
        draws.seconds_wall += first.seconds_wall  # the discarded attempt's time counts
    return draws, record


def validate_run(
    folder: str | Path,
    n_samples: int,
    seed: int = 0,
    confidence: float = 0.95,
    progress: TextIO | None = None,
    rtol: float = REPLAY_RTOL,
    atol: float = REPLAY_ATOL,
    tol: float = 1e-6,
    grid_step: int = 1,
    engine: Engine | None = None,
    chunk_size: int | None = None,
    integrator: str = "batch",
    checks: int = BATCH_CHECKS,
    jobs: int | None = 1,
) -> ValidationReport:
    """Replay the plan in ``folder`` over ``n_samples`` draws of its declared distribution.

    The draws are split into chunks of ``chunk_size``, each drawn from its own stream
    (:func:`draw_chunks`: ``numpy.random.SeedSequence(seed).spawn``) and replayed by
    :func:`replay_chunk`, in this process, in ``jobs`` processes of this machine or on
    the workers of ``engine``: the report is the same, bit for bit, whatever runs the chunks.

    With ``integrator="batch"`` the draws of a chunk of a forward, hybrid or closed-loop plan are
    integrated together (:mod:`chaosplan.integrate_batch`: DOP853's steps on the output
    grid, every step of every draw checked by DOP853's acceptance test at ``rtol``, ``atol``;
    a draw that fails it is replayed adaptively). The first draws of ``checks`` chunks,
    spread over all of them, are replayed adaptively as well, at ``rtol``, ``atol`` and at
    a tolerance :data:`CHECK_TIGHTEN` times tighter (the reference); if a batched replay lies
    further than :data:`BATCH_CHECK_FACTOR` times the tolerance from the reference, every
    chunk is replayed adaptively and ``validation.json``'s ``replay.batch.fell_back`` says why. Inverse plans
    are replayed as with ``integrator="adaptive"``.

    Args:
        folder: A run folder written by ``chaosplan run`` (with ``config.yaml``).
        n_samples: Number of Monte Carlo draws N (at least :data:`MIN_SAMPLES`).
        seed: Seed of the ``SeedSequence`` the chunks' streams are spawned from.
        confidence: Coverage of every interval, in (0, 1).
        progress: Stream for the progress bar (None: silent).
        rtol: Relative tolerance of the adaptive replay (forward plans).
        atol: Absolute tolerance of the adaptive replay.
        tol: A margin >= -tol counts as satisfied [N m, rad, rad/s, m].
        grid_step: Use every ``grid_step``-th time of the run's grid (the last always).
        engine: Where the chunks run (:func:`chaosplan.distributed.open_engine`); default: here, one after another.
        chunk_size: Draws per chunk, default :func:`chunk_size_for` ``(n_samples, batched)``, ``batched`` whether the
            plan has a batched replay (part of what the draws are: the same seed with another chunk size gives
            other draws).
        integrator: ``batch`` (default) or ``adaptive`` (:data:`INTEGRATORS`).
        checks: Draws of a batched validation checked against the adaptive replay (0: none).
        jobs: Processes of this machine to run the chunks in when ``engine`` is None (1: this
            process; None: :func:`auto_jobs`). Forked processes, where the platform has fork.

    Returns:
        The :class:`ValidationReport` (nothing is written; see :func:`write_validation`).

    Raises:
        ChaosplanError: Bad arguments, a folder that cannot be validated
            (:class:`RunFolderError`), or a replay that fails.
    """
    _check_validate_arguments(n_samples, confidence, grid_step, chunk_size)
    _check_integration_arguments(integrator, jobs)
    t_start = time.perf_counter()
    run = load_run(folder)
    scn, _, traj = _finished(run)
    plan, cfg = run.plan, scn.config
    _check_replayer(plan.formulation)
    idx = _grid_indices(traj.t.size, grid_step)
    t, n, frame = traj.t[idx], int(n_samples), _report_frame(run)
    replayer = REPLAYERS[plan.formulation](scn, plan, t, rtol, atol)
    chunks = draw_chunks(n, seed, chunk_size, batched=replayer.replay_batch is not None)
    batched = integrator == "batch" and replayer.replay_batch is not None
    # the batch kernels where this process compiles them (a worker that cannot runs them in the virtual machine)
    spec = replace(_replay_spec(run, t, frame, rtol, atol), integrator=integrator, kernels=batched and compiler() is not None,
                   check_every=check_every(len(chunks), checks) if batched else 0)
    engine = engine if engine is not None else _local_engine(jobs, len(chunks), replayer)
    draws, record = _replay_checked(spec, chunks, engine, progress, n, f"chaosplan: validate {cfg.name}", batched)
    data, arrays = _report(run, replayer, draws.X, draws.thetas, t, idx, frame, confidence, tol)
    data.update(_draws_record(n, seed, chunks, engine, draws, confidence, tol, t_start))
    _replay_fields(data["replay"], replayer, draws, n, record)
    return ValidationReport(run.path, data, arrays)


def _local_engine(jobs: int | None, n_chunks: int, replayer: Replayer) -> Engine:
    """This process, or ``jobs`` forked processes of this machine (None: :func:`auto_jobs`)."""
    n_jobs = auto_jobs(n_chunks, replayer.configuration_uncertain) if jobs is None else int(jobs)
    return SerialEngine() if n_jobs <= 1 or n_chunks < 2 else ProcessEngine(min(n_jobs, n_chunks))


def _replay_fields(replay: dict[str, Any], replayer: Replayer, draws: _Draws, n: int, record: dict[str, Any] | None) -> None:
    """``validation.json``'s ``replay``: the right-hand-side evaluations, which integrator ran and ``batch``."""
    replay["mean_rhs_evaluations"] = draws.n_rhs / n
    replay["integrator"] = "batch" if record is not None and not record["fell_back"] else "adaptive"
    if replay["integrator"] == "batch":
        replay["method"] = replayer.batch_method
        replay["adaptive_method"] = replayer.method
    replay["batch"] = record


def _batch_record(draws: _Draws, n: int) -> dict[str, Any]:
    """``validation.json``'s ``replay.batch``: the checked draws, the worst difference, what was replayed adaptively,
    and ``fell_back`` (why the batched replays were discarded, else None)."""
    checks = [r.check for r in draws.results if r.check is not None]
    worst = max((c["max_scaled_diff"] for c in checks), default=None)
    worst_adaptive = max((c["adaptive_max_scaled_diff"] for c in checks), default=None)
    adaptive = sorted(i for r in draws.results for i in r.adaptive_draws)
    fell_back = None
    if worst is not None and not worst <= BATCH_CHECK_FACTOR:
        bad = max(checks, key=lambda c: c["max_scaled_diff"])
        fell_back = (f"the batched replay of draw {bad['draw']} differs from its adaptive replay at a {CHECK_TIGHTEN:g} times "
                     f"tighter tolerance by {worst:.3g} times the tolerance (at most {BATCH_CHECK_FACTOR:g} accepted)")
    return {
        "checked_draws": [c["draw"] for c in checks],
        "checks": checks,
        "max_scaled_diff": worst,
        "max_abs_diff": {key: max((c[f"max_abs_diff_{key}"] for c in checks), default=None) for key in ("q", "qdot", "tau")},
        "adaptive_max_scaled_diff": worst_adaptive,
        "adaptive_max_abs_diff": {key: max((c[f"adaptive_max_abs_diff_{key}"] for c in checks), default=None)
                                  for key in ("q", "qdot", "tau")},
        "reference_tolerance": {"rtol": None, "atol": None},
        "tolerance_factor": BATCH_CHECK_FACTOR,
        "draws_replayed_adaptively": adaptive,
        "halved_steps": int(sum(r.n_halved for r in draws.results)),
        "dynamics": sorted({r.dynamics for r in draws.results if r.dynamics is not None}),
        "fell_back": fell_back,
    }


def auto_jobs(n_chunks: int, integrates: bool) -> int:
    """How many processes pay for a validation (``--jobs auto``).

    The usable cores that other processes leave idle (the cores less the 1-minute load average
    beyond this process's own 1), at most 8 and one per chunk, when the replays integrate
    (forward, hybrid, closed-loop plans: 10-100 ms a draw); one when they do not (an inverse
    plan's ``pin.rnea``: 1-3 ms a draw, less than a process costs), when there is one chunk, or
    without ``fork``. On 2 cores busy with another job, 2 processes took longer than 1 (each
    draw 2.7 times as long: measured on the UR5 closed loop at a load of 2.2).
    """
    if not integrates or n_chunks < 2 or "fork" not in multiprocessing.get_all_start_methods():
        return 1
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        cores = os.cpu_count() or 1
    try:
        busy = max(0.0, os.getloadavg()[0] - 1.0)  # this process runs (it has just read the run): 1 of the load is ours
    except OSError:
        busy = 0.0
    idle = int(math.floor(cores - busy + 0.5))
    return max(1, min(idle, 8, n_chunks))


class ProcessEngine(Engine):
    """The chunks in ``n`` processes of this machine (``--jobs``).

    Forked after the set-up (:func:`_setup`), so the processes start with the scenario and the
    replayer built: a few milliseconds each, where a Dask LocalCluster's workers take seconds to
    start and import. A chunk is a task, as on Dask: the report is the same, bit for bit.

    Forked only from a process with no other thread: a fork copies the calling thread alone, and a lock another
    thread held (an idle Dask offload thread's, a logger's, the allocator's) would stay locked in the child. With
    other threads the processes come from a fork server (a clean process that imports and sets up on its own,
    seconds more). ``concurrent.futures``' pool, not ``multiprocessing.Pool``: a process that dies breaks the
    pool and the validation fails, where ``Pool`` waits for the lost chunk forever.
    """

    kind = "processes"
    local = False

    def __init__(self, n: int) -> None:
        self.n_workers = int(n)
        self.description = f"{self.n_workers} processes of this machine"

    def map(self, fn: Callable[[Any, Any], Any], items: Sequence[Any], shared: Any = None, name: str = "chaosplan",
            raise_errors: bool = True) -> Iterator[tuple[int, Any]]:
        from concurrent.futures import ProcessPoolExecutor, as_completed
        from concurrent.futures.process import BrokenProcessPool

        alone = threading.active_count() == 1
        if alone and isinstance(shared, ReplaySpec):
            _setup(shared)  # built once here, inherited by the processes
        ctx = multiprocessing.get_context("fork" if alone else "forkserver")
        self.description = f"{self.n_workers} processes of this machine, " + ("forked" if alone else "from a fork server")
        with ProcessPoolExecutor(self.n_workers, mp_context=ctx) as pool:
            futures = {pool.submit(fn, shared, item): i for i, item in enumerate(items)}
            try:
                for done in as_completed(futures):
                    yield futures[done], done.result()
            except BrokenProcessPool as exc:
                raise ChaosplanError(f"a validation process ended before its chunk was done ({exc}); "
                                     "'--jobs 1' replays the draws in this process") from None
            finally:
                for f in futures:
                    f.cancel()


def _check_validate_arguments(n_samples: int, confidence: float, grid_step: int, chunk_size: int | None) -> None:
    """Reject bad arguments of :func:`validate_run` before the folder is read or a draw is made."""
    check_arguments(n_samples, confidence, grid_step)
    if chunk_size is not None and (isinstance(chunk_size, bool) or not isinstance(chunk_size, (int, np.integer)) or chunk_size < 1):
        raise ChaosplanError(f"chunk_size must be an integer >= 1, got {chunk_size!r}")


def _check_replayer(formulation: str) -> None:
    """A formulation without a Monte Carlo replayer is an error naming the ones there are (before anything is drawn)."""
    if formulation not in REPLAYERS:
        raise ChaosplanError(
            f"no Monte Carlo replayer for formulation {formulation!r} yet (chaosplan.validation.REPLAYERS has "
            f"{', '.join(sorted(REPLAYERS))})"
        )


def _draws_record(n: int, seed: int, chunks: list[DrawChunk], engine: Engine, draws: _Draws, confidence: float, tol: float,
                  t_start: float) -> dict[str, Any]:
    """``validation.json``'s record of how the draws were made and run: their streams, engine, settings and times.

    ``seconds_total`` runs from ``t_start`` to now (the report built), the per-sample
    times are the draws' loop, replay and geometry over ``n``.
    """
    return {
        "n_samples": n,
        "seed": int(seed),
        "draws": {"chunk_size": chunks[0].size, "n_chunks": len(chunks),
                  "streams": f"numpy.random.SeedSequence({int(seed)}).spawn({len(chunks)})"},
        "engine": {**engine.to_dict(), "rescheduled_chunks": draws.rescheduled},
        "confidence": float(confidence),
        "tolerance": float(tol),
        "seconds_total": time.perf_counter() - t_start,
        "seconds_draws": draws.seconds_wall,
        "seconds_per_sample": draws.seconds_loop / n,
        "seconds_per_sample_replay": draws.seconds_replay / n,
        "seconds_per_sample_geometry": draws.seconds_geometry / n,
    }


def _replay_spec(run: RunFolder, t: np.ndarray, frame: str, rtol: float, atol: float) -> ReplaySpec:
    """The run as the workers rebuild it: ``config.yaml`` and ``plan.json`` as read by :func:`load_run`."""
    assert run.config_path is not None
    try:
        config = yaml.safe_load(run.config_path.read_text())
        plan = json.loads((run.path / "plan.json").read_text())
    except (OSError, ValueError, yaml.YAMLError) as exc:  # load_run read them a moment ago
        raise RunFolderError(f"{run.path}: cannot read the run again: {exc}") from None
    return ReplaySpec(config, str(run.config_path.resolve().parent), plan, np.asarray(t, dtype=float), frame,
                      float(rtol), float(atol))


def _parameter_entries(scn: Scenario, thetas: np.ndarray, confidence: float) -> dict[str, Any]:
    """The draws themselves against the declared distribution: each parameter's mean and std with their intervals."""
    params = {}
    for j, (name, dist) in enumerate(zip(scn.inertia.names, scn.inertia.distributions)):
        st = _mc_stats(thetas[:, j], confidence)
        params[name] = {
            "distribution": dist.to_dict(),
            "mean": _scalar_entry(float(dist.mean), st["mean"], st["mean_low"], st["mean_high"]),
            "std": _scalar_entry(float(dist.std), st["std"], st["std_low"], st["std_high"]),
        }
    return params


def _band_entries(
    traj: Trajectories,
    X: dict[str, np.ndarray],
    st: dict[str, dict[str, np.ndarray]],
    t: np.ndarray,
    idx: np.ndarray,
    arrays: dict[str, np.ndarray],
) -> dict[str, Any]:
    """The bands of ``trajectories.npz`` on the report's grid beside the MC ones (their arrays added to ``arrays``)."""
    bands = {}
    for key in BANDS:
        band = traj.band(key)
        if band is None or key not in X:
            continue
        pm, ps = (b[idx] for b in band)
        if pm.shape != st[key]["mean"].shape:
            continue
        bands[key] = _band_summary(pm, ps, st[key], t)
        for stat, val in st[key].items():
            arrays[f"mc_{key}_{stat}"] = val
        arrays.update({f"mc_{key}_min": X[key].min(axis=0), f"mc_{key}_max": X[key].max(axis=0),
                       f"pred_{key}_mean": pm, f"pred_{key}_std": ps})
    return bands


def _distance_entry(
    scn: Scenario,
    result: Mapping[str, Any],
    X: dict[str, np.ndarray],
    d: dict[str, np.ndarray],
    t: np.ndarray,
    confidence: float,
    arrays: dict[str, np.ndarray],
) -> dict[str, Any]:
    """The MC band ``d`` of the signed distance: its smallest mean over time beside the prediction, the per-draw minima."""
    i, j = np.unravel_index(int(np.argmin(d["mean"])), d["mean"].shape)
    pred = (result.get("margins_family") or {}).get("min_distance_mean")
    if pred is None:
        pred = (result.get("margins") or {}).get("min_distance")
    per_draw_min = X["distance"].min(axis=(1, 2))
    m, lo, hi = mean_interval(per_draw_min, confidence)
    distances = {
        "pairs": scn.distance.pair_names if scn.distance is not None else [],
        "min_over_time_of_mean": {"t": float(t[i]), "pair": int(j), **_scalar_entry(pred, d["mean"][i, j], d["mean_low"][i, j], d["mean_high"][i, j])},
        "per_draw_min": {"mean": float(m), "ci": [float(lo), float(hi)], "min": float(per_draw_min.min()), "max": float(per_draw_min.max())},
    }
    for stat, val in d.items():
        arrays[f"mc_distance_{stat}"] = val
    return distances


def _summary(scalars: dict[str, Any], constraints: dict[str, Any], statistical: dict[str, Any], n: int) -> dict[str, Any]:
    """How many predictions lie inside their MC interval; the constraints some draw breaks; the failed ones."""
    predicted_inside = [e["inside"] for e in scalars.values() if "inside" in e]
    claims = {**constraints, **statistical}
    failed = [k for k, e in claims.items() if e.get("verdict") == "fail"]
    return {
        "predictions_inside": int(sum(predicted_inside)),
        "predictions_compared": len(predicted_inside),
        "constraints_broken_by_some_draw": [k for k, e in constraints.items() if e["n_satisfied"] < n],
        "statistical_failed": failed,
        "claims_failed": list(failed),  # the same list under the gate's name (statistical_failed is kept for old readers)
        "claims_inconclusive": [k for k, e in claims.items() if e.get("verdict") == "inconclusive"],
    }


def _report(
    run: RunFolder,
    replayer: Replayer,
    X: dict[str, np.ndarray],
    thetas: np.ndarray,
    t: np.ndarray,
    idx: np.ndarray,
    frame: str,
    confidence: float,
    tol: float,
) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """Statistics, comparisons and constraint rates from the per-draw arrays ``X`` (n, n_t, k)."""
    scn, result, traj = _finished(run)
    cfg = scn.config
    n = thetas.shape[0]
    alpha = float(cfg.constraints.alpha)
    arrays: dict[str, np.ndarray] = {"t": t, "thetas": thetas, "parameter_names": np.array(scn.inertia.names, dtype=str)}
    st = {key: _mc_stats(val, confidence) for key, val in X.items()}
    params = _parameter_entries(scn, thetas, confidence)
    bands = _band_entries(traj, X, st, t, idx, arrays)
    arrays.update(alpha=np.float64(alpha), tau_lower=scn.tau_lower, tau_upper=scn.tau_upper,
                  joint_names=np.array(scn.robot.joint_names, dtype=str))
    if "tip" in bands:
        bands["tip"]["frame"] = frame

    scalars: dict[str, Any] = {}
    statistical: dict[str, Any] = {}
    family = (result.get("terminal") or {}).get("family") if isinstance(result.get("terminal"), dict) else None
    if cfg.formulation != "inverse":
        _terminal(run, X, frame, confidence, tol, family, scalars, statistical, arrays)
    distances = _distance_entry(scn, result, X, st["distance"], t, confidence, arrays) if "distance" in X else None
    constraints = _constraint_entries(run, X, st, alpha, confidence, tol, arrays, n)
    data = {
        "format": VALIDATION_FORMAT,
        "name": cfg.name,
        "formulation": cfg.formulation,
        "mode": cfg.mode,
        "planned_for": "the family (gPC over the distribution)" if scn.uncertain else "the nominal robot (parameter means)",
        "alpha": alpha,
        "intervals": {
            "mean": "Student t",
            "std": "Bonett (2006): chi-square with the sample kurtosis (distribution-free to first order)",
            "sum_of_variances": "Student t of the squared deviations, on the log scale",
            "rate": "Clopper-Pearson (exact)",
        },
        "replay": {"method": replayer.method, **replayer.settings, "n_grid": int(t.size), "configuration_uncertain": replayer.configuration_uncertain},
        "parameters": params,
        "quantities": {"scalars": scalars, "bands": bands, "distance": distances},
        "constraints": {"per_draw": constraints, "statistical": statistical},
        "summary": _summary(scalars, constraints, statistical, n),
    }
    return data, arrays


def _terminal(
    run: RunFolder,
    X: dict[str, np.ndarray],
    frame: str,
    confidence: float,
    tol: float,
    family: Mapping[str, Any] | None,
    scalars: dict[str, Any],
    statistical: dict[str, Any],
    arrays: dict[str, np.ndarray],
) -> None:
    """Terminal state: predicted (``result.json`` terminal.family) vs MC; the terminal statistical constraints."""
    scn, _, _ = _finished(run)
    cfg = scn.config
    qT, vT, pT = X["q"][:, -1], X["qdot"][:, -1], X["tip"][:, -1]
    term = cfg.terminal
    if term.error == "q":
        e = qT - scn.qf
    elif term.error == "q_qdot":
        e = np.hstack([qT - scn.qf, vT - scn.vf])
    else:
        model = scn.robot.model
        data = model.createData()
        pin.framesForwardKinematics(model, data, scn.qf)
        e = pT - data.oMf[scn.robot.frame_id(str(term.frame))].translation
    arrays.update(terminal_q=qT, terminal_qdot=vT, terminal_frame=pT, terminal_error=e)
    fam = dict(family or {})
    for name, vals in (("q", qT), ("qdot", vT), ("frame", pT), ("error", e)):
        st = _mc_stats(vals, confidence)
        pm = fam.get(f"{name}_mean")
        ps = fam.get(f"{name}_std")
        for i in range(vals.shape[1]):
            scalars[f"terminal.{name}_mean[{i}]"] = _scalar_entry(None if pm is None else float(pm[i]),
                                                                  st["mean"][i], st["mean_low"][i], st["mean_high"][i])
            if name != "error":
                scalars[f"terminal.{name}_std[{i}]"] = _scalar_entry(None if ps is None else float(ps[i]),
                                                                     st["std"][i], st["std_low"][i], st["std_high"][i])
    S, slo_, shi_ = sum_variance_interval(e, confidence)
    scalars["terminal.error_variance"] = _scalar_entry(fam.get("error_variance"), S, slo_, shi_)

    if term.hard_mean:
        of_error = term.hard_mean == "error"
        dev = e if of_error else np.hstack([qT - scn.qf, vT - scn.vf])
        # One claim on k components: each component's interval at 1 - (1 - c) / k (Bonferroni), so that a plan whose
        # mean is at its goal fails with probability at most 1 - c, not about k (1 - c)
        k = max(1, int(np.sum(np.std(dev, axis=0) > 0)))
        m, lo, hi = mean_interval(dev, 1.0 - (1.0 - confidence) / k)
        inside = (lo - tol <= 0.0) & (0.0 <= hi + tol)
        statistical["terminal_mean"] = {
            "constraint": (f"E[e(t_f)] = 0 (error {term.error!r})" if of_error else "E[q(t_f)] = qf, E[qdot(t_f)] = vf")
                          + ("" if scn.uncertain else " (planned for the nominal robot only)"),
            "mc": m,
            "ci_low": lo,
            "ci_high": hi,
            "max_abs_mc": float(np.max(np.abs(m))),
            "components_tested": k,
            "verdict": "pass" if bool(np.all(inside)) else "fail",
        }
    if term.variance_max is not None:
        bound = float(term.variance_max)
        statistical["terminal_variance"] = {
            "constraint": f"sum_i Var[e_i(t_f)] <= {bound:g} (Eq. 56, error {term.error!r})",
            "bound": bound,
            "predicted": fam.get("error_variance"),
            "mc": S,
            "ci": [slo_, shi_],
            "verdict": _verdict(bound - shi_, bound - slo_, tol),
        }


def _constraint_entries(
    run: RunFolder,
    X: dict[str, np.ndarray],
    st: dict[str, dict[str, np.ndarray]],
    alpha: float,
    confidence: float,
    tol: float,
    arrays: dict[str, np.ndarray],
    n: int,
) -> dict[str, Any]:
    """Per-draw rates and MC mu +/- alpha sigma margins of every configured constraint."""
    scn, result, _ = _finished(run)
    predicted = _predicted_margins(run)
    out: dict[str, Any] = {}
    for b in _bounds(scn):
        margins = _margin(X[b.values], b.lower, b.upper, axis=(1, 2))  # (n,) worst over time and components
        arrays[f"margin:{b.name}"] = margins
        k = int(np.sum(margins >= -tol))
        lo, hi = rate_interval(k, n, confidence)
        est, pess, opt = _alpha_margin(st[b.values], b, alpha)
        entry: dict[str, Any] = {
            "nlp_form": b.nlp_form,
            "rate": k / n,
            "rate_ci": [lo, hi],
            "n_satisfied": k,
            "worst_margin": float(margins.min()),
            "margin_quantiles": {q: float(np.quantile(margins, float(q))) for q in ("0.01", "0.05", "0.5")},
            "alpha_margin_mc": est,
            "alpha_margin_mc_range": [pess, opt],
            "alpha_margin_predicted": predicted.get(b.name),
            "reference": b.reference,
            "verdict": _verdict(pess, opt, tol),
        }
        if b.name == "collision":
            entry.update(_collision_forms(scn, st, alpha, est))
            for form in ("configuration", "distance"):
                entry[f"alpha_margin_predicted_{form}"] = predicted.get(f"collision_{form}")
            if entry["form"] == "configuration":  # not monotone in sigma: no interval envelope, the estimate decides
                entry["alpha_margin_mc_range"] = None
                entry["verdict"] = "pass" if entry["alpha_margin_mc"] >= -tol else "fail"
        out[b.name] = entry
    return out


def _predicted_margins(run: RunFolder) -> dict[str, Any]:
    """``result.json``'s margins (``margins_family``, else ``margins``) moved to the reference of :func:`_bounds`.

    The run measured its joint and velocity margins against its NLP's bounds, the URDF
    limits less ``constraints.joint_limit_margin`` / ``velocity_limit_margin``; the Monte
    Carlo margins are measured against the URDF limits (the insets are the NLP's device,
    not the claim), so the inset is added back. A round folder of ``chaosplan certify``
    solved ``config_planned.yaml`` (tightened bounds) but claims ``config.yaml``'s: the
    collision margin and half-space offsets are moved back by their difference, and the
    torque margins (tightened per joint) recomputed from the torque bands. Without this
    the predicted and Monte Carlo columns are not comparable (issue 23).
    """
    from chaosplan.config import parse_config

    scn, result, traj = _finished(run)
    out: dict[str, Any] = dict(result.get("margins_family") or result.get("margins") or {})
    claimed = scn.config.constraints
    planned = claimed
    path = run.path / "config_planned.yaml"
    if path.is_file():
        try:
            planned = parse_config(yaml.safe_load(path.read_text()), str(path)).constraints
        except (OSError, ValueError, yaml.YAMLError, ChaosplanError) as exc:
            raise RunFolderError(f"{path}: cannot be read: {exc}") from None

    def shift(key: str, by: float) -> None:
        if out.get(key) is not None:
            out[key] = float(out[key]) + by

    shift("joint_limits", float(planned.joint_limit_margin))
    shift("velocity_limits", float(planned.velocity_limit_margin))
    for key in ("collision", "collision_configuration", "collision_distance"):
        shift(key, float(planned.collision.margin) - float(claimed.collision.margin))
    for key, i, _ in _half_space_keys(scn):
        if i < len(planned.half_spaces):
            shift(key, float(planned.half_spaces[i].offset) - float(claimed.half_spaces[i].offset))
    band = traj.band("tau")
    if planned.torque != claimed.torque and band is not None:
        mu, sd = band
        alpha = float(scn.alpha)
        out["torque_upper"] = float(np.min(scn.tau_upper - (mu + alpha * sd)))
        out["torque_lower"] = float(np.min((mu - alpha * sd) - scn.tau_lower))
    return out


def _collision_forms(scn: Scenario, st: dict[str, dict[str, np.ndarray]], alpha: float, distance_form: float) -> dict[str, Any]:
    """Both collision forms with the MC statistics: distance of mu_q +/- alpha sigma_q, and mu_d - alpha sigma_d."""
    assert scn.distance is not None
    margin = float(scn.config.constraints.collision.margin)
    mu, sd = st["q"]["mean"], st["q"]["std"]
    configs = np.concatenate([mu + alpha * sd, mu - alpha * sd]) if alpha > 0 else mu
    conf = float(np.min(np.stack([scn.distance.distances(x) for x in configs])) - margin)
    form = scn.config.constraints.collision.form
    return {
        "form": form,
        "alpha_margin_mc_configuration": conf,
        "alpha_margin_mc_distance": distance_form,
        "alpha_margin_mc": conf if form == "configuration" else distance_form,
    }


# --------------------------------------------------------------------------- #
# Writing
# --------------------------------------------------------------------------- #
def write_validation(report: ValidationReport, folder: str | Path | None = None, plots: bool = True) -> list[Path]:
    """Write ``validation_*.png`` (optional), ``validation.npz`` and, last, ``validation.json``.

    Every file is written atomically (a temporary name, renamed into place); the
    run's own files are not touched.

    Args:
        report: From :func:`validate_run`.
        folder: Where to write (default: the run folder).
        plots: Also write the figures (:mod:`chaosplan.validation_plots`).

    Returns:
        The files written.
    """
    out = Path(folder) if folder is not None else report.folder
    written: list[Path] = []
    if plots:
        from chaosplan.validation_plots import (
            write_validation_plots,  # visualisation at the edge
        )

        written += write_validation_plots(report, out)
    written.append(write_npz(out / "validation.npz", report.arrays))
    written.append(write_json(out / "validation.json", report.data))
    return written


def print_summary(report: ValidationReport, stream: TextIO = sys.stderr) -> None:
    """Print a few lines of the report (what ``chaosplan validate`` shows)."""
    d = report.data
    stream.write(
        f"chaosplan: validated {d['name']} ({d['formulation']}, {d['mode']}) over {d['n_samples']} draws, "
        f"{1e3 * d['seconds_per_sample']:.1f} ms per draw\n"
    )
    eng = d.get("engine") or {}
    if eng.get("kind", "serial") != "serial":
        stream.write(f"  on {eng['description']}: {d['draws']['n_chunks']} chunks of {d['draws']['chunk_size']} draws "
                     f"in {d['seconds_draws']:.1f} s\n")
    batch = (d.get("replay") or {}).get("batch")
    if batch:
        if batch.get("fell_back"):
            stream.write(f"  batched integration discarded ({batch['fell_back']}): every draw replayed adaptively\n")
        elif batch.get("checks"):
            ref = batch["reference_tolerance"]
            stream.write(f"  batched integration (DOP853 steps on the grid, {d['replay']['mean_rhs_evaluations']:.0f} right-hand sides a draw); "
                         f"{len(batch['checks'])} draws checked against DOP853 at rtol = {ref['rtol']:g}: batched within "
                         f"{batch['max_abs_diff']['q']:.1e} rad, {batch['max_abs_diff']['qdot']:.1e} rad/s "
                         f"(the adaptive replay at rtol = {d['replay']['rtol']:g}: {batch['adaptive_max_abs_diff']['q']:.1e}, "
                         f"{batch['adaptive_max_abs_diff']['qdot']:.1e})\n")
        if batch.get("draws_replayed_adaptively"):
            stream.write(f"  {len(batch['draws_replayed_adaptively'])} draws replayed adaptively (a step failed DOP853's test)\n")
    for r in eng.get("rescheduled_chunks", []):
        stream.write(f"  chunk {r['chunk']} (draws {r['draws'][0]}-{r['draws'][1]}) was run again ({r['reason']}; "
                     f"given to a worker {r['attempts']} times): its draws are complete\n")
    if d["constraints"]["per_draw"]:
        stream.write("  margins (negative: broken) against the config's bounds: torque bounds, URDF joint and velocity limits "
                     "(without the NLP's *_limit_margin), half-space offsets, collision margin; predicted (gPC, result.json) "
                     "and Monte Carlo against the same reference:\n")

    def predicted(e: Mapping[str, Any]) -> str:
        p = e.get("alpha_margin_predicted")
        return "      n/a" if p is None else f"{p: .4g}"

    stream.writelines(f"  {name:26s} holds in {100 * e['rate']:6.2f} % of draws (CI {100 * e['rate_ci'][0]:.2f}-{100 * e['rate_ci'][1]:.2f} %), "
            f"worst margin {e['worst_margin']: .4g}; mu +/- alpha sigma margin: predicted {predicted(e)}, Monte Carlo "
            f"{e['alpha_margin_mc']: .4g} ({e['verdict']})\n" for name, e in d["constraints"]["per_draw"].items())
    for name, e in d["constraints"]["statistical"].items():
        est = e.get("mc")
        est_txt = f"{est:.4g} CI [{e['ci'][0]:.4g}, {e['ci'][1]:.4g}]" if isinstance(est, float) else f"max |E| {e['max_abs_mc']:.3g}"
        stream.write(f"  {name:26s} {est_txt}: {e['verdict']}\n")
    s = d["summary"]
    if s["predictions_compared"]:  # an inverse plan's terminal state is its goal: no terminal statistic to compare
        stream.write(f"  predictions inside the MC interval: {s['predictions_inside']} of {s['predictions_compared']} terminal statistics\n")
    for key, b in d["quantities"]["bands"].items():
        if not b["deterministic"]:
            stream.write(
                f"  band {key:5s}: mean in CI at {100 * b['mean']['in_ci_fraction']:.0f} % of points, "
                f"std in CI at {100 * b['std']['in_ci_fraction']:.0f} % (max |diff| {b['std']['max_abs_diff']:.3g}, "
                f"max MC std {b['max_mc_std']:.3g})\n"
            )


def _claim_line(name: str, e: Mapping[str, Any]) -> str:
    """One line for a claim: its Monte Carlo margin (or estimate) and interval, and how often the draws keep it."""
    if "alpha_margin_mc" in e:
        unit = margin_unit(name)
        rng = e.get("alpha_margin_mc_range")
        ci = f" (interval {rng[0]:.4g} .. {rng[1]:.4g})" if rng else ""
        pred = e.get("alpha_margin_predicted")
        pred_txt = f", predicted {pred:.4g}" if pred is not None else ""
        return (f"{name}: {e['nlp_form']}: Monte Carlo margin {e['alpha_margin_mc']:.4g} {unit}{ci}{pred_txt}; "
                f"holds in {100 * e['rate']:.1f} % of draws, worst draw {e['worst_margin']:.4g} {unit} (reference: {e['reference']})")
    if "bound" in e:
        return f"{name}: {e['constraint']}: Monte Carlo {e['mc']:.4g}, interval {e['ci'][0]:.4g} .. {e['ci'][1]:.4g}"
    return f"{name}: {e['constraint']}: max |E| {e['max_abs_mc']:.4g} (its interval excludes 0)"


def failed_claims(report: ValidationReport, strict: bool = False) -> list[str]:
    """One line per validated claim that fails (``verdict`` fail; with ``strict`` also inconclusive ones).

    The gate of ``chaosplan validate`` (exit status 7 when this is not empty): a claim
    fails when even the optimistic end of its Monte Carlo interval breaks it. A claim
    the draws cannot decide (it sits on its bound: the interval straddles it) is
    *inconclusive*: by default it passes with a note (:func:`inconclusive_claims`;
    ``chaosplan certify`` decides such claims by tightening them), with ``strict`` it fails.
    """
    entries = {**report.data["constraints"]["per_draw"], **report.data["constraints"]["statistical"]}
    bad = ("fail", "inconclusive") if strict else ("fail",)
    return [f"{e['verdict']}: " + _claim_line(k, e) if strict else _claim_line(k, e)
            for k, e in entries.items() if e.get("verdict") in bad]


def gate_summary(report: ValidationReport, strict: bool = False) -> str:
    """The last line of a validation that fails its gate: how many claims failed and, with ``strict``, how
    many were inconclusive, each with the ``validation.json`` field that lists them."""
    entries = {**report.data["constraints"]["per_draw"], **report.data["constraints"]["statistical"]}
    n_failed = sum(1 for e in entries.values() if e.get("verdict") == "fail")
    n_open = sum(1 for e in entries.values() if e.get("verdict") == "inconclusive") if strict else 0
    what = [f"{n_failed} failed (validation.json: summary.claims_failed)"] if n_failed else []
    what += [f"{n_open} inconclusive, failed by --strict (validation.json: summary.claims_inconclusive)"] if n_open else []
    return f"of the claims validated over {report.data.get('n_samples', '?')} draws, {' and '.join(what) or 'none failed'}"


def inconclusive_claims(report: ValidationReport) -> list[str]:
    """One line per claim the Monte Carlo draws cannot decide (see :func:`failed_claims`)."""
    entries = {**report.data["constraints"]["per_draw"], **report.data["constraints"]["statistical"]}
    return [_claim_line(k, e) for k, e in entries.items() if e.get("verdict") == "inconclusive"]
