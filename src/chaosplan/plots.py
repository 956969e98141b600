"""Figures of a plan: torques, joint trajectories, arm snapshots, end-effector path (PNG).

This module sits at the edge of the package: it reads the evaluated trajectories
(a :class:`~chaosplan.trajectories.Trajectories`, the one definition of
``trajectories.npz``, or a mapping of its keys to arrays: an evaluator's dict, an
``np.load``-ed npz, or only the keys a figure needs) and a ``pin.Model``, and
writes PNG files. Nothing in the core imports it.

The figures follow the paper's Sec. 5.1-5.2:

* :func:`plot_torques` -- Fig. 5-6: every joint's input torque, the gPC mean
  :math:`\\mu_{\\tau_i}` with the band :math:`\\mu_{\\tau_i} \\pm \\alpha \\sigma_{\\tau_i}`
  (Eq. (54)), the torque of every collocation point's robot, the nominal robot's
  torque and the actuation limits :math:`\\{\\underline{\\tau}, \\overline{\\tau}\\}`;
* :func:`plot_joints` -- :math:`q(t)` and :math:`\\dot q(t)`, with
  :math:`\\mu \\pm \\alpha \\sigma` bands where the states are uncertain (Fig. 11, 14);
* :func:`plot_snapshots` -- Fig. 2 and 7: the arm at evenly spaced times,
  progressively darkening from light grey to black, with the end-effector path,
  the start and goal marked 'x', the obstacles and the walls (half-spaces)
  projected onto a plane; with an uncertain configuration also
  :math:`\\mu_q \\pm \\alpha \\sigma_q` (Fig. 9-12);
* :func:`plot_tip_path` -- Fig. 2-4: the end-effector path, mean with the
  :math:`\\mu \\pm \\alpha \\sigma` band, every collocation point's path, the
  nominal robot's, obstacles, walls, start and target;
* :func:`plot_pareto` -- the front of a Pareto sweep (:mod:`chaosplan.sweep`).

Rendering uses :class:`matplotlib.figure.Figure` with the Agg canvas directly, not
``pyplot``: no backend is switched, no global figure registry is touched, and a
figure is garbage once the function returns (there is nothing to close).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import numpy as np
import pinocchio as pin
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.cm import ScalarMappable
from matplotlib.collections import LineCollection, PolyCollection
from matplotlib.colors import LinearSegmentedColormap, Normalize
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, Patch, Polygon
from matplotlib.text import Text

from chaosplan.errors import ChaosplanError
from chaosplan.robot import resolve_frame
from chaosplan.trajectories import Trajectories

__all__ = [
    "PlotDataError",
    "plot_torques",
    "plot_joints",
    "plot_snapshots",
    "plot_tip_path",
    "plot_pareto",
    "has_tip_family",
    "write_plots",
    "arm_points",
    "default_plane",
    "obstacle_outline",
    "new_figure",
]

#: Resolution of the written PNGs [dots per inch].
DPI = 120
_AXES = ("x", "y", "z")
# Grey level of the first and last snapshot (1 = white, 0 = black), as in Fig. 2 / 7.
_GREY_START, _GREY_END = 0.78, 0.0
_N_CIRCLE = 48  # points per circle when outlining cylinders and capsules
#: A joint whose torques stay below this fraction of the largest one (at least 1 N m) is drawn as zero.
_ZERO_TORQUE = 1e-9


class PlotDataError(ChaosplanError, ValueError):
    """The trajectory arrays handed to a plot are missing a key or have a wrong shape."""


#: What the figures read: the record, or a mapping of ``trajectories.npz`` keys to arrays.
TrajectoryArrays = Trajectories | Mapping[str, Any]


def _arrays(traj: TrajectoryArrays) -> Mapping[str, Any]:
    """The arrays of ``traj`` by ``trajectories.npz`` key (a record's absent fields left out)."""
    return traj.arrays() if isinstance(traj, Trajectories) else traj


# --------------------------------------------------------------------------- #
# Reading the trajectory arrays
# --------------------------------------------------------------------------- #
def _get(traj: Mapping[str, Any], key: str) -> np.ndarray:
    try:
        return np.asarray(traj[key])
    except KeyError:
        keys = ", ".join(sorted(map(str, traj.keys()))) or "(none)"
        raise PlotDataError(f"trajectory has no key {key!r}; it has: {keys}") from None


def _array(traj: Mapping[str, Any], key: str, shape: tuple[int | None, ...]) -> np.ndarray:
    """``traj[key]`` as a float array, checked against ``shape`` (None = any size)."""
    a = np.asarray(_get(traj, key), dtype=float)
    ok = a.ndim == len(shape) and all(s is None or s == n for s, n in zip(shape, a.shape))
    if not ok:
        want = "(" + ", ".join("*" if s is None else str(s) for s in shape) + ")"
        raise PlotDataError(f"trajectory[{key!r}] has shape {a.shape}, expected {want}")
    return a


def _time_and_names(traj: Mapping[str, Any]) -> tuple[np.ndarray, list[str]]:
    t = _array(traj, "t", (None,))  # (n_t,) [s]
    if t.size < 2:
        raise PlotDataError(f"trajectory['t'] needs at least 2 samples, has {t.size}")
    names = [str(n) for n in np.atleast_1d(_get(traj, "joint_names"))]
    return t, names


def _scalar(traj: Mapping[str, Any], key: str, default: Any) -> Any:
    if key not in traj:
        return default
    return np.asarray(traj[key]).item()


def _any_positive(a: np.ndarray) -> bool:
    return bool(np.any(np.nan_to_num(a) > 0.0))


# --------------------------------------------------------------------------- #
# Small figure helpers
# --------------------------------------------------------------------------- #
def new_figure(width: float, height: float) -> Figure:
    """A figure on its own Agg canvas (no pyplot, no global state), constrained layout; size in inches."""
    fig = Figure(figsize=(width, height), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def lay_out_once(fig: Figure) -> None:
    """Run ``fig``'s layout engine once, at the PNG's resolution, and remove it.

    ``savefig`` of a figure with a layout engine draws it twice: once without rendering, for the layout, then
    for the pixels. The layout is what the first draw is for, so it runs alone here, at :data:`DPI` as
    ``savefig`` would, and the figure is then saved without an engine: one draw, the same pixels, about a
    third less time.
    """
    engine = fig.get_layout_engine()
    if engine is not None:
        fig.set_dpi(DPI)
        engine.execute(fig)
        fig.set_layout_engine(None)  # layout done (rcParams may bring an engine back: then savefig lays out again)


_PAD = 0.06  # [in] between a margin's texts, and at the figure's edges


def lay_out_panels(fig: Figure, grid: Sequence[Sequence[Any]]) -> None:
    """Place a grid of panels (``grid[row][col]``, invisible ones ignored; x shared, its labels on the lowest
    panels) by the measured size of the texts that set its margins, and remove the figure's layout engine.

    matplotlib's constrained layout finds the margins by working out every panel's ticks, which the PNG's draw
    then works out again: 0.3-0.45 s of the 0.8-0.9 s of a 7-joint arm's ``joints.png``. The texts that set the
    margins are few, and measured here without the ticks: each column's widest y tick label (from the axis'
    locator and formatter, over the view) and y label, the rows' titles, the lowest row's x tick labels and x label,
    the figure's title. The panels then share one width and one height, as ``subplots`` makes them.
    """
    fig.set_dpi(DPI)
    renderer = fig.canvas.get_renderer()
    rc = _rc()
    fig.set_layout_engine(None)

    def size(text: str, fontsize: Any, rotation: float = 0.0) -> tuple[float, float]:
        """Width and height [in] of ``text`` drawn at ``fontsize``."""
        if not text:
            return 0.0, 0.0
        box = Text(0, 0, text, fontsize=fontsize, rotation=rotation, figure=fig).get_window_extent(renderer)
        return box.width / DPI, box.height / DPI

    rows, cols = len(grid), len(grid[0])
    tick_room = (rc["ytick.major.size"] + rc["ytick.major.pad"]) / 72.0
    label_room = rc["axes.labelpad"] / 72.0
    left, title_h, bottom_h, right = [0.0] * cols, [0.0] * rows, 0.0, _PAD
    for r, row in enumerate(grid):
        for c, ax in enumerate(row):
            if ax is None or not ax.get_visible():
                continue
            y_ticks = _tick_labels(ax.yaxis, ax.get_ylim())
            label = ax.yaxis.label
            left[c] = max(left[c], size(label.get_text(), label.get_fontsize(), 90.0)[0] + label_room
                          + max((size(t, rc["ytick.labelsize"])[0] for t in y_ticks), default=0.0) + tick_room + _PAD)
            # (the left and right titles' Text objects have no public accessor; their size is what is read)
            titles = (("center", ax.title), ("right", getattr(ax, "_right_title", ax.title)), ("left", getattr(ax, "_left_title", ax.title)))
            heights = [size(ax.get_title(loc), title.get_fontsize())[1] + rc["axes.titlepad"] / 72.0 for loc, title in titles]
            offset = ax.yaxis.get_major_formatter().get_offset()
            title_h[r] = max(title_h[r], *heights, size(offset, rc["ytick.labelsize"])[1] + _PAD)
            if ax.xaxis.get_tick_params()["labelbottom"]:
                x_ticks = _tick_labels(ax.xaxis, ax.get_xlim())
                tick_h = max((size(t, rc["xtick.labelsize"])[1] for t in x_ticks), default=0.0)
                bottom_h = max(bottom_h, tick_h + tick_room + label_room + size(ax.xaxis.label.get_text(), ax.xaxis.label.get_fontsize())[1])
                right = max(right, max((size(t, rc["xtick.labelsize"])[0] for t in x_ticks[-1:]), default=0.0) / 2)
    width, height = fig.get_size_inches()
    sup = fig.get_suptitle()
    top = title_h[0] + (size(sup, rc["figure.titlesize"])[1] + 2 * _PAD if sup else _PAD)
    gap_w = max(left[1:], default=0.0) + right
    gap_h = max(title_h[1:], default=0.0) + _PAD
    panel_w = (width - left[0] - right - (cols - 1) * gap_w) / cols
    panel_h = (height - top - bottom_h - _PAD - (rows - 1) * gap_h) / rows
    if panel_w <= 0 or panel_h <= 0:  # texts too large for the figure: leave it to matplotlib's layout
        fig.set_layout_engine("constrained")
        return
    if sup:
        fig.suptitle(sup, y=1.0 - _PAD / height, va="top")  # at the top, above the margin kept for it
    fig.subplots_adjust(left=left[0] / width, right=1.0 - right / width, bottom=(bottom_h + _PAD) / height, top=1.0 - top / height,
                        wspace=gap_w / panel_w, hspace=gap_h / panel_h)


def _rc() -> Mapping[str, Any]:
    """The rcParams :func:`lay_out_panels` reads, font sizes in points."""
    from matplotlib import rcParams
    from matplotlib.font_manager import FontProperties

    out = {k: rcParams[k] for k in ("ytick.major.size", "ytick.major.pad", "axes.labelpad", "axes.titlepad")}
    for k in ("ytick.labelsize", "xtick.labelsize", "figure.titlesize"):
        out[k] = FontProperties(size=rcParams[k]).get_size_in_points()
    return out


def _tick_labels(axis: Any, limits: tuple[float, float]) -> list[str]:
    """The major tick labels ``axis`` will draw over ``limits``, from its locator and formatter (no tick made)."""
    lo, hi = sorted(limits)
    slack = 1e-10 * max(hi - lo, abs(hi), 1e-300)
    locs = [v for v in axis.get_major_locator().tick_values(lo, hi) if lo - slack <= v <= hi + slack]
    return [t for t in axis.get_major_formatter().format_ticks(locs) if t]


def _save(fig: Figure, path: str | Path) -> Path:
    """Write ``fig`` as a PNG at :data:`DPI`, laid out once (:func:`lay_out_once`). The figure is not cleared
    afterwards (it is garbage once its function returns)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    lay_out_once(fig)
    fig.savefig(path, dpi=DPI, format="png")
    return path


def _grid(n: int) -> tuple[int, int]:
    """Rows and columns of subplots for ``n`` joints: one column up to 3 joints, else two."""
    if n <= 3:
        return n, 1
    return math.ceil(n / 2), 2


def _subplots(fig: Figure, n: int, rows: int, cols: int) -> list[Any]:
    axes = fig.subplots(rows, cols, sharex=True, squeeze=False)
    flat = [axes[r, c] for r in range(rows) for c in range(cols)]
    for ax in flat[n:]:
        ax.set_visible(False)
    return flat[:n]


def _units(model: pin.Model | None, nv: int) -> list[str]:
    """Unit of each velocity coordinate: [rad] for rotations, [m] for translations."""
    units = ["rad"] * nv
    if model is None or model.nv != nv:
        return units
    for joint in list(model.joints)[1:]:
        name = joint.shortname()
        linear = name in ("JointModelPX", "JointModelPY", "JointModelPZ") or "Prismatic" in name or "Translation" in name
        for k in range(joint.idx_v, joint.idx_v + joint.nv):
            units[k] = "m" if linear else ("rad" if joint.nv == 1 or "Spherical" in name else "rad | m")
    return units


def _plan_kind(mode: str) -> str:
    """``"<mode> plan"``, or ``"plan"`` without a mode, for the figures' titles."""
    return f"{mode} plan" if mode else "plan"


def _corner_note(ax: Any, text: str, color: str) -> None:
    """A small note at the top right of ``ax``, in the place of its title."""
    ax.set_title(text, loc="right", fontsize="x-small", color=color, pad=2.0)


# --------------------------------------------------------------------------- #
# Torques (Fig. 5-6)
# --------------------------------------------------------------------------- #
def plot_torques(traj: TrajectoryArrays, path: str | Path, title: str | None = None) -> None:
    """Plot every joint's input torque over time, as the paper's Fig. 5-6.

    Per joint :math:`i`: the gPC mean :math:`\\mu_{\\tau_i}(t)` (solid) with the
    shaded band :math:`\\mu_{\\tau_i} \\pm \\alpha \\sigma_{\\tau_i}` (the quantity
    Eq. (54) keeps within the limits), thin light lines for the torque of every
    collocation point's robot, the nominal robot's torque (dashed; without a family
    of robots, only where it differs from the mean) and dotted lines at the finite
    limits ``tau_lower``, ``tau_upper``. A limit farther from the torques than 60 %
    of their range is not drawn (it would flatten the curves) but named above the
    subplot as off scale.

    Args:
        traj: Trajectory arrays: ``t`` (n_t,) [s], ``tau_mean``, ``tau_std``,
            ``tau_nominal`` (n_t, nv) [N m], ``tau_points`` (n_cp, n_t, nv) [N m]
            (n_cp may be 0), ``tau_lower``, ``tau_upper`` (nv,) [N m],
            ``joint_names`` (nv,); optional ``alpha`` (default 1), ``mode`` and
            ``actuated`` (names of the actuated joints, hybrid plans). A joint whose
            torques are zero up to round-off (an unactuated one) is drawn on a fixed
            scale with a note.
        path: PNG file to write (parent directories are created).
        title: Figure title; by default names the mode and :math:`\\alpha`.

    Raises:
        PlotDataError: A key is missing or an array has the wrong shape.
    """
    d = _torque_data(_arrays(traj))
    nv = len(d.names)
    rows, cols = _grid(nv)
    fig = new_figure(6.4 if cols == 1 else 10.0, 0.6 + 2.2 * rows)
    axes = _subplots(fig, nv, rows, cols)
    legend: dict[str, Any] = {}  # label -> handle, over all joints
    for i, ax in enumerate(axes):
        for h in _torque_panel(ax, d, i):
            legend.setdefault(h.get_label(), h)
    axes[0].legend(handles=list(legend.values()), fontsize="small", loc="best", framealpha=0.85)
    for ax in axes[-cols:]:
        ax.set_xlabel("t [s]")
        ax.xaxis.set_tick_params(labelbottom=True)
    if title is None:
        title = f"Input torques, {_plan_kind(d.mode)}" + (rf" ($\alpha$ = {d.alpha:g})" if d.uncertain else "")
    fig.suptitle(title)
    lay_out_panels(fig, [[axes[r * cols + c] if r * cols + c < nv else None for c in range(cols)] for r in range(rows)])
    _save(fig, path)


@dataclass
class _TorqueData:
    """The arrays :func:`plot_torques` draws, checked, and what follows from them."""

    t: np.ndarray  # (n_t,) [s]
    names: list[str]  # (nv,)
    mean: np.ndarray  # (n_t, nv) [N m]
    std: np.ndarray  # (n_t, nv) [N m]
    nominal: np.ndarray  # (n_t, nv) [N m]
    points: np.ndarray  # (n_cp, n_t, nv) [N m]
    lower: np.ndarray  # (nv,) [N m]
    upper: np.ndarray  # (nv,) [N m]
    alpha: float
    mode: str
    uncertain: bool  # some std is positive
    family: bool  # a family of robots: uncertain, or collocation points
    actuated: set[str] | None  # names of the actuated joints (hybrid plans)
    scale: float  # largest torque drawn [N m]


def _torque_data(traj: Mapping[str, Any]) -> _TorqueData:
    """The torque arrays of ``traj``, checked against ``t`` and ``joint_names``."""
    t, names = _time_and_names(traj)
    n_t, nv = t.size, len(names)
    mean = _array(traj, "tau_mean", (n_t, nv))
    std = _array(traj, "tau_std", (n_t, nv))
    nominal = _array(traj, "tau_nominal", (n_t, nv))
    points = _array(traj, "tau_points", (None, n_t, nv))
    lower = _array(traj, "tau_lower", (nv,))
    upper = _array(traj, "tau_upper", (nv,))
    alpha = float(_scalar(traj, "alpha", 1.0))
    mode = str(_scalar(traj, "mode", ""))
    uncertain = _any_positive(std)
    family = uncertain or points.shape[0] > 0
    actuated = {str(n) for n in np.atleast_1d(traj["actuated"])} if "actuated" in traj else None
    curves = [mean + alpha * std, mean - alpha * std, nominal, points.reshape(-1, nv)]
    scale = max(float(np.max(np.abs(c))) for c in curves if c.size)
    return _TorqueData(t, names, mean, std, nominal, points, lower, upper, alpha, mode, uncertain, family, actuated, scale)


def _torque_panel(ax: Any, d: _TorqueData, i: int) -> list[Any]:
    """Draw joint ``i``'s torques on ``ax``; returns its legend handles."""
    t, alpha, mean, std, nominal, points = d.t, d.alpha, d.mean[:, i], d.std[:, i], d.nominal[:, i], d.points
    handles: list[Any] = []
    if points.shape[0] > 0:
        segs = np.stack([np.column_stack([t, points[j, :, i]]) for j in range(points.shape[0])])
        ax.add_collection(LineCollection(segs, colors="C0", linewidths=0.6, alpha=0.35, zorder=1))
        handles.append(Line2D([], [], color="C0", lw=0.6, alpha=0.5, label=f"collocation points ({points.shape[0]})"))
    if _any_positive(std):  # a joint with a deterministic torque (unactuated: 0) has no band
        ax.fill_between(t, mean - alpha * std, mean + alpha * std, color="C0", alpha=0.25, lw=0, zorder=2)
        handles.append(Patch(color="C0", alpha=0.25, label=rf"$\mu \pm {alpha:g}\,\sigma$"))
    (h,) = ax.plot(t, mean, color="C0", lw=1.6, zorder=3,
                   label=r"mean $\mu_\tau$" if d.uncertain else r"$\tau$ (nominal robot)")
    handles.append(h)
    # With a family of robots the nominal one is always shown (for a torque affine in
    # the uncertain parameters it lies on the mean); alone, only where it differs.
    if d.family or not np.allclose(nominal, mean, rtol=1e-9, atol=1e-9):
        (h,) = ax.plot(t, nominal, color="k", lw=1.1, ls=(0, (4, 3)), zorder=4, label="nominal robot")
        handles.append(h)
    shown = [mean - alpha * std, mean + alpha * std, nominal, points[:, :, i].ravel()]
    lo, hi = min(float(np.min(a)) for a in shown if a.size), max(float(np.max(a)) for a in shown if a.size)
    handles += _torque_limits(ax, d.lower[i], d.upper[i], lo, hi)
    ax.set_xlim(t[0], t[-1])
    ax.autoscale_view(scalex=False)  # LineCollection does not autoscale by itself
    ax.margins(y=0.08)
    if max(abs(lo), abs(hi)) <= _ZERO_TORQUE * max(1.0, d.scale):
        # Identically zero up to round-off (an unactuated joint of a hybrid plan): a fixed
        # scale instead of magnified 1e-15 noise.
        ax.set_ylim(-1.0, 1.0)
        what = "unactuated" if d.actuated is not None and d.names[i] not in d.actuated else "zero torque"
        _corner_note(ax, rf"{what}: $\tau$ = 0 (|$\tau$| $\leq$ {max(abs(lo), abs(hi)):.1e} N m)", "0.35")
    ax.set_ylabel(rf"{d.names[i]}" "\n" r"$\tau$ [N m]", fontsize="medium" if len(d.names) <= 3 else "small")
    ax.grid(True, lw=0.4, alpha=0.5)
    return handles


def _torque_limits(ax: Any, lower: float, upper: float, lo: float, hi: float) -> list[Any]:
    """Draw the finite limits within 60 % of the torques' range ``[lo, hi]``, name the others; returns legend handles.

    A limit far from the torques would squash them into a flat line, hence the note instead.
    """
    reach = 0.6 * (hi - lo)
    bound_drawn, off_scale = False, []
    for which, b in (("lower", lower), ("upper", upper)):
        if not np.isfinite(b):
            continue
        if lo - reach <= b <= hi + reach:
            ax.axhline(b, color="C3", lw=1.0, ls=":", zorder=0)
            bound_drawn = True
        else:
            off_scale.append(f"{which} {b:g}")
    if off_scale:
        _corner_note(ax, "limits off scale: " + ", ".join(off_scale) + " N m", "C3")
    return [Line2D([], [], color="C3", lw=1.0, ls=":", label="torque limits")] if bound_drawn else []


# --------------------------------------------------------------------------- #
# Joint trajectories
# --------------------------------------------------------------------------- #
def plot_joints(
    traj: TrajectoryArrays,
    path: str | Path,
    title: str | None = None,
    model: pin.Model | None = None,
) -> None:
    """Plot :math:`q(t)` and :math:`\\dot q(t)` of every joint (left and right column).

    The planned trajectory ``q``/``qdot`` is drawn solid; where ``q_std``/``qdot_std``
    is positive the gPC mean (dash-dot) and the band :math:`\\mu \\pm \\alpha \\sigma`
    are added (the paper's Fig. 11 and 14).

    Args:
        traj: Trajectory arrays: ``t`` (n_t,) [s], ``q``, ``qdot`` (n_t, nv) and,
            optionally, ``q_mean``, ``q_std``, ``qdot_mean``, ``qdot_std`` (n_t, nv),
            ``alpha``, ``joint_names`` (nv,).
        path: PNG file to write.
        title: Figure title.
        model: Optional model whose joint types give the units ([m] for prismatic
            joints); without it every joint is labelled in [rad].

    Raises:
        PlotDataError: A key is missing or an array has the wrong shape.
    """
    traj = _arrays(traj)
    t, names = _time_and_names(traj)
    n_t, nv = t.size, len(names)
    alpha = float(_scalar(traj, "alpha", 1.0))
    units = _units(model, nv)
    fig = new_figure(10.0, 0.6 + (1.9 if nv <= 3 else 1.5) * nv)
    axes = fig.subplots(nv, 2, sharex=True, squeeze=False)
    label_size = "medium" if nv <= 3 else "small"
    legend_drawn = [False, False]
    for col, (key, sym, dot) in enumerate((("q", "q", ""), ("qdot", r"\dot q", "/s"))):
        value = _array(traj, key, (n_t, nv))  # (n_t, nv)
        has_stats = f"{key}_mean" in traj and f"{key}_std" in traj
        mean = _array(traj, f"{key}_mean", (n_t, nv)) if has_stats else value
        std = _array(traj, f"{key}_std", (n_t, nv)) if has_stats else np.zeros_like(value)
        for i in range(nv):
            ax = axes[i, col]
            ax.plot(t, value[:, i], color="C0" if col == 0 else "C2", lw=1.5, label="plan")
            if _any_positive(std[:, i]):
                c = "C1"
                ax.fill_between(t, mean[:, i] - alpha * std[:, i], mean[:, i] + alpha * std[:, i],
                                color=c, alpha=0.25, lw=0, label=rf"$\mu \pm {alpha:g}\,\sigma$")
                ax.plot(t, mean[:, i], color=c, lw=1.1, ls="-.", label=r"mean $\mu$")
                if not legend_drawn[col]:
                    ax.legend(fontsize="x-small", loc="best", framealpha=0.85)
                    legend_drawn[col] = True
            ax.set_xlim(t[0], t[-1])
            ax.set_ylabel(rf"{names[i]}" "\n" rf"${sym}$ [{units[i]}{dot}]", fontsize=label_size)
            ax.grid(True, lw=0.4, alpha=0.5)
        axes[-1, col].set_xlabel("t [s]")
    axes[0, 0].set_title("position")
    axes[0, 1].set_title("velocity")
    fig.suptitle(title or "Joint trajectories")
    lay_out_panels(fig, axes)
    _save(fig, path)


# --------------------------------------------------------------------------- #
# Kinematics for the snapshots
# --------------------------------------------------------------------------- #
def _leaf_frames(model: pin.Model) -> list[tuple[int, int]]:
    """(leaf joint, frame id) pairs: each joint without children and its model's last frame on it."""
    parents = list(model.parents)
    has_child = set(parents[1:])
    leaves = [j for j in range(1, model.njoints) if j not in has_child]
    out = []
    for j in leaves:
        ids = [k for k, f in enumerate(model.frames) if f.parentJoint == j]
        out.append((j, ids[-1]))  # the last one parsed: 'tip', 'tool0', ...
    return out


def _chain(model: pin.Model, leaf: int) -> list[int]:
    """Joint indices from the universe (0) down to ``leaf``, in kinematic order."""
    chain = [leaf]
    while chain[-1] != 0:
        chain.append(int(model.parents[chain[-1]]))
    return chain[::-1]


def arm_points(model: pin.Model, q: np.ndarray) -> tuple[np.ndarray, list[list[int]], list[str]]:
    """World positions of the arm's drawing points along a trajectory.

    The points are the world origin (the base), every joint's origin and, for each
    leaf joint (a joint without children), the last frame of the model attached to
    it (the end effector: ``tip``, ``tool0``, ...), from ``pin.forwardKinematics``
    and ``pin.updateFramePlacements``.

    Args:
        model: The robot; not modified.
        q: Configurations, (n_t, nq) [rad | m].

    Returns:
        ``(P, chains, ee_names)``: ``P`` of shape (n_t, njoints + n_leaves, 3) [m] in
        the world frame, column ``j < njoints`` the origin of joint ``j`` (0 = the
        world origin) and column ``njoints + l`` leaf ``l``'s end frame; ``chains``
        the column indices of each polyline base -> ... -> end frame; ``ee_names``
        the end frames' names.

    Raises:
        PlotDataError: ``q`` is not (n_t, model.nq).
    """
    q = np.asarray(q, dtype=float)
    if q.ndim != 2 or q.shape[1] != model.nq:
        raise PlotDataError(f"q has shape {q.shape}, expected (n_t, nq = {model.nq}) for model {model.name!r}")
    leaves = _leaf_frames(model)
    data = model.createData()
    nj = model.njoints
    P = np.zeros((q.shape[0], nj + len(leaves), 3))  # (n_t, n_points, 3) [m]
    for k, qk in enumerate(q):
        pin.forwardKinematics(model, data, qk)
        pin.updateFramePlacements(model, data)
        for j in range(nj):
            P[k, j] = data.oMi[j].translation
        for l, (_, fid) in enumerate(leaves):
            P[k, nj + l] = data.oMf[fid].translation
    chains = [_chain(model, j) + [nj + l] for l, (j, _) in enumerate(leaves)]
    return P, chains, [model.frames[fid].name for _, fid in leaves]


def default_plane(points: np.ndarray) -> tuple[str, str]:
    """The two world axes along which ``points`` spread the most, in x, y, z order.

    Args:
        points: World positions, (..., 3) [m].

    Returns:
        A pair such as ``("x", "y")``. Ties are broken in favour of x, then y.
    """
    p = np.asarray(points, dtype=float).reshape(-1, 3)
    spread = np.ptp(p, axis=0)
    spread = np.where(spread < 1e-9 * max(1.0, float(spread.max())), 0.0, spread)
    best = sorted(sorted(range(3), key=lambda a: (-spread[a], a))[:2])
    return _AXES[best[0]], _AXES[best[1]]


def _plane_axes(plane: Sequence[str] | None) -> tuple[int, int] | None:
    if plane is None:
        return None
    ok = len(plane) == 2 and all(str(a).lower() in _AXES for a in plane) and plane[0] != plane[1]
    if not ok:
        raise PlotDataError(f"plane must be two different axes among x, y, z, got {plane!r}")
    return _AXES.index(str(plane[0]).lower()), _AXES.index(str(plane[1]).lower())


# --------------------------------------------------------------------------- #
# Obstacles and walls in the plane
# --------------------------------------------------------------------------- #
def _convex_hull(p: np.ndarray) -> np.ndarray:
    """Convex hull of 2-D points (Andrew's monotone chain), counter-clockwise, (k, 2)."""
    pts = sorted(set(map(tuple, np.round(p, 12))))
    if len(pts) <= 2:
        return np.array(pts)

    def cross(o: tuple, a: tuple, b: tuple) -> float:
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower: list[tuple] = []
    for pt in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], pt) <= 0:
            lower.pop()
        lower.append(pt)
    upper: list[tuple] = []
    for pt in reversed(pts):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], pt) <= 0:
            upper.pop()
        upper.append(pt)
    return np.array(lower[:-1] + upper[:-1])


