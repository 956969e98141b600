"""Figures of a plan: torques, joint trajectories and arm snapshots (PNG).

This module sits at the edge of the package: it reads the evaluated trajectory
arrays (the ``trajectories.npz`` contract, see :mod:`chaosplan.evaluation`) and a
``pin.Model``, and writes PNG files. Nothing in the core imports it.

The figures follow the paper's Sec. 5.2:

* :func:`plot_torques` -- Fig. 5-6: every joint's input torque, the gPC mean
  :math:`\\mu_{\\tau_i}` with the band :math:`\\mu_{\\tau_i} \\pm \\alpha \\sigma_{\\tau_i}`
  (Eq. (54)), the torque of every collocation point's robot, the nominal robot's
  torque and the actuation limits :math:`\\{\\underline{\\tau}, \\overline{\\tau}\\}`;
* :func:`plot_joints` -- :math:`q(t)` and :math:`\\dot q(t)`, with
  :math:`\\mu \\pm \\alpha \\sigma` bands where the states are uncertain (Fig. 11, 14);
* :func:`plot_snapshots` -- Fig. 2 and 7: the arm at evenly spaced times,
  progressively darkening from light grey to black, with the end-effector path,
  the start and goal marked 'x', the obstacles and the walls (half-spaces)
  projected onto a plane.

Rendering uses :class:`matplotlib.figure.Figure` with the Agg canvas directly, not
``pyplot``: no backend is switched, no global figure registry is touched, and a
figure is garbage once the function returns (there is nothing to close).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import numpy as np
import pinocchio as pin
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.cm import ScalarMappable
from matplotlib.collections import LineCollection
from matplotlib.colors import LinearSegmentedColormap, Normalize
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, Patch, Polygon

from chaosplan.errors import ChaosplanError

__all__ = [
    "PlotDataError",
    "plot_torques",
    "plot_joints",
    "plot_snapshots",
    "write_plots",
    "arm_points",
    "default_plane",
    "obstacle_outline",
]

#: Resolution of the written PNGs [dots per inch].
DPI = 120
_AXES = ("x", "y", "z")
# Grey level of the first and last snapshot (1 = white, 0 = black), as in Fig. 2 / 7.
_GREY_START, _GREY_END = 0.78, 0.0
_N_CIRCLE = 48  # points per circle when outlining cylinders and capsules


class PlotDataError(ChaosplanError, ValueError):
    """The trajectory arrays handed to a plot are missing a key or have a wrong shape."""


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
def _new_figure(width: float, height: float) -> Figure:
    fig = Figure(figsize=(width, height), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _save(fig: Figure, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=DPI, format="png")
    fig.clear()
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


# --------------------------------------------------------------------------- #
# Torques (Fig. 5-6)
# --------------------------------------------------------------------------- #
def plot_torques(traj: Mapping[str, Any], path: str | Path, title: str | None = None) -> None:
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
            ``joint_names`` (nv,); optional ``alpha`` (default 1) and ``mode``.
        path: PNG file to write (parent directories are created).
        title: Figure title; by default names the mode and :math:`\\alpha`.

    Raises:
        PlotDataError: A key is missing or an array has the wrong shape.
    """
    t, names = _time_and_names(traj)
    n_t, nv = t.size, len(names)
    mean = _array(traj, "tau_mean", (n_t, nv))  # (n_t, nv) [N m]
    std = _array(traj, "tau_std", (n_t, nv))  # (n_t, nv) [N m]
    nominal = _array(traj, "tau_nominal", (n_t, nv))  # (n_t, nv) [N m]
    points = _array(traj, "tau_points", (None, n_t, nv))  # (n_cp, n_t, nv) [N m]
    lower = _array(traj, "tau_lower", (nv,))  # (nv,) [N m]
    upper = _array(traj, "tau_upper", (nv,))  # (nv,) [N m]
    alpha = float(_scalar(traj, "alpha", 1.0))
    mode = str(_scalar(traj, "mode", ""))
    uncertain = _any_positive(std)
    family = uncertain or points.shape[0] > 0

    rows, cols = _grid(nv)
    fig = _new_figure(6.4 if cols == 1 else 10.0, 0.6 + 2.2 * rows)
    axes = _subplots(fig, nv, rows, cols)
    legend: dict[str, Any] = {}  # label -> handle, over all joints
    for i, ax in enumerate(axes):
        handles: list[Any] = []
        if points.shape[0] > 0:
            segs = np.stack([np.column_stack([t, points[j, :, i]]) for j in range(points.shape[0])])
            ax.add_collection(LineCollection(segs, colors="C0", linewidths=0.6, alpha=0.35, zorder=1))
            handles.append(Line2D([], [], color="C0", lw=0.6, alpha=0.5, label=f"collocation points ({points.shape[0]})"))
        if uncertain:
            ax.fill_between(t, mean[:, i] - alpha * std[:, i], mean[:, i] + alpha * std[:, i],
                            color="C0", alpha=0.25, lw=0, zorder=2)
            handles.append(Patch(color="C0", alpha=0.25, label=rf"$\mu \pm {alpha:g}\,\sigma$"))
        (h,) = ax.plot(t, mean[:, i], color="C0", lw=1.6, zorder=3,
                       label=r"mean $\mu_\tau$" if uncertain else r"$\tau$ (nominal robot)")
        handles.append(h)
        # With a family of robots the nominal one is always shown (for a torque affine in
        # the uncertain parameters it lies on the mean); alone, only where it differs.
        if family or not np.allclose(nominal[:, i], mean[:, i], rtol=1e-9, atol=1e-9):
            (h,) = ax.plot(t, nominal[:, i], color="k", lw=1.1, ls=(0, (4, 3)), zorder=4, label="nominal robot")
            handles.append(h)
        # A limit far from the torques would squash them into a flat line: it is drawn
        # only when it lies within 60 % of the torques' range, else named in a note.
        shown = [mean[:, i] - alpha * std[:, i], mean[:, i] + alpha * std[:, i], nominal[:, i], points[:, :, i].ravel()]
        lo, hi = min(float(np.min(a)) for a in shown if a.size), max(float(np.max(a)) for a in shown if a.size)
        reach = 0.6 * (hi - lo)
        bound_drawn, off_scale = False, []
        for which, b in (("lower", lower[i]), ("upper", upper[i])):
            if not np.isfinite(b):
                continue
            if lo - reach <= b <= hi + reach:
                ax.axhline(b, color="C3", lw=1.0, ls=":", zorder=0)
                bound_drawn = True
            else:
                off_scale.append(f"{which} {b:g}")
        if bound_drawn:
            handles.append(Line2D([], [], color="C3", lw=1.0, ls=":", label="torque limits"))
        if off_scale:
            ax.set_title("limits off scale: " + ", ".join(off_scale) + " N m", loc="right",
                         fontsize="x-small", color="C3", pad=2.0)
        ax.set_xlim(t[0], t[-1])
        ax.autoscale_view(scalex=False)  # LineCollection does not autoscale by itself
        ax.margins(y=0.08)
        ax.set_ylabel(rf"{names[i]}" "\n" r"$\tau$ [N m]", fontsize="medium" if nv <= 3 else "small")
        ax.grid(True, lw=0.4, alpha=0.5)
        for h in handles:
            legend.setdefault(h.get_label(), h)
    axes[0].legend(handles=list(legend.values()), fontsize="small", loc="best", framealpha=0.85)
    for ax in axes[-cols:]:
        ax.set_xlabel("t [s]")
        ax.xaxis.set_tick_params(labelbottom=True)
    if title is None:
        kind = f"{mode} plan" if mode else "plan"
        title = f"Input torques, {kind}" + (rf" ($\alpha$ = {alpha:g})" if uncertain else "")
    fig.suptitle(title)
    _save(fig, path)


