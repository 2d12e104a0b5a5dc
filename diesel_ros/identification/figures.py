"""Figures like the paper's 3-8: measured against simulated speed, pressure and opacity.

Uses matplotlib's object API with the Agg canvas directly (no pyplot state, no display),
so it is safe in a headless CLI and in worker threads.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np

UNITS = {
    "speed": "speed (rpm)",
    "intake_pressure": "intake pressure (kPa)",
    "airflow": "airflow (kg/s)",
    "opacity": "opacity (%)",
}
#: (paper figure number, signal, data set) for the six figures of section 2.2.
PAPER_FIGURES = (
    (3, "speed", "identification"),
    (4, "intake_pressure", "identification"),
    (5, "opacity", "identification"),
    (6, "speed", "validation"),
    (7, "intake_pressure", "validation"),
    (8, "opacity", "validation"),
)


def plot_measured_simulated(
    path: Path,
    time_s: np.ndarray,
    measured: np.ndarray,
    simulated: np.ndarray,
    title: str,
    ylabel: str,
    zoom_s: float = 120.0,
) -> Path:
    """One PNG: measurement and free-run simulation of a signal against time.

    The top panel shows the whole record; a record of many minutes is unreadable at
    that scale, so the bottom panel zooms on its first ``zoom_s`` seconds, the scale of
    the paper's figures.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    zoom = time_s <= time_s[0] + zoom_s
    panels = [np.ones_like(zoom)] + ([zoom] if not np.all(zoom) else [])
    fig = Figure(figsize=(10, 2.8 * len(panels) + 0.6), dpi=100)
    FigureCanvasAgg(fig)
    axes = fig.subplots(len(panels), 1, squeeze=False)[:, 0]
    for ax, sel in zip(axes, panels, strict=True):
        ax.plot(time_s[sel], measured[sel], color="0.55", lw=0.8, label="measured")
        ax.plot(time_s[sel], simulated[sel], color="tab:red", lw=0.9, label="model (free run)")
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
    axes[0].set_title(title)
    axes[0].legend(loc="upper right", fontsize=8)
    axes[-1].set_xlabel("time (s)")
    fig.tight_layout()
    fig.savefig(path)
    return path


def write_figures(
    out_dir: Path,
    sample_time: float,
    measured: Mapping[str, Mapping[str, np.ndarray]],
    simulated: Mapping[str, Mapping[str, np.ndarray]],
    fits: Mapping[str, Mapping[str, float]],
) -> list[str]:
    """Figures 3-8 (and airflow) for the "identification" and "validation" data sets.

    ``measured`` and ``simulated`` map a data-set name to signal arrays; ``fits`` gives
    the FIT % shown in each title. Returns the file names written.
    """
    written = []
    figures = [*PAPER_FIGURES, (None, "airflow", "identification"), (None, "airflow", "validation")]
    for number, signal, dataset in figures:
        if signal not in simulated.get(dataset, {}):
            continue
        y = measured[dataset][signal]
        t = np.arange(y.size) * sample_time
        fit = fits.get(dataset, {}).get(signal)
        prefix = f"fig{number}_" if number else ""
        name = f"{prefix}{signal}_{dataset}.png"
        label = f"Figure {number}: " if number else ""
        title = f"{label}{signal.replace('_', ' ')}, {dataset} data"
        if fit is not None:
            title += f" (FIT {fit:.1f} %)"
        plot_measured_simulated(
            out_dir / name, t, y, simulated[dataset][signal], title, UNITS[signal]
        )
        written.append(name)
    return written