def _obstacle_dict(obstacle: Any) -> Mapping[str, Any]:
    if hasattr(obstacle, "to_dict"):  # chaosplan.collision.Obstacle
        return obstacle.to_dict()
    if not isinstance(obstacle, Mapping):
        raise PlotDataError(f"an obstacle must be a mapping, got {type(obstacle).__name__}")
    return obstacle


def obstacle_outline(obstacle: Mapping[str, Any], axes: tuple[int, int]) -> tuple[str, np.ndarray, float]:
    """The projection of an obstacle onto a world plane.

    Shapes follow :class:`chaosplan.collision.Obstacle`: box ``size`` = full extents,
    cylinder and capsule along the obstacle's z axis, pose ``position`` and URDF
    ``rpy``. The projection is exact for a box (hull of its 8 corners) and a sphere
    (a disc), and exact up to the sampling of the end circles for a cylinder and a
    capsule (hull of the two end discs' outlines).

    Args:
        obstacle: The obstacle's configuration mapping (or an ``Obstacle``).
        axes: World axis indices of the plane's horizontal and vertical axis.

    Returns:
        ``("circle", centre (2,), radius)`` or ``("polygon", vertices (k, 2), 0.0)`` [m].

    Raises:
        PlotDataError: Unknown shape or missing parameter.
    """
    d = _obstacle_dict(obstacle)
    shape = d.get("shape")
    name = d.get("name", "?")
    try:
        position = np.asarray(d.get("position", (0.0, 0.0, 0.0)), dtype=float).reshape(3)
        R = pin.rpy.rpyToMatrix(*np.asarray(d.get("rpy", (0.0, 0.0, 0.0)), dtype=float).reshape(3))
        ax = list(axes)
        if shape == "sphere":
            return "circle", position[ax], float(d["radius"])
        if shape == "box":
            half = 0.5 * np.asarray(d["size"], dtype=float).reshape(3)
            local = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * half
        elif shape in ("cylinder", "capsule"):
            r, h = float(d["radius"]), 0.5 * float(d["length"])
            a = np.linspace(0.0, 2.0 * np.pi, _N_CIRCLE, endpoint=False)
            ring = np.column_stack([r * np.cos(a), r * np.sin(a)])
            local = np.vstack([np.column_stack([ring, np.full(len(a), z)]) for z in (-h, h)])
        elif shape == "mesh":  # the convex hull coal checks (an absolute file, as in scene.json)
            from chaosplan.collision import mesh_hull

            scale = d.get("scale", (1.0, 1.0, 1.0))
            local = np.asarray(mesh_hull(str(d["file"]), np.broadcast_to(np.asarray(scale, dtype=float), (3,))).points(), dtype=float)
        else:
            raise PlotDataError(f"obstacle {name!r}: unknown shape {shape!r}; known: box, sphere, cylinder, capsule, mesh")
    except KeyError as e:
        raise PlotDataError(f"obstacle {name!r} (shape {shape!r}) has no {e.args[0]!r}") from None
    world = local @ R.T + position  # (n, 3) [m]
    proj = world[:, ax]
    if shape == "capsule":  # each hemispherical cap projects onto a disc of radius r
        a = np.linspace(0.0, 2.0 * np.pi, _N_CIRCLE, endpoint=False)
        disc = np.column_stack([r * np.cos(a), r * np.sin(a)])
        ends = (np.array([[0.0, 0.0, -h], [0.0, 0.0, h]]) @ R.T + position)[:, ax]
        proj = np.vstack([proj] + [e + disc for e in ends])
    return "polygon", _convex_hull(proj), 0.0


