"""The README's Python API example runs as written, and the top-level names exist."""

from __future__ import annotations

import os
import re
from pathlib import Path

import pytest

import chaosplan

ROOT = Path(__file__).resolve().parents[1]


def _readme_example() -> str:
    text = (ROOT / "README.md").read_text()
    section = text[text.index("## Python API") :]
    return re.search(r"```python\n(.*?)```", section, re.S).group(1)  # type: ignore[union-attr]


def test_every_public_name_resolves() -> None:
    for name in chaosplan.__all__:
        assert getattr(chaosplan, name) is not None, name
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        chaosplan.nope  # noqa: B018


@pytest.mark.slow
def test_readme_python_example_runs(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    (tmp_path / "configs").symlink_to(ROOT / "configs")
    cwd = os.getcwd()
    os.chdir(tmp_path)
    try:
        namespace: dict = {}
        exec(compile(_readme_example(), "README.md", "exec"), namespace)  # noqa: S102
    finally:
        os.chdir(cwd)
    result, report = namespace["result"], namespace["report"]
    assert result.solution.status == "Solve_Succeeded"
    # The first solve is the reference plan (tests/data/reference_plans.json: first_t_f); it broke |tau| <= 10
    # between its nodes, and the run's two refinement rounds backed the bounds off (t_f 1.3302 -> 1.3355 s)
    assert result.result["refinement"]["history"][0]["t_f"] == pytest.approx(1.330221656, rel=1e-6)
    assert result.plan.t_f == pytest.approx(1.335546012, rel=1e-6) and result.result["refinement"]["converged"]
    assert (tmp_path / "out" / "demo" / "result.json").is_file()
    assert report.data["n_samples"] == 50
    printed = capsys.readouterr().out.splitlines()
    assert printed[0].startswith("Solve_Succeeded t_f = 1.3355 s")


def test_load_scenario_takes_a_mapping_like_the_file() -> None:
    import yaml

    path = ROOT / "configs" / "pick_place_inverse_time_deterministic.yaml"
    a = chaosplan.load_scenario(path)
    b = chaosplan.load_scenario(yaml.safe_load(path.read_text()), base_dir=path.parent)
    assert a.config == b.config and a.robot.joint_names == b.robot.joint_names
    with pytest.raises(chaosplan.ConfigError, match="task.qf"):
        d = yaml.safe_load(path.read_text())
        d["task"]["qf"] = [0.1, float("nan")]
        chaosplan.load_scenario(d, base_dir=path.parent)
