"""``diesel-ros bag info BAG`` and ``diesel-ros bag recover BAG``.

``info`` prints what ``ros2 bag info`` would plus the chunk compression and the sample
time; ``recover`` rebuilds a bag whose recorder was killed, or every bag below an output
directory (a killed ``sweep``, ``compare`` or ``demo``). A bag problem prints one
line on stderr and exits 2; nothing here needs ROS.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import asdict
from typing import Any

from diesel_ros.bag import BagError, bag_directories, bag_info, recover


def register(subparsers: Any) -> None:
    """Add the ``bag`` sub-command (``info``, ``recover``) to the ``diesel-ros`` parser."""
    parser = subparsers.add_parser("bag", help="inspect or repair a recorded bag")
    tools = parser.add_subparsers(dest="bag_command", required=True, metavar="TOOL")
    info = tools.add_parser("info", help="topics, types, counts, duration, compression, Ts")
    info.add_argument("bag", help="bag directory")
    info.add_argument("--json", action="store_true", help="print the summary as JSON")
    info.set_defaults(func=run_info)
    rec = tools.add_parser("recover", help="rebuild summary and metadata.yaml after a kill")
    rec.add_argument("bag", help="bag directory, or an output directory: every bag below it")
    rec.set_defaults(func=run_recover)


def run_info(args: argparse.Namespace) -> int:
    """Print a bag's summary; 2 when the bag cannot be read."""
    try:
        info = bag_info(args.bag)
    except BagError as exc:
        return _fail(exc)
    if args.json:
        data = asdict(info)
        data["path"] = str(info.path)
        print(json.dumps(data, indent=2))
    else:
        print(info.format())
    return 0


def run_recover(args: argparse.Namespace) -> int:
    """Rebuild a bag (or every bag below a directory) in place.

    2 when there is no bag, or a bag holds nothing an MCAP reader could use; the other
    bags of a directory are still rebuilt and reported before that exit.
    """
    try:
        bags = bag_directories(args.bag)
    except BagError as exc:
        return _fail(exc)
    code = 0
    for bag in bags:
        try:
            report = recover(bag)
        except BagError as exc:
            code = _fail(exc)
            continue
        print(report.summary())
    return code


def _fail(exc: BagError) -> int:
    print(f"error: {exc}", file=sys.stderr)
    return 2