# --------------------------------------------------------------------------- #
# Joint trajectories
# --------------------------------------------------------------------------- #
def plot_joints(
    traj: Mapping[str, Any],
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
    t, names = _time_and_names(traj)
    n_t, nv = t.size, len(names)
    alpha = float(_scalar(traj, "alpha", 1.0))
    units = _units(model, nv)
    fig = _new_figure(10.0, 0.6 + (1.9 if nv <= 3 else 1.5) * nv)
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
        else:
            raise PlotDataError(f"obstacle {name!r}: unknown shape {shape!r}; known: box, sphere, cylinder, capsule")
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
# Snapshots (Fig. 2, 7)
# --------------------------------------------------------------------------- #
def plot_snapshots(
    model: pin.Model,
    traj: Mapping[str, Any],
    path: str | Path,
    obstacles: Iterable[Mapping[str, Any]] = (),
    half_spaces: Iterable[Mapping[str, Any]] = (),
    n_snapshots: int = 12,
    plane: Sequence[str] | None = None,
    title: str | None = None,
) -> tuple[str, str]:
    """Draw the arm at evenly spaced times, light grey to black, as the paper's Fig. 2 / 7.

    Each snapshot is a polyline base -> joint origins -> end frame per kinematic
    chain (see :func:`arm_points`), projected onto ``plane``. The end frame's path
    over all samples is drawn as a line with 'x' at its start and goal. Obstacles
    are drawn as their projections (:func:`obstacle_outline`); a half-space
    :math:`n \\cdot p \\ge o` whose normal lies in the plane is drawn as the line
    :math:`n \\cdot p = o`, hatched on the forbidden side; others are skipped.

    Args:
        model: The robot; not modified.
        traj: Trajectory arrays with ``t`` (n_t,) [s] and ``q`` (n_t, nq).
        path: PNG file to write.
        obstacles: Obstacle mappings as in the configuration (or ``Obstacle`` objects).
        half_spaces: Mappings ``{"frames": [...], "normal": [nx, ny, nz], "offset": o}``.
        n_snapshots: Number of configurations drawn (at most n_t), first and last included.
        plane: World axes of the drawing, e.g. ``("x", "z")``; by default the two
            axes with the largest spread of the drawing points over the motion
            (:func:`default_plane`).
        title: Figure title.

    Returns:
        The plane drawn, e.g. ``("x", "y")``.

    Raises:
        PlotDataError: Missing key, wrong shape, bad plane or obstacle.
    """
    t = _array(traj, "t", (None,))  # (n_t,) [s]
    q = _array(traj, "q", (t.size, None))  # (n_t, nq)
    P, chains, ee_names = arm_points(model, q)  # (n_t, n_points, 3) [m]
    ij = _plane_axes(plane)
    if ij is None:
        plane = default_plane(P)
        ij = _plane_axes(plane)
    assert ij is not None
    plane = (_AXES[ij[0]], _AXES[ij[1]])
    P2 = P[:, :, list(ij)]  # (n_t, n_points, 2) [m]

    n_snap = max(1, min(int(n_snapshots), t.size))
    idx = np.unique(np.round(np.linspace(0, t.size - 1, n_snap)).astype(int))
    cmap = LinearSegmentedColormap.from_list("snapshots", [(_GREY_START,) * 3, (_GREY_END,) * 3])
    norm = Normalize(vmin=float(t[0]), vmax=float(t[-1]) if t[-1] > t[0] else float(t[0]) + 1.0)

    # View limits: arm and obstacles, padded; then walls near the arm.
    outlines = [(_obstacle_dict(o), *obstacle_outline(o, ij)) for o in obstacles]
    pts = [P2.reshape(-1, 2)]
    for _, kind, geo, r in outlines:
        pts.append(geo[None, :] + np.array([[-r, -r], [r, r]]) if kind == "circle" else geo)
    allp = np.vstack(pts)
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
    xlim, ylim = (float(lo[0]), float(hi[0])), (float(lo[1]), float(hi[1]))

    ratio = float(np.clip((ylim[1] - ylim[0]) / (xlim[1] - xlim[0]), 0.35, 1.6))
    fig = _new_figure(6.4, 0.9 + 5.0 * ratio)
    ax = fig.add_subplot()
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
        style = dict(facecolor=(0.85, 0.3, 0.25, 0.35), edgecolor=(0.6, 0.1, 0.1), lw=1.2, zorder=2)
        patch = Circle(tuple(geo), r, **style) if kind == "circle" else Polygon(geo, closed=True, **style)
        ax.add_patch(patch)
        centre = geo if kind == "circle" else geo.mean(axis=0)
        ax.annotate(str(d.get("name", "")), centre, ha="center", va="center", fontsize="small",
                    color=(0.45, 0.05, 0.05), zorder=6)
    if outlines:
        handles.append(Patch(facecolor=(0.85, 0.3, 0.25, 0.35), edgecolor=(0.6, 0.1, 0.1), label="obstacle"))

    for n, k in enumerate(idx):
        colour = cmap(norm(t[k]))
        for chain in chains:
            xy = P2[k, chain]
            ax.plot(xy[:, 0], xy[:, 1], color=colour, lw=2.0, marker="o", ms=3.5,
                    solid_capstyle="round", zorder=3 + n / len(idx))
    handles.append(Line2D([], [], color="0.35", lw=2.0, marker="o", ms=3.5, label=f"arm ({len(idx)} snapshots)"))

    nj = model.njoints
    for l, name in enumerate(ee_names):
        ee = P2[:, nj + l]
        (h,) = ax.plot(ee[:, 0], ee[:, 1], color="C0", lw=1.2, zorder=5, label=f"{name} path")
        handles.append(h)
        ax.plot(ee[[0, -1], 0], ee[[0, -1], 1], ls="none", marker="x", ms=9, mew=2.0, color="C3", zorder=7)
    handles.append(Line2D([], [], ls="none", marker="x", ms=8, mew=2.0, color="C3", label="start, goal"))

    ax.set_xlim(*xlim)
    ax.set_ylim(*ylim)
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel(f"{plane[0]} [m]")
    ax.set_ylabel(f"{plane[1]} [m]")
    ax.grid(True, lw=0.4, alpha=0.4)
    ax.legend(handles=handles, fontsize="small", loc="best", framealpha=0.85)
    fig.colorbar(ScalarMappable(norm=norm, cmap=cmap), ax=ax, label="t [s]", shrink=0.8, aspect=30)
    ax.set_title(title or f"Configuration time history ({plane[0]}-{plane[1]} plane)")
    _save(fig, path)
    return plane


# --------------------------------------------------------------------------- #
# All figures
# --------------------------------------------------------------------------- #
def write_plots(
    out_dir: str | Path,
    traj: Mapping[str, Any],
    model: pin.Model,
    obstacles: Iterable[Mapping[str, Any]] = (),
    half_spaces: Iterable[Mapping[str, Any]] = (),
    title: str | None = None,
) -> list[Path]:
    """Write ``torques.png``, ``joints.png`` and ``snapshots.png`` into ``out_dir``.

    Args:
        out_dir: Output directory (created if missing).
        traj: Trajectory arrays (a dict or an ``np.load``-ed npz), see :func:`plot_torques`.
        model: The robot the plan is for.
        obstacles: Obstacle mappings (see :func:`obstacle_outline`).
        half_spaces: Half-space mappings (see :func:`plot_snapshots`).
        title: Prefix of the figures' titles, e.g. the scenario's name.

    Returns:
        The three paths written, in that order.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = [out / "torques.png", out / "joints.png", out / "snapshots.png"]

    def titled(what: str) -> str | None:
        return f"{title}: {what}" if title else None

    plot_torques(traj, paths[0], title=titled("input torques"))
    plot_joints(traj, paths[1], title=titled("joint trajectories"), model=model)
    plot_snapshots(model, traj, paths[2], obstacles=list(obstacles), half_spaces=list(half_spaces),
                   title=titled("configuration time history"))
    return paths
