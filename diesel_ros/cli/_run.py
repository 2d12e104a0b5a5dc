"""What every sub-command shares: one line and exit code 2 for errors a user can fix.

And the rules every command follows for its options (:func:`check_number`) and its
output (:func:`add_force`: refused when it exists unless ``--force``). Small results
(:func:`output_directory`, a model) are written atomically, so a failed or interrupted
run leaves nothing; recordings (:func:`recording_directory`) are written at the named
path from the first message, so a killed run leaves its bags there to recover.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import shutil
import signal
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from types import FrameType
from typing import TypeVar

from diesel_ros import interrupt
from diesel_ros.outputs import atomic_directory

T = TypeVar("T")


class CommandError(Exception):
    """A problem the user can fix (bad argument, missing file): one line, exit 2."""


def user_errors() -> tuple[type[BaseException], ...]:
    """The error families of the core that mean bad input rather than a bug."""
    from rclpy.exceptions import ParameterException  # a node's value out of its ROS range

    from diesel_ros.bag import BagError
    from diesel_ros.control.errors import ControlError
    from diesel_ros.engine import EngineError
    from diesel_ros.nnsysid import IdentificationError
    from diesel_ros.nodes.parameters import ParameterError
    from diesel_ros.signals import ExcitationError, ProfileError
    from diesel_ros.system.session import SessionTimeoutError

    return (CommandError, BagError, ControlError, EngineError, IdentificationError,
            ParameterError, ParameterException, SessionTimeoutError, ExcitationError,
            ProfileError, OSError)


def guarded(handler: Callable[[T], int]) -> Callable[[T], int]:
    """Wrap a sub-command: user errors print ``error: ...`` and exit 2, no traceback."""

    def run(args: T) -> int:
        try:
            return handler(args)
        except user_errors() as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2

    return run


#: Units of the closed-loop metrics (control/metrics.py), carried by every metrics JSON
#: and table the commands print.
METRIC_UNITS = {"samples": "samples", "speed_rmse": "rpm", "speed_rmse_transient": "rpm",
                "opacity_peak": "%", "opacity_excess": "% s",
                "eta_op": "normalised: 1 weighs 10 % of opacity like 500 rpm of speed",
                "training_criterion": "normalised (half the pass sum of eq. 22 terms)"}


#: The optional extras of setup.py, by the modules each brings: what to install when a
#: command needs one that is missing.
EXTRAS: dict[str, tuple[str, ...]] = {"cluster": ("dask", "distributed"), "deep": ("torch",)}


def require_extra(extra: str, what: str) -> None:
    """CommandError naming ``pip install 'diesel_ros[EXTRA]'`` when the extra is missing.

    The extras (dask and distributed for ``compare --scheduler``, torch for the deep
    models) are not installed by a plain ``pip install .``; a command that needs one says
    so before it starts, in one line, rather than failing with an ImportError mid-run.
    Only looks the modules up (``find_spec``), so the check costs no import.
    """
    import importlib.util

    missing = [name for name in EXTRAS[extra] if importlib.util.find_spec(name) is None]
    if missing:
        raise CommandError(
            f"{what} needs the {extra!r} extra ({', '.join(missing)} not installed): "
            f"pip install 'diesel_ros[{extra}]' (or pip install {' '.join(EXTRAS[extra])})")


def check_scheduler(address: str) -> None:
    """``--scheduler``: empty (local workers) or a Dask address, with the cluster extra."""
    if not address:
        return
    if not address.startswith(("tcp://", "tls://", "inproc://")):
        raise CommandError(f"--scheduler must look like tcp://HOST:PORT, got {address!r}")
    require_extra("cluster", "--scheduler")


# -- checked arguments ----------------------------------------------------------------
def check_number(name: str, value: float, *, lo: float | None = None,
                 hi: float | None = None, lo_open: bool = False) -> float:
    """``value`` if finite and within [lo, hi] (``lo_open``: > lo), else a CommandError.

    argparse takes ``nan``, ``inf`` and negative numbers for any float or int option;
    each command checks its options here before it creates or starts anything.
    """
    bad = not math.isfinite(value) or (lo is not None and (value <= lo if lo_open
                                                             else value < lo)) \
        or (hi is not None and value > hi)
    if bad:
        if lo is not None and hi is not None:
            want = f" in {'(' if lo_open else '['}{_fmt(lo)}, {_fmt(hi)}]"
        elif lo is not None:
            want = f" {'>' if lo_open else '>='} {_fmt(lo)}"
        else:
            want = "" if hi is None else f" <= {_fmt(hi)}"
        kind = "an integer" if isinstance(value, int) else "a finite number"
        raise CommandError(f"{name} must be {kind}{want}, got {value!r}")
    return value


def add_nn_u_options(parser: argparse.ArgumentParser) -> None:
    """The options of NN_U's learning law and inputs that ``sweep`` and ``compare`` share."""
    from diesel_ros.control.learning import LearningConfig
    from diesel_ros.control.network import NetworkConfig

    # the defaults the help names are the configuration classes' own, so they cannot drift
    parser.add_argument("--law", default="", choices=("", "paper", "robust"),
                        help="NN_U's learning law: paper (eq. (21) as written) or robust "
                             f"(default: {LearningConfig().law})")
    parser.add_argument("--opacity-smoothing", type=float, default=None, metavar="A",
                        help="NN_U's network.opacity_smoothing in [0, 1): 0 reads eq. (23)'s "
                             "opacity prediction itself (default: the controller's, "
                             f"{NetworkConfig().opacity_smoothing:g})")
    parser.add_argument("--recurrent-cap", type=float, default=None, metavar="C",
                        help="NN_U's learning.recurrent_cap: > 0 learns along dT/dW through "
                             "its own opacity input, capped at C times dU/dW (robust law); "
                             "0: dU/dW alone (default: the controller's, "
                             f"{LearningConfig().recurrent_cap:g})")


