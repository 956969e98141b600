#!/usr/bin/env python
r"""Growth benchmark (issue 26, item 5): solve time and peak memory against the size of the problem.

One time-optimal inverse plan of the UR5 is grown along one size at a time, the others held at the base case:

* ``points``: the collocation points n_cp = 3, 9, 27, 81, by the number of uncertain parameters n_p = 1-4
  at gPC order 2 on the tensor roots (n_cp = 3^n_p; the basis grows with it, n_b = 3, 6, 10, 15). The
  parameters, in this order: the bundled UR5 workcell's two (the payload's mass U(2, 0.5) kg and its grasp
  offset along the tool axis U(0.05, 0.02) m), then the upper arm's and the forearm's ``link_scale`` (mass
  and inertia together) U(mean 1, std 0.05). An inverse plan's torques are linear in the inertial
  parameters (one regressor per node serves every point), so its NLP does not grow with n_cp;
* ``joints``: 2, 6, 7 -- the planar 2-link arm of ``configs/pick_place_inverse_time.yaml``, the UR5 of
  ``configs/ur5_pick_place.yaml`` and the Panda of ``configs/panda_shelf.yaml`` (fingers locked), each with
  its own start, goal, limits and half-spaces and the base case's size (the planar arm's NLP is built in SX,
  the arms' with per-node kernels: ``solver.symbolic: auto``);
* ``obstacles``: 0, 1, 2, 5, 10, 20 spheres (``spheres_near_line``);
* ``nodes``: ``trajectory.n_nodes`` = 31, 61, 91, 121 (the control points stay 12);

and, where every point's robot carries states of its own and the NLP does grow with n_cp:

* ``points_cl``: ``configs/ur5_closed_loop.yaml`` as bundled (computed torque, gains planned, 41 nodes, no
  obstacles) on n_cp = 3, 9, 18 Gauss points of its one parameter (``gpc.n_points``; n_b stays 3). 27 points
  ran at 24 s an iteration on this machine at load 3.5, about an hour for the run; 81 would take many.

The base case (``base_config``): the UR5 workcell's start and goal, payload mass U(mean 2, std 0.5) kg at
``tool0`` on gPC order 2 and 3 points, 12 control points of degree 5, 61 nodes, its floor half-space on the
tool and the wrist, and 2 spheres near the line (``BASE_OBSTACLES``; ``--base-obstacles K`` sets it) in place
of its crate and bin. Every arm's config is normalised the same way: one uncertain parameter (the config's
first), no scene, no broad phase (every pair in the NLP, so that every obstacle's rows are there),
self-collision off (its pairs would be a constant that hides the obstacles' growth).

The spheres (``spheres_near_line``): sphere ``i`` of ``k`` stands beside the point of the hand's path along
the joint-space line from ``task.q0`` to ``task.qf`` (the solver's start) at s = (i + 1/2) / k, in a
direction across the path that turns by the golden angle from one sphere to the next (a quarter turn more
where a direction does not fit). Its radius is ``RADIUS_FRACTION`` of the hand's reach (8 %, as ``chaosplan
init``'s sphere; 5 cm on the UR5); it is moved out from the path in 1 cm steps until the whole robot clears
it along the line by ``CLEARANCE`` beyond the collision margin, and kept only where it then comes within
``RELEVANCE`` beyond the margin (near enough to matter to the plan) and lies inside every half-space. The
line clears every sphere, so the problem stays feasible at any k: what grows is the work, not the difficulty
(``collision_margin`` in the rows says whether the plan touches one).

Every run is one ``chaosplan run CONFIG --out DIR --no-plots --no-html`` child process with an empty kernel
cache and one thread, through ``scripts/benchmark_problems.py``'s runner (``run_child``): its wall time is
``process_s``, its user and system CPU seconds are ``cpu_s`` (``RUSAGE_CHILDREN`` before and after it: the
measure of its work that another job on the machine inflates least), its resident high-water mark
``VmHWM``, read from ``/proc`` while it runs, is ``peak_mb``; ``solve_s`` (IPOPT's wall time with its
derivative evaluations), ``iterations`` (both summed over the refinement rounds), the NLP's size and ``t_f`` are the run's ``result.json``. ``s_per_iter`` = ``solve_s / iterations``: IPOPT's
iteration counts change from one size to the next, the cost of an iteration shows the growth of the work. A
point whose first run took less than ``REPEAT_UNDER`` seconds is run ``--repeat`` times (3) and reports the
medians of its times and peaks; the slower ones run once. A point any of whose runs does not exit 0 is shown
as failed with its exit status and the last line it printed (a run stopped at ``--timeout``, 90 minutes: the
iterations and IPOPT seconds its progress lines had reached, ``progress``), and stays out of the fits, which
say over how many of the points they are.

The fits (``fit_exponent``): the least-squares slope b of log y against log x, y = a x^b, for y = solve_s,
s_per_iter, process_s, cpu_s and peak_mb, x = n_cp, the number of joints, of obstacles (k >= 1) or of nodes. For
the obstacles also the collision part of an iteration, s_per_iter(k) - s_per_iter(0), against k
(``collision_growth``): the issue asks that it grow no faster than linearly, which the run states with
``LINEAR_TOLERANCE`` of slack for a noisy machine.

``--quick`` runs 2 or 3 sizes of each axis once (about 6 minutes); the full run (20 points) took 30 minutes
on this project's 2-core machine with another job beside it at load 3-5 (docs/benchmarks_arms.md, "Growth
with the problem's size"), 20 of them in the closed loop's 9 and 18 points. ``--only`` takes a comma-separated list of the axes.
``--json FILE`` writes a JSON list, one row per point, rewritten after each: ``axis``, ``size``, ``arm``,
``n_joints``, ``n_params``, ``n_b``, ``n_cp``, ``n_obstacles``, ``n_pairs``, ``n_nodes`` (as configured;
``n_nodes_final`` after the refinement's node doublings), ``n_variables``, ``n_constraints``, ``exit``,
``status``, ``success``, ``solve_s``, ``iterations``, ``s_per_iter``, ``process_s``, ``cpu_s``, ``peak_mb``, ``t_f``,
``collision_margin`` (the least distance less the collision margin on the run's dense grid: about 0 when an
obstacle is active), ``refinement_rounds``, ``load`` (the 1-minute load average at the point's start),
``repeat`` (its runs), ``runs`` (every run's figures), ``error`` and, for a run stopped before its
``result.json``, ``iterations_done`` and ``solve_s_done``.

Usage: python scripts/benchmark_growth.py [--quick] [--only points,joints,obstacles,nodes,points_cl]
       [--json FILE] [--out DIR] [--repeat N] [--timeout S] [--base-obstacles K]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import resource
import shutil
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import yaml

sys.path.insert(0, str(Path(__file__).resolve().parent))

from benchmark_problems import _env, _last_line, machine, run_child  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
CONFIGS = REPO / "configs"

#: The arms of the ``joints`` axis: the bundled config each is taken from (its start, goal, limits, half-spaces).
ARM_CONFIGS: dict[str, str] = {
    "planar": "pick_place_inverse_time.yaml",
    "ur5": "ur5_pick_place.yaml",
    "panda": "panda_shelf.yaml",
}
BASE_ARM = "ur5"  # the arm of the points, obstacles and nodes axes
BASE_OBSTACLES = 2  # spheres of the base case (the UR5 workcell has two obstacles: the crate and the bin's wall)
BASE_NODES = 61
BASE_CTRL = 12
#: The uncertain parameters added one by one along the ``points`` axis after the UR5 workcell's own two.
LINK_SCALES = ("upper_arm_link", "forearm_link")
LINK_SCALE_STD = 0.05

CLOSED_LOOP_CONFIG = "ur5_closed_loop.yaml"  # the points_cl axis: every point's robot carries its own states
AXES: dict[str, str] = {"points": "n_cp", "joints": "n_joints", "obstacles": "n_obstacles", "nodes": "n_nodes", "points_cl": "n_cp"}
SIZES: dict[str, tuple[Any, ...]] = {
    "points": (1, 2, 3, 4),  # uncertain parameters: n_cp = 3, 9, 27, 81
    "joints": ("planar", "ur5", "panda"),
    "obstacles": (0, 1, 2, 5, 10, 20),
    "nodes": (31, 61, 91, 121),
    "points_cl": (3, 9, 18),  # the closed loop's n_cp (gpc.n_points, one parameter): 27 take about an hour, 81 many
}
QUICK_SIZES: dict[str, tuple[Any, ...]] = {
    "points": (1, 2),
    "joints": ("planar", "ur5"),
    "obstacles": (0, 2, 5),
    "nodes": (31, 61, 91),
    "points_cl": (3, 9),
}
REPEAT_UNDER = 60.0  # [s] a point is run again (up to --repeat times, medians reported) while its first run took less

RADIUS_FRACTION = 0.08  # a sphere's radius, of the hand's reach (chaosplan init's sphere; the UR5: 5 cm)
CLEARANCE = 0.015  # [m] beyond the collision margin: the line clears every sphere at least this far
RELEVANCE = 0.08  # [m] beyond the collision margin: every sphere comes at least this near the line
LINE_SAMPLES = 41  # configurations of the line the clearances are measured at
STEP = 0.01  # [m] a sphere is moved out from the hand's path in these steps
MAX_OFFSET = 0.4  # [m] beyond its radius, at most
GOLDEN_ANGLE = math.pi * (3.0 - math.sqrt(5.0))
LINEAR_TOLERANCE = 0.15  # the collision part's exponent may exceed 1 by this much and still count as linear (noise)
Y_KEYS = ("solve_s", "s_per_iter", "process_s", "cpu_s", "peak_mb")


# ---------------------------------------------------------------------------- configs


def _load(name: str) -> dict[str, Any]:
    return yaml.safe_load((CONFIGS / name).read_text())


def _normalised(cfg: dict[str, Any], name: str) -> dict[str, Any]:
    """``cfg`` at the base case's size: its first uncertain parameter on order 2, 3 points, 12 control points,
    61 nodes; no obstacles (the caller places them), no scene, no broad phase, no self-collision."""
    c = json.loads(json.dumps(cfg))
    c["name"] = name
    c["description"] = f"benchmark_growth: {name}, from configs/{cfg['name']}.yaml"
    c["mode"] = "uncertain"
    c["uncertainty"] = {"parameters": c["uncertainty"]["parameters"][:1]}
    c["gpc"] = {"order": 2, "rule": "roots"}
    c["trajectory"] = {"degree": 5, "n_ctrl": BASE_CTRL, "n_nodes": BASE_NODES}
    cons = c["constraints"]
    cons.pop("scene", None)
    cons["obstacles"] = []
    cons["collision"] = {"margin": float(cons.get("collision", {}).get("margin", 0.0))}
    cons["self_collision"] = {"enabled": False}
    return c


def base_config(arm: str = BASE_ARM, n_obstacles: int = BASE_OBSTACLES) -> dict[str, Any]:
    """The base case of ``arm`` (see the module's docstring) with ``n_obstacles`` spheres near its line."""
    c = _normalised(_load(ARM_CONFIGS[arm]), f"growth_{arm}")
    c["constraints"]["obstacles"] = spheres_near_line(c, n_obstacles)
    return c


def points_config(n_params: int, n_obstacles: int = BASE_OBSTACLES) -> dict[str, Any]:
    """The base case with ``n_params`` uncertain parameters (1-4): n_cp = 3^n_p on the tensor roots of order 2."""
    extra = [{"name": f"{link}_scale", "kind": "link_scale", "link": link,
              "distribution": {"type": "uniform", "mean": 1.0, "std": LINK_SCALE_STD}} for link in LINK_SCALES]
    params = _load(ARM_CONFIGS[BASE_ARM])["uncertainty"]["parameters"] + extra
    if not 1 <= n_params <= len(params):
        raise ValueError(f"points: 1 to {len(params)} uncertain parameters, not {n_params}")
    c = base_config(n_obstacles=n_obstacles)
    c["uncertainty"]["parameters"] = params[:n_params]
    c["name"] = f"growth_{BASE_ARM}_params{n_params}"
    return c


def closed_loop_config(n_cp: int) -> dict[str, Any]:
    """``configs/ur5_closed_loop.yaml`` (computed torque, gains planned, payload U(mean 2, std 0.8) kg, order 2)
    on ``n_cp`` Gauss points of its one parameter (``gpc.n_points``: the basis stays n_b = 3)."""
    c = _load(CLOSED_LOOP_CONFIG)
    c["gpc"] = {"order": 2, "rule": "roots", "n_points": int(n_cp)}
    c["name"] = f"growth_{BASE_ARM}_closed_loop_points{int(n_cp)}"
    return c


def config_for(axis: str, size: Any, base_obstacles: int = BASE_OBSTACLES) -> dict[str, Any]:
    """The config of one point: ``axis`` grown to ``size``, the rest the base case's (with ``base_obstacles``
    spheres where the obstacles are not the axis)."""
    if axis == "points":
        return points_config(int(size), base_obstacles)
    if axis == "joints":
        return base_config(str(size), base_obstacles)
    if axis == "obstacles":
        c = base_config(n_obstacles=int(size))
        c["name"] = f"growth_{BASE_ARM}_obstacles{int(size)}"
        return c
    if axis == "nodes":
        if int(size) % 2 == 0 or int(size) < 3:
            raise ValueError(f"nodes: an odd number of at least 3 (composite Simpson), not {size}")
        c = base_config(n_obstacles=base_obstacles)
        c["trajectory"]["n_nodes"] = int(size)
        c["name"] = f"growth_{BASE_ARM}_nodes{int(size)}"
        return c
    if axis == "points_cl":
        return closed_loop_config(int(size))
    raise ValueError(f"axis {axis!r} is not one of {', '.join(AXES)}")


def _across(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors across the unit tangent ``t``, the first horizontal where it can be."""
    a = np.cross(t, [0.0, 0.0, 1.0])
    if np.linalg.norm(a) < 1e-6:
        a = np.cross(t, [1.0, 0.0, 0.0])
    a /= np.linalg.norm(a)
    return a, np.cross(t, a)


def spheres_near_line(cfg: dict[str, Any], k: int) -> list[dict[str, Any]]:
    """``k`` spheres beside the hand's path along the joint-space line, clear of the line and near it (see the
    module's docstring). ``cfg`` is an obstacle-free config; its first uncertain parameter's frame is the hand.

    Raises:
        ValueError: Where some sphere fits in no direction (a tighter workspace than this benchmark's arms).
    """
    import pinocchio as pin

    from chaosplan.api import load_scenario
    from chaosplan.collision import SignedDistance, obstacles_from_config

    if k <= 0:
        return []
    free = json.loads(json.dumps(cfg))
    free["constraints"]["obstacles"] = []
    scn = load_scenario(free)
    model, data = scn.robot.model, scn.robot.model.createData()
    hand = model.getFrameId(cfg["uncertainty"]["parameters"][0]["frame"])
    q0, qf = np.asarray(scn.q0, float), np.asarray(scn.qf, float)
    line = [q0 + s * (qf - q0) for s in np.linspace(0.0, 1.0, LINE_SAMPLES)]

    def at(s: float) -> np.ndarray:
        pin.framesForwardKinematics(model, data, q0 + s * (qf - q0))
        return data.oMf[hand].translation.copy()

    pin.framesForwardKinematics(model, data, q0)
    root = data.oMi[1].translation.copy()
    reach = max(float(np.linalg.norm(at(s) - root)) for s in np.linspace(0.0, 1.0, LINE_SAMPLES))
    radius = float(f"{RADIUS_FRACTION * reach:.2g}")
    margin = float(cfg["constraints"]["collision"]["margin"])
    spaces = [(np.asarray(h["normal"], float) / np.linalg.norm(h["normal"]), float(h.get("offset", 0.0)))
              for h in cfg["constraints"].get("half_spaces", [])]

    def clearance(o: dict[str, Any]) -> float:
        sd = SignedDistance(model, scn.robot.collision_model, obstacles_from_config([o]))
        return min(float(np.min(sd.distances(q))) for q in line)

    def placed(name: str, p: np.ndarray, n: np.ndarray) -> dict[str, Any] | None:
        for d in radius + np.arange(STEP, MAX_OFFSET + STEP / 2, STEP):
            c = np.round(p + d * n, 4)
            if any(float(nh @ c) - radius < b for nh, b in spaces):
                return None
            o = {"name": name, "shape": "sphere", "radius": radius, "position": [float(x) for x in c]}
            gap = clearance(o) - margin
            if gap >= CLEARANCE:
                return o if gap <= RELEVANCE else None
        return None

    out: list[dict[str, Any]] = []
    for i in range(k):
        s = (i + 0.5) / k
        p = at(s)
        t = at(min(s + 0.01, 1.0)) - at(max(s - 0.01, 0.0))
        e1, e2 = _across(t / np.linalg.norm(t))
        for turn in range(4):
            phi = i * GOLDEN_ANGLE + turn * math.pi / 2
            o = placed(f"sphere{i:02d}", p, math.cos(phi) * e1 + math.sin(phi) * e2)
            if o is not None:
                out.append(o)
                break
        else:
            raise ValueError(f"{cfg['name']}: sphere {i} of {k} (s = {s:.3f} of the line) fits in no direction")
    return out


# ---------------------------------------------------------------------------- fits


def fit_exponent(x: Sequence[float], y: Sequence[float | None]) -> float | None:
    """The least-squares slope b of log y against log x (y = a x^b) over the pairs with x > 0 and y > 0;
    ``None`` with fewer than 2 such pairs or one x only."""
    pts = [(math.log(a), math.log(b)) for a, b in zip(x, y) if a is not None and b is not None and a > 0 and b > 0]
    if len(pts) < 2 or len({p[0] for p in pts}) < 2:
        return None
    lx, ly = np.array(pts).T
    return float(np.polyfit(lx, ly, 1)[0])


def _ok(rows: list[dict[str, Any]], axis: str) -> list[dict[str, Any]]:
    return [r for r in rows if r["axis"] == axis and r["success"]]


def fits(rows: list[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """Per axis: the exponent of every y of ``Y_KEYS`` over the successful points of x > 0 (``n_fit``), and how
    many points of x > 0 there are (``n_points``: the difference failed)."""
    out: dict[str, dict[str, Any]] = {}
    for axis, xkey in AXES.items():
        every = [r for r in rows if r["axis"] == axis and (r[xkey] or 0) > 0]  # log x: the obstacle-free point is not fitted
        if not every:
            continue
        ok = [r for r in every if r["success"]]
        out[axis] = dict(x=xkey, n_fit=len(ok), n_points=len(every),
                         **{y: fit_exponent([r[xkey] for r in ok], [r.get(y) for r in ok]) for y in Y_KEYS})
    return out


def collision_growth(rows: list[dict[str, Any]]) -> dict[str, Any] | None:
    """The collision part of an iteration, s_per_iter(k) - s_per_iter(0), against the obstacles k >= 1: its
    exponent, its cost per obstacle (the least-squares slope of s_per_iter against k over every successful k)
    and whether it grows at most linearly (exponent <= 1 + ``LINEAR_TOLERANCE``). ``None`` without the k = 0
    point or two successful k >= 1."""
    ok = _ok(rows, "obstacles")
    zero = [r["s_per_iter"] for r in ok if r["n_obstacles"] == 0]
    more = [r for r in ok if r["n_obstacles"] > 0]
    if not zero or len(more) < 2:
        return None
    k = [r["n_obstacles"] for r in more]
    part = [r["s_per_iter"] - zero[0] for r in more]
    b = fit_exponent(k, part)
    per = float(np.polyfit([r["n_obstacles"] for r in ok], [r["s_per_iter"] for r in ok], 1)[0])
    return dict(exponent=b, per_obstacle_s=per, zero_s=zero[0], n_fit=sum(1 for p in part if p > 0), n_points=len(more),
                at_most_linear=None if b is None else b <= 1.0 + LINEAR_TOLERANCE)


# ---------------------------------------------------------------------------- one point


def _sizes(cfg: dict[str, Any]) -> dict[str, Any]:
    """The point's sizes as chaosplan resolves them: joints, gPC basis and points, collision pairs."""
    from chaosplan.api import load_scenario

    scn = load_scenario(cfg)
    return dict(n_joints=int(scn.nv), n_params=len(cfg["uncertainty"]["parameters"]), n_b=int(scn.gpc.n_b),
                n_cp=int(scn.gpc.n_cp), n_obstacles=len(cfg["constraints"].get("obstacles", [])),
                n_pairs=0 if scn.distance is None else int(scn.distance.n_pairs), n_nodes=int(cfg["trajectory"]["n_nodes"]))


_ITER_LINE = re.compile(r"^\s*iter\s+(\d+)\s.*\[\s*([0-9.]+) s\]\s*$")


def progress(log: Path) -> tuple[int, float] | None:
    """The IPOPT iterations and seconds a run's progress lines (``iter N ... [T s]``) say it had done: over every
    solve in the log (a solve starts at ``iter 0``), the last N and T of each, summed. ``None`` without such lines.
    What a run stopped at ``--timeout`` did, which its missing ``result.json`` cannot say."""
    done: list[tuple[int, float]] = []
    for line in log.read_text(errors="replace").splitlines():
        m = _ITER_LINE.match(line)
        if m is None:
            continue
        n, t = int(m.group(1)), float(m.group(2))
        if n == 0 or not done:
            done.append((n, t))
        else:
            done[-1] = (n, t)
    return (sum(n for n, _ in done), sum(t for _, t in done)) if done else None


def _run_once(path: Path, folder: Path, work: Path, timeout: float) -> dict[str, Any]:
    """One ``chaosplan run`` of the config at ``path`` into ``folder`` with an empty kernel cache: its figures."""
    shutil.rmtree(folder, ignore_errors=True)
    folder.mkdir(parents=True)
    cache = Path(tempfile.mkdtemp(prefix="kernels_", dir=work))
    run = folder / "run"
    before = resource.getrusage(resource.RUSAGE_CHILDREN)  # the children run one at a time: the difference is this one's
    rc, wall, peak = run_child([sys.executable, "-m", "chaosplan", "run", str(path), "--out", str(run), "--no-plots", "--no-html"],
                               _env(cache), timeout, folder / "run.log")
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime + after.ru_stime) - (before.ru_utime + before.ru_stime)
    shutil.rmtree(cache, ignore_errors=True)
    res = run / "result.json"
    r = json.loads(res.read_text()) if res.is_file() else {}
    nlp, ref = r.get("nlp") or {}, r.get("refinement") or {}
    out = dict(exit=rc, process_s=wall, cpu_s=cpu, peak_mb=peak, status=r.get("status"), solve_s=r.get("solve_time"),
               iterations=r.get("iterations"), t_f=r.get("t_f"), n_variables=nlp.get("n_variables"),
               n_constraints=nlp.get("n_constraints"), n_nodes_final=ref.get("n_nodes"), refinement_rounds=ref.get("rounds"),
               collision_margin=(r.get("margins_dense") or r.get("margins") or {}).get("collision"))
    if rc != 0:
        out["error"] = _last_line(folder / "run.log")
        if not r:
            done = progress(folder / "run.log")
            if done is not None:
                out["iterations_done"], out["solve_s_done"] = done
    return out


def _median(xs: list[Any]) -> float | None:
    xs = [x for x in xs if x is not None]
    return float(np.median(xs)) if xs else None


def measure(axis: str, size: Any, work: Path, timeout: float, repeat: int = 1,
            base_obstacles: int = BASE_OBSTACLES) -> dict[str, Any]:
    """Plan the point ``(axis, size)`` in ``chaosplan run`` child processes, ``repeat`` of them if the first took
    less than ``REPEAT_UNDER`` seconds; its row (see the module's docstring): the medians of the times and peaks
    over the runs, the rest from the first run, every run's figures in ``runs``. The point fails when any of its
    runs does not exit 0."""
    cfg = config_for(axis, size, base_obstacles)
    folder = work / axis / str(size)
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "config.yaml"
    path.write_text(yaml.safe_dump(cfg, sort_keys=False))
    row: dict[str, Any] = dict(axis=axis, size=size, arm=str(size) if axis == "joints" else BASE_ARM, **_sizes(cfg),
                               load=os.getloadavg()[0])
    runs = [_run_once(path, folder / "run0", work, timeout)]
    while len(runs) < repeat and runs[0]["exit"] == 0 and runs[0]["process_s"] < REPEAT_UNDER:
        runs.append(_run_once(path, folder / f"run{len(runs)}", work, timeout))
    first = runs[0]
    failed = [x for x in runs if x["exit"] != 0]
    row.update({k: first[k] for k in ("status", "iterations", "t_f", "n_variables", "n_constraints", "n_nodes_final",
                                      "refinement_rounds", "collision_margin")})
    row.update(exit=failed[0]["exit"] if failed else 0, success=not failed, repeat=len(runs),
               **{k: _median([x[k] for x in runs]) for k in ("solve_s", "process_s", "cpu_s", "peak_mb")})
    per = [x["solve_s"] / x["iterations"] for x in runs if x["solve_s"] and x["iterations"]]
    row["s_per_iter"] = _median(per)
    row["runs"] = runs
    if failed:
        row["status"] = failed[0]["status"] or ("stopped at the timeout" if failed[0]["exit"] == -9 else None)
        row["error"] = failed[0].get("error", "")
        if failed[0].get("iterations_done"):
            row["iterations_done"], row["solve_s_done"] = failed[0]["iterations_done"], failed[0]["solve_s_done"]
            row["error"] = (f"{row['iterations_done']} iterations in {row['solve_s_done']:.0f} s of IPOPT when stopped"
                            f" ({row['solve_s_done'] / row['iterations_done']:.2f} s per iteration); {row['error']}")
    return row


# ---------------------------------------------------------------------------- the tables


def _f(x: Any, fmt: str = ".2f") -> str:
    return "-" if x is None else format(x, fmt)


def table(rows: list[dict[str, Any]]) -> str:
    """One line per point, by axis and size; a failed point says so with its exit status."""
    L = [f"{'axis':9} {'size':>6} {'arm':6} {'joints':>6} {'n_p':>3} {'n_b':>3} {'n_cp':>4} {'obst':>4} {'pairs':>5}"
         f" {'nodes':>5} {'vars':>6} {'cons':>6} {'exit':>4} {'runs':>4} {'iter':>5} {'solve_s':>8} {'s/iter':>7} {'process_s':>9} {'cpu_s':>7}"
         f" {'peak_mb':>7} {'t_f':>7} {'coll margin':>11} {'load':>5}"]
    for r in rows:
        nodes = str(r["n_nodes"]) + ("*" if r.get("n_nodes_final") not in (None, r["n_nodes"]) else "")
        L.append(f"{r['axis']:9} {str(r['size']):>6} {r['arm']:6} {r['n_joints']:>6} {r['n_params']:>3} {_f(r.get('n_b'), 'd'):>3}"
                 f" {r['n_cp']:>4} {r['n_obstacles']:>4} {r['n_pairs']:>5} {nodes:>5} {_f(r.get('n_variables'), 'd'):>6}"
                 f" {_f(r.get('n_constraints'), 'd'):>6} {r['exit']:>4} {r.get('repeat', 1):>4} {_f(r.get('iterations'), 'd'):>5} {_f(r.get('solve_s')):>8}"
                 f" {_f(r.get('s_per_iter'), '.3f'):>7} {r['process_s']:>9.2f} {_f(r.get('cpu_s')):>7} {r['peak_mb']:>7.0f} {_f(r.get('t_f'), '.4f'):>7}"
                 f" {_f(r.get('collision_margin'), '.4f'):>11} {r['load']:>5.2f}"
                 + ("" if r["success"] else f"  FAILED: {r.get('status') or ''} {r.get('error', '')}".rstrip()))
    return "\n".join(L)


def exponents(rows: list[dict[str, Any]]) -> str:
    """The fitted exponents per axis, and the statement on the obstacles' collision cost."""
    L = [f"{'axis':9} {'against':15} {'fit over':>9} " + " ".join(f"{y:>10}" for y in Y_KEYS)]
    for axis, f in fits(rows).items():
        L.append(f"{axis:9} {'log ' + f['x']:15} {f['n_fit']:>4} of {f['n_points']:<2} "
                 + " ".join(f"{_f(f[y], '.2f'):>10}" for y in Y_KEYS))
    c = collision_growth(rows)
    if c is not None:
        verdict = ("unknown" if c["at_most_linear"] is None else "at most linear" if c["at_most_linear"]
                   else "FASTER THAN LINEAR")
        L.append(f"\ncollision cost per iteration, s_per_iter(k) - s_per_iter(0) = {c['zero_s']:.4f} s: exponent in k"
                 f" {_f(c['exponent'], '.2f')} over {c['n_fit']} of {c['n_points']} points, {1e3 * c['per_obstacle_s']:.2f} ms"
                 f" per obstacle and iteration: {verdict} (the issue: no faster than linear; slack {LINEAR_TOLERANCE})")
    elif any(r["axis"] == "obstacles" for r in rows):
        L.append("\ncollision cost per iteration: not fitted (the k = 0 point or two points with obstacles failed)")
    return "\n".join(L)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="a few sizes per axis: a smoke run of a few minutes")
    ap.add_argument("--only", default=",".join(AXES), help="the axes, of " + ",".join(AXES))
    ap.add_argument("--json", default=None, help="write one row per point to this file")
    ap.add_argument("--out", default=None, help="keep the run folders here (default: a temporary folder, removed)")
    ap.add_argument("--timeout", type=float, default=5400.0, help="per run [s]")
    ap.add_argument("--base-obstacles", type=int, default=BASE_OBSTACLES,
                    help=f"spheres of the base case, where the obstacles are not the axis ({BASE_OBSTACLES})")
    ap.add_argument("--repeat", type=int, default=None, help="runs per point while the first took under a minute, their medians reported (default 3; --quick: 1)")
    a = ap.parse_args(argv)
    axes = [x for x in a.only.split(",") if x]
    for x in axes:
        if x not in AXES:
            ap.error(f"--only: {x!r} is not one of {', '.join(AXES)}")
    sizes = QUICK_SIZES if a.quick else SIZES
    repeat = a.repeat if a.repeat is not None else 1 if a.quick else 3
    if repeat < 1:
        ap.error("--repeat: at least 1")
    work = Path(a.out) if a.out else Path(tempfile.mkdtemp(prefix="chaosplan_growth_"))
    work.mkdir(parents=True, exist_ok=True)
    print(f"benchmark_growth: {', '.join(f'{x} {list(sizes[x])}' for x in axes)}, {a.base_obstacles} spheres in the base case,"
          f" {repeat} run{'s' if repeat > 1 else ''} a point; {machine()}", flush=True)
    rows: list[dict[str, Any]] = []
    t0 = time.perf_counter()
    print(table([]), flush=True)
    for axis in axes:
        for size in sizes[axis]:
            row = measure(axis, size, work, a.timeout, repeat, a.base_obstacles)
            rows.append(row)
            print(table([row]).split("\n")[-1], flush=True)
            if a.json:
                Path(a.json).write_text(json.dumps(rows, indent=1, default=float))
    print(f"\n{table(rows)}\n\n{exponents(rows)}\n\n{len(rows)} points in {time.perf_counter() - t0:.0f} s; {machine()}")
    if not a.out:
        shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