def _half_plane_in_view(normal: np.ndarray, offset: float, xlim: tuple, ylim: tuple) -> np.ndarray:
    """The part of the view rectangle with ``normal . p <= offset`` (Sutherland-Hodgman), (k, 2)."""
    rect = [(xlim[0], ylim[0]), (xlim[1], ylim[0]), (xlim[1], ylim[1]), (xlim[0], ylim[1])]
    out = []
    for a, b in zip(rect, rect[1:] + rect[:1]):
        fa, fb = normal @ a - offset, normal @ b - offset
        if fa <= 0:
            out.append(a)
        if fa * fb < 0:
            s = fa / (fa - fb)
            out.append((a[0] + s * (b[0] - a[0]), a[1] + s * (b[1] - a[1])))
    return np.array(out)


def _in_plane_normal(hs: Mapping[str, Any], axes: tuple[int, int]) -> tuple[np.ndarray, float] | None:
    """(unit in-plane normal (2,), offset [m]) of a half-space whose normal lies in the plane, else None."""
    if "normal" not in hs:
        raise PlotDataError(f"half-space {dict(hs)!r} has no 'normal'")
    n = np.asarray(hs["normal"], dtype=float).reshape(3)
    norm = float(np.linalg.norm(n))
    if norm == 0.0:
        raise PlotDataError(f"half-space normal must be non-zero, got {hs['normal']!r}")
    n = n / norm  # the offset refers to the unit normal, as in the constraint (Eq. (54))
    n2 = n[list(axes)]
    if np.linalg.norm(n2) < 1.0 - 1e-9:
        return None
    return n2, float(hs.get("offset", 0.0))


