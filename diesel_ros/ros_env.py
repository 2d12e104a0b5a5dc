"""Keep DDS on this host and give each process a domain of its own.

Every command, test and node started by this project must stay on the loopback
interface (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``) and must not cross-talk with
parallel runs: :func:`claim_domain_id` locks a free ``ROS_DOMAIN_ID`` for the life of the
process, and :func:`localhost_environment` applies both before rclpy starts.
"""

from __future__ import annotations

import fcntl
import os
import sys
import tempfile
from pathlib import Path
from typing import IO

_held: list[IO[str]] = []


def claim_domain_id(first: int = 1, count: int = 100) -> int:
    """Lock the first free domain id in ``first..first+count-1`` for this process.

    The lock is an exclusive ``flock`` on a file per id, released when the process ends,
    so two test runs (or a test run and a demo) never share a domain.
    """
    lock_dir = Path(tempfile.gettempdir()) / "diesel_ros_domains"
    lock_dir.mkdir(exist_ok=True)
    start = os.getpid() % count
    for i in range(count):
        domain = first + (start + i) % count
        handle = open(lock_dir / f"{domain}.lock", "w")  # noqa: SIM115 - held for the process
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            handle.close()
            continue
        _held.append(handle)
        return domain
    raise RuntimeError(f"no free ROS domain id in {first}..{first + count - 1}")


def localhost_environment(claim: bool = True) -> int:
    """Restrict DDS to the local host; claim a domain unless ROS_DOMAIN_ID is set.

    Returns the domain id in force. Also points AMENT_PREFIX_PATH at this interpreter's
    prefix when unset: the PyPI ROS wheels need it and nothing else sets it.
    """
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    os.environ.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
    os.environ.setdefault("AMENT_PREFIX_PATH", sys.prefix)
    if claim and not os.environ.get("ROS_DOMAIN_ID"):
        os.environ["ROS_DOMAIN_ID"] = str(claim_domain_id())
    return int(os.environ.get("ROS_DOMAIN_ID", "0"))


def _exec_with_domain(argv: list[str]) -> None:
    """``python -m diesel_ros.ros_env -- CMD...``: run CMD on a locked, local-only domain.

    The Makefile wraps its recipes in this so every run gets a domain of its own; the
    lock's file descriptor is inherited across exec, so it is held until CMD ends.
    """
    if argv and argv[0] == "--":
        argv = argv[1:]
    if not argv:
        raise SystemExit("usage: python -m diesel_ros.ros_env -- COMMAND [ARGS...]")
    os.environ.pop("ROS_DOMAIN_ID", None)
    domain = localhost_environment(claim=True)
    for handle in _held:
        os.set_inheritable(handle.fileno(), True)
    os.environ["DIESEL_ROS_DOMAIN_LOCKED"] = str(domain)
    os.execvp(argv[0], argv)


if __name__ == "__main__":
    _exec_with_domain(sys.argv[1:])
