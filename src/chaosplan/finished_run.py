"""A finished run folder with its scenario, rebuilt from the folder's ``config.yaml``.

:mod:`chaosplan.run_folder` reads a run folder without building a scenario (the
viewer and the exporter need none, and the reader sits below
:mod:`chaosplan.scenario`). What replays the plan over a family of robots
(``chaosplan validate``, ``chaosplan export`` of a forward or hybrid plan) needs the
scenario too; it is rebuilt here, one layer above both, and checked to be the
plan's (formulation and joints).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from chaosplan.config import load_config
from chaosplan.errors import ChaosplanError
from chaosplan.plan import Plan
from chaosplan.run_folder import RunFolder, RunFolderError, read_run_files, run_folder_of
from chaosplan.scenario import Scenario, build_scenario

__all__ = ["FinishedRun", "load_finished_run", "plan_scenario"]


@dataclass
class FinishedRun(RunFolder):
    """A finished :class:`~chaosplan.run_folder.RunFolder` and the scenario rebuilt from its ``config.yaml``.

    Attributes:
        scenario: The scenario of ``config.yaml`` (its robot is :attr:`robot`).
    """

    scenario: Scenario | None = None


def _rebuild_scenario(cfg_path: Path) -> Scenario:
    """The scenario of ``config.yaml``; a config that does not validate is a :class:`RunFolderError` naming the file."""
    try:
        cfg, base = load_config(cfg_path)
        return build_scenario(cfg, base)
    except ChaosplanError as exc:  # ConfigError, RobotError, DistributionError: name the file
        text = str(exc)
        raise RunFolderError(text if str(cfg_path) in text else f"{cfg_path}: {text}") from None


def plan_scenario(folder: Path, cfg_path: Path, plan: Plan) -> Scenario:
    """The scenario rebuilt from ``config.yaml``, checked to be the plan's (formulation and joints)."""
    scenario = _rebuild_scenario(cfg_path)
    cfg = scenario.config
    if plan.formulation != cfg.formulation:
        raise RunFolderError(f"{folder}: plan.json is a {plan.formulation!r} plan but config.yaml says "
                             f"formulation {cfg.formulation!r}")
    if list(plan.joint_names) != list(scenario.robot.joint_names):
        raise RunFolderError(f"{folder}: plan.json's joints {plan.joint_names} are not config.yaml's robot's "
                             f"{scenario.robot.joint_names}")
    return scenario


def load_finished_run(path: str | Path) -> FinishedRun:
    """Read a finished run folder and rebuild its scenario: the folder's robot is the scenario's.

    The files are read and checked first (:func:`~chaosplan.run_folder.read_run_files`
    with ``finished=True``), then the scenario is rebuilt (:func:`plan_scenario`), then
    the rest is read for its robot, so the errors come in the order a reader meets them.

    Raises:
        RunFolderError: As :func:`chaosplan.run_folder.load_run_folder` with
            ``finished=True``; and ``config.yaml`` failing to validate, or not being the plan's.
    """
    files = read_run_files(path, finished=True)
    scenario = plan_scenario(files.path, files.config_path, files.plan)
    run = run_folder_of(files, scenario.robot)
    return FinishedRun(**vars(run), scenario=scenario)