# --------------------------------------------------------------------------- #
# The scene in the plane: view limits, walls, obstacles (shared by Fig. 2-4, 7)
# --------------------------------------------------------------------------- #
_OBSTACLE_FACE, _OBSTACLE_EDGE = (0.85, 0.3, 0.25, 0.35), (0.6, 0.1, 0.1)


def _scene_view(
    points2: np.ndarray,
    obstacles: Iterable[Any],
    half_spaces: Iterable[Mapping[str, Any]],
    ij: tuple[int, int],
) -> tuple[list[tuple], list[tuple], tuple[float, float], tuple[float, float], float]:
    """Obstacle outlines, in-plane walls and padded view limits around ``points2`` (k, 2) [m].

    Returns:
        ``(outlines, walls, xlim, ylim, span)``: ``outlines`` of (mapping, kind, geometry,
        radius), ``walls`` of (index, mapping, unit normal (2,), offset) for the
        half-spaces whose normal lies in the plane; a wall whose line is within the
        drawing's span is pulled into the view.
    """
    outlines = [(_obstacle_dict(o), *obstacle_outline(o, ij)) for o in obstacles]
    pts = [np.asarray(points2, dtype=float).reshape(-1, 2)]
    for _, kind, geo, r in outlines:
        pts.append(geo[None, :] + np.array([[-r, -r], [r, r]]) if kind == "circle" else geo)
    allp = np.vstack(pts)
    allp = allp[np.all(np.isfinite(allp), axis=1)]
    lo, hi = allp.min(axis=0), allp.max(axis=0)
    span = float(max(np.max(hi - lo), 0.1))
    walls = []
    for k, hs in enumerate(half_spaces):
        got = _in_plane_normal(hs, ij)
        if got is None:
            continue
        n2, off = got
        centre = 0.5 * (lo + hi)
        foot = centre - (n2 @ centre - off) * n2
        if np.linalg.norm(foot - centre) <= span:
            lo, hi = np.minimum(lo, foot), np.maximum(hi, foot)
        walls.append((k, hs, n2, off))
    pad = 0.08 * span
    lo, hi = lo - pad, hi + pad
    return outlines, walls, (float(lo[0]), float(hi[0])), (float(lo[1]), float(hi[1])), span


