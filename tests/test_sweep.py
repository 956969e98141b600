"""Tests of chaosplan.sweep and ``chaosplan sweep``: the effort / terminal-variance front.

The solving tests use a cheap variant of ``configs/pick_place_forward_variance.yaml``
(gPC order 2 with 6 points, 41 nodes; built as a dict from the
YAML as ``conftest.py`` does). The front is checked on the replayed statistics: a
weighted sum with larger weight on the variance cannot have more variance and less
effort; the effort column is checked against an independent quadrature of the
plan file, the variance column against the run's own result file and against the
per-joint std columns.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Any

import matplotlib.image
import numpy as np
import pytest
import yaml
from conftest import CONFIGS, config_dict, scenario_from_dict
from scipy.interpolate import BSpline

from chaosplan import sweep as sweep_module
from chaosplan.cli import main
from chaosplan.errors import ConfigError, PlanningError
from chaosplan.sweep import (
    SweepResult,
    non_dominated,
    pareto_scenario,
    parse_weights,
    run_sweep,
)

VARIANCE_CONFIG = CONFIGS / "pick_place_forward_variance.yaml"
WEIGHTS = [0.0, 30.0, 1.0e4]


def cheap_config() -> dict[str, Any]:
    """The variance-optimal pick-and-place, made cheap: order 2 (6 points), 41 nodes (the config's 16 control points)."""
    d = config_dict(VARIANCE_CONFIG)
    d["gpc"].update(order=2, n_points=6)
    d["trajectory"].update(n_nodes=41)
    return d


def write_config(d: dict[str, Any], folder: Path) -> Path:
    path = folder / f"{d['name']}.yaml"
    path.write_text(yaml.safe_dump(d, sort_keys=False))
    return path


@pytest.fixture(scope="module")
def swept(tmp_path_factory: pytest.TempPathFactory) -> tuple[SweepResult, Path]:
    """The cheap config swept over WEIGHTS (given out of order), with run folders."""
    out = tmp_path_factory.mktemp("sweep")
    res = run_sweep(scenario_from_dict(cheap_config()), [WEIGHTS[2], WEIGHTS[0], WEIGHTS[1]], out, n_grid=201)
    return res, out


# --------------------------------------------------------------------------- input, no solving


def test_parse_weights() -> None:
    assert parse_weights("100, 0,10,1e3,10") == [0.0, 10.0, 100.0, 1000.0]
    assert parse_weights([2, 1]) == [1.0, 2.0]
    for bad, what in (("", "at least one"), (" ", "at least one"), ([], "at least one"), ("1,-2", ">= 0"),
                      ("1,nan", ">= 0"), ("inf", ">= 0"), ("1,x", "'x' is not a number"), ("1,,2", "not a number")):
        with pytest.raises(ConfigError, match=what) as e:
            parse_weights(bad)
        assert e.value.path == "--weights"


def test_non_dominated_closed_form() -> None:
    effort = [1.0, 2.0, 3.0, 2.5, 2.0 * (1 + 1e-9)]
    variance = [3.0, 2.0, 1.0, 2.5, 2.0]
    # (2.5, 2.5) is dominated by (2, 2); the round-off twin of (2, 2) dominates nothing and is not dominated.
    assert non_dominated(effort, variance) == [True, True, True, False, True]
    assert non_dominated([1.0], [1.0]) == [True]
    assert non_dominated([], []) == []


def test_pareto_scenario_replaces_the_objective_only() -> None:
    scn = scenario_from_dict(cheap_config())
    scn_w = pareto_scenario(scn, 30.0)
    assert scn_w.config.objective.terms == {"effort": 1.0, "terminal_variance": 30.0}
    assert scn_w.config.name == "pick_place_forward_variance_w30"
    for key in ("terminal", "constraints", "gpc", "trajectory", "task", "solver", "uncertainty"):
        assert getattr(scn_w.config, key) == getattr(scn.config, key), key
    assert scn.config.objective.terms == {"terminal_variance": 1.0, "effort": 1.0e-4}  # the original is untouched
    assert scn_w.gpc is scn.gpc and scn_w.robot is scn.robot


def test_configs_without_terminal_variance_are_refused() -> None:
    inverse = scenario_from_dict(config_dict(CONFIGS / "pick_place_inverse_time.yaml"))
    with pytest.raises(ConfigError, match="formulation 'inverse'.*deterministic") as e:
        run_sweep(inverse, [1.0])
    assert e.value.path == "formulation"
    deterministic = scenario_from_dict(config_dict(CONFIGS / "pick_place_forward_effort_deterministic.yaml"))
    with pytest.raises(ConfigError, match="mode 'uncertain'"):
        pareto_scenario(deterministic, 1.0)


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--weights", ""], "--weights: needs at least one weight"),
        (["--weights", "1,-1"], "--weights: every weight must be finite and >= 0"),
        (["--weights", "1,a"], "'a' is not a number"),
    ],
)
def test_cli_bad_weights_exit_2(argv: list[str], message: str, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    assert main(["sweep", str(VARIANCE_CONFIG), *argv, "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("chaosplan: error: ") and message in err[0]
    assert not (tmp_path / "out").exists()


def test_cli_bad_config_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    assert main(["sweep", str(tmp_path / "missing.yaml"), "--weights", "1", "--out", str(tmp_path / "o")]) == 2
    assert "not found" in capsys.readouterr().err
    inverse = CONFIGS / "pick_place_inverse_time.yaml"
    assert main(["sweep", str(inverse), "--weights", "1", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("chaosplan: error: formulation: ") and "terminal variance" in err[-1]
    assert not (tmp_path / "o").exists()


# --------------------------------------------------------------------------- the front (solves)


@pytest.mark.slow
def test_front_is_monotone_in_the_weight(swept: tuple[SweepResult, Path]) -> None:
    """More weight on the variance: less terminal variance (replayed), more effort; every point non-dominated."""
    res, _ = swept
    pts = res.points
    assert [p.weight for p in pts] == WEIGHTS  # sorted
    assert all(p.success for p in pts) and not res.failed
    effort = np.array([p.effort for p in pts])
    var = np.array([p.terminal_variance for p in pts])
    assert np.all(np.diff(effort) > 0.0), effort
    assert np.all(np.diff(var) < 0.0), var
    assert all(p.non_dominated for p in pts)
    # A real trade: the variance-heavy plan more than halves the variance and costs clearly more effort.
    assert var[-1] < 0.5 * var[0] and effort[-1] > 1.3 * effort[0]
    for p in pts:
        # The replay (adaptive integration) and the NLP's transcribed states agree to the transcription error.
        assert p.terminal_variance == pytest.approx(p.terminal_variance_nlp, rel=0.05)
        # error 'q': the variance is the sum of the joints' terminal variances.
        assert p.terminal_variance == pytest.approx(float(np.sum(p.q_std**2)), rel=1e-12)
        assert p.terminal_mean_error < 5e-3  # the hard mean E[q(t_f)] = qf is kept at every weight


@pytest.mark.slow
def test_front_files_and_fields(swept: tuple[SweepResult, Path]) -> None:
    res, out = swept
    with (out / "pareto.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert list(rows[0]) == [
        "weight", "status", "success", "non_dominated", "effort", "terminal_variance", "terminal_variance_nlp",
        "terminal_mean_error", "q_std_joint1", "q_std_joint2", "frame_std_x", "frame_std_y", "frame_std_z",
        "t_f", "iterations", "solve_time", "max_violation",
    ]
    assert [float(r["weight"]) for r in rows] == WEIGHTS
    doc = json.loads((out / "pareto.json").read_text())
    assert doc["format"] == "chaosplan.pareto/1" and doc["name"] == "pick_place_forward_variance"
    assert doc["objective"] == "effort + weight * terminal_variance" and doc["frame"] == "tip"
    assert doc["joint_names"] == ["joint1", "joint2"]
    for row, point, p in zip(rows, doc["points"], res.points):
        assert row["status"] == point["status"] == "Solve_Succeeded" and row["success"] == "True"
        assert float(row["effort"]) == pytest.approx(point["effort"], rel=1e-9)
        assert float(row["terminal_variance"]) == pytest.approx(point["terminal_variance"], rel=1e-9)
        assert [float(row["q_std_joint1"]), float(row["q_std_joint2"])] == pytest.approx(point["q_std"], rel=1e-9)
        assert len(point["frame_std"]) == 3 and int(row["iterations"]) == point["iterations"] > 0
        assert row["max_violation"] == "" and point["max_violation"] is None
        run = out / f"w_{p.weight:g}"
        result = json.loads((run / "result.json").read_text())
        assert result["objective"]["terms"].keys() == {"effort", "terminal_variance"}
        assert result["terminal"]["family"]["error_variance"] == pytest.approx(point["terminal_variance"], rel=1e-12)
        # The effort column against an independent quadrature of the portable plan (tau spline, 2000 midpoints).
        plan = json.loads((run / "plan.json").read_text())
        assert plan["quantity"] == "tau"
        tau = BSpline(np.asarray(plan["knots"]), np.asarray(plan["control_points"]), plan["degree"])
        t = (np.arange(2000) + 0.5) * plan["t_f"] / 2000
        assert point["effort"] == pytest.approx(float(np.sum(tau(t) ** 2)) * plan["t_f"] / 2000, rel=1e-5)
        assert {"plan.json", "trajectories.npz", "scene.json", "result.json"} <= {f.name for f in run.iterdir()}
        assert not (run / "torques.png").exists()  # run plots only with run_plots
    img = matplotlib.image.imread(out / "pareto.png")
    assert img.shape[0] > 100 and float(np.var(img[..., :3])) > 0.0


@pytest.mark.slow
def test_cli_failed_weight_exits_3_after_writing(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                 capsys: pytest.CaptureFixture) -> None:
    """A failing weight is recorded with its status; the others are solved (warm-started) and written; exit 3."""
    calls: list[tuple[float, Any]] = []
    real = sweep_module.run_scenario

    def flaky(scn, progress=None, n_grid=401, warm_start=None):  # type: ignore[no-untyped-def]
        w = scn.config.objective.terms["terminal_variance"]
        calls.append((w, None if warm_start is None else warm_start.control_points))
        if w == 30.0:
            raise PlanningError("Maximum_Iterations_Exceeded", 17, 0.25)
        return real(scn, progress=progress, n_grid=n_grid, warm_start=warm_start)

    monkeypatch.setattr(sweep_module, "run_scenario", flaky)
    config = write_config(cheap_config(), tmp_path)
    out = tmp_path / "out"
    assert main(["sweep", str(config), "--weights", "1e4,30,0", "--out", str(out), "--no-runs"]) == 3
    err = capsys.readouterr().err
    assert "w = 30: Maximum_Iterations_Exceeded" in err.strip().splitlines()[-1]
    # Warm starts: none for the first weight; the failed weight and the one after start from w = 0's plan.
    assert [w for w, _ in calls] == WEIGHTS
    assert calls[0][1] is None and calls[1][1] is not None
    np.testing.assert_array_equal(calls[1][1], calls[2][1])
    with (out / "pareto.csv").open() as fh:
        rows = {float(r["weight"]): r for r in csv.DictReader(fh)}
    assert rows[30.0]["status"] == "Maximum_Iterations_Exceeded" and rows[30.0]["success"] == "False"
    assert rows[30.0]["effort"] == "" and rows[30.0]["iterations"] == "17" and float(rows[30.0]["max_violation"]) == 0.25
    assert rows[0.0]["success"] == rows[1e4]["success"] == "True"
    assert (out / "pareto.png").is_file() and not any(out.glob("w_*"))


@pytest.mark.slow
def test_cli_every_weight_failing_still_writes_the_table(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    """IPOPT stopped after 2 iterations: every weight fails with its real status; table and plot name them."""
    d = cheap_config()
    d["solver"]["max_iter"] = 2
    out = tmp_path / "out"
    assert main(["sweep", str(write_config(d, tmp_path)), "--weights", "0,1", "--out", str(out)]) == 3
    assert "2 of 2 weights failed" in capsys.readouterr().err
    doc = json.loads((out / "pareto.json").read_text())
    assert [p["status"] for p in doc["points"]] == ["Maximum_Iterations_Exceeded"] * 2
    assert all(p["iterations"] == 2 and p["effort"] is None and p["max_violation"] > 0 for p in doc["points"])
    assert (out / "pareto.png").is_file() and not any(out.glob("w_*"))