def nn_u_params(args: argparse.Namespace) -> dict[str, object]:
    """The controller parameters :func:`add_nn_u_options` set, checked (CommandError)."""
    from diesel_ros.control.overrides import nn_u_overrides

    # callers that build their own namespace may omit the options
    law = getattr(args, "law", "")
    a = getattr(args, "opacity_smoothing", None)
    if a is not None:
        check_number("--opacity-smoothing", a, lo=0.0, hi=1.0)
        if a >= 1.0:
            raise CommandError(f"--opacity-smoothing must be below 1, got {a!r}")
    cap = getattr(args, "recurrent_cap", None)
    if cap is not None:
        check_number("--recurrent-cap", cap, lo=0.0, hi=1e6)
    return nn_u_overrides(law, a, cap)


def _fmt(v: float) -> str:
    return str(int(v)) if float(v).is_integer() and abs(v) < 1e16 else f"{v:g}"


# -- output directories -----------------------------------------------------------------
def add_force(parser: argparse.ArgumentParser) -> None:
    """The ``--force`` option of every command that writes an output directory."""
    parser.add_argument("--force", action="store_true",
                        help="replace an existing output (a model: once the run "
                             "succeeded; a recording: moved aside, removed at the end)")


def check_output(path: Path, force: bool, option: str = "--out") -> None:
    """Refuse an existing ``path`` unless ``force``: the rule of every command.

    Called before any work, so a run that would be refused at its end never starts.
    """
    if (path.exists() or path.is_symlink()) and not force:
        raise CommandError(f"{option} {path} exists; choose a new directory or pass --force")


@contextlib.contextmanager
def output_directory(path: Path, force: bool, *, option: str = "--out") -> Iterator[Path]:
    """An output directory of small results (a model), written atomically.

    Yields an empty staging directory (:func:`diesel_ros.outputs.atomic_directory`). On
    success it replaces ``path`` (which may exist only with ``force``); on any error or
    interrupt the staging directory is removed, so ``path`` is either the old one or
    the complete new one, never half-written or empty. Recordings use
    :func:`recording_directory` instead.
    """
    check_output(path, force, option)
    entered = False
    try:
        with atomic_directory(path.absolute()) as staging:
            entered = True
            yield staging
            if not any(staging.iterdir()):
                raise CommandError(f"the run wrote nothing to {path}")
    except OSError as exc:
        if entered:
            raise
        raise CommandError(f"cannot write {option} {path}: {exc.strerror or exc}") from None