def _plane_figure(xlim: tuple[float, float], ylim: tuple[float, float], width: float = 6.4) -> tuple[Figure, Any]:
    """A figure with one equal-aspect axes whose height follows the view's aspect ratio."""
    ratio = float(np.clip((ylim[1] - ylim[0]) / (xlim[1] - xlim[0]), 0.35, 1.6))
    fig = new_figure(width, 0.9 + 5.0 * ratio)
    return fig, fig.add_subplot()


def _draw_scene(ax: Any, outlines: list[tuple], walls: list[tuple], xlim: tuple, ylim: tuple, span: float) -> list[Any]:
    """Draw the walls (line, hatched forbidden side) and obstacles; returns legend handles."""
    handles: list[Any] = []
    for k, hs, n2, off in walls:
        forbidden = _half_plane_in_view(n2, off, xlim, ylim)
        if len(forbidden) >= 3:
            ax.add_patch(Polygon(forbidden, closed=True, facecolor="none", edgecolor="0.55",
                                 hatch="///", lw=0.0, zorder=0))
        d = np.array([-n2[1], n2[0]])  # along the line
        p0 = off * n2
        L = 4.0 * (span + float(np.linalg.norm(p0)))
        line = np.array([p0 - L * d, p0 + L * d])
        ax.plot(line[:, 0], line[:, 1], color="0.3", lw=1.4, zorder=1)
        frames = ", ".join(map(str, hs.get("frames", [])))
        handles.append(Patch(facecolor="none", edgecolor="0.4", hatch="///",
                             label=f"wall (half-space {k}{': ' + frames if frames else ''})"))
    for d, kind, geo, r in outlines:
        style = dict(facecolor=_OBSTACLE_FACE, edgecolor=_OBSTACLE_EDGE, lw=1.2, zorder=2)
        patch = Circle(tuple(geo), r, **style) if kind == "circle" else Polygon(geo, closed=True, **style)
        ax.add_patch(patch)
        centre = geo if kind == "circle" else geo.mean(axis=0)
        ax.annotate(str(d.get("name", "")), centre, ha="center", va="center", fontsize="small",
                    color=(0.45, 0.05, 0.05), zorder=6)
    if outlines:
        handles.append(Patch(facecolor=_OBSTACLE_FACE, edgecolor=_OBSTACLE_EDGE, label="obstacle"))
    return handles


def _finish_plane(ax: Any, plane: tuple[str, str], xlim: tuple, ylim: tuple, handles: list[Any]) -> None:
    ax.set_xlim(*xlim)
    ax.set_ylim(*ylim)
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel(f"{plane[0]} [m]")
    ax.set_ylabel(f"{plane[1]} [m]")
    ax.grid(True, lw=0.4, alpha=0.4)
    ax.legend(handles=handles, fontsize="small", loc="best", framealpha=0.85)


def _resolve_plane(plane: Sequence[str] | None, points: np.ndarray) -> tuple[tuple[str, str], tuple[int, int]]:
    """The plane asked for, or :func:`default_plane` of ``points`` (..., 3); with its axis indices."""
    ij = _plane_axes(plane)
    if ij is None:
        ij = _plane_axes(default_plane(points))
    assert ij is not None
    return (_AXES[ij[0]], _AXES[ij[1]]), ij


# --------------------------------------------------------------------------- #
# Snapshots (Fig. 2, 7, 9-12)
# --------------------------------------------------------------------------- #
def _uncertain_configurations(traj: Mapping[str, Any], q: np.ndarray) -> tuple[np.ndarray, np.ndarray, float] | None:
    """``(q_mean, q_std, alpha)`` (n_t, nq) when the trajectory's configuration is uncertain, else None."""
    if "q_mean" not in traj or "q_std" not in traj:
        return None
    mean = _array(traj, "q_mean", q.shape)
    std = _array(traj, "q_std", q.shape)
    if not _any_positive(std):
        return None
    return mean, std, float(_scalar(traj, "alpha", 1.0))


