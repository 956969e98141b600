"""Tests of ``chaosplan batch`` (chaosplan.batch), run serially: no Dask needed.

Bad ``--set`` input is refused before any case runs, naming the key; a batch with a
bad config and a case that IPOPT fails completes the others and reports both; a
resumed batch solves no finished case again (counted by wrapping the runner's
``run_scenario``, and checked on the files); every field of ``batch.csv`` and
``batch.json`` is documented. The cases are the deterministic time-optimal
pick-and-place with 31 nodes and 10 control points (a fraction of a second each).
"""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Any

import pytest
import yaml
from conftest import CONFIGS, REPO, config_dict

from chaosplan import runner
from chaosplan.batch import STATUS_EXIT, parse_set, plan_cases
from chaosplan.cli import main
from chaosplan.errors import ConfigError

STD = "uncertainty.parameters[0].distribution.std"


def cheap_config(folder: Path, name: str = "det", **solver: Any) -> Path:
    d = config_dict(CONFIGS / "pick_place_inverse_time_deterministic.yaml")
    d["trajectory"].update(n_nodes=31, n_ctrl=10)
    d["gpc"].update(n_points=3)
    d["solver"].update(solver)
    path = folder / f"{name}.yaml"
    path.write_text(yaml.safe_dump(d, sort_keys=False))
    return path


def bad_config(folder: Path) -> Path:
    d = config_dict(CONFIGS / "pick_place_inverse_time_deterministic.yaml")
    d["trajectory"]["n_knots"] = 3  # not a key of the schema
    path = folder / "bad.yaml"
    path.write_text(yaml.safe_dump(d, sort_keys=False))
    return path


def rows(out: Path) -> dict[str, dict[str, str]]:
    with (out / "batch.csv").open() as fh:
        return {r["case"]: r for r in csv.DictReader(fh)}


# --------------------------------------------------------------------------- --set input
def test_parse_set_values_and_paths() -> None:
    o = parse_set(f"{STD}=0.1, 0.2,1e-3,pi/6,0.2")
    assert o.path == ("uncertainty", "parameters", 0, "distribution", "std")
    assert o.values == (0.1, 0.2, 1e-3, pytest.approx(0.5235987755982988)) and o.texts == ("0.1", "0.2", "1e-3", "pi/6")
    assert parse_set("task.qf=[0, 1],[1.5, 0]").values == ([0, 1], [1.5, 0])
    assert parse_set("trajectory.n_nodes=31,41").values == (31, 41)
    assert parse_set("constraints.joint_limits=true,false").values == (True, False)
    assert parse_set("task.qf[1]=0").path == ("task", "qf", 1)
    for text, what in [
        ("novalue", "expected KEY.PATH=V1,V2"),
        ("=1", "expected KEY.PATH=V1,V2"),
        ("a..b=1", "a key path is names joined by '.'"),
        ("a[x]=1", "a key path"),
        (f"{STD}=0.1,,0.2", "an empty value"),
        (f"{STD}=nan", "'nan' is not a finite number"),
        (f"{STD}=-inf", "'-inf' is not a finite number"),
        (f"{STD}=.inf", "is not a finite number"),
        (f"{STD}=1e400", "'1e400' is not a finite number"),
        (f"{STD}=[1, .nan]", "is not a finite number"),
        ("task.qf=[1", "is not a value"),
    ]:
        with pytest.raises(ConfigError, match=what):
            parse_set(text)


def test_set_keys_are_checked_against_every_config(tmp_path: Path) -> None:
    cfg = cheap_config(tmp_path)
    for text, key, what in [
        ("solver.max_itr=3", "solver.max_itr", "unknown key"),
        ("foo.bar=1", "foo.bar", "foo: unknown key"),
        ("uncertainty.parameters[2].distribution.std=1", "uncertainty.parameters[2].distribution.std", "has 1 entry, no [2]"),
        ("uncertainty.parameters[0].distribution.sdt=1", "uncertainty.parameters[0].distribution.sdt", "unknown field(s) 'sdt'"),
        ("task.q0[0].x=1", "task.q0[0].x", "is a value, not a section"),
        (f"{STD}=0.1,-1", STD, "need std > 0"),
        ("trajectory.n_nodes=41.5", "trajectory.n_nodes", "valid integer"),
    ]:
        with pytest.raises(ConfigError) as e:
            plan_cases([cfg], [text])
        assert e.value.path == f"--set {key}" and what in str(e.value), str(e.value)
    with pytest.raises(ConfigError, match="given twice"):
        plan_cases([cfg], ["trajectory.n_nodes=31", "trajectory.n_nodes=41"])
    # A key the file does not set but the schema has is fine (the section is created).
    cases = plan_cases([cfg], ["solver.max_iter=50,60", "trajectory.n_nodes=31,41"])
    assert [c.name for c in cases] == ["det__max_iter=50__n_nodes=31", "det__max_iter=50__n_nodes=41",
                                       "det__max_iter=60__n_nodes=31", "det__max_iter=60__n_nodes=41"]
    assert cases[3].resolved["solver"]["max_iter"] == 60 and cases[3].resolved["trajectory"]["n_nodes"] == 41


