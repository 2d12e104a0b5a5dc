"""Figures like the paper's 11 and 12: speed and opacity per eta_Op, baseline beside them."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np


def sweep_figures(out_dir: Path, runs: list[dict[str, Any]], profile: Any) -> list[Path]:
    """One speed and one opacity PNG per plant, from the bags the runs recorded."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from diesel_ros.bag import read_signals

    written: list[Path] = []
    for plant in sorted({r["plant"] for r in runs}):
        mine = [r for r in runs if r["plant"] == plant]
        data = [(r, read_signals(r["bag"]).signals) for r in mine]
        n = min(len(s["speed"]) for _, s in data)
        t = np.arange(n) * profile.sample_time
        for signal, ref, unit, number in (("speed", profile.speed_array(n), "rpm", 11),
                                          ("opacity", profile.opacity_array(n), "%", 12)):
            fig, ax = plt.subplots(figsize=(9, 4.5))
            ax.plot(t, ref, "k--", lw=1.2, label="reference" if signal == "speed"
                    else "constraint Op_ref")
            for r, s in data:
                label = ("baseline (PI + smoke map)" if r["controller"] == "baseline"
                         else f"neural, eta_Op = {r['eta_op']:g}")
                style: dict[str, Any] = (
                    {"color": "0.5", "lw": 1.5} if r["controller"] == "baseline" else {}
                )
                ax.plot(t, s[signal][:n], label=label, **style)
            ax.set_xlabel("time (s)")
            ax.set_ylabel(f"{signal} ({unit})")
            ax.set_title(f"{'Engine speed' if signal == 'speed' else 'Opacity'} "
                         f"({plant} plant), cf. paper Fig. {number}")
            ax.grid(alpha=0.3)
            ax.legend(fontsize=8)
            fig.tight_layout()
            path = out_dir / f"{plant}_{signal}.png"
            fig.savefig(path, dpi=110)
            plt.close(fig)
            written.append(path)
    return written
