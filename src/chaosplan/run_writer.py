"""Writing a run folder: the files ``chaosplan run`` leaves, ``result.json`` last.

:func:`write_outputs` writes what :func:`chaosplan.runner.run_scenario` produced:
``trajectories.npz``, ``plan.json``, ``scene.json``, ``config.yaml`` (the validated
config, :func:`chaosplan.runner.run_folder_config`), the plots and ``plan.html`` (the viewer's page,
:func:`write_viewer_html`), then ``result.json``, whose presence says the run finished.
:mod:`chaosplan.run_folder` reads them back. The writer sits above both the runner and
the viewer, so that planning imports no visualisation (the plots and the viewer are
imported here, at the edge, only when asked for).
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import TextIO

import yaml

from chaosplan.config import load_config
from chaosplan.output import atomic_write, write_json
from chaosplan.robot import Robot
from chaosplan.run_folder import scene_dict
from chaosplan.runner import RunResult, run_folder_config, run_scenario
from chaosplan.scenario import Scenario, build_scenario
from chaosplan.trajectories import Trajectories

__all__ = ["run_config", "write_outputs", "write_viewer_html"]


def write_viewer_html(out_dir: str | Path, robot: Robot | None = None) -> Path | None:
    """Write ``plan.html``, the self-contained meshcat viewer of the run in ``out_dir``.

    Args:
        out_dir: A run folder holding ``plan.json``, ``trajectories.npz`` and ``scene.json``.
        robot: The plan's robot, if loaded already.

    Returns:
        The file written, or None (after a one-line note on stderr) when meshcat
        is not installed: the planner does not need it.
    """
    from chaosplan.viewer import MeshcatNotInstalledError, load_run_folder, write_html  # visualisation at the edge

    try:
        return write_html(load_run_folder(out_dir, robot=robot), Path(out_dir) / "plan.html")
    except MeshcatNotInstalledError as exc:
        print(f"chaosplan: note: plan.html not written: {exc}", file=sys.stderr)
        return None


def _write_config_yaml(path: Path, scn: Scenario) -> Path:
    """Write :func:`~chaosplan.runner.run_folder_config` as YAML, atomically."""
    text = (
        f"# The validated config of run {scn.config.name!r}, written by 'chaosplan run'\n"
        "# ('chaosplan validate' rebuilds the scenario from it; see docs/outputs.md).\n"
        + yaml.safe_dump(run_folder_config(scn), sort_keys=False, default_flow_style=None)
    )
    atomic_write(path, lambda fh: fh.write(text))
    return path


def write_outputs(res: RunResult, out_dir: str | Path, plots: bool = True, html: bool = True) -> list[Path]:
    """Write the run's files into ``out_dir``.

    trajectories.npz, plan.json, scene.json and config.yaml (the validated config,
    :func:`~chaosplan.runner.run_folder_config`: what ``chaosplan validate`` rebuilds the scenario
    from), then (optionally) the plots and plan.html (the viewer, skipped with a
    note if meshcat is not installed), and result.json last.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written = [
        Trajectories.from_arrays(res.evaluation.arrays).to_npz(out / "trajectories.npz"),  # the one definition of the file
        write_json(out / "plan.json", res.plan.to_dict()),
        write_json(out / "scene.json", scene_dict(res.scenario)),
        _write_config_yaml(out / "config.yaml", res.scenario),
    ]
    if plots:
        from chaosplan.plots import write_plots  # visualisation at the edge

        cfg = res.scenario.config
        written += write_plots(
            out,
            res.evaluation.arrays,
            res.scenario.robot.model,
            obstacles=res.scenario.obstacles,
            half_spaces=[h.model_dump() for h in cfg.constraints.half_spaces],
            title=f"{cfg.name} ({cfg.mode})",
        )
    if html:
        page = write_viewer_html(out, robot=res.scenario.robot)
        if page is not None:
            written.append(page)
    # result.json last: its presence says the run finished.
    written.append(write_json(out / "result.json", res.result))
    return written


def run_config(
    path: str | Path, out_dir: str | Path, progress: TextIO | None = None, plots: bool = True, html: bool = True
) -> RunResult:
    """Load, solve and write one config."""
    cfg, base = load_config(path)
    res = run_scenario(build_scenario(cfg, base), progress=progress)
    write_outputs(res, out_dir, plots=plots, html=html)
    return res
