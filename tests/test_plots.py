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

from chaosplan.plots import (
    PlotDataError,
    arm_points,
    default_plane,
    obstacle_outline,
    plot_snapshots,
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


def test_ur5_does_not_crash(ur5: pin.Model, tmp_path: Path) -> None:
    rng = np.random.default_rng(3)
    assert ur5.nv == 6
    q0 = rng.uniform(-1.0, 1.0, 6)
    qf = q0 + rng.uniform(-0.8, 0.8, 6)
    traj = _traj(ur5, q0, qf, bump=rng.uniform(-0.3, 0.3, 6), uncertain=True, t_f=2.0, n_t=61)
    traj["tau_lower"] = -np.asarray(ur5.effortLimit)
    traj["tau_upper"] = np.full(6, np.inf)  # an unbounded side is simply not drawn
    # Uncertain states, as a forward-dynamics plan has them: drawn as bands.
    traj["q_std"] = 0.02 * np.sin(np.pi * traj["t"] / traj["t"][-1])[:, None] * np.ones(6)
    traj["qdot_std"] = 0.05 * np.abs(traj["qdot"])
    obstacles = [{"name": "table", "shape": "box", "size": [1.0, 1.0, 0.05], "position": [0.0, 0.0, -0.05]}]
    walls = [{"frames": ["tool0"], "normal": [0.0, 0.0, 1.0], "offset": 0.0}]
    paths = write_plots(tmp_path, traj, ur5, obstacles, walls, "UR5")
    for p in paths:
        _assert_png(p)


def test_no_global_matplotlib_state_and_core_stays_headless() -> None:
    """Importing and using the plots leaves pyplot and the backend alone; the core never imports them."""
    import subprocess
    import sys

    code = (
        "import sys, pkgutil, importlib, chaosplan\n"
        "core = [m.name for m in pkgutil.walk_packages(chaosplan.__path__, 'chaosplan.')\n"
        "        if m.name not in ('chaosplan.plots', 'chaosplan.cli')]\n"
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