def plot_snapshots(
    model: pin.Model,
    traj: TrajectoryArrays,
    path: str | Path,
    obstacles: Iterable[Mapping[str, Any]] = (),
    half_spaces: Iterable[Mapping[str, Any]] = (),
    n_snapshots: int = 12,
    plane: Sequence[str] | None = None,
    title: str | None = None,
    q_goal: Sequence[float] | np.ndarray | None = None,
) -> tuple[str, str]:
    """Draw the arm at evenly spaced times, light grey to black, as the paper's Fig. 2 / 7.

    Each snapshot is a polyline base -> joint origins -> end frame per kinematic
    chain (see :func:`arm_points`), projected onto ``plane``. The end frame's path
    over all samples is drawn as a line with 'x' at its start and goal. Obstacles
    are drawn as their projections (:func:`obstacle_outline`); a half-space
    :math:`n \\cdot p \\ge o` whose normal lies in the plane is drawn as the line
    :math:`n \\cdot p = o`, hatched on the forbidden side; others are skipped.

    When the configuration is uncertain (``q_std`` positive somewhere: forward and
    hybrid plans, or a deterministic plan replayed over a distribution) the solid
    arms are the mean configuration :math:`\\mu_q` and every snapshot also shows the
    configurations :math:`\\mu_q + \\alpha\\sigma_q` (dashed) and
    :math:`\\mu_q - \\alpha\\sigma_q` (dotted), every joint shifted together by its
    componentwise std, as in Eq. (49) and the paper's Fig. 9-12. The path is then
    the end frame's path of :math:`\\mu_q`.

    Args:
        model: The robot; not modified.
        traj: Trajectory arrays with ``t`` (n_t,) [s] and ``q`` (n_t, nq); optional
            ``q_mean``, ``q_std`` (n_t, nq) and ``alpha``.
        path: PNG file to write.
        obstacles: Obstacle mappings as in the configuration (or ``Obstacle`` objects).
        half_spaces: Mappings ``{"frames": [...], "normal": [nx, ny, nz], "offset": o}``.
        n_snapshots: Number of configurations drawn (at most n_t), first and last included.
        plane: World axes of the drawing, e.g. ``("x", "z")``; by default the two
            axes with the largest spread of the drawing points over the motion
            (:func:`default_plane`).
        title: Figure title.
        q_goal: Goal configuration (nq,) whose end frames are marked 'x'; default
            ``traj['q_goal']``, else the plan's end (``q[-1]`` when deterministic,
            ``q_mean[-1]`` when uncertain).

    Returns:
        The plane drawn, e.g. ``("x", "y")``.

    Raises:
        PlotDataError: Missing key, wrong shape, bad plane or obstacle.
    """
    traj = _arrays(traj)
    t = _array(traj, "t", (None,))  # (n_t,) [s]
    snap = _snapshot_points(model, traj, t, n_snapshots, plane, q_goal)
    cmap = LinearSegmentedColormap.from_list("snapshots", [(_GREY_START,) * 3, (_GREY_END,) * 3])
    norm = Normalize(vmin=float(t[0]), vmax=float(t[-1]) if t[-1] > t[0] else float(t[0]) + 1.0)
    outlines, walls, xlim, ylim, span = _scene_view(
        np.concatenate([snap.P2.reshape(-1, 2), snap.goal2] + [p.reshape(-1, 2) for p in snap.P2_pm]),
        obstacles, half_spaces, snap.ij,
    )
    fig, ax = _plane_figure(xlim, ylim)
    handles = _draw_scene(ax, outlines, walls, xlim, ylim, span)
    handles += _draw_arms(ax, snap, [cmap(norm(t[k])) for k in snap.idx])
    handles += _draw_end_paths(ax, snap, model.njoints)
    _finish_plane(ax, snap.plane, xlim, ylim, handles)
    fig.colorbar(ScalarMappable(norm=norm, cmap=cmap), ax=ax, label="t [s]", shrink=0.8, aspect=30)
    ax.set_title(title or f"Configuration time history ({snap.plane[0]}-{snap.plane[1]} plane)")
    _save(fig, path)
    return snap.plane


@dataclass
class _Snapshots:
    """The drawing points of :func:`plot_snapshots` in the plane (see :func:`arm_points`)."""

    idx: np.ndarray  # (n_snap,) the time samples drawn
    P2: np.ndarray  # (n_t, n_points, 2) [m]: of mu_q when uncertain, else of q
    P2_pm: list[np.ndarray]  # (n_snap, n_points, 2) at mu + alpha sigma, mu - alpha sigma; [] when deterministic
    goal2: np.ndarray  # (n_points, 2) [m] at the goal configuration
    chains: list[list[int]]
    ee_names: list[str]
    plane: tuple[str, str]
    ij: tuple[int, int]
    alpha: float | None  # the alpha of the spread; None when deterministic


def _snapshot_points(
    model: pin.Model,
    traj: Mapping[str, Any],
    t: np.ndarray,
    n_snapshots: int,
    plane: Sequence[str] | None,
    q_goal: Sequence[float] | np.ndarray | None,
) -> _Snapshots:
    """The arm's drawing points along the motion, at the snapshots' spread and at the goal, projected onto the plane."""
    q = _array(traj, "q", (t.size, None))  # (n_t, nq)
    spread = _uncertain_configurations(traj, q)
    n_snap = max(1, min(int(n_snapshots), t.size))
    idx = np.unique(np.round(np.linspace(0, t.size - 1, n_snap)).astype(int))
    q_solid = q if spread is None else spread[0]
    P, chains, ee_names = arm_points(model, q_solid)  # (n_t, n_points, 3) [m]
    P_pm: list[np.ndarray] = []  # (n_snap, n_points, 3) at mu + alpha sigma, mu - alpha sigma
    if spread is not None:
        mean, std, alpha = spread
        P_pm = [arm_points(model, mean[idx] + sgn * alpha * std[idx])[0] for sgn in (1.0, -1.0)]
    plane, ij = _resolve_plane(plane, P)
    P2 = P[:, :, list(ij)]  # (n_t, n_points, 2) [m]
    P2_pm = [p[:, :, list(ij)] for p in P_pm]
    goal = _goal_configuration(traj, model.nq, q_goal)
    goal2 = (arm_points(model, goal[None, :])[0][0] if goal is not None else P[-1])[:, list(ij)]  # (n_points, 2)
    return _Snapshots(idx, P2, P2_pm, goal2, chains, ee_names, plane, ij, None if spread is None else spread[2])


def _draw_arms(ax: Any, snap: _Snapshots, colours: list[Any]) -> list[Any]:
    """Draw every snapshot's arm (and its mu_q +/- alpha sigma_q arms) in its colour; returns legend handles."""
    idx = snap.idx
    for n, (k, colour) in enumerate(zip(idx, colours)):
        for chain in snap.chains:
            xy = snap.P2[k, chain]
            ax.plot(xy[:, 0], xy[:, 1], color=colour, lw=2.0, marker="o", ms=3.5,
                    solid_capstyle="round", zorder=3 + n / len(idx))
            for p2, ls in zip(snap.P2_pm, ((0, (4, 2)), (0, (1, 1.5)))):
                xy = p2[n, chain]
                ax.plot(xy[:, 0], xy[:, 1], color=colour, lw=1.2, ls=ls, alpha=0.6, marker="o", ms=2.0,
                        zorder=2.5 + n / len(idx))
    what = "arm" if snap.alpha is None else r"mean configuration $\mu_q$"
    handles = [Line2D([], [], color="0.35", lw=2.0, marker="o", ms=3.5, label=f"{what} ({len(idx)} snapshots)")]
    if snap.alpha is not None:
        a = snap.alpha
        handles.append(Line2D([], [], color="0.35", lw=1.2, ls=(0, (4, 2)), alpha=0.6, label=rf"$\mu_q + {a:g}\,\sigma_q$"))
        handles.append(Line2D([], [], color="0.35", lw=1.2, ls=(0, (1, 1.5)), alpha=0.6, label=rf"$\mu_q - {a:g}\,\sigma_q$"))
    return handles