@contextlib.contextmanager
def recording_directory(path: Path, force: bool, *, option: str = "--out") -> Iterator[Path]:
    """Where a command records its bags: ``path`` itself, from the first message.

    A recording may be the only copy of a long run, so, as rosbag2 does, it is written
    where the user named it: a run killed at any moment (SIGKILL, the OOM killer, power
    loss) leaves its bags at ``path``, and ``diesel-ros bag recover PATH`` rebuilds them.
    The command's rule stays: an existing ``path`` is refused unless ``force``; with it,
    the old one is moved aside (``.NAME.replaced-PID``, named on stderr) and removed when
    the run ends. A run that ends in an error or an interrupt keeps what it recorded; one
    that leaves ``path`` without a file (nothing recorded yet) gets the old one back.

    Yields ``path``, created empty before anything runs (so an unwritable place is one
    error line at once): a directory of bags, or the bag directory itself, which the bag
    writer accepts while it is empty.
    """
    check_output(path, force, option)
    old: Path | None = None
    try:
        if path.exists() or path.is_symlink():
            old = path.with_name(f".{path.name}.replaced-{os.getpid()}")
            os.replace(path, old)
            print(f"{option} {path} exists: moved to {old} until this run ends",
                  file=sys.stderr, flush=True)
        path.mkdir(parents=True)
    except OSError as exc:
        _put_back(old, path)
        raise CommandError(f"cannot write {option} {path}: {exc.strerror or exc}") from None
    try:
        yield path
    except BaseException:
        if not _holds_files(path):
            shutil.rmtree(path, ignore_errors=True)
            _put_back(old, path)
            old = None
        raise
    finally:
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)


def _holds_files(path: Path) -> bool:
    """Whether ``path`` holds any file at any depth (a recording started there)."""
    return path.is_dir() and any(p.is_file() for p in path.rglob("*"))


def _put_back(old: Path | None, path: Path) -> None:
    """Return a moved-aside output to ``path`` (a run that recorded nothing)."""
    if old is not None and not (path.exists() or path.is_symlink()):
        with contextlib.suppress(OSError):
            os.replace(old, path)


# -- interrupts -------------------------------------------------------------------------
#: If no safe point comes within this many seconds (a long computation), raise anyway.
_FALLBACK_S = 3.0


class SafeInterrupt:
    """SIGINT/SIGTERM become KeyboardInterrupt at the run's next safe point.

    The first signal is remembered (:attr:`requested`) and a stop requested from
    :mod:`diesel_ros.interrupt`; the code that may be interrupted raises it where that is
    safe (:func:`~diesel_ros.interrupt.safe_point`: the session's spin loop, between two
    executor turns), not in rclpy or a node callback. Further signals are ignored, so
    closing the bag is never interrupted in turn. A long computation with no safe point
    is interrupted by a fallback alarm after ``_FALLBACK_S`` s.
    """

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self) -> None:
        self.requested: int | None = None
        self._previous: dict[int, object] = {}
        self._timer: tuple[float, float] = (0.0, 0.0)  # someone else's alarm (a test timeout)
        self._entered = 0.0

    def _on_signal(self, signum: int, _frame: FrameType | None) -> None:
        if self.requested is not None:
            return
        self.requested = signum
        for sig in self.SIGNALS:
            signal.signal(sig, signal.SIG_IGN)
        interrupt.request_stop()
        signal.setitimer(signal.ITIMER_REAL, _FALLBACK_S)  # the pending one ends with the run

    def _on_alarm(self, signum: int, frame: FrameType | None) -> None:
        if self.requested is not None:  # our fallback: raise unless a safe point already did
            if interrupt.take_stop():
                raise KeyboardInterrupt
            return
        previous = self._previous.get(signal.SIGALRM)
        if callable(previous):  # not ours: the alarm of whoever set one before us
            previous(signum, frame)

    def __enter__(self) -> SafeInterrupt:
        self._timer, self._entered = signal.getitimer(signal.ITIMER_REAL), time.monotonic()
        for sig in self.SIGNALS:
            self._previous[sig] = signal.signal(sig, self._on_signal)
        self._previous[signal.SIGALRM] = signal.signal(signal.SIGALRM, self._on_alarm)
        return self

    def __exit__(self, *exc: object) -> None:
        interrupt.cancel_stop()  # a stop that came too late to act on: the run is done
        signal.setitimer(signal.ITIMER_REAL, 0.0)
        for sig, handler in self._previous.items():  # the bags are closed by now
            signal.signal(sig, handler)  # type: ignore[arg-type]
        remaining, interval = self._timer
        if remaining > 0:  # give back the alarm that was pending when we started
            left = remaining - (time.monotonic() - self._entered)
            signal.setitimer(signal.ITIMER_REAL, max(left, 1e-3), interval)