@pytest.mark.parametrize("argv, key, what", [
    (["--set", "solver.max_itr=3"], "--set solver.max_itr", "unknown key"),
    (["--set", f"{STD}=0.1,inf"], f"--set {STD}", "'inf' is not a finite number"),
    (["--set", "trajectory.n_nodes"], "--set", "expected KEY.PATH=V1,V2"),
])
def test_cli_bad_set_exits_2_before_any_case(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture,
                                             argv: list[str], key: str, what: str) -> None:
    monkeypatch.setattr(runner, "run_scenario", lambda *a, **k: pytest.fail("a case ran"))
    out = tmp_path / "out"
    assert main(["batch", str(cheap_config(tmp_path)), "--out", str(out), *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"chaosplan: error: {key}") and what in err[0], err
    assert not out.exists()


def test_workers_without_dask_is_a_clear_error(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture) -> None:
    from chaosplan import distributed

    monkeypatch.setattr(distributed, "dask_available", lambda: False)
    cfg = cheap_config(tmp_path)
    for flag in (["--workers", "2"], ["--scheduler", "tcp://127.0.0.1:8786"]):
        assert main(["batch", str(cfg), "--out", str(tmp_path / "o"), *flag]) == 2
        err = capsys.readouterr().err
        assert "not installed" in err and 'pip install "chaosplan[distributed]"' in err and flag[0] in err
    assert main(["batch", str(cfg), "--out", str(tmp_path / "o"), "--workers", "0"]) == 2
    assert "--workers must be an integer >= 1" in capsys.readouterr().err


# --------------------------------------------------------------------------- running and resuming
@pytest.mark.slow
def test_batch_records_failures_completes_the_rest_and_resumes(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                               capsys: pytest.CaptureFixture) -> None:
    solved: list[str] = []
    real = runner.run_scenario

    def counting(scn, *args, **kwargs):  # type: ignore[no-untyped-def]
        solved.append(f"{scn.config.solver.max_iter}/{scn.config.trajectory.n_nodes}")
        return real(scn, *args, **kwargs)

    monkeypatch.setattr(runner, "run_scenario", counting)
    cfg, bad = cheap_config(tmp_path), bad_config(tmp_path)
    out = tmp_path / "out"
    argv = ["batch", str(cfg), str(bad), "--out", str(out), "--no-plots", "--no-html", "--set", "solver.max_iter=2,300"]
    assert main(argv) == 5
    err = capsys.readouterr().err
    assert "1 of 4 cases ok" in err and "det__max_iter=2: solver_failed (Maximum_Iterations_Exceeded)" in err
    assert "bad__max_iter=300: invalid" in err and err.strip().splitlines()[-1].startswith("chaosplan: error: 3 of 4 cases failed")
    assert sorted(solved) == ["2/31", "300/31"]
    table = rows(out)
    ok, failed = table["det__max_iter=300"], table["det__max_iter=2"]
    assert ok["status"] == "ok" and ok["exit"] == "0" and ok["solver_status"] == "Solve_Succeeded" and ok["skipped"] == "False"
    assert float(ok["t_f"]) == pytest.approx(float(ok["objective"])) and int(ok["iterations"]) > 2
    assert float(ok["wall_time"]) >= float(ok["solve_time"]) > 0 and ok["overrides"] == "solver.max_iter=300"
    assert failed["status"] == "solver_failed" and failed["exit"] == str(STATUS_EXIT["solver_failed"]) == "3"
    assert failed["iterations"] == "2" and failed["objective"] == "" and "IPOPT failed" in failed["message"]
    for name in ("bad__max_iter=2", "bad__max_iter=300"):
        assert table[name]["status"] == "invalid" and table[name]["exit"] == "2"
        assert "trajectory.n_knots: unknown key" in table[name]["message"]
    result = json.loads((out / "det__max_iter=300" / "result.json").read_text())
    assert result["t_f"] == pytest.approx(float(ok["t_f"]), rel=1e-9)
    assert yaml.safe_load((out / "det__max_iter=300" / "config.yaml").read_text())["solver"]["max_iter"] == 300
    assert not (out / "det__max_iter=2" / "result.json").exists()
    doc = json.loads((out / "batch.json").read_text())
    assert doc["format"] == "chaosplan.batch/1" and doc["sets"] == {"solver.max_iter": [2, 300]}
    assert (doc["n_cases"], doc["n_ok"], doc["n_failed"], doc["n_skipped"], doc["n_pending"]) == (4, 1, 3, 0, 0)
    assert doc["engine"]["kind"] == "serial" and [c["case"] for c in doc["cases"]] == list(table)

    # Resumed: the finished case is not solved again (its files untouched); the one without result.json is.
    done = out / "det__max_iter=300" / "result.json"
    stamp, text = done.stat().st_mtime_ns, done.read_text()
    solved.clear()
    assert main(argv) == 5
    assert solved == ["2/31"] and done.stat().st_mtime_ns == stamp and done.read_text() == text
    again = rows(out)
    assert again["det__max_iter=300"]["skipped"] == "True" and again["det__max_iter=300"]["status"] == "ok"
    assert again["det__max_iter=300"]["t_f"] == ok["t_f"]
    capsys.readouterr()

    # A grid with one more value runs only the new case; a changed config runs its case again.
    solved.clear()
    assert main([*argv[:-1], "solver.max_iter=300,400", "--quiet"]) == 5  # the bad config's cases stay invalid
    assert solved == ["400/31"]
    d = yaml.safe_load(cfg.read_text())
    d["trajectory"]["n_nodes"] = 33
    cfg.write_text(yaml.safe_dump(d))
    solved.clear()
    assert main(["batch", str(cfg), "--out", str(out), "--no-plots", "--no-html", "--set", "solver.max_iter=300", "--quiet"]) == 0
    assert solved == ["300/33"]
    assert yaml.safe_load(done.with_name("config.yaml").read_text())["trajectory"]["n_nodes"] == 33
    assert not any(p.name.startswith(".") for p in out.rglob("*"))  # no temporary file left


# --------------------------------------------------------------------------- documentation
@pytest.mark.slow
def test_outputs_doc_has_every_batch_field(tmp_path: Path) -> None:
    from test_docs import _rows, _section, documented, field_paths

    from chaosplan.batch import run_batch

    batch = run_batch([cheap_config(tmp_path), bad_config(tmp_path)], tmp_path / "out", plots=False, html=False)
    assert [r.status for r in batch.records] == ["ok", "invalid"]
    text = (REPO / "docs" / "outputs.md").read_text()
    section = _section(text, "batch.json")
    table = _rows(section)
    data = json.loads((tmp_path / "out" / "batch.json").read_text())
    missing = [".".join(p) for p in dict.fromkeys(field_paths(data)) if not documented(p, section, table)]
    assert not missing, f"docs/outputs.md, section batch.json, does not document: {missing}"
    with (tmp_path / "out" / "batch.csv").open() as fh:
        columns = next(csv.reader(fh))
    missing = [c for c in columns if not documented(("cases[]", c), section, table)]
    assert not missing, f"docs/outputs.md, section batch.json, has no row for the batch.csv columns: {missing}"


@pytest.mark.slow
def test_outputs_doc_has_the_validation_draws_and_engine(tmp_path: Path) -> None:
    """validation.json's draws, engine and seconds_draws (written by every validation, serial or on Dask)."""
    from test_docs import _rows, _section, documented, field_paths

    from chaosplan.run_writer import run_config
    from chaosplan.validation import validate_run, write_validation

    run_config(cheap_config(tmp_path), tmp_path / "run", plots=False, html=False)
    write_validation(validate_run(tmp_path / "run", 12), plots=False)
    data = json.loads((tmp_path / "run" / "validation.json").read_text())
    section = _section((REPO / "docs" / "outputs.md").read_text(), "validation.json")
    table = _rows(section)
    new = [p for p in dict.fromkeys(field_paths(data)) if p[0] in ("draws", "engine", "seconds_draws")]
    assert len(new) >= 8
    missing = [".".join(p) for p in new if not documented(p, section, table)]
    assert not missing, f"docs/outputs.md, section validation.json, does not document: {missing}"
