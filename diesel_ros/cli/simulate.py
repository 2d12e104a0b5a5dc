"""``diesel-ros simulate``: free-run a model written by ``diesel-ros fit`` on new data.

With ``--output`` the run starts from that column's first measured samples (as many as
the model's lags) and ``metrics.json`` gets the RMSE and FIT (%) of the samples after
them; without, it starts from rest. ``prediction.csv`` and ``prediction.png`` are
written in any case; the directory appears complete or not at all.
"""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path
from typing import Any

import numpy as np

from diesel_ros.cli._run import CommandError, guarded
from diesel_ros.cli.fit import columns
from diesel_ros.outputs import atomic_directory


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``simulate`` sub-command to the ``diesel-ros`` parser."""
    p = sub.add_parser("simulate", help="free-run a fitted model on data",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("model", type=Path, help="model directory written by diesel-ros fit")
    p.add_argument("data", type=Path, help="CSV file or bag directory")
    p.add_argument("--inputs", required=True, type=columns, help="input columns or topics, A,B")
    p.add_argument("--output", help="measured output column: start from it, score against it")
    p.add_argument("--out", required=True, type=Path, help="directory to write")
    p.add_argument("--no-figure", action="store_true")
    p.set_defaults(func=guarded(run))


def _write_csv(path: Path, model: Any, yhat: np.ndarray, y: np.ndarray | None) -> None:
    ts = model.sample_time
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["sample", *(["time"] if ts else []), f"{model.output} (simulated)",
                    *([f"{model.output} (measured)"] if y is not None else [])])
        for k, v in enumerate(yhat):
            w.writerow([k, *([f"{k * ts:.9g}"] if ts else []), f"{v:.10g}",
                        *([f"{y[k]:.10g}"] if y is not None else [])])


def _figure(path: Path, model: Any, yhat: np.ndarray, y: np.ndarray | None) -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    t = np.arange(yhat.size) * (model.sample_time or 1.0)
    fig = Figure(figsize=(10, 3.4), dpi=100)
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    if y is not None:
        ax.plot(t, y, color="0.55", lw=0.8, label="measured")
    ax.plot(t, yhat, color="tab:red", lw=0.9, label=f"{model.kind} model (free run)")
    ax.set_xlabel("time (s)" if model.sample_time else "sample")
    ax.set_ylabel(model.output)
    ax.grid(alpha=0.3)
    ax.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path)


def run(args: argparse.Namespace) -> int:
    """Simulate, write prediction.csv, the figure and (with --output) metrics.json."""
    from diesel_ros.fitting.dataset import load_experiment
    from diesel_ros.fitting.generic import load_model_dir, metrics

    model = load_model_dir(args.model)
    if len(args.inputs) != len(model.inputs):
        raise CommandError(f"the model has {len(model.inputs)} input(s) "
                           f"({', '.join(model.inputs)}), --inputs gives {len(args.inputs)}")
    if args.out.exists() and not args.out.is_dir():
        raise CommandError(f"--out {args.out} exists and is not a directory")
    exp = load_experiment(args.data, args.inputs, args.output)
    yhat = model.simulate(exp.u, exp.y)
    if not np.all(np.isfinite(yhat)):
        raise CommandError("the simulation diverged (non-finite output)")
    result: dict[str, Any] = {"kind": model.kind, "out": str(args.out)}
    # Our three files replace their namesakes in --out; other files there are kept, and
    # a file this run does not write (metrics.json without --output) is not left stale.
    with atomic_directory(args.out, merge=True) as tmp:
        _write_csv(tmp / "prediction.csv", model, yhat, exp.y)
        if exp.y is not None:
            result.update(metrics(exp.y, yhat, model.max_lag))
            (tmp / "metrics.json").write_text(json.dumps(
                {k: result[k] for k in ("rmse", "fit", "n")}, indent=2) + "\n")
        if not args.no_figure:
            _figure(tmp / "prediction.png", model, yhat, exp.y)
        written = {f.name for f in tmp.iterdir()}
    for name in {"prediction.csv", "metrics.json", "prediction.png"} - written:
        (args.out / name).unlink(missing_ok=True)
    print(json.dumps(result, indent=2))
    return 0
