"""Tests of chaosplan.plots: the figures are written, readable, not blank.

The trajectories are synthetic (a minimum-jerk motion, torques from ``pin.rnea``
on copies of the model with different tip payloads); the plotting module is only
asked to draw them. The drawing plane is checked against the robot's geometry:
the planar arm moves in x-y, whatever the plotting code computes.
"""

from __future__ import annotations

import importlib.metadata
from pathlib import Path

import matplotlib.image
import numpy as np
import pinocchio as pin
import pytest
from matplotlib.collections import LineCollection, PolyCollection
from matplotlib.figure import Figure

from chaosplan.plots import (
    PlotDataError,
    _tip_figure,
    arm_points,
    default_plane,
    has_tip_family,
    obstacle_outline,
    plot_snapshots,
    plot_tip_path,
    plot_torques,
    write_plots,
)

ROBOTS = Path(__file__).resolve().parents[1] / "robots"
OBSTACLES = [
    {"name": "post", "shape": "box", "size": [0.2, 0.2, 0.4], "position": [1.6, 0.0, 0.0], "rpy": [0.0, 0.0, 0.0]},
    {"name": "ball", "shape": "sphere", "radius": 0.15, "position": [0.3, 1.5, 0.0]},
    {"name": "pipe", "shape": "cylinder", "radius": 0.1, "length": 0.6, "position": [0.8, -1.4, 0.0],
     "rpy": [np.pi / 2, 0.0, 0.3]},
    {"name": "pill", "shape": "capsule", "radius": 0.08, "length": 0.3, "position": [1.5, 1.0, 0.0]},
]
WALL = [{"frames": ["joint2", "tip"], "normal": [1.0, 0.0, 0.0], "offset": 0.0}]


# --------------------------------------------------------------------------- #
# Synthetic trajectories
# --------------------------------------------------------------------------- #
def _min_jerk(q0: np.ndarray, qf: np.ndarray, t: np.ndarray, bump: np.ndarray) -> tuple[np.ndarray, ...]:
    """q, qdot, qddot of q0 + (qf - q0) s(t/T) + bump sin(pi t/T)^2, analytically differentiated."""
    T = t[-1]
    u = t / T
    s = 10 * u**3 - 15 * u**4 + 6 * u**5
    ds = (30 * u**2 - 60 * u**3 + 30 * u**4) / T
    dds = (60 * u - 180 * u**2 + 120 * u**3) / T**2
    b = np.sin(np.pi * u) ** 2
    db = np.pi / T * np.sin(2 * np.pi * u)
    ddb = 2 * (np.pi / T) ** 2 * np.cos(2 * np.pi * u)
    dq = qf - q0
    q = q0 + np.outer(s, dq) + np.outer(b, bump)
    v = np.outer(ds, dq) + np.outer(db, bump)
    a = np.outer(dds, dq) + np.outer(ddb, bump)
    return q, v, a


