"""Compiled kernels: a per-node CasADi Function as C, built by the system's C compiler, cached on disk.

CasADi's SX virtual machine runs a kernel's straight-line code one instruction at a
time. The same code compiled is 3-9 times faster (the Panda's ABA Hessian over 121
nodes: 43 ms in the virtual machine, 13 ms at ``-O0``, 4.8 ms at ``-O1``). Compiling it
takes 4 s at ``-O0`` and 50 s at ``-O1``, so a library is built once and kept.

The cache key is a digest of the generated C source, the compiler and its flags. The
source holds every number of the model (the kernels take the inertial parameters as an
input, but the kinematics are constants), so a changed URDF is a new key and never a
stale library. ``CHAOSPLAN_CACHE`` names the folder (default
``$XDG_CACHE_HOME/chaosplan/kernels``, or ``~/.cache/chaosplan/kernels``). A library is
written under a temporary name and renamed when complete, so a concurrent or interrupted
build never leaves half a file.

Why our own: CasADi's ``jit`` option compiles into a temporary folder on every run (no
cache), and ``casadi.Importer`` needs a compiler plugin that the PyPI wheel does not
ship for every platform. The system compiler plus ``casadi.external`` is what both
do underneath.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import casadi as ca

from chaosplan.errors import ChaosplanError

__all__ = ["cache_dir", "compiled", "compiler"]

#: The compiler's flags: -O1 is 9x the virtual machine on the arm kernels; -O2 and -Os compile longer for no more.
FLAGS = ("-O1", "-shared", "-fPIC")


def cache_dir() -> Path:
    """Where compiled kernels are kept (``CHAOSPLAN_CACHE``, else the user's cache folder)."""
    env = os.environ.get("CHAOSPLAN_CACHE")
    if env:
        return Path(env).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "chaosplan" / "kernels"


def compiler() -> str | None:
    """The C compiler: ``CC``, else ``cc`` or ``gcc`` on the path; None when there is none."""
    cc = os.environ.get("CC")
    if cc:
        return shutil.which(cc)
    return shutil.which("cc") or shutil.which("gcc")


def _library(fn: ca.Function, cc: str) -> tuple[str, Path]:
    cg = ca.CodeGenerator(f"{fn.name()}.c", {"with_header": False})
    cg.add(fn)
    source = cg.dump()
    key = hashlib.sha256("\0".join([source, cc, *FLAGS, ca.__version__]).encode()).hexdigest()[:20]
    return source, cache_dir() / f"{fn.name()}_{key}.so"


def compiled(fn: ca.Function, build: bool) -> ca.Function | None:
    """The compiled twin of ``fn`` (same inputs, outputs and sparsity), or None.

    Args:
        fn: An SX Function whose name is a C identifier.
        build: Compile it when the cache does not hold it (else None is returned then).

    Returns None when there is no C compiler. Raises :class:`ChaosplanError` when the
    compiler fails (its message), so that ``solver.compile: on`` never silently runs slow.
    """
    cc = compiler()
    if cc is None:
        return None
    source, lib = _library(fn, cc)
    if not lib.exists():
        if not build:
            return None
        lib.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryDirectory(prefix="chaosplan-cc-") as tmp:
            c_file = Path(tmp) / f"{fn.name()}.c"
            c_file.write_text(source)
            out = lib.parent / f".{lib.name}.{os.getpid()}.tmp"
            proc = subprocess.run([cc, *FLAGS, str(c_file), "-o", str(out), "-lm"], capture_output=True, text=True)
            if proc.returncode != 0:
                out.unlink(missing_ok=True)
                raise ChaosplanError(f"compiling kernel {fn.name()!r} with {cc} failed: {proc.stderr.strip()[-500:]}")
            os.replace(out, lib)  # complete, or not there at all
        print(f"chaosplan: compiled kernel {fn.name()} ({len(source) // 1000} kB of C) into {lib}", file=sys.stderr)
    return ca.external(fn.name(), str(lib))
