"""One child process of a benchmark, stopped the way a user stops it (the one place).

The start-up and DDS benchmarks each start another process (a node, the echo, ``ros2
launch``), measure against it and must then stop it whatever happened: SIGINT first, as
Ctrl-C in a terminal (a node's clean shutdown path is part of what is exercised), then
SIGKILL if it has not ended in ``wait_s`` seconds, so a hung child never outlives the
benchmark nor holds the machine during the next figure.
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
from collections.abc import Iterator, Sequence
from typing import Any

__all__ = ["child"]


@contextlib.contextmanager
def child(cmd: Sequence[str], *, group: bool = False, wait_s: float = 15.0,
          **popen: Any) -> Iterator[subprocess.Popen[Any]]:
    """Start ``cmd`` (``subprocess.Popen`` keywords in ``popen``); stop it on leaving.

    ``group``: the child leads a process group of its own and the signals go to the
    whole group: ``ros2 launch`` forwards SIGINT to its nodes itself, but a node it left
    behind would otherwise survive the SIGKILL. The environment gets
    ``PYTHONUNBUFFERED=1`` so that a marker line arrives when printed.
    """
    env = dict(popen.pop("env", None) or os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen(list(cmd), env=env, start_new_session=group, **popen)

    def send(sig: int) -> None:
        with contextlib.suppress(ProcessLookupError):
            if group:
                os.killpg(proc.pid, sig)
            else:
                proc.send_signal(sig)

    try:
        yield proc
    finally:
        if group or proc.poll() is None:  # a group may outlive its leader
            send(signal.SIGINT)
        try:
            proc.wait(timeout=wait_s)
        except subprocess.TimeoutExpired:
            send(signal.SIGKILL)
            proc.wait()
