"""``chaosplan certify`` (issue 13): chance constraints' alpha, the certify loop, its between-node repair and exit status.

The alphas are checked against independent facts (the two-point law on which Cantelli's bound is
tight; Monte Carlo of a quantity affine in a uniform parameter). The loop runs on small variants of
the Sec. 5.2 pick-and-place (few nodes, few control points, a few hundred draws); a certified plan is
then validated afresh with another seed and more draws, and the uncertified first plan of the same
config is shown to fail that same check (the check can fail).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from chaosplan.certify import _Uncertifiable, _tighten_variance, certify
from chaosplan.cli import EXIT_ERROR, EXIT_UNCERTIFIED, main
from chaosplan.config import parse_config
from chaosplan.errors import ConfigError
from chaosplan.pce.distributions import Normal, Uniform
from chaosplan.pce.statistics import cantelli_alpha, surrogate_alpha
from chaosplan.scenario import build_scenario
from chaosplan.validation import validate_run

from conftest import UNCERTAIN_CONFIG, config_dict


# --------------------------------------------------------------------------- alpha of constraints.chance
@pytest.mark.parametrize("p", [0.5, 0.75, 0.9, 0.95, 0.99])
def test_cantelli_alpha_is_its_closed_form_and_tight(p: float) -> None:
    a = cantelli_alpha(p)
    assert a == pytest.approx(math.sqrt(p / (1 - p)), rel=1e-15)
    # Cantelli's bound is attained by the two-point law X = a w.p. 1/(1+a^2), -1/a otherwise (mean 0, std 1):
    # P(X < mu + a sigma) is then exactly p, so no smaller alpha is distribution-free.
    w = 1.0 / (1.0 + a * a)
    values, probs = np.array([a, -1.0 / a]), np.array([w, 1.0 - w])
    mean = float(probs @ values)
    std = math.sqrt(float(probs @ (values - mean) ** 2))
    assert mean == pytest.approx(0.0, abs=1e-12) and std == pytest.approx(1.0, rel=1e-12)
    assert float(probs[values < mean + a * std - 1e-12].sum()) == pytest.approx(p, rel=1e-12)


def test_surrogate_alpha_is_the_standardized_quantile() -> None:
    assert surrogate_alpha(0.95, [Uniform.from_mean_std(1.0, 0.5)]) == pytest.approx(0.45 * math.sqrt(12.0), rel=1e-12)
    assert surrogate_alpha(0.95, [Normal(0.0, 2.0)]) == pytest.approx(1.6448536269514722, rel=1e-9)
    # a quantity affine in the parameter (either sign) holds below mu + alpha sigma in a fraction p of draws
    rng = np.random.default_rng(3)
    theta = Uniform.from_mean_std(1.0, 0.5).sample(400_000, rng)
    a = surrogate_alpha(0.9, [Uniform.from_mean_std(1.0, 0.5)])
    for x in (2.0 + 3.0 * theta, 1.0 - 0.5 * theta):
        assert np.mean(x <= x.mean() + a * x.std()) == pytest.approx(0.9, abs=0.003)
    with pytest.raises(ConfigError, match="constraints.chance.method"):
        surrogate_alpha(0.9, [])


def _chance_config(**chance: object) -> dict:
    d = config_dict(UNCERTAIN_CONFIG)
    del d["constraints"]["alpha"]
    d["constraints"]["chance"] = chance
    return d


def test_chance_sets_alpha_of_the_scenario_and_the_run_folder_keeps_it_implicit() -> None:
    from chaosplan.runner import run_folder_config

    for method, expected in (("cantelli", math.sqrt(0.95 / 0.05)), ("surrogate", 0.45 * math.sqrt(12.0))):
        cfg = parse_config(_chance_config(probability=0.95, method=method))
        scn = build_scenario(cfg, UNCERTAIN_CONFIG.parent)
        assert scn.alpha == pytest.approx(expected, rel=1e-12)
        assert scn.config.constraints.alpha == pytest.approx(expected, rel=1e-12)  # what evaluation and validation read
        data = run_folder_config(scn)
        assert "alpha" not in data["constraints"] and data["constraints"]["chance"]["method"] == method
        again = build_scenario(parse_config(data), UNCERTAIN_CONFIG.parent)  # config.yaml gives the same alpha
        assert again.alpha == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize(
    "edit, key",
    [
        (lambda d: d["constraints"].update(alpha=2.0), "constraints.alpha"),
        (lambda d: d["constraints"]["chance"].update(probability=1.0), "constraints.chance.probability"),
        (lambda d: d["constraints"]["chance"].update(probability=float("nan")), "constraints.chance.probability"),
        (lambda d: d["constraints"]["chance"].update(method="chebyshev"), "constraints.chance.method"),
        (lambda d: d["constraints"]["chance"].update(level=0.9), "constraints.chance.level"),
        (lambda d: d["constraints"].update(joint_limit_margin=-0.1), "constraints.joint_limit_margin"),
        (lambda d: d["constraints"].update(velocity_limit_margin="fast"), "constraints.velocity_limit_margin"),
    ],
)
def test_bad_chance_and_margins_name_the_key(edit, key: str) -> None:
    d = _chance_config(probability=0.9)
    edit(d)
    with pytest.raises(ConfigError) as exc:
        parse_config(d)
    assert exc.value.path == key or str(exc.value).startswith(key)


def test_limit_margins_shrink_the_nlp_limits() -> None:
    d = config_dict(UNCERTAIN_CONFIG)
    d["constraints"].update(joint_limit_margin=0.25, velocity_limit_margin=1.5)
    scn = build_scenario(parse_config(d), UNCERTAIN_CONFIG.parent)
    plain = build_scenario(parse_config(config_dict(UNCERTAIN_CONFIG)), UNCERTAIN_CONFIG.parent)
    nv = scn.nv
    np.testing.assert_allclose(scn.state_upper[:nv], plain.state_upper[:nv] - 0.25)
    np.testing.assert_allclose(scn.state_lower[nv:], plain.state_lower[nv:] + 1.5)
    d["constraints"]["velocity_limit_margin"] = 1e3
    with pytest.raises(ConfigError, match="constraints.velocity_limit_margin"):
        build_scenario(parse_config(d), UNCERTAIN_CONFIG.parent)


def test_a_variance_bound_that_would_close_is_uncertifiable() -> None:
    class Cfg:  # the planned scenario's terminal bound
        class config:
            class terminal:
                variance_max = 0.01

    claim = {"name": "terminal_variance", "bound": 0.01, "predicted": 0.01, "mc": 0.03, "ci": [0.025, 0.036]}
    with pytest.raises(_Uncertifiable, match="terminal_variance"):
        _tighten_variance({}, Cfg, claim)


def test_std_interval_of_a_deterministic_quantity_is_zero() -> None:
    """10000 equal draws (an inverse plan's joint velocity): round-off once gave an interval up to 2.6e6."""
    from chaosplan.validation import std_interval

    s, lo, hi = std_interval(np.full((10000, 3), 1.819774715151912))
    assert np.all(s == 0.0) and np.all(lo == 0.0) and np.all(hi == 0.0)
    x = np.random.default_rng(1).uniform(size=(400, 2)) * 1e-9 + 5.0  # a real (if small) spread keeps its interval
    s, lo, hi = std_interval(x)
    assert np.all(lo < s) and np.all(s < hi) and np.all(s > 1e-10)


def test_a_terminal_mean_off_the_goal_refines_the_transcription_or_raises_the_order() -> None:
    """More nodes where the run's transcription check failed (the NLP's states are the error), else a higher gPC order."""
    from chaosplan.certify import _repairs
    from chaosplan.runner import run_folder_config

    scn = build_scenario(parse_config(config_dict(UNCERTAIN_CONFIG)), UNCERTAIN_CONFIG.parent)  # order 2, 9 roots, 121 nodes
    claim = {"name": "terminal_mean", "kind": "statistical", "verdict": "fail"}
    for passed, key, to in ((False, "trajectory.n_nodes", 241), (True, "gpc.order, gpc.n_points", [3, 12])):
        planned = run_folder_config(scn)
        result = {"checks": {"transcription": {"passed": passed, "detail": "max |q_NLP - q_replay| = 0.004 rad"}}}
        state = {"node_doublings": 0, "order_raises": 0}
        changes = _repairs([claim], planned, scn, scn, None, result, state, 1e-6)
        assert [c["key"] for c in changes] == [key] and changes[0]["to"] == to
        assert parse_config(planned)  # the repaired config validates


# --------------------------------------------------------------------------- the loop (NLP solves)
def _small_config(tmp_path: Path, n_nodes: int = 31) -> Path:
    """Sec. 5.2 with a short spline and few nodes: a second to solve, milliseconds a draw."""
    d = config_dict(UNCERTAIN_CONFIG)
    d["name"] = f"pick_place_small_{n_nodes}"
    d["trajectory"].update(n_ctrl=8, n_nodes=n_nodes)
    d["gpc"].update(order=1, n_points=3)  # the torques are affine in the payload mass: order 1 is exact
    path = tmp_path / f"small_{n_nodes}.yaml"
    path.write_text(yaml.safe_dump(d))
    return path


@pytest.mark.slow
def test_certified_plan_holds_on_a_fresh_larger_monte_carlo(tmp_path: Path) -> None:
    cert = certify(_small_config(tmp_path), tmp_path / "out", samples=300, max_rounds=6, seed=10)
    d = json.loads((tmp_path / "out" / "certificate.json").read_text())
    assert cert.certified and d["certified"] and d["reason"] is None, d["reason"]
    assert d["n_samples"] == 300 and d["confidence"] == 0.95 and all(c["verdict"] == "pass" for c in d["claims"])
    assert len(d["rounds"]) >= 2  # the first plan, made on the surrogate alone, is not certified
    assert d["objective"]["after"] > d["objective"]["before"]  # certification costs time
    assert d["grid"]["n_grid"] >= 401 and (d["grid"]["n_grid"] - 1) % (d["grid"]["n_nodes"] - 1) == 0

    def fresh(folder: Path) -> dict:
        rep = validate_run(folder, 1500, seed=12345, confidence=0.95)
        return {k: e for k, e in rep.data["constraints"]["per_draw"].items()}

    final = fresh(tmp_path / "out")
    first = fresh(tmp_path / "out" / "round_0")  # the same claims, the uncertified plan: the check can fail
    for name in ("torque_upper", "torque_lower"):
        assert final[name]["verdict"] == "pass", (name, final[name]["alpha_margin_mc_range"])
    assert any(first[name]["verdict"] != "pass" for name in ("torque_upper", "torque_lower"))
    assert all(e["verdict"] == "pass" for e in final.values())


@pytest.mark.slow
def test_fine_grid_catches_a_coarse_node_grid_and_repairs_it(tmp_path: Path) -> None:
    """7 nodes: the plan holds mu +/- sigma at its nodes and breaks it by 18 N m between them. The run itself
    catches it on its dense grid: the backed-off NLP is infeasible (a 27 N m back-off of a 10 N m bound),
    so it doubles the nodes and refines again; certify takes the 13 nodes, solves again from that plan on a
    fine grid that holds them, and validates a plan that already holds."""
    cert = certify(_small_config(tmp_path, n_nodes=7), tmp_path / "out", samples=200, max_rounds=6, seed=3)
    d = cert.data
    refined = d["rounds"][0]["refined_nodes"]
    assert refined["from"] == 7 and refined["to"] == 13 and [f["n_nodes"] for f in refined["failed_solves"]] == [7]
    assert "Infeasible" in refined["failed_solves"][0]["error"]
    refinement = json.loads((tmp_path / "out" / "round_0" / "result.json").read_text())["refinement"]
    assert d["rounds"][0]["n_nodes"] == 13 and refinement["converged"] and refinement["n_nodes"] == 13
    assert cert.certified, cert.reason
    assert d["grid"]["n_nodes"] > 7 and d["grid"]["n_grid"] >= 401
    assert (d["grid"]["n_grid"] - 1) % (d["grid"]["n_nodes"] - 1) == 0  # the nodes are on the grid
    final = {c["name"]: c for c in d["claims"]}
    assert all(final[name]["verdict"] == "pass" for name in ("torque_upper", "torque_lower"))
    # between the nodes, on the fine grid: the final plan's own surrogate (trajectories.npz) and the Monte Carlo
    # band keep mu +/- sigma inside the claimed +/-10 N m at every one of the grid's times
    z = np.load(tmp_path / "out" / "validation.npz")
    assert z["t"].size == d["grid"]["n_grid"]
    for mean, std in ((z["pred_tau_mean"], z["pred_tau_std"]), (z["mc_tau_mean"], z["mc_tau_std"])):
        assert np.all(mean + std <= z["tau_upper"] + 1e-6) and np.all(mean - std >= z["tau_lower"] - 1e-6)
    assert np.all(z["tau_upper"] == 10.0) and np.all(z["tau_lower"] == -10.0)


@pytest.mark.slow
def test_chance_constraints_are_certified_with_the_probability_measured_beside_the_target(tmp_path: Path) -> None:
    d = yaml.safe_load(_small_config(tmp_path).read_text())
    del d["constraints"]["alpha"]
    d["constraints"]["chance"] = {"probability": 0.8, "method": "surrogate"}
    (tmp_path / "chance.yaml").write_text(yaml.safe_dump(d))
    cert = certify(tmp_path / "chance.yaml", tmp_path / "out", samples=300, max_rounds=6, seed=5)
    assert cert.certified, cert.reason
    data = cert.data
    assert data["chance"] == {"probability": 0.8, "method": "surrogate", "alpha": pytest.approx(0.3 * math.sqrt(12.0))}
    chance = [c for c in data["claims"] if c["kind"] == "chance"]
    bounds = [c for c in data["claims"] if c["kind"] == "bound"]
    assert len(chance) == len(bounds) and {c["of"] for c in chance} == {c["name"] for c in bounds}
    for c in chance:
        assert c["probability_target"] == 0.8 and c["probability_ci"][0] >= 0.8 and c["verdict"] == "pass"
    # independently: a fresh, larger draw of robots keeps each torque bound in at least 80 % of them
    rep = validate_run(tmp_path / "out", 1000, seed=777)
    for name in ("torque_upper", "torque_lower"):
        assert rep.data["constraints"]["per_draw"][name]["rate_ci"][0] >= 0.8


@pytest.mark.slow
def test_uncertifiable_claim_gives_its_exit_status(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out"
    code = main(["certify", str(_small_config(tmp_path, n_nodes=11)), "--out", str(out), "--samples", "100",
                 "--max-rounds", "1", "--no-plots", "--no-html", "--quiet"])
    err = capsys.readouterr().err
    assert code == EXIT_UNCERTIFIED == 6
    d = json.loads((out / "certificate.json").read_text())
    assert d["certified"] is False and d["status"] == "uncertified"
    failing = [c["name"] for c in d["claims"] if c["verdict"] != "pass"]
    assert failing and all(name in d["reason"] for name in failing)
    assert "not certified" in err and failing[0] in err
    assert (out / "plan.json").is_file() and (out / "round_0" / "validation.json").is_file()


def test_certify_bad_arguments_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cfg = _small_config(tmp_path)
    for extra in (["--samples", "5"], ["--samples", "100", "--max-rounds", "0"], ["--samples", "100", "--confidence", "1.5"]):
        assert main(["certify", str(cfg), "--out", str(tmp_path / "o"), *extra]) == EXIT_ERROR
    bad = yaml.safe_load(cfg.read_text())
    bad["constraints"]["chance"] = {"probability": 0.9}
    (tmp_path / "bad.yaml").write_text(yaml.safe_dump(bad))
    assert main(["certify", str(tmp_path / "bad.yaml"), "--out", str(tmp_path / "o"), "--samples", "100"]) == EXIT_ERROR
    assert "constraints.alpha" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()
