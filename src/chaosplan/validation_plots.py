"""Figures of a Monte Carlo validation (PNG), at the edge of the package.

Reads a validation's ``data`` (what ``validation.json`` holds) and ``arrays``
(what ``validation.npz`` holds): anything with those two attributes
(:class:`ValidationData`, which :class:`chaosplan.validation.ValidationReport`
is; this module does not import the validation), and writes, into the run folder:

* ``validation_<X>.png`` for every uncertain band X of ``tau``, ``q``, ``qdot``,
  ``tip``: per component, the gPC band :math:`\\mu \\pm \\alpha\\sigma` of the run
  (filled) against the Monte Carlo one (dashed), the range of the draws (dotted) and,
  for torques, the bounds;
* ``validation_terminal.png`` (plans with an uncertain end state): the histogram of
  every terminal-error component with the predicted and the Monte Carlo mean
  :math:`\\pm` std, and the terminal frame positions of the draws in the plane of
  motion with the predicted mean :math:`\\pm` std;
* ``validation_constraints.png``: the rate at which each constraint holds over the
  draws, with its interval.

Matplotlib's Agg canvas is used directly (``chaosplan.plots.new_figure``), never
``pyplot``; files are written atomically.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from chaosplan import output
from chaosplan.output import atomic_write
from chaosplan.plots import DPI, lay_out_once, lay_out_panels, new_figure

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ["ValidationData", "plot_bands", "plot_constraints", "plot_terminal", "write_validation_plots"]


class ValidationData(Protocol):
    """What the figures are drawn from (:class:`chaosplan.validation.ValidationReport` is one)."""

    @property
    def data(self) -> Mapping[str, Any]:
        """What ``validation.json`` holds (README, "validation.json")."""

    @property
    def arrays(self) -> Mapping[str, np.ndarray]:
        """What ``validation.npz`` holds."""

_PRED, _MC = "tab:blue", "tab:red"
_LABELS = {"tau": ("torque", "N m"), "q": ("joint position", "rad"), "qdot": ("joint velocity", "rad/s"), "tip": ("frame position", "m")}


def _save(fig: Figure, path: Path) -> Path:
    lay_out_once(fig)  # one draw instead of savefig's two (chaosplan.plots)
    atomic_write(path, lambda fh: fig.savefig(fh, dpi=DPI, format="png"), binary=True)
    return path


def plot_bands(report: ValidationData, key: str, path: Path) -> Path:
    """gPC band vs Monte Carlo band of ``key`` (``tau``, ``q``, ``qdot``, ``tip``), one panel per component."""
    a, alpha = report.arrays, float(report.data["alpha"])
    t = a["t"]
    pm, ps = a[f"pred_{key}_mean"], a[f"pred_{key}_std"]
    mm, ms = a[f"mc_{key}_mean"], a[f"mc_{key}_std"]
    k = pm.shape[1]
    names = [str(x) for x in a["joint_names"]] if key != "tip" else ["x", "y", "z"][:k]
    what, unit = _LABELS.get(key, (key, ""))
    fig = new_figure(7.0, 2.2 * k + 0.6)
    axes = fig.subplots(k, 1, sharex=True, squeeze=False)[:, 0]
    for j, ax in enumerate(axes):
        ax.fill_between(t, pm[:, j] - alpha * ps[:, j], pm[:, j] + alpha * ps[:, j], color=_PRED, alpha=0.25, lw=0,
                        label=f"gPC $\\mu \\pm {alpha:g}\\sigma$")
        ax.plot(t, pm[:, j], color=_PRED, lw=1.5, label="gPC $\\mu$")
        ax.plot(t, mm[:, j], color=_MC, lw=1.0, ls="--", label="Monte Carlo $\\mu$")
        for sgn in (-1, 1):
            ax.plot(t, mm[:, j] + sgn * alpha * ms[:, j], color=_MC, lw=1.0, ls="--",
                    label=f"Monte Carlo $\\mu \\pm {alpha:g}\\sigma$" if sgn > 0 else None)
        ax.plot(t, a[f"mc_{key}_min"][:, j], color="0.4", lw=0.8, ls=":", label="range of the draws")
        ax.plot(t, a[f"mc_{key}_max"][:, j], color="0.4", lw=0.8, ls=":")
        if key == "tau":
            for bound in (a["tau_lower"][j], a["tau_upper"][j]):
                if np.isfinite(bound):
                    ax.axhline(bound, color="k", lw=0.8)
        ax.set_ylabel(f"{names[j]} [{unit}]")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7, ncol=2, loc="best")
    axes[-1].set_xlabel("t [s]")
    d = report.data
    fig.suptitle(f"{d['name']} ({d['mode']})\n{what}: gPC prediction vs {d['n_samples']} Monte Carlo draws", fontsize=9)
    lay_out_panels(fig, [[ax] for ax in axes])  # by the measured labels, not the constrained layout (chaosplan.plots)
    return _save(fig, path)


def plot_terminal(report: ValidationData, path: Path) -> Path:
    """Terminal-error histograms and the terminal frame positions of the draws, with the predicted mean +/- std."""
    a, d = report.arrays, report.data
    e = a["terminal_error"]
    sc = d["quantities"]["scalars"]
    n_e = e.shape[1]
    fig = new_figure(3.0 * (n_e + 1), 3.2)
    axes = fig.subplots(1, n_e + 1, squeeze=False)[0]
    for i in range(n_e):
        ax = axes[i]
        ax.hist(e[:, i], bins=40, color="0.75")
        mean = sc[f"terminal.error_mean[{i}]"]
        ax.axvline(mean["mc"], color=_MC, ls="--", label="Monte Carlo mean")
        for sgn in (-1, 1):
            ax.axvline(mean["mc"] + sgn * np.std(e[:, i], ddof=1), color=_MC, ls=":", lw=0.8)
        if mean.get("predicted") is not None:
            ax.axvline(mean["predicted"], color=_PRED, label="gPC mean")
        ax.set_xlabel(f"terminal error [{i}]")
        ax.legend(fontsize=7)
    ax = axes[-1]
    p = a["terminal_frame"]
    spread = np.std(p, axis=0)
    i0, i1 = np.argsort(spread)[::-1][:2] if spread.max() > 0 else (0, 1)
    i0, i1 = sorted((int(i0), int(i1)))
    ax.scatter(p[:, i0], p[:, i1], s=4, color="0.5", label="draws")
    for src, color, style in (("mc", _MC, "--"), ("predicted", _PRED, "-")):
        m = [sc[f"terminal.frame_mean[{i}]"].get(src) for i in (i0, i1)]
        s = [sc[f"terminal.frame_std[{i}]"].get(src) for i in (i0, i1)]
        if None in m or None in s:
            continue
        ax.plot([m[0] - s[0], m[0] + s[0], m[0] + s[0], m[0] - s[0], m[0] - s[0]],
                [m[1] - s[1], m[1] - s[1], m[1] + s[1], m[1] + s[1], m[1] - s[1]], color=color, ls=style,
                label=("gPC" if src == "predicted" else "Monte Carlo") + " mean $\\pm$ std")
    axis = "xyz"
    ax.set_xlabel(f"{axis[i0]} [m]")
    ax.set_ylabel(f"{axis[i1]} [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend(fontsize=7)
    fig.suptitle(f"{d['name']} ({d['mode']}): terminal state over {d['n_samples']} draws", fontsize=9)
    return _save(fig, path)


def plot_constraints(report: ValidationData, path: Path) -> Path:
    """Rate at which each per-draw constraint holds, with its Clopper-Pearson interval."""
    d = report.data
    entries: dict[str, Any] = d["constraints"]["per_draw"]
    names = list(entries)
    rates = np.array([entries[k]["rate"] for k in names])
    lo = np.array([entries[k]["rate_ci"][0] for k in names])
    hi = np.array([entries[k]["rate_ci"][1] for k in names])
    fig = new_figure(7.0, 0.45 * len(names) + 1.2)
    ax = fig.subplots()
    y = np.arange(len(names))
    ax.barh(y, rates, color=["tab:green" if r >= 1.0 else "tab:orange" for r in rates])
    ax.errorbar(rates, y, xerr=[rates - lo, hi - rates], fmt="none", ecolor="k", capsize=3)
    ax.set_yticks(y, names, fontsize=8)
    ax.set_xlim(0.0, 1.02)
    ax.invert_yaxis()
    ax.set_xlabel(f"fraction of draws satisfying the constraint at every instant ({100 * d['confidence']:g} % interval)")
    ax.set_title(f"{d['name']} ({d['mode']}), {d['n_samples']} draws", fontsize=9)
    return _save(fig, path)


def _figure_jobs(report: ValidationData, folder: str | Path) -> list[Callable[[], Path]]:
    """Every validation figure that applies, as a function that writes it into ``folder`` and gives its file, in
    :func:`write_validation_plots`' order (independent of each other)."""
    out = Path(folder)
    jobs: list[Callable[[], Path]] = []
    for key, band in report.data["quantities"]["bands"].items():
        if not band["deterministic"]:
            jobs.append(partial(plot_bands, report, key, out / f"validation_{key}.png"))
    if "terminal_error" in report.arrays:
        jobs.append(partial(plot_terminal, report, out / "validation_terminal.png"))
    if report.data["constraints"]["per_draw"]:
        jobs.append(partial(plot_constraints, report, out / "validation_constraints.png"))
    return jobs


def write_validation_plots(report: ValidationData, folder: str | Path) -> list[Path]:
    """Write every validation figure that applies into ``folder``; returns the files.

    Every other figure is drawn in a forked child where that is safe (:func:`chaosplan.output.forking_is_safe`), the
    rest here: the six figures of the UR5 closed loop took 1.7-3 s one after the other, on one of two cores. The
    files are the same either way; a figure that fails in the child is a :class:`~chaosplan.errors.ChaosplanError`.
    """
    jobs = _figure_jobs(report, folder)
    waiting = output.in_child(lambda: [job() for job in jobs[::2]]) if len(jobs) > 1 and output.forking_is_safe() else None
    if waiting is None:
        return [job() for job in jobs]
    try:
        mine = [job() for job in jobs[1::2]]
    finally:
        theirs = waiting()  # waited for even when a figure here failed
    return [theirs[k // 2] if k % 2 == 0 else mine[k // 2] for k in range(len(jobs))]
