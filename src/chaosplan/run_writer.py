"""Writing a run folder: the files ``chaosplan run`` leaves, ``result.json`` last.

:func:`write_outputs` writes what :func:`chaosplan.runner.run_scenario` produced:
``trajectories.npz``, ``plan.json``, ``scene.json``, ``config.yaml`` (the validated
config, :func:`chaosplan.runner.run_folder_config`), the plots and ``plan.html`` (the viewer's page,
:func:`write_viewer_html`), then ``result.json``, whose presence says the run finished.
:mod:`chaosplan.run_folder` reads them back. The writer sits above both the runner and
the viewer, so that planning imports no visualisation (the plots and the viewer are
imported here, at the edge, only when asked for).

The plots and ``plan.html`` are most of the writing, and neither needs the other, so where it is safe the
plots are drawn in a forked child on the spare core while the parent writes the page (:func:`write_outputs`'
``parallel``): the same files, sooner (an uncertain Panda's folder in 1.7-1.8 s instead of 2.5-3.0 s). ``chaosplan
run`` forks that child before the solve (:class:`PlotsChild`), so that its imports (0.5-0.6 s of matplotlib) are
done by the time the plan is.
"""

from __future__ import annotations

import contextlib
import os
import pickle
import sys
from pathlib import Path
from typing import Any, Callable, Iterator, TextIO

import yaml

from chaosplan.config import load_config
from chaosplan.errors import ChaosplanError
from chaosplan.output import atomic_write, fork_child, forking_is_safe, in_child, report_to_parent, wait_for_child, write_json
from chaosplan.robot import Robot
from chaosplan.run_folder import scene_dict
from chaosplan.runner import RunResult, run_folder_config, run_scenario
from chaosplan.scenario import Scenario, build_scenario
from chaosplan.trajectories import Trajectories

__all__ = ["PlotsChild", "prepared_plots", "run_config", "write_outputs", "write_viewer_html"]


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


