"""Writing a run's outputs: result.json, plan.json, trajectories.npz (and plots, at the edge).

What ``trajectories.npz`` holds is defined once, by :class:`chaosplan.trajectories.Trajectories`.

Files are written to a temporary name in the output folder and renamed into place,
so a run that fails part-way leaves no half-written file and never overwrites a
previous run's file with a broken one. Every field is documented in README.md.
"""

from __future__ import annotations

import json
import math
import os
import signal
import sys
import tempfile
import threading
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np

from chaosplan.errors import ChaosplanError

RESULT_FORMAT = "chaosplan.result/1"


def atomic_write(path: Path, write: Callable[[Any], None], binary: bool = False) -> None:
    """Write a file atomically: ``write(fh)`` fills a temporary file beside ``path``, renamed over it at the end.

    A failure (or an interrupt) leaves ``path`` as it was and no temporary file behind.

    Args:
        path: The file to write.
        write: Called with the open temporary file.
        binary: Open it in binary mode.
    """
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb" if binary else "w") as fh:
            write(fh)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; give the file the usual permissions
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _jsonable(x: Any) -> Any:
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, (np.floating, float)):
        v = float(x)
        return v if math.isfinite(v) else None
    if isinstance(x, np.integer):
        return int(x)
    return x


def write_json(path: str | Path, data: dict[str, Any]) -> Path:
    """Write ``data`` as indented JSON atomically (non-finite floats become null)."""
    path = Path(path)
    text = json.dumps(_jsonable(data), indent=2) + "\n"
    atomic_write(path, lambda fh: fh.write(text))
    return path


def write_npz(path: str | Path, arrays: Mapping[str, Any]) -> Path:
    """Write arrays to a compressed ``.npz`` atomically.

    ``trajectories.npz`` is written by :meth:`chaosplan.trajectories.Trajectories.to_npz`.
    """
    path = Path(path)
    named: dict[str, Any] = dict(arrays)
    atomic_write(path, lambda fh: np.savez_compressed(fh, **named), binary=True)
    return path


# --------------------------------------------------------------------------- figures in a forked child
def forking_is_safe() -> bool:
    """Whether figures may be drawn in a forked child (:func:`chaosplan.run_writer.write_outputs`'s plots,
    :func:`chaosplan.validation_plots.write_validation_plots`' every other figure): on Linux (macOS's system libraries
    are not fork-safe), with a core to spare, and with no thread but this one (a fork copies only the calling
    thread, and a lock another thread held would stay locked in the child; ``chaosplan run`` cancels its
    background kernel builds before writing, :func:`chaosplan.compiled.cancel_builds`)."""
    if not (sys.platform.startswith("linux") and hasattr(os, "fork")):
        return False
    return len(os.sched_getaffinity(0)) >= 2 and threading.active_count() == 1


def in_child(write: Callable[[], list[Path]]) -> Callable[[], list[Path]]:
    """Run ``write`` in a forked child; returns the function that waits for it and gives the paths it wrote, or
    raises :class:`ChaosplanError` with the child's error (or the signal that ended it).

    Why a fork and not a pool: the child needs the figures' data and the robot model as they are in memory
    (nothing to pickle, no second import of matplotlib), and it lives for one job. It ends with ``os._exit``:
    no atexit handler of the parent's (the kernel builder's) runs twice.
    """
    read_end, write_end = os.pipe()
    pid = fork_child(lambda: report_to_parent(write_end, write), read_end)
    os.close(write_end)
    return lambda: wait_for_child(pid, read_end)


def fork_child(child: Callable[[], int], *parents: int) -> int:
    """Fork a child that closes the parent's file descriptors ``parents``, takes the default signal handlers (a Ctrl-C
    or a kill ends it, as it does the parent), runs ``child`` and exits with its status by ``os._exit`` (no atexit
    handler of the parent's runs twice); its pid."""
    pid = os.fork()
    if pid == 0:
        status = 1
        try:
            for fd in parents:
                os.close(fd)
            for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
                signal.signal(sig, signal.SIG_DFL)
            status = child()
        finally:
            os._exit(status)
    return pid


def report_to_parent(write_end: int, write: Callable[[], list[Path]]) -> int:
    """In a figures' child: run ``write`` and send its paths, or its error, to the parent through ``write_end``; the
    exit status."""
    try:
        message, status = {"paths": [str(p) for p in write()]}, 0
    except BaseException as exc:  # everything: it is reported to the parent, which raises it
        message, status = {"error": f"{type(exc).__name__}: {exc}"}, 1
    with os.fdopen(write_end, "w") as fh:
        json.dump(message, fh)
    sys.stdout.flush()
    sys.stderr.flush()
    return status


def wait_for_child(pid: int, read_end: int) -> list[Path]:
    """Wait for a figures' child: the paths it wrote, or :class:`ChaosplanError` with its error (or the signal that ended it)."""
    with os.fdopen(read_end) as fh:
        text = fh.read()
    code = os.waitstatus_to_exitcode(os.waitpid(pid, 0)[1])
    message = json.loads(text) if text else {}
    if "paths" in message and code == 0:
        return [Path(p) for p in message["paths"]]
    why = message.get("error") or (f"ended by signal {-code}" if code < 0 else f"exit status {code}")
    raise ChaosplanError(f"writing the plots failed: {why}")
