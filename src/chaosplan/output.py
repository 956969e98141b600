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
import tempfile
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np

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
