"""The growth benchmark's own parts (scripts/benchmark_growth.py), without planning.

Its fits recover known exponents, it tells a linear collision cost from a faster one, a failed point stays in
the table and out of the fits, and every point's config is what its axis says it is and a config ``chaosplan
check`` accepts, with its spheres clear of the joint-space line and near it. Nothing here is timed.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

SCRIPTS = Path(__file__).resolve().parents[1] / "scripts"
sys.path.insert(0, str(SCRIPTS))

import benchmark_growth as bg  # noqa: E402

from chaosplan import cli  # noqa: E402
from chaosplan.api import load_scenario  # noqa: E402


def test_fit_exponent_recovers_a_known_slope() -> None:
    x = [3, 9, 27, 81]
    assert bg.fit_exponent(x, [2.0 * v**1.7 for v in x]) == pytest.approx(1.7, abs=1e-12)
    assert bg.fit_exponent(x, [5.0] * 4) == pytest.approx(0.0, abs=1e-12)
    noise = np.exp(np.random.default_rng(0).normal(0.0, 0.02, 6))
    xs = [1, 2, 5, 10, 20, 40]
    assert bg.fit_exponent(xs, [0.3 * v * n for v, n in zip(xs, noise)]) == pytest.approx(1.0, abs=0.05)
    # missing and non-positive values are left out; one point, or one x, is no fit
    assert bg.fit_exponent([0, 2, 4, 8], [1.0, 4.0, None, 64.0]) == pytest.approx(2.0, abs=1e-12)
    assert bg.fit_exponent([2, 4], [1.0, None]) is None
    assert bg.fit_exponent([3, 3], [1.0, 2.0]) is None


def _row(axis: str, size: Any, success: bool = True, **kw: Any) -> dict[str, Any]:
    r = dict(axis=axis, size=size, arm="ur5", n_joints=6, n_params=1, n_b=3, n_cp=3, n_obstacles=2, n_pairs=16, n_nodes=61,
             n_nodes_final=61, repeat=1, n_variables=1000, n_constraints=3000, exit=0 if success else 3, success=success,
             status="Solve_Succeeded" if success else "Infeasible_Problem_Detected", iterations=50, solve_s=5.0, s_per_iter=0.1,
             process_s=8.0, cpu_s=6.0, peak_mb=300.0, t_f=1.0, collision_margin=0.0, load=1.0)
    r.update(kw)
    return r


def _obstacle_rows(cost: Any, ks: tuple[int, ...] = (0, 1, 2, 5, 10, 20)) -> list[dict[str, Any]]:
    return [_row("obstacles", k, n_obstacles=k, n_pairs=8 * k, s_per_iter=cost(k), solve_s=50 * cost(k)) for k in ks]


def test_collision_growth_tells_linear_from_faster() -> None:
    lin = bg.collision_growth(_obstacle_rows(lambda k: 0.02 + 0.004 * k))
    assert lin["exponent"] == pytest.approx(1.0, abs=1e-9) and lin["at_most_linear"] is True
    assert lin["per_obstacle_s"] == pytest.approx(0.004, abs=1e-12) and lin["zero_s"] == pytest.approx(0.02)
    quad = bg.collision_growth(_obstacle_rows(lambda k: 0.02 + 0.0004 * k**2))
    assert quad["exponent"] == pytest.approx(2.0, abs=1e-9) and quad["at_most_linear"] is False
    # the collision part is what grows: a large constant part does not hide a quadratic one
    assert bg.collision_growth(_obstacle_rows(lambda k: 5.0 + 0.0004 * k**2))["exponent"] == pytest.approx(2.0, abs=1e-9)
    # without the obstacle-free point there is nothing to subtract
    assert bg.collision_growth(_obstacle_rows(lambda k: 0.02 + 0.004 * k, ks=(1, 2, 5))) is None


def test_a_failed_point_is_shown_and_left_out_of_the_fit() -> None:
    rows = [_row("nodes", n, n_nodes=n, solve_s=0.01 * n, s_per_iter=0.0002 * n, process_s=0.02 * n, cpu_s=0.015 * n, peak_mb=2.0 * n)
            for n in (31, 61, 91)]
    rows.append(_row("nodes", 121, success=False, exit=-9, n_nodes=121, solve_s=900.0, s_per_iter=0.3,
                     error="IPOPT: Maximum_Iterations_Exceeded"))
    f = bg.fits(rows)["nodes"]
    assert (f["n_fit"], f["n_points"], f["x"]) == (3, 4, "n_nodes")
    assert all(f[y] == pytest.approx(1.0, abs=1e-9) for y in bg.Y_KEYS)
    text = bg.table(rows)
    assert len(text.splitlines()) == 5
    failed = text.splitlines()[-1]
    assert "FAILED" in failed and "Maximum_Iterations_Exceeded" in failed and "  -9 " in failed
    assert "fit over" in bg.exponents(rows) and "   3 of 4 " in bg.exponents(rows)


def test_progress_reads_what_a_stopped_run_had_done(tmp_path: Path) -> None:
    log = tmp_path / "run.log"
    log.write_text("chaosplan: growth: closed_loop dynamics\n  NLP: 10 variables, 10 constraints (built in 1.00 s)\n"
                   "  iter    0  objective  2.47e+03  infeasibility 1.88e-03  [  2.48 s]\n"
                   "  iter    1  objective  2.45e+03  infeasibility 2.25e-02  [  5.41 s]\n"
                   "  iter   88  objective  3.53e+02  infeasibility 1.00e-08  [198.11 s]\n"
                   "  IPOPT: Solve_Succeeded after 88 iterations in 198.11 s\n"
                   "  dense grid (801 times): 5 broken: solving again from the plan (refinement round 1)\n"
                   "  iter    0  objective  3.53e+02  infeasibility 6.56e-01  [  0.56 s]\n"
                   "  iter   12  objective  3.53e+02  infeasibility 1.00e-03  [ 20.00 s]\n")
    assert bg.progress(log) == (100, pytest.approx(218.11))
    log.write_text("chaosplan: error: task.q0: expected 6 values\n")
    assert bg.progress(log) is None


@pytest.fixture(scope="module")
def configs() -> dict[tuple[str, Any], dict[str, Any]]:
    return {(axis, s): bg.config_for(axis, s) for axis, sizes in bg.SIZES.items() for s in sizes}


def test_every_point_is_what_its_axis_says(configs: dict[tuple[str, Any], dict[str, Any]]) -> None:
    for n_p in bg.SIZES["points"]:
        scn = load_scenario(configs[("points", n_p)])
        assert scn.gpc.n_cp == 3**n_p and scn.inertia.n_params == n_p
    assert [bg.config_for("points", n)["uncertainty"]["parameters"][-1]["kind"] for n in (1, 2, 3, 4)] == \
        ["payload", "payload_com", "link_scale", "link_scale"]
    assert [load_scenario(configs[("joints", arm)]).nv for arm in bg.SIZES["joints"]] == [2, 6, 7]
    for n in bg.SIZES["nodes"]:
        assert configs[("nodes", n)]["trajectory"] == {"degree": 5, "n_ctrl": bg.BASE_CTRL, "n_nodes": n}
    for k in bg.SIZES["obstacles"]:
        assert len(configs[("obstacles", k)]["constraints"]["obstacles"]) == k
    for n in bg.SIZES["points_cl"]:
        scn = load_scenario(configs[("points_cl", n)])
        assert scn.config.formulation == "closed_loop" and (scn.gpc.n_cp, scn.gpc.n_b) == (n, 3)
    # everything but the grown size is the base case's
    base = bg.base_config()
    for (axis, s), c in configs.items():
        if axis in ("joints", "points_cl"):
            continue
        same = {key: v for key, v in c.items() if key not in ("name", "uncertainty", "trajectory", "constraints")}
        assert same == {key: v for key, v in base.items() if key not in ("name", "uncertainty", "trajectory", "constraints")}
        assert c["constraints"]["half_spaces"] == base["constraints"]["half_spaces"]
        if axis != "obstacles":
            assert c["constraints"]["obstacles"] == base["constraints"]["obstacles"]
    assert bg.config_for("obstacles", 5) == bg.config_for("obstacles", 5)  # no randomness
    assert bg.config_for("joints", "panda", base_obstacles=0)["constraints"]["obstacles"] == []
    assert len(bg.config_for("nodes", 31, base_obstacles=5)["constraints"]["obstacles"]) == 5
    with pytest.raises(ValueError, match="odd"):
        bg.config_for("nodes", 60)


def test_the_spheres_are_clear_of_the_line_and_near_it(configs: dict[tuple[str, Any], dict[str, Any]]) -> None:
    from chaosplan.collision import SignedDistance, obstacles_from_config

    for key in [("obstacles", 20), ("joints", "planar"), ("joints", "panda")]:
        cfg = configs[key]
        scn = load_scenario(cfg)
        margin = cfg["constraints"]["collision"]["margin"]
        q0, qf = np.asarray(scn.q0), np.asarray(scn.qf)
        line = [q0 + s * (qf - q0) for s in np.linspace(0.0, 1.0, bg.LINE_SAMPLES)]
        for o in cfg["constraints"]["obstacles"]:
            sd = SignedDistance(scn.robot.model, scn.robot.collision_model, obstacles_from_config([o]))
            gap = min(float(np.min(sd.distances(q))) for q in line) - margin
            assert bg.CLEARANCE <= gap <= bg.RELEVANCE, (key, o["name"], gap)
            for h in cfg["constraints"].get("half_spaces", []):
                n = np.asarray(h["normal"], float) / np.linalg.norm(h["normal"])
                assert n @ np.asarray(o["position"]) - o["radius"] >= h.get("offset", 0.0)
        assert len({o["name"] for o in cfg["constraints"]["obstacles"]}) == len(cfg["constraints"]["obstacles"])


@pytest.mark.parametrize("key", [("points", 4), ("joints", "planar"), ("joints", "panda"), ("obstacles", 0),
                                 ("obstacles", 20), ("nodes", 121), ("points_cl", 9)])
def test_chaosplan_check_accepts_the_configs(key: tuple[str, Any], configs: dict[tuple[str, Any], dict[str, Any]],
                                             tmp_path: Path) -> None:
    path = tmp_path / "config.yaml"
    path.write_text(yaml.safe_dump(json.loads(json.dumps(configs[key])), sort_keys=False))
    assert cli.main(["check", str(path)]) == 0