def _rnea(model: pin.Model, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
    data = model.createData()
    return np.stack([pin.rnea(model, data, q[k], v[k], a[k]).copy() for k in range(len(q))])


def _with_payload(model: pin.Model, mass: float) -> pin.Model:
    """A copy of the model with a point mass [kg] at its last frame."""
    m = model.copy()
    f = m.frames[len(m.frames) - 1]
    m.inertias[f.parentJoint] = m.inertias[f.parentJoint] + pin.Inertia(
        mass, f.placement.translation, np.zeros((3, 3))
    )
    return m


def _traj(model: pin.Model, q0: np.ndarray, qf: np.ndarray, bump: np.ndarray, uncertain: bool,
          t_f: float = 1.2, n_t: int = 121) -> dict[str, np.ndarray]:
    t = np.linspace(0.0, t_f, n_t)
    q, v, a = _min_jerk(q0, qf, t, bump)
    tau_nominal = _rnea(_with_payload(model, 1.0), q, v, a)
    nv = model.nv
    if uncertain:
        masses = 1.0 + 0.5 * np.sqrt(3.0) * np.linspace(-1.0, 1.0, 5)  # spans U(mean 1, std 0.5)
        tau_points = np.stack([_rnea(_with_payload(model, m), q, v, a) for m in masses])
        tau_mean, tau_std = tau_points.mean(axis=0), tau_points.std(axis=0)
    else:
        tau_points = np.zeros((0, n_t, nv))
        tau_mean, tau_std = tau_nominal, np.zeros_like(tau_nominal)
    zeros = np.zeros_like(q)
    return {
        "t": t, "q": q, "qdot": v, "qddot": a,
        "q_mean": q, "q_std": zeros, "qdot_mean": v, "qdot_std": zeros,
        "tau_nominal": tau_nominal, "tau_mean": tau_mean, "tau_std": tau_std, "tau_points": tau_points,
        "alpha": np.float64(1.0),
        "tau_lower": np.full(nv, -10.0), "tau_upper": np.full(nv, 10.0),
        "joint_names": np.array(list(model.names)[1:], dtype=str),
        "mode": np.array("uncertain" if uncertain else "deterministic"),
    }


@pytest.fixture(scope="module")
def arm() -> pin.Model:
    return pin.buildModelFromUrdf(str(ROBOTS / "planar_2link.urdf"))


@pytest.fixture(scope="module")
def ur5() -> pin.Model:
    urdf = importlib.metadata.distribution("example-robot-data").locate_file(
        "cmeel.prefix/share/example-robot-data/robots/ur_description/urdf/ur5_robot.urdf"
    )
    return pin.buildModelFromUrdf(str(urdf))


def _arm_traj(arm: pin.Model, uncertain: bool = True) -> dict[str, np.ndarray]:
    q0, qf = np.array([np.pi / 6, np.pi / 6]), np.array([-np.pi / 6, -np.pi / 6])
    return _traj(arm, q0, qf, bump=np.array([0.0, 1.0]), uncertain=uncertain)


def _assert_png(path: Path) -> None:
    assert path.is_file() and path.stat().st_size > 0
    with path.open("rb") as f:
        assert f.read(8) == b"\x89PNG\r\n\x1a\n"
    img = matplotlib.image.imread(path)
    assert img.ndim == 3 and img.shape[0] > 100 and img.shape[1] > 100
    assert float(np.var(img[..., :3])) > 0.0


# --------------------------------------------------------------------------- #
# Tests
# --------------------------------------------------------------------------- #
def test_write_plots_planar_arm(arm: pin.Model, tmp_path: Path) -> None:
    paths = write_plots(tmp_path / "figs", _arm_traj(arm), arm, OBSTACLES, WALL, "pick and place")
    assert [p.name for p in paths] == ["torques.png", "joints.png", "snapshots.png"]
    for p in paths:
        _assert_png(p)
        assert p.stat().st_size < 400_000  # small enough to keep next to a result


def test_write_plots_deterministic_from_npz(arm: pin.Model, tmp_path: Path) -> None:
    """The arrays as evaluation writes them: an npz, no collocation points, zero std."""
    np.savez(tmp_path / "trajectories.npz", **_arm_traj(arm, uncertain=False))
    with np.load(tmp_path / "trajectories.npz") as traj:
        for p in write_plots(tmp_path, traj, arm, OBSTACLES[:1], WALL, None):
            _assert_png(p)


def test_planar_arm_is_drawn_in_xy(arm: pin.Model, tmp_path: Path) -> None:
    traj = _arm_traj(arm)
    assert plot_snapshots(arm, traj, tmp_path / "s.png", OBSTACLES, WALL) == ("x", "y")
    # An explicit plane is honoured (here: looking at the arm edge-on).
    assert plot_snapshots(arm, traj, tmp_path / "xz.png", plane=("x", "z")) == ("x", "z")
    _assert_png(tmp_path / "xz.png")
    with pytest.raises(PlotDataError, match="plane"):
        plot_snapshots(arm, traj, tmp_path / "bad.png", plane=("x", "x"))


def test_arm_points_match_closed_form(arm: pin.Model) -> None:
    """Base, elbow and tip of the planar arm: (0,0), (cos q1, sin q1), + (cos(q1+q2), sin(q1+q2))."""
    q = np.array([[0.3, -1.1], [np.pi / 6, np.pi / 6]])
    P, chains, ee = arm_points(arm, q)
    assert ee == ["tip"]
    assert len(chains) == 1
    xy = P[:, chains[0], :]  # (n_t, 4, 3): world, joint1, joint2, tip
    q1, q12 = q[:, 0], q.sum(axis=1)
    elbow = np.column_stack([np.cos(q1), np.sin(q1), 0 * q1])
    tip = elbow + np.column_stack([np.cos(q12), np.sin(q12), 0 * q1])
    np.testing.assert_allclose(xy[:, 0], 0.0, atol=1e-12)
    np.testing.assert_allclose(xy[:, 1], 0.0, atol=1e-12)
    np.testing.assert_allclose(xy[:, 2], elbow, atol=1e-12)
    np.testing.assert_allclose(xy[:, 3], tip, atol=1e-12)


def test_default_plane() -> None:
    rng = np.random.default_rng(0)
    p = rng.normal(size=(50, 3)) * np.array([0.01, 2.0, 1.0])
    assert default_plane(p) == ("y", "z")
    p = rng.normal(size=(50, 3)) * np.array([3.0, 0.0, 1.0])
    assert default_plane(p) == ("x", "z")


def test_obstacle_outlines() -> None:
    xy = (0, 1)
    kind, geo, r = obstacle_outline(OBSTACLES[0], xy)
    assert kind == "polygon"
    np.testing.assert_allclose(np.sort(geo[:, 0]), [1.5, 1.5, 1.7, 1.7])
    np.testing.assert_allclose(np.sort(geo[:, 1]), [-0.1, -0.1, 0.1, 0.1])
    # A box yawed by 45 deg projects onto a square with its corners at half the diagonal.
    box45 = {"shape": "box", "size": [1.0, 1.0, 1.0], "position": [0, 0, 0], "rpy": [0, 0, np.pi / 4]}
    _, geo, _ = obstacle_outline(box45, xy)
    np.testing.assert_allclose(np.max(np.abs(geo), axis=0), [np.sqrt(0.5)] * 2, atol=1e-12)
    kind, centre, r = obstacle_outline(OBSTACLES[1], xy)
    assert kind == "circle" and r == 0.15
    np.testing.assert_allclose(centre, [0.3, 1.5])
    # Upright cylinder seen from above: a disc; from the side (x-z): a radius x length rectangle.
    cyl = {"shape": "cylinder", "radius": 0.1, "length": 0.6, "position": [0, 0, 0]}
    _, geo, _ = obstacle_outline(cyl, xy)
    np.testing.assert_allclose(np.linalg.norm(geo, axis=1), 0.1, atol=1e-12)
    _, geo, _ = obstacle_outline(cyl, (0, 2))
    np.testing.assert_allclose(np.ptp(geo, axis=0), [0.2, 0.6], atol=1e-12)
    # Capsule from the side: length + 2 radius tall.
    _, geo, _ = obstacle_outline({**cyl, "shape": "capsule"}, (0, 2))
    np.testing.assert_allclose(np.ptp(geo, axis=0), [0.2, 0.8], atol=1e-3)
    with pytest.raises(PlotDataError, match="unknown shape"):
        obstacle_outline({"name": "x", "shape": "cone", "position": [0, 0, 0]}, xy)


def test_missing_key_lists_the_keys(arm: pin.Model, tmp_path: Path) -> None:
    traj = _arm_traj(arm)
    del traj["tau_std"]
    with pytest.raises(PlotDataError, match="tau_std.*it has: .*tau_mean"):
        plot_torques(traj, tmp_path / "t.png")


def _figure_record(fig: Figure) -> dict[str, object]:
    """What a saved figure shows, read before ``_save`` clears it: size, and per visible axes its
    y label, titles, lines (label, x, y) and line collections' segments."""
    axes = []
    for ax in fig.axes:
        if not ax.get_visible() or ax.get_label() == "<colorbar>":
            continue
        axes.append({
            "ylabel": ax.get_ylabel(),
            "title": ax.get_title(loc="right"),
            "lines": [(ln.get_label(), np.asarray(ln.get_xdata(), dtype=float), np.asarray(ln.get_ydata(), dtype=float))
                      for ln in ax.lines],
            "segments": [np.asarray(seg) for c in ax.collections if isinstance(c, LineCollection) for seg in c.get_segments()],
            "fills": [p.vertices.copy() for c in ax.collections
                      if isinstance(c, PolyCollection) and not isinstance(c, LineCollection) for p in c.get_paths()],
        })
    return {"size": tuple(fig.get_size_inches()), "axes": axes}


def _line(ax: dict, label: str) -> tuple[np.ndarray, np.ndarray]:
    found = [(x, y) for name, x, y in ax["lines"] if name == label]
    assert len(found) == 1, (label, [name for name, _, _ in ax["lines"]])
    return found[0]


def test_ur5_figures_show_its_joints_and_the_given_arrays(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """erd:ur5 (6 joints): a panel per joint named after it, drawing exactly the arrays given; PNGs of the figure's size.

    torques.png: 3 x 2 panels (two columns beyond 3 joints), each with the mean, the nominal
    robot, every collocation point and the mu +/- alpha sigma band of its joint; joints.png:
    q and qdot per joint; snapshots.png: the tool0 path of mu_q, computed here by Pinocchio.
    """
    from chaosplan import plots
    from chaosplan.plots import DPI
    from chaosplan.robot import load_robot

    robot = load_robot("erd:ur5")
    model, names = robot.model, robot.joint_names
    assert names == ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint", "wrist_2_joint",
                     "wrist_3_joint"]
    rng = np.random.default_rng(3)
    q0 = rng.uniform(-1.0, 1.0, 6)
    traj = _traj(model, q0, q0 + rng.uniform(-0.8, 0.8, 6), bump=rng.uniform(-0.3, 0.3, 6), uncertain=True,
                 t_f=2.0, n_t=61)
    traj["joint_names"] = np.array(names)
    traj["tau_lower"] = -np.asarray(model.effortLimit)
    traj["tau_upper"] = np.full(6, np.inf)  # an unbounded side is simply not drawn
    traj["alpha"] = np.float64(2.0)
    # Uncertain states, as a forward-dynamics plan has them: drawn as bands.
    traj["q_std"] = 0.02 * np.sin(np.pi * traj["t"] / traj["t"][-1])[:, None] * np.ones(6)
    traj["qdot_std"] = 0.05 * np.abs(traj["qdot"])
    traj["q_mean"] = traj["q"] + traj["q_std"]
    t, alpha = traj["t"], 2.0

    figures: dict[str, dict[str, object]] = {}
    original = plots._save

    def record(fig: Figure, path: str | Path) -> Path:
        figures[Path(path).name] = _figure_record(fig)
        return original(fig, path)

    monkeypatch.setattr(plots, "_save", record)
    walls = [{"frames": ["tool0"], "normal": [0.0, 0.0, 1.0], "offset": -1.0}]
    paths = write_plots(tmp_path, traj, model, half_spaces=walls, title="UR5")
    assert [p.name for p in paths] == ["torques.png", "joints.png", "snapshots.png"]  # no tip arrays: no tip_path.png

    torques = figures["torques.png"]
    assert torques["size"] == (10.0, 0.6 + 2.2 * 3)
    assert len(torques["axes"]) == 6
    for i, ax in enumerate(torques["axes"]):
        assert ax["ylabel"].split("\n")[0] == names[i]
        for label, key in ((r"mean $\mu_\tau$", "tau_mean"), ("nominal robot", "tau_nominal")):
            x, y = _line(ax, label)
            np.testing.assert_array_equal(x, t)
            np.testing.assert_array_equal(y, traj[key][:, i])
        segments = np.stack(ax["segments"])  # (n_cp, n_t, 2): every collocation point's torque of this joint
        np.testing.assert_array_equal(segments[:, :, 1], traj["tau_points"][:, :, i])
        (band,) = ax["fills"]
        upper = traj["tau_mean"][:, i] + alpha * traj["tau_std"][:, i]
        lower = traj["tau_mean"][:, i] - alpha * traj["tau_std"][:, i]
        np.testing.assert_allclose([band[:, 1].min(), band[:, 1].max()], [lower.min(), upper.max()], rtol=1e-12)
        # the finite lower limit is either drawn or named as off scale
        limit = traj["tau_lower"][i]
        drawn = any(np.all(y == limit) for _, _, y in ax["lines"])
        assert drawn != (f"lower {limit:g}" in ax["title"]), (names[i], ax["title"])

    joints = figures["joints.png"]
    assert joints["size"] == (10.0, 0.6 + 1.5 * 6)
    assert len(joints["axes"]) == 12  # rows: joints; columns: q, qdot
    for i in range(6):
        for col, (key, unit) in enumerate((("q", "[rad]"), ("qdot", "[rad/s]"))):
            ax = joints["axes"][2 * i + col]
            assert ax["ylabel"].split("\n")[0] == names[i] and ax["ylabel"].endswith(unit)
            np.testing.assert_array_equal(_line(ax, "plan")[1], traj[key][:, i])
            np.testing.assert_array_equal(_line(ax, r"mean $\mu$")[1], traj[f"{key}_mean"][:, i])

    # snapshots.png: the tool0 path of mu_q in the plane drawn, against Pinocchio's forward kinematics
    data = model.createData()
    fid = model.getFrameId("tool0")
    tool0 = []
    for qk in traj["q_mean"]:
        pin.framesForwardKinematics(model, data, qk)
        tool0.append(data.oMf[fid].translation.copy())
    (snap,) = figures["snapshots.png"]["axes"]
    x, y = _line(snap, r"tool0 path of $\mu_q$")
    xyz = np.array(tool0)
    matches = [(a, b) for a in range(3) for b in range(3)
               if a != b and np.allclose(x, xyz[:, a], atol=1e-12) and np.allclose(y, xyz[:, b], atol=1e-12)]
    assert len(matches) == 1

    for p in paths:  # non-empty PNGs of exactly the figure's size at DPI
        _assert_png(p)
        img = matplotlib.image.imread(p)
        w, h = figures[p.name]["size"]
        assert abs(img.shape[0] - h * DPI) < 1 and abs(img.shape[1] - w * DPI) < 1, (p.name, img.shape)


def test_no_global_matplotlib_state_and_core_stays_headless() -> None:
    """Importing and using the plots leaves pyplot and the backend alone; the core never imports them.

    The edge is ``chaosplan.cli`` and the plotting modules (``chaosplan.plots``,
    ``chaosplan.validation_plots``, any ``*plots``); everything else is core, the
    sweep included (it imports the plots only to draw its front).
    """
    import subprocess
    import sys

    code = (
        "import sys, pkgutil, importlib, chaosplan\n"
        "core = [m.name for m in pkgutil.walk_packages(chaosplan.__path__, 'chaosplan.')\n"
        "        if m.name != 'chaosplan.cli' and not m.name.endswith('plots')]  # the edge: *plots, cli\n"
        "for name in core: importlib.import_module(name)\n"
        "assert 'chaosplan.plots' not in sys.modules, 'a core module imports chaosplan.plots'\n"
        "assert 'matplotlib' not in sys.modules, 'a core module imports matplotlib'\n"
        "import matplotlib\n"
        "backend = dict.__getitem__(matplotlib.rcParams, 'backend')\n"
        "import chaosplan.plots\n"
        "assert 'matplotlib.pyplot' not in sys.modules\n"
        "assert dict.__getitem__(matplotlib.rcParams, 'backend') == backend\n"
    )
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr


# --------------------------------------------------------------------------- #
# Uncertain configurations: tip path, +/- alpha sigma snapshots, hybrid-like bands
# --------------------------------------------------------------------------- #
def _planar_fk(q: np.ndarray) -> np.ndarray:
    """Tip of the planar 2-link arm (links of 1 m), (..., 3) [m], in closed form."""
    q1, q12 = q[..., 0], q[..., 0] + q[..., 1]
    return np.stack([np.cos(q1) + np.cos(q12), np.sin(q1) + np.sin(q12), 0.0 * q1], axis=-1)


def _family_traj(arm: pin.Model, uncertain_plan: bool = True, n_cp: int = 7) -> dict[str, np.ndarray]:
    """Forward-plan arrays: every collocation point's robot ends elsewhere (the payload scales the motion).

    Statistics are the sample mean/std of the points (equal weights): the plots only draw them.
    """
    traj = _arm_traj(arm, uncertain=False)
    q_nom = traj["q"]  # (n_t, 2)
    scale = np.linspace(0.7, 1.3, n_cp)  # each robot goes a different fraction of the way
    q0 = q_nom[0]
    q_points = q0 + scale[:, None, None] * (q_nom - q0)[None]  # (n_cp, n_t, 2)
    tip_points = _planar_fk(q_points)
    traj.update(
        q_points=q_points, qdot_points=scale[:, None, None] * traj["qdot"][None],
        q_mean=q_points.mean(axis=0), q_std=q_points.std(axis=0),
        tip_points=tip_points, tip_mean=tip_points.mean(axis=0), tip_std=tip_points.std(axis=0),
        tip_nominal=_planar_fk(q_nom), tip_frame=np.array("tip"),
        mode=np.array("uncertain" if uncertain_plan else "deterministic"),
        formulation=np.array("forward"),
    )
    return traj


def test_tip_path_written_for_a_family(arm: pin.Model, tmp_path: Path) -> None:
    """Forward arrays (a family of end-effector paths) add tip_path.png to the figures."""
    traj = _family_traj(arm)
    paths = write_plots(tmp_path, traj, arm, OBSTACLES[:1], WALL, "forward",
                        q_goal=[-np.pi / 6, -np.pi / 6])
    assert [p.name for p in paths] == ["torques.png", "joints.png", "snapshots.png", "tip_path.png"]
    for p in paths:
        _assert_png(p)


def test_deterministic_plan_over_a_family_shows_it(arm: pin.Model, tmp_path: Path) -> None:
    """A deterministic plan replayed over a distribution: tip_points present, the family is drawn."""
    traj = _family_traj(arm, uncertain_plan=False)
    traj["tip_std"] = np.zeros_like(traj["tip_std"])  # even without a band, the points make it a family
    assert has_tip_family(traj)
    np.savez(tmp_path / "trajectories.npz", **traj)
    with np.load(tmp_path / "trajectories.npz") as npz:
        names = [p.name for p in write_plots(tmp_path, npz, arm, OBSTACLES[:1], WALL)]
    assert "tip_path.png" in names
    _assert_png(tmp_path / "tip_path.png")


def test_no_tip_path_without_a_family(arm: pin.Model, tmp_path: Path) -> None:
    """Inverse-formulation arrays (no tip arrays) and a lone deterministic robot: three figures."""
    assert not has_tip_family(_arm_traj(arm, uncertain=False))
    traj = _family_traj(arm)
    traj.update(tip_std=np.zeros_like(traj["tip_std"]), tip_points=np.zeros((0, traj["t"].size, 3)))
    assert not has_tip_family(traj)
    assert [p.name for p in write_plots(tmp_path, traj, arm)] == ["torques.png", "joints.png", "snapshots.png"]


def test_tip_path_band_is_the_componentwise_std(arm: pin.Model) -> None:
    """The band's ellipses have semi-axes alpha sigma_x, alpha sigma_y around the mean, in the x-y plane."""
    traj = _family_traj(arm)
    traj["alpha"] = np.float64(2.0)
    fig, plane = _tip_figure(traj, OBSTACLES[:1], WALL, None, None, None, n_ellipses=5)
    assert plane == ("x", "y")
    ax = fig.axes[0]
    fills = [c for c in ax.collections if isinstance(c, PolyCollection) and len(c.get_paths()) == traj["t"].size]
    assert len(fills) == 1
    verts = np.stack([p.vertices[:32] for p in fills[0].get_paths()])  # (n_t, 32, 2)
    np.testing.assert_allclose(verts.max(axis=1) - verts.min(axis=1), 4.0 * traj["tip_std"][:, :2], atol=1e-9)
    np.testing.assert_allclose(0.5 * (verts.max(axis=1) + verts.min(axis=1)), traj["tip_mean"][:, :2], atol=1e-9)
    # The wall x = 0 is in view: the leftmost band point, mu_x - alpha sigma_x, is inside the limits.
    assert ax.get_xlim()[0] <= min(0.0, float(np.min(traj["tip_mean"][:, 0] - 2.0 * traj["tip_std"][:, 0])))


def test_tip_path_bad_arrays_name_the_key(arm: pin.Model, tmp_path: Path) -> None:
    traj = _family_traj(arm)
    del traj["tip_mean"]
    with pytest.raises(PlotDataError, match="tip_mean"):
        plot_tip_path(traj, tmp_path / "a.png")
    traj = _family_traj(arm)
    traj["tip_std"] = traj["tip_std"][:, :2]
    with pytest.raises(PlotDataError, match=r"tip_std.*\(121, 2\)"):
        plot_tip_path(traj, tmp_path / "b.png")
    traj = _family_traj(arm)
    traj["tip_points"] = traj["tip_points"][:, :-1]
    with pytest.raises(PlotDataError, match="tip_points"):
        write_plots(tmp_path, traj, arm)
    traj = _family_traj(arm)
    traj["tip_std"] = -traj["tip_std"] - 1.0
    with pytest.raises(PlotDataError, match="tip_std.*negative"):
        plot_tip_path(traj, tmp_path / "c.png")
    with pytest.raises(PlotDataError, match="goal configuration"):
        write_plots(tmp_path, _family_traj(arm), arm, q_goal=[0.0, 0.0, 0.0])


def test_snapshots_draw_mean_plus_minus_sigma(arm: pin.Model, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Uncertain configuration: per snapshot the mean arm plus the mu +/- alpha sigma arms (3 polylines)."""
    from chaosplan import plots

    traj = _family_traj(arm)
    drawn: list[int] = []  # arm polylines (marker 'o') of each figure saved
    monkeypatch.setattr(plots, "_save", lambda fig, path: drawn.append(
        sum(1 for line in fig.axes[0].lines if line.get_marker() == "o")))
    plot_snapshots(arm, traj, tmp_path / "s.png", n_snapshots=6)
    plot_snapshots(arm, dict(traj, q_std=np.zeros_like(traj["q_std"])), tmp_path / "s.png", n_snapshots=6)
    assert drawn == [3 * 6, 6]
    monkeypatch.undo()
    plot_snapshots(arm, traj, tmp_path / "s.png", OBSTACLES[:1], WALL)
    _assert_png(tmp_path / "s.png")


def test_ur5_family_in_3d(ur5: pin.Model, tmp_path: Path) -> None:
    """A 6-joint arm with an uncertain configuration: snapshots and tip path pick a plane and draw."""
    rng = np.random.default_rng(4)
    q0 = rng.uniform(-1.0, 1.0, 6)
    traj = _traj(ur5, q0, q0 + rng.uniform(-0.8, 0.8, 6), bump=rng.uniform(-0.3, 0.3, 6), uncertain=True,
                 t_f=2.0, n_t=41)
    traj["tau_upper"] = np.full(6, np.inf)
    traj["tau_lower"] = np.full(6, -np.inf)
    q = traj["q"]
    q_points = q[None] + 0.05 * np.linspace(-1.0, 1.0, 5)[:, None, None] * np.sin(np.pi * traj["t"] / 2.0)[None, :, None]
    data = ur5.createData()
    fid = ur5.getFrameId("tool0")

    def tool(qk: np.ndarray) -> np.ndarray:
        pin.framesForwardKinematics(ur5, data, qk)
        return data.oMf[fid].translation.copy()

    tip_points = np.stack([[tool(qk) for qk in qp] for qp in q_points])
    traj.update(q_mean=q_points.mean(0), q_std=q_points.std(0), tip_points=tip_points, tip_mean=tip_points.mean(0),
                tip_std=tip_points.std(0), tip_nominal=np.stack([tool(qk) for qk in q]), tip_frame=np.array("tool0"))
    for p in write_plots(tmp_path, traj, ur5, half_spaces=[{"frames": ["tool0"], "normal": [0, 0, 1], "offset": -1.0}]):
        _assert_png(p)


def test_hybrid_like_bands(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Double pendulum, joint 1 actuated, joint 2 free: a torque band on joint 1 only, a q band on joint 2.

    The existing torque and joint plots draw exactly those bands (one fill per uncertain curve).
    """
    from chaosplan import plots

    pend = pin.buildModelFromUrdf(str(ROBOTS / "double_pendulum.urdf"))
    assert pend.nv == 2
    t = np.linspace(0.0, 4.0, 81)
    q = np.column_stack([-np.pi * np.cos(np.pi * t / 8.0), 0.3 * np.sin(np.pi * t / 4.0)])
    v = np.gradient(q, t, axis=0)
    spread = np.sin(np.pi * t / 4.0) ** 2  # zero at the ends: the start is deterministic
    tau_mean = np.column_stack([5.0 * np.sin(np.pi * t / 2.0), 0.0 * t])
    tau_std = np.column_stack([0.8 * spread, 0.0 * t])  # the unactuated joint's torque is exactly 0
    q_std = np.column_stack([0.0 * t, 0.2 * spread])
    traj = {
        "t": t, "q": q, "qdot": v, "q_mean": q + np.column_stack([0.0 * t, 0.05 * spread]), "q_std": q_std,
        "qdot_mean": v, "qdot_std": np.column_stack([0.0 * t, 0.3 * spread]),
        "tau_mean": tau_mean, "tau_std": tau_std, "tau_nominal": tau_mean,
        "tau_points": tau_mean[None] + np.linspace(-1.5, 1.5, 5)[:, None, None] * tau_std[None],
        "tau_lower": np.array([-10.0, 0.0]), "tau_upper": np.array([10.0, 0.0]),
        "alpha": np.float64(1.0), "joint_names": np.array(["joint1", "joint2"]), "mode": np.array("uncertain"),
        "actuated": np.array(["joint1"]),
    }
    # The unactuated torque as a solver returns it: zero up to round-off.
    noise = 1e-15 * np.random.default_rng(5).standard_normal((6, t.size))
    for key, row in (("tau_mean", 0), ("tau_nominal", 1)):
        traj[key] = traj[key].copy()
        traj[key][:, 1] = noise[row]
    traj["tau_points"][:, :, 1] = noise[1:]
    fills: list[list[int]] = []  # filled bands per visible axes of each figure saved
    ylims: list[list[tuple[float, float]]] = []
    original = plots._save

    def count(fig: Figure, path: Path) -> Path:
        axes = [ax for ax in fig.axes if ax.get_visible()]
        fills.append([sum(1 for c in ax.collections if isinstance(c, PolyCollection) and not isinstance(c, LineCollection))
                      for ax in axes])
        ylims.append([ax.get_ylim() for ax in axes])
        return original(fig, path)

    monkeypatch.setattr(plots, "_save", count)
    plot_torques(traj, tmp_path / "torques.png")
    plots.plot_joints(traj, tmp_path / "joints.png", model=pend)
    assert fills[0] == [1, 0]  # torque band on the actuated joint only
    assert ylims[0][1] == (-1.0, 1.0) and ylims[0][0][1] > 5.0  # the zero torque is not magnified noise
    # joints.png: rows (joint1, joint2) x columns (q, qdot), axes in row order
    assert fills[1] == [0, 0, 1, 1]
    for name in ("torques.png", "joints.png"):
        _assert_png(tmp_path / name)


def _text_clashes(fig: Figure) -> list[str]:
    """After a draw: texts outside the figure, texts over another panel, and texts of different panels (or of a
    panel and the figure's title) over each other."""
    renderer = fig.canvas.get_renderer()
    panels = [ax for ax in fig.axes if ax.get_visible()]
    texts = []  # (panel index or -1 for the figure, bbox, what)
    for i, ax in enumerate(panels):
        drawn = [tick.label1 for axis in (ax.xaxis, ax.yaxis) for tick in axis._update_ticks()]  # the ticks in view
        decorations = [*drawn, ax.xaxis.label, ax.yaxis.label, ax.yaxis.get_offset_text(),
                       ax.title, ax._left_title, ax._right_title]
        texts += [(i, t.get_window_extent(renderer), t.get_text()) for t in decorations if t.get_visible() and t.get_text()]
    texts += [(-1, t.get_window_extent(renderer), t.get_text()) for t in fig.texts if t.get_text()]
    if fig._suptitle is not None:
        texts.append((-1, fig._suptitle.get_window_extent(renderer), fig._suptitle.get_text()))
    out = []
    inside = fig.bbox.padded(1.0)
    for i, box, what in texts:
        if not (inside.x0 <= box.x0 and box.x1 <= inside.x1 and inside.y0 <= box.y0 and box.y1 <= inside.y1):
            out.append(f"{what!r} leaves the figure")
        out += [f"{what!r} lies over panel {j}" for j, ax in enumerate(panels) if j != i and box.overlaps(ax.bbox)]
    for a in range(len(texts)):
        for b in range(a + 1, len(texts)):
            if texts[a][0] != texts[b][0] and texts[a][1].overlaps(texts[b][1]):
                out.append(f"{texts[a][2]!r} lies over {texts[b][2]!r}")
    return out


@pytest.mark.parametrize("case", ["planar", "ur5", "panda_long_names", "large_and_small_torques"])
def test_joint_and_torque_panels_are_laid_out_without_clashes(case: str, tmp_path: Path,
                                                              monkeypatch: pytest.MonkeyPatch) -> None:
    """joints.png and torques.png are placed by their measured labels (plots.lay_out_panels), not by matplotlib's
    layout engine: no label leaves the figure or lies over another panel or its labels, for 2, 6 and 7 joints
    (an empty seventh slot), names of 22 characters, and torques of 1e4 N m and of 1e-4 N m (an offset above the
    panel), limits off scale (a note above the panel) and an unactuated joint (its note)."""
    from chaosplan import plots
    from chaosplan.robot import load_robot

    if case == "planar":
        model = pin.buildModelFromUrdf(str(ROBOTS / "planar_2link.urdf"))
    else:
        model = load_robot("erd:ur5" if case == "ur5" else "erd:panda").model
    rng = np.random.default_rng(7)
    q0 = rng.uniform(-1.0, 1.0, model.nv)
    traj = _traj(model, q0, q0 + rng.uniform(-0.8, 0.8, model.nv), bump=rng.uniform(-0.3, 0.3, model.nv), uncertain=True)
    if case == "panda_long_names":
        traj["joint_names"] = np.array([f"left_arm_{k}_elbow_joint" for k in range(model.nv)])  # 22 characters
    if case == "large_and_small_torques":
        scale = np.where(np.arange(model.nv) % 2 == 0, 1e4, 1e-4)
        for key in ("tau_nominal", "tau_mean", "tau_std", "tau_points"):
            traj[key] = traj[key] * scale
        traj["tau_mean"][:, -1] = traj["tau_nominal"][:, -1] = traj["tau_std"][:, -1] = traj["tau_points"][:, :, -1] = 0.0
        traj["actuated"] = np.array(traj["joint_names"][:-1])
        traj["q"] = traj["q_mean"] = 1000.0 + 1e-3 * traj["q"]  # an offset on the joints' panels too
    saved: list[tuple[str, list[str]]] = []
    original = plots._save

    def check(fig: Figure, path: Path) -> Path:
        written = original(fig, path)
        assert fig.get_layout_engine() is None  # laid out by lay_out_panels
        saved.append((Path(path).name, _text_clashes(fig)))
        return written

    monkeypatch.setattr(plots, "_save", check)
    plots.plot_torques(traj, tmp_path / "torques.png")
    plots.plot_joints(traj, tmp_path / "joints.png", model=model)
    assert [name for name, _ in saved] == ["torques.png", "joints.png"]
    assert all(not clashes for _, clashes in saved), saved


@pytest.mark.parametrize("k, names, scale", [(2, ["joint1", "joint2"], 1.0), (7, [f"left_arm_{j}_elbow_joint" for j in range(7)], 1.0),
                                             (3, ["x", "y", "z"], 1e4)])
def test_validation_band_figures_are_laid_out_without_clashes(k: int, names: list[str], scale: float, tmp_path: Path,
                                                              monkeypatch: pytest.MonkeyPatch) -> None:
    """validation_<X>.png is placed by its measured labels (plots.lay_out_panels): no label leaves the figure or lies
    over another panel or its labels, for 2 and 7 panels, names of 22 characters and values with an offset."""
    from types import SimpleNamespace

    from chaosplan import validation_plots

    t = np.linspace(0.0, 2.0, 201)
    base = scale * (1.0 + np.sin(np.outer(t, np.arange(1, k + 1))))
    arrays = {"t": t, "joint_names": np.array(names), "tau_lower": -np.full(k, 50.0), "tau_upper": np.full(k, 50.0)}
    for src in ("pred", "mc"):
        arrays[f"{src}_tau_mean"], arrays[f"{src}_tau_std"] = base, 0.1 * np.abs(base) + 0.01
    arrays["mc_tau_min"], arrays["mc_tau_max"] = base - 1.0, base + 1.0
    report = SimpleNamespace(arrays=arrays, data={"alpha": 1.0, "name": "arm_with_a_long_name_for_its_title", "mode": "uncertain",
                                                  "n_samples": 1000})
    saved = []
    original = validation_plots._save

    def check(fig: Figure, path: Path) -> Path:
        written = original(fig, path)
        assert fig.get_layout_engine() is None  # laid out by lay_out_panels
        saved.append(_text_clashes(fig))
        return written

    monkeypatch.setattr(validation_plots, "_save", check)
    validation_plots.plot_bands(report, "tau", tmp_path / "validation_tau.png")
    assert saved == [[]], saved
    _assert_png(tmp_path / "validation_tau.png")
