"""The NMPC's problem functions as compiled C: CasADi code generation, built once, cached.

CasADi evaluates an SX function on its virtual machine; the same function written out as
C and compiled with gcc runs the NMPC's solve about three times faster (the Hessian of the
Lagrangian of the model's rollout is most of the work). Compiling takes tens of seconds,
so a library is built once per problem and kept in a cache directory
(``$DIESEL_ROS_CACHE_DIR``, else ``$XDG_CACHE_HOME/diesel_ros/nmpc``, else
``~/.cache/diesel_ros/nmpc``), named by a hash of its own C source: the model's weights,
the horizon, the weights' layout and the CasADi version are all in that source, so a
changed model or problem can never load a stale library. Two processes that need the same
library at once (``compare``'s workers) take a lock: one compiles, the other waits and
loads it.

No compiler (``$CC``, else ``gcc``), an unwritable cache or a failed compile is not an
error: :func:`compiled_library` returns None and the controller keeps the SX functions
(same results, slower), saying why once in the log.
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import logging
import os
import shutil
import subprocess
import tempfile
from pathlib import Path
from typing import Any

import casadi as ca

_LOG = logging.getLogger(__name__)

#: gcc flags: -O1 is about as fast to run as -O2 here and compiles in a third of the time
FLAGS = ("-O1", "-shared", "-fPIC")
COMPILE_TIMEOUT_S = 900.0
#: the functions an nlpsol may read from a library, beyond its oracle ``nlp``
_DEPENDENCIES = ("nlp_f", "nlp_g", "nlp_fg", "nlp_grad", "nlp_grad_f", "nlp_jac_g",
                 "nlp_jac_fg", "nlp_hess_l")
_WARNED: set[str] = set()


def cache_directory() -> Path:
    """Where compiled libraries are kept (see the module docstring)."""
    env = os.environ.get("DIESEL_ROS_CACHE_DIR")
    if env:
        return Path(env)
    xdg = os.environ.get("XDG_CACHE_HOME")
    base = Path(xdg) if xdg else Path.home() / ".cache"
    return base / "diesel_ros" / "nmpc"


def compiler() -> str | None:
    """The C compiler to use (``$CC``, else ``gcc``), or None when there is none."""
    return shutil.which(os.environ.get("CC") or "gcc")


def _source(solver: Any, name: str) -> str:
    """C source of ``solver``'s oracle and the derivative functions it evaluates."""
    gen = ca.CodeGenerator(f"{name}.c", {"with_header": False})
    gen.add(solver.oracle())
    for dep in _DEPENDENCIES:
        if solver.has_function(dep):
            gen.add(solver.get_function(dep))
    with tempfile.TemporaryDirectory(prefix="diesel_ros_cg_") as tmp:
        gen.generate(tmp + os.sep)
        return (Path(tmp) / f"{name}.c").read_text()


def _once(why: str) -> None:
    if why not in _WARNED:
        _WARNED.add(why)
        _LOG.warning("NMPC without compiled functions (same results, slower): %s", why)


def compiled_library(solver: Any, kind: str) -> Path | None:
    """The compiled library of ``solver``'s functions (built when not cached), or None.

    Args:
        solver: an SX-based CasADi nlpsol.
        kind: a short name of the plugin ("sqpmethod", "ipopt"): part of the file name.
    """
    cc = compiler()
    if cc is None:
        _once("no C compiler (set CC or install gcc)")
        return None
    source = _source(solver, "nmpc")
    version = str(getattr(ca, "__version__", ""))
    digest = hashlib.sha256("\0".join((source, version, cc, *FLAGS)).encode())
    key = f"nmpc_{kind}_{digest.hexdigest()[:24]}"
    folder = cache_directory()
    lib = folder / f"{key}.so"
    if lib.is_file():
        return lib
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with _locked(folder / f"{key}.lock"):
            if lib.is_file():  # another process built it while this one waited
                return lib
            _compile(cc, source, lib)
    except (OSError, subprocess.SubprocessError) as exc:
        _once(f"compiling into {folder} failed: {exc}")
        return None
    return lib


@contextlib.contextmanager
def _locked(path: Path) -> Any:
    with open(path, "a") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


def _compile(cc: str, source: str, lib: Path) -> None:
    """Compile ``source`` into ``lib``, atomically: a reader never sees half a library."""
    _LOG.info("NMPC: compiling its problem functions once into %s (tens of seconds)", lib)
    with tempfile.TemporaryDirectory(prefix="diesel_ros_cg_") as tmp:
        c_file = Path(tmp) / "nmpc.c"
        c_file.write_text(source)
        partial = lib.with_suffix(f".{os.getpid()}.tmp")
        try:
            done = subprocess.run([cc, *FLAGS, str(c_file), "-o", str(partial), "-lm"],
                                  capture_output=True, text=True, timeout=COMPILE_TIMEOUT_S)
            if done.returncode != 0:
                raise subprocess.SubprocessError(done.stderr.strip()[-500:] or
                                                 f"{cc} exited with {done.returncode}")
            os.replace(partial, lib)
        finally:
            partial.unlink(missing_ok=True)


def load(name: str, plugin: str, solver: Any, options: dict[str, Any]) -> tuple[Any, bool]:
    """(``solver`` with its functions compiled, True), or (``solver`` itself, False)."""
    lib = compiled_library(solver, plugin)
    if lib is None:
        return solver, False
    try:
        return ca.nlpsol(name, plugin, str(lib), options), True
    except RuntimeError as exc:  # a damaged library: rebuilt on the next start
        lib.unlink(missing_ok=True)
        _once(f"loading {lib} failed: {exc}")
        return solver, False