def _draw_end_paths(ax: Any, snap: _Snapshots, nj: int) -> list[Any]:
    """Draw every end frame's path with 'x' at its start and goal; returns legend handles."""
    handles: list[Any] = []
    for l, name in enumerate(snap.ee_names):
        ee = snap.P2[:, nj + l]
        (h,) = ax.plot(ee[:, 0], ee[:, 1], color="C0", lw=1.2, zorder=5,
                       label=f"{name} path" + ("" if snap.alpha is None else r" of $\mu_q$"))
        handles.append(h)
        ends = np.array([ee[0], snap.goal2[nj + l]])
        ax.plot(ends[:, 0], ends[:, 1], ls="none", marker="x", ms=9, mew=2.0, color="C3", zorder=7)
    handles.append(Line2D([], [], ls="none", marker="x", ms=8, mew=2.0, color="C3", label="start, goal"))
    return handles


# --------------------------------------------------------------------------- #
# End-effector path (Fig. 2-4)
# --------------------------------------------------------------------------- #
def _ellipse_polygons(centre: np.ndarray, semi: np.ndarray, n: int = 32) -> np.ndarray:
    """Axis-aligned ellipses, (k, n, 2), from centres (k, 2) and semi-axes (k, 2) [m]."""
    a = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    ring = np.column_stack([np.cos(a), np.sin(a)])  # (n, 2)
    return centre[:, None, :] + semi[:, None, :] * ring[None, :, :]


def has_tip_family(traj: TrajectoryArrays) -> bool:
    """Whether the arrays carry an end-effector family: a positive ``tip_std`` or some ``tip_points``."""
    traj = _arrays(traj)
    std = np.asarray(traj["tip_std"]) if "tip_std" in traj else np.zeros(0)
    n_points = np.asarray(traj["tip_points"]).shape[0] if "tip_points" in traj else 0
    return _any_positive(std) or n_points > 0


def _tip_figure(
    traj: TrajectoryArrays,
    obstacles: Iterable[Mapping[str, Any]],
    half_spaces: Iterable[Mapping[str, Any]],
    plane: Sequence[str] | None,
    target: np.ndarray | None,
    title: str | None,
    n_ellipses: int,
) -> tuple[Figure, tuple[str, str]]:
    """The figure of :func:`plot_tip_path`, not yet saved, and the plane drawn."""
    traj = _arrays(traj)
    t = _array(traj, "t", (None,))  # (n_t,) [s]
    n_t = t.size
    mean = _array(traj, "tip_mean", (n_t, 3))  # (n_t, 3) [m]
    std = _array(traj, "tip_std", (n_t, 3))  # (n_t, 3) [m]
    nominal = _array(traj, "tip_nominal", (n_t, 3)) if "tip_nominal" in traj else None
    points = _array(traj, "tip_points", (None, n_t, 3)) if "tip_points" in traj else np.zeros((0, n_t, 3))
    if np.any(np.nan_to_num(std, nan=0.0) < 0.0):
        raise PlotDataError("trajectory['tip_std'] has negative entries")
    alpha = float(_scalar(traj, "alpha", 1.0))
    frame = str(_scalar(traj, "tip_frame", "end effector"))
    mode = str(_scalar(traj, "mode", ""))
    everything = np.concatenate([mean, mean + alpha * std, mean - alpha * std, points.reshape(-1, 3)]
                                + ([nominal] if nominal is not None else []))
    plane, ij = _resolve_plane(plane, everything)
    ax2 = list(ij)
    m2, s2 = mean[:, ax2], alpha * std[:, ax2]
    lows, highs = m2 - s2, m2 + s2
    outlines, walls, xlim, ylim, span = _scene_view(
        np.concatenate([lows, highs, points[:, :, ax2].reshape(-1, 2)]
                       + ([nominal[:, ax2]] if nominal is not None else [])
                       + ([np.asarray(target, dtype=float)[None, ax2]] if target is not None else [])),
        obstacles, half_spaces, ij,
    )
    fig, ax = _plane_figure(xlim, ylim)
    handles = _draw_scene(ax, outlines, walls, xlim, ylim, span)

    if _any_positive(std[:, ax2]):
        # The band is the union of the per-time ellipses with semi-axes alpha sigma (componentwise std,
        # correlation not shown): an opaque light fill, so overlaps do not darken; a few drawn in outline.
        ell = _ellipse_polygons(m2, s2)
        ax.add_collection(PolyCollection(ell, facecolors=(0.75, 0.85, 0.95), edgecolors="none", zorder=1.5))
        every = np.unique(np.round(np.linspace(0, n_t - 1, max(2, n_ellipses))).astype(int))
        ax.add_collection(PolyCollection(ell[every], facecolors="none", edgecolors=(0.3, 0.5, 0.75, 0.6),
                                         linewidths=0.6, zorder=2.6))
        handles.append(Patch(facecolor=(0.75, 0.85, 0.95), edgecolor=(0.3, 0.5, 0.75, 0.6),
                             label=rf"$\mu \pm {alpha:g}\,\sigma$ (per-time ellipses)"))
    if points.shape[0] > 0:
        ax.add_collection(LineCollection(points[:, :, ax2], colors="C0", linewidths=0.6, alpha=0.45, zorder=3))
        ax.plot(points[:, -1, ax2[0]], points[:, -1, ax2[1]], ls="none", marker="o", ms=2.5, color="C0",
                alpha=0.7, zorder=3.1)
        handles.append(Line2D([], [], color="C0", lw=0.6, alpha=0.6, marker="o", ms=2.5,
                              label=f"collocation points ({points.shape[0]}), end dots"))
    (h,) = ax.plot(m2[:, 0], m2[:, 1], color="C0", lw=2.0, zorder=4, label=r"mean $\mu$")
    handles.append(h)
    if nominal is not None:
        (h,) = ax.plot(nominal[:, ax2[0]], nominal[:, ax2[1]], color="k", lw=1.1, ls=(0, (4, 3)), zorder=4.5,
                       label="nominal robot")
        handles.append(h)
    start = nominal[0, ax2] if nominal is not None else m2[0]
    ax.plot(*start, ls="none", marker="o", ms=8, mfc="white", mec="C3", mew=2.0, zorder=7)
    handles.append(Line2D([], [], ls="none", marker="o", ms=7, mfc="white", mec="C3", mew=2.0, label="start"))
    if target is not None:
        tg = np.asarray(target, dtype=float).reshape(3)[ax2]
        ax.plot(*tg, ls="none", marker="x", ms=10, mew=2.5, color="C3", zorder=7)
        handles.append(Line2D([], [], ls="none", marker="x", ms=9, mew=2.5, color="C3", label="target"))

    _finish_plane(ax, plane, xlim, ylim, handles)
    if title is None:
        title = f"{frame} path, {_plan_kind(mode)} ({plane[0]}-{plane[1]} plane)"
    ax.set_title(title)
    return fig, plane


def plot_tip_path(
    traj: TrajectoryArrays,
    path: str | Path,
    obstacles: Iterable[Mapping[str, Any]] = (),
    half_spaces: Iterable[Mapping[str, Any]] = (),
    plane: Sequence[str] | None = None,
    target: Sequence[float] | np.ndarray | None = None,
    title: str | None = None,
    n_ellipses: int = 16,
) -> tuple[str, str]:
    """The end-effector path in the plane of motion with its spread, as the paper's Fig. 2-4.

    Drawn: the gPC mean path :math:`\\mu_p(t)` (solid); the band
    :math:`\\mu_p \\pm \\alpha \\sigma_p` as the union of axis-aligned ellipses with
    semi-axes :math:`\\alpha\\sigma_{p,x}, \\alpha\\sigma_{p,y}` at every time sample
    (componentwise std: each ellipse's extreme along a plane axis is the
    :math:`\\mu \\pm \\alpha\\sigma` a half-space along that axis constrains, Eq. (46),
    (48)), ``n_ellipses`` of them outlined; the path of every collocation point's
    robot (thin, a dot at its end); the nominal robot's path (dashed); obstacles and
    in-plane walls as in :func:`plot_snapshots`; the start 'o' and the target 'x'.
    A deterministic plan replayed over a distribution has the same arrays: its
    family shows which constraints the robots it was not planned for break.

    Args:
        traj: Trajectory arrays: ``t`` (n_t,) [s], ``tip_mean``, ``tip_std`` (n_t, 3)
            [m]; optional ``tip_nominal`` (n_t, 3), ``tip_points`` (n_cp, n_t, 3) [m],
            ``tip_frame``, ``alpha``, ``mode``.
        path: PNG file to write.
        obstacles: Obstacle mappings (see :func:`obstacle_outline`).
        half_spaces: Half-space mappings (see :func:`plot_snapshots`).
        plane: World axes of the drawing; default: the two along which the paths spread most.
        target: World position (3,) [m] of the end frame at the goal configuration, marked 'x'.
        title: Figure title.
        n_ellipses: Number of band ellipses drawn in outline (evenly spaced in time).

    Returns:
        The plane drawn.

    Raises:
        PlotDataError: A key is missing, an array has the wrong shape, ``tip_std``
            is negative, or a bad plane or obstacle.
    """
    traj = _arrays(traj)
    fig, plane_drawn = _tip_figure(traj, obstacles, half_spaces, plane,
                                   None if target is None else np.asarray(target, dtype=float), title, n_ellipses)
    _save(fig, path)
    return plane_drawn