def write_outputs(res: RunResult, out_dir: str | Path, plots: bool = True, html: bool = True,
                  parallel: bool | None = None, plots_child: PlotsChild | None = None) -> list[Path]:
    """Write the run's files into ``out_dir``.

    trajectories.npz, plan.json, scene.json and config.yaml (the validated config,
    :func:`~chaosplan.runner.run_folder_config`: what ``chaosplan validate`` rebuilds the scenario
    from), then (optionally) the plots and plan.html (the viewer, skipped with a
    note if meshcat is not installed), and result.json last.

    Args:
        parallel: Draw the plots in a forked child while this process writes plan.html. ``None`` (the
            default): where that is safe (:func:`forking_is_safe`); ``True``: wherever there is ``os.fork``;
            ``False``: one after the other.
            The files are the same either way; an error of the plots' child is raised here, and
            result.json is then not written.
        plots_child: A :class:`PlotsChild` started for this run before its solve: it draws the plots (with
            ``plots``; ``parallel`` is then not asked).
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written = [
        Trajectories.from_arrays(res.evaluation.arrays).to_npz(out / "trajectories.npz"),  # the one definition of the file
        write_json(out / "plan.json", res.plan.to_dict()),
        write_json(out / "scene.json", scene_dict(res.scenario)),
        _write_config_yaml(out / "config.yaml", res.scenario),
    ]
    draw = (lambda: _write_plots(res, out)) if plots else list
    if plots and plots_child is not None:
        waiting = plots_child.draw(res.evaluation.arrays, out)
    else:
        fork = plots and html and (forking_is_safe() if parallel is None else parallel and hasattr(os, "fork"))
        waiting = in_child(draw) if fork else None  # waits for the child and gives its paths
    try:
        plotted = draw() if waiting is None else []
        page = write_viewer_html(out, robot=res.scenario.robot) if html else None
    finally:
        if waiting is not None:  # also when the page failed: the child is waited for, never left running
            plotted = waiting()
    written += plotted + ([page] if page is not None else [])
    # result.json last: its presence says the run finished.
    written.append(write_json(out / "result.json", res.result))
    return written


def _write_plots(res: RunResult, out: Path) -> list[Path]:
    return _draw_plots(res.scenario, res.evaluation.arrays, out)


def _draw_plots(scn: Scenario, arrays: dict[str, Any], out: Path) -> list[Path]:
    """The plots of the evaluation ``arrays`` of a plan of ``scn`` (its robot, obstacles, half-spaces and name: the
    config's, which no refinement round or retry changes) into ``out``."""
    from chaosplan.plots import write_plots  # visualisation at the edge

    cfg = scn.config
    return write_plots(out, arrays, scn.robot.model, obstacles=scn.obstacles,
                       half_spaces=[h.model_dump() for h in cfg.constraints.half_spaces], title=f"{cfg.name} ({cfg.mode})")


class PlotsChild:
    """The plots' child forked before a run's solve (:func:`prepared_plots`): it imports the plotting code on the
    spare core while the parent solves (0.5-0.6 s of matplotlib that :func:`write_outputs`' fork after the solve
    waits for), then draws the plots of the evaluation it is sent (:meth:`draw`) with the scenario it was forked
    with. Not sent one (the solve failed, or no plots), it ends without drawing (:meth:`close`).
    """

    def __init__(self, pid: int, send: int, receive: int) -> None:
        self._pid, self._send, self._receive = pid, send, receive
        self._asked = False

    @classmethod
    def start(cls, scn: Scenario) -> PlotsChild | None:
        """Fork it for ``scn`` where :func:`forking_is_safe`, else None."""
        if not forking_is_safe():
            return None
        go_read, go_write = os.pipe()
        read_end, write_end = os.pipe()
        pid = fork_child(lambda: cls._serve(scn, go_read, write_end), go_write, read_end)
        os.close(go_read)
        os.close(write_end)
        return cls(pid, go_write, read_end)

    @staticmethod
    def _serve(scn: Scenario, go_read: int, write_end: int) -> int:
        """The child: import the plotting code, wait for the evaluation and draw it; its exit status."""
        with contextlib.suppress(Exception):  # an import error is met again, and reported, when it draws
            import chaosplan.plots  # noqa: F401  (the point of this child)
        with os.fdopen(go_read, "rb") as fh:
            data = fh.read()
        if not data:  # closed without an evaluation: nothing to draw
            return 0
        arrays, out = pickle.loads(data)
        return report_to_parent(write_end, lambda: _draw_plots(scn, arrays, Path(out)))

    def draw(self, arrays: dict[str, Any], out: Path) -> Callable[[], list[Path]]:
        """Send it the evaluation to draw into ``out``; returns the function that waits for it and gives the paths
        it wrote, or raises :class:`ChaosplanError` with its error."""
        if self._asked:
            raise ChaosplanError("internal error: a PlotsChild draws once")
        self._asked = True
        with contextlib.suppress(BrokenPipeError), os.fdopen(self._send, "wb") as fh:  # a child gone: its wait says why
            fh.write(pickle.dumps((arrays, str(out)), protocol=pickle.HIGHEST_PROTOCOL))
        return lambda: wait_for_child(self._pid, self._receive)

    def close(self) -> int | None:
        """End it without drawing, if it was not asked to (it reads the end of its input and exits): its exit status,
        or None when it was asked to draw (the wait :meth:`draw` returned reaps it)."""
        if self._asked:
            return None
        self._asked = True
        os.close(self._send)
        os.close(self._receive)
        return os.waitstatus_to_exitcode(os.waitpid(self._pid, 0)[1])


@contextlib.contextmanager
def prepared_plots(scn: Scenario, wanted: bool = True) -> Iterator[PlotsChild | None]:
    """A :class:`PlotsChild` for ``scn`` while the block runs (None where it is not ``wanted`` or cannot fork),
    ended at the block's end if :func:`write_outputs` did not use it."""
    child = PlotsChild.start(scn) if wanted else None
    try:
        yield child
    finally:
        if child is not None:
            child.close()


def run_config(
    path: str | Path, out_dir: str | Path, progress: TextIO | None = None, plots: bool = True, html: bool = True
) -> RunResult:
    """Load, solve and write one config."""
    cfg, base = load_config(path)
    scn = build_scenario(cfg, base)
    with prepared_plots(scn, plots) as child:
        res = run_scenario(scn, progress=progress)
        write_outputs(res, out_dir, plots=plots, html=html, plots_child=child)
    return res
