"""``diesel-ros demo``: the whole pipeline, record -> identify -> sweep, into one folder."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from diesel_ros.cli._run import CommandError, guarded


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``demo`` sub-command to the ``diesel-ros`` parser."""
    p = sub.add_parser("demo", help="record, identify and sweep, end to end")
    p.add_argument("--out", required=True, type=Path, help="output directory (replaced)")
    p.add_argument("--duration", type=float, default=1500.0,
                   help="engine seconds of each identification/validation recording")
    p.add_argument("--eta-op", type=float, nargs="+", default=[0.0, 0.2, 0.8])
    p.add_argument("--quick", action="store_true", help="smaller identification search")
    p.set_defaults(func=guarded(run))


def run(args: argparse.Namespace) -> int:
    """Run record, bag info, record, identify and sweep into ``args.out``, in that order.

    Each step goes through :func:`diesel_ros.cli.main`, exactly as typed on the command
    line, so the demo exercises the commands users run. ``args.out`` is replaced only if
    an earlier demo made it (``demo.marker``), never a folder of the user's.

    Returns:
        0, or the exit code of the first step that failed.
    """
    import shutil

    from diesel_ros.cli import main

    out: Path = args.out
    if out.exists():
        if not (out / "demo.marker").exists():
            raise CommandError(f"{out} exists and was not made by `diesel-ros demo`")
        shutil.rmtree(out)
    out.mkdir(parents=True)
    (out / "demo.marker").write_text("made by diesel-ros demo; removed by the next demo\n")
    steps = [
        ["record", "--out", str(out / "identification"), "--duration", str(args.duration),
         "--seed", "1", "--signal", "aprbs", "--noise", "--low", "0.1", "--high", "0.9"],
        ["bag", "info", str(out / "identification")],
        ["record", "--out", str(out / "validation"), "--duration", str(args.duration),
         "--seed", "2", "--signal", "aprbs", "--noise", "--low", "0.1", "--high", "0.9"],
        ["identify", str(out / "identification"), "--validation", str(out / "validation"),
         "--out", str(out / "model"), *(["--quick"] if args.quick else [])],
        ["sweep", "--model", str(out / "model"), "--out", str(out / "sweep"),
         "--eta-op", *[f"{e:g}" for e in args.eta_op]],
    ]
    for argv in steps:
        print(f"\n== diesel-ros {' '.join(argv)}", file=sys.stderr, flush=True)
        code = main(argv)
        if code:
            return code
    print(f"\ndemo done: {out}/model/report.json, {out}/sweep/metrics.json and figures")
    return 0