# --------------------------------------------------------------------------- #
# Pareto front (effort vs terminal variance)
# --------------------------------------------------------------------------- #
def plot_pareto(
    weights: Sequence[float],
    effort: Sequence[float],
    variance: Sequence[float],
    non_dominated: Sequence[bool],
    path: str | Path,
    failed: Sequence[float] = (),
    title: str | None = None,
    variance_label: str = "terminal variance",
) -> Path:
    """The front of a Pareto sweep: effort against terminal variance, one point per weight.

    Non-dominated points are filled and joined in order of effort; dominated ones
    are hollow grey. Every point is labelled with its weight; failed weights are
    listed in a note.

    Args:
        weights: Weight of every solved point.
        effort: Their effort [(N m)^2 s].
        variance: Their terminal variance (unit in ``variance_label``).
        non_dominated: Whether each point is on the front.
        path: PNG file to write.
        failed: Weights whose solve failed.
        title: Figure title.
        variance_label: Label of the variance axis.

    Raises:
        PlotDataError: The sequences differ in length or hold non-finite values.
    """
    w, e, v = (np.asarray(x, dtype=float).reshape(-1) for x in (weights, effort, variance))
    nd = np.asarray(non_dominated, dtype=bool).reshape(-1)
    if not (w.size == e.size == v.size == nd.size):
        raise PlotDataError(f"weights, effort, variance, non_dominated differ in length: {w.size}, {e.size}, {v.size}, {nd.size}")
    for name, a in (("effort", e), ("variance", v), ("weights", w)):
        if not np.all(np.isfinite(a)):
            raise PlotDataError(f"{name} has non-finite values: {a.tolist()}")
    fig = new_figure(6.4, 4.8)
    ax = fig.add_subplot()
    order = np.argsort(e[nd], kind="stable")
    ax.plot(e[nd][order], v[nd][order], color="C0", lw=1.2, marker="o", ms=7, zorder=3,
            label="non-dominated")
    if np.any(~nd):
        ax.plot(e[~nd], v[~nd], ls="none", marker="o", ms=7, mfc="none", mec="0.5", mew=1.5, zorder=3,
                label="dominated")
    # Labels alternate above-right and below-left along the effort axis, so close neighbours do not overlap.
    for n, k in enumerate(np.argsort(e, kind="stable")):
        above = n % 2 == 0
        ax.annotate(f"w = {w[k]:g}", (e[k], v[k]), xytext=(6, 5) if above else (-6, -5), textcoords="offset points",
                    ha="left" if above else "right", va="bottom" if above else "top", fontsize="small")
    if len(failed):
        _corner_note(ax, "failed: w = " + ", ".join(f"{x:g}" for x in failed), "C3")
    ax.set_xlabel(r"effort $\int\, \Sigma_i\, z_i \tau_i^2\,dt$ [(N m)$^2$ s]")
    ax.set_ylabel(variance_label)
    ax.margins(x=0.15, y=0.12)
    ax.grid(True, lw=0.4, alpha=0.5)
    if w.size:
        ax.legend(fontsize="small", loc="best", framealpha=0.85)
    fig.suptitle(title or "Pareto front: effort vs terminal variance")
    return _save(fig, path)


# --------------------------------------------------------------------------- #
# All figures
# --------------------------------------------------------------------------- #
def _goal_configuration(traj: Mapping[str, Any], nq: int, q_goal: Any = None) -> np.ndarray | None:
    """The goal configuration (nq,): ``q_goal``, else ``traj['q_goal']``, else the plan's end.

    The plan's end is where a hard terminal condition puts it: the nominal robot's
    ``q[-1]`` for a deterministic plan, the family's mean ``q_mean[-1]`` for an
    uncertain one (``E[q(t_f)] = q_f``). None when none of these is given.
    """
    if q_goal is None and "q_goal" in traj:
        q_goal = traj["q_goal"]
    if q_goal is None:
        key = "q" if str(_scalar(traj, "mode", "")) == "deterministic" or "q_mean" not in traj else "q_mean"
        if key not in traj:
            return None
        q_goal = np.asarray(traj[key], dtype=float)[-1]
    q_goal = np.asarray(q_goal, dtype=float).reshape(-1)
    if q_goal.size != nq:
        raise PlotDataError(f"goal configuration has {q_goal.size} values, expected nq = {nq}")
    return q_goal


def _goal_tip(model: pin.Model, traj: Mapping[str, Any], q_goal: Any = None) -> np.ndarray | None:
    """World position (3,) [m] of frame ``tip_frame`` at the goal configuration (:func:`_goal_configuration`)."""
    frame = str(_scalar(traj, "tip_frame", ""))
    q = _goal_configuration(traj, model.nq, q_goal)
    if q is None or not frame:
        return None
    try:
        fid = resolve_frame(model, frame)  # the frame the run chose for the name (chaosplan.robot's rule)
    except ChaosplanError:
        return None
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    return data.oMf[fid].translation.copy()


def write_plots(
    out_dir: str | Path,
    traj: TrajectoryArrays,
    model: pin.Model,
    obstacles: Iterable[Mapping[str, Any]] = (),
    half_spaces: Iterable[Mapping[str, Any]] = (),
    title: str | None = None,
    q_goal: Sequence[float] | np.ndarray | None = None,
) -> list[Path]:
    """Write ``torques.png``, ``joints.png``, ``snapshots.png`` and, for a family, ``tip_path.png``.

    ``tip_path.png`` (:func:`plot_tip_path`) is written when the arrays carry an
    end-effector family (:func:`has_tip_family`: forward and hybrid plans, and
    deterministic ones replayed over a distribution).

    Args:
        out_dir: Output directory (created if missing).
        traj: Trajectory arrays (a dict or an ``np.load``-ed npz), see :func:`plot_torques`.
        model: The robot the plan is for.
        obstacles: Obstacle mappings (see :func:`obstacle_outline`).
        half_spaces: Half-space mappings (see :func:`plot_snapshots`).
        title: Prefix of the figures' titles, e.g. the scenario's name.
        q_goal: Goal configuration (nq,) [rad | m] marked in the snapshots and the tip
            path; default ``traj['q_goal']``, else the plan's end (``q[-1]`` for a
            deterministic plan, ``q_mean[-1]`` for an uncertain one: where the hard
            terminal conditions put it).

    Returns:
        The paths written, in that order.
    """
    traj = _arrays(traj)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = [out / "torques.png", out / "joints.png", out / "snapshots.png"]
    obstacles, half_spaces = list(obstacles), list(half_spaces)

    def titled(what: str) -> str | None:
        return f"{title}: {what}" if title else None

    plot_torques(traj, paths[0], title=titled("input torques"))
    plot_joints(traj, paths[1], title=titled("joint trajectories"), model=model)
    plot_snapshots(model, traj, paths[2], obstacles=obstacles, half_spaces=half_spaces,
                   title=titled("configuration time history"), q_goal=q_goal)
    if has_tip_family(traj):
        paths.append(out / "tip_path.png")
        target = _goal_tip(model, traj, q_goal)
        plot_tip_path(traj, paths[3], obstacles=obstacles, half_spaces=half_spaces, target=target,
                      title=titled(f"{_scalar(traj, 'tip_frame', 'end-effector')} path"))
    return paths
