"""Fronts, hypervolumes, the table and the figure of ``diesel-ros compare``.

A front point is one knob value of one controller: the median over seeds and profiles
of the transient speed RMSE (rpm) and of the opacity excess (% * s), with their min and
max. Both are to be minimised; the hypervolume of a front is the area it dominates up
to a reference point, here 1.1 times the worst median RMSE and excess over all the
plant's fronts, so the three controllers of a plant are scored on the same box. A
second hypervolume uses the box of the baseline's and the NMPC's fronts alone: a
diverged setting (NN_U at a large eta_Op) would otherwise stretch the common box so far
that every front fills nearly all of it.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["draw_fronts", "format_table", "fronts", "hypervolume", "nmpc_stats"]

_X, _Y = "opacity_excess", "speed_rmse_transient"


def _point(runs: list[dict[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {"runs": len(runs)}
    for key in (_X, _Y, "opacity_peak", "speed_rmse"):
        v = np.array([r[key] for r in runs], dtype=float)
        out[key] = {"median": float(np.median(v)), "min": float(v.min()), "max": float(v.max())}
    return out


def hypervolume(points: list[tuple[float, float]], ref: tuple[float, float]) -> float:
    """Area dominated by ``points`` (both coordinates minimised) inside the box to ``ref``."""
    inside = sorted((x, y) for x, y in points if x < ref[0] and y < ref[1])
    area, best_y = 0.0, ref[1]
    for i, (x, y) in enumerate(inside):
        best_y = min(best_y, y)
        x_next = inside[i + 1][0] if i + 1 < len(inside) else ref[0]
        area += (x_next - x) * (ref[1] - best_y)
    return area


def _reference(controllers: Any) -> tuple[float, float]:
    """1.1 times the worst median excess and RMSE over the given controllers' points."""
    pts = [p for c in controllers for p in c["points"]]
    return (1.1 * max(p[_X]["median"] for p in pts), 1.1 * max(p[_Y]["median"] for p in pts))


def fronts(runs: list[dict[str, Any]]) -> dict[str, Any]:
    """Per plant: per controller its points by knob value, hypervolumes, reference point."""
    out: dict[str, Any] = {}
    for plant in sorted({r["plant"] for r in runs}):
        mine = [r for r in runs if r["plant"] == plant]
        per: dict[str, Any] = {}
        for ctrl in sorted({r["controller"] for r in mine}):
            rs = [r for r in mine if r["controller"] == ctrl]
            values = sorted({r["value"] for r in rs})
            per[ctrl] = {"knob": rs[0]["knob"],
                         "points": [{"value": v, **_point([r for r in rs if r["value"] == v])}
                                    for v in values]}
        ref = _reference(per.values())
        # a second box from the baseline and the NMPC alone: one diverged setting of any
        # controller would otherwise stretch the common box until every front fills it
        classical = [c for name, c in per.items() if name != "neural"] or list(per.values())
        box = _reference(classical)
        for c in per.values():
            pts = [(p[_X]["median"], p[_Y]["median"]) for p in c["points"]]
            c["hypervolume"] = hypervolume(pts, ref)
            c["hypervolume_classical_box"] = hypervolume(pts, box)
        out[plant] = {"controllers": per, "reference_point": {_X: ref[0], _Y: ref[1]},
                      "classical_box": {_X: box[0], _Y: box[1]}}
    return out


def nmpc_stats(solve_ms: list[float], solve_cpu_ms: list[float] | None = None,
               horizon: int = 10) -> dict[str, Any]:
    """Median, p99 and max of the NMPC's per-sample solve time over all its runs, ms.

    ``solve_ms`` is wall time (what real time sees, other processes on the machine
    included); ``solve_cpu_ms`` the CPU time of the same solves (the solver's own cost).
    """
    if not solve_ms:
        return {"solve_ms_median": None, "solve_ms_p99": None, "horizon": horizon, "samples": 0}
    ms = np.asarray(solve_ms, dtype=float)
    out: dict[str, Any] = {
        "solve_ms_median": float(np.median(ms)), "solve_ms_p99": float(np.percentile(ms, 99)),
        "solve_ms_max": float(ms.max()), "horizon": horizon, "samples": int(ms.size)}
    if solve_cpu_ms:
        cpu = np.asarray(solve_cpu_ms, dtype=float)
        out.update(solve_cpu_ms_median=float(np.median(cpu)),
                   solve_cpu_ms_p99=float(np.percentile(cpu, 99)))
    return out


def format_table(result: dict[str, Any]) -> str:
    """The fronts as a fixed-width table with units, one row per knob value."""
    lines = [f"{'plant':8} {'controller':10} {'knob':>15} {'transient rpm':>22} "
             f"{'excess %*s':>20} {'peak %':>7} {'runs':>4}"]
    for plant, f in result["fronts"].items():
        for ctrl, c in f["controllers"].items():
            for p in c["points"]:
                y, x = p[_Y], p[_X]
                lines.append(
                    f"{plant:8} {ctrl:10} {c['knob'] + '=' + format(p['value'], 'g'):>15} "
                    f"{y['median']:7.1f} [{y['min']:5.1f},{y['max']:6.1f}] "
                    f"{x['median']:6.2f} [{x['min']:5.2f},{x['max']:5.2f}] "
                    f"{p['opacity_peak']['median']:7.1f} {p['runs']:4d}")
            lines.append(f"{plant:8} {ctrl:10} hypervolume {c['hypervolume']:.1f} rpm*%*s "
                         f"(classical box: {c['hypervolume_classical_box']:.1f})")
    n = result["nmpc"]
    if n.get("samples"):
        lines.append(f"nmpc solve per sample: median {n['solve_ms_median']:.1f} ms, "
                     f"p99 {n['solve_ms_p99']:.1f} ms, max {n['solve_ms_max']:.1f} ms "
                     f"(H = {n['horizon']}, {n['samples']} samples); CPU time median "
                     f"{n.get('solve_cpu_ms_median', float('nan')):.1f} ms, p99 "
                     f"{n.get('solve_cpu_ms_p99', float('nan')):.1f} ms")
    for c in result.get("cross_check", []):
        worst = max(c["max_abs_diff"].values())
        lines.append(f"cross-check {c['plant']} {c['controller']} (value {c['value']:g}, seed "
                     f"{c['seed']}): core vs nodes max |diff| {worst:.3g} "
                     f"({'equal' if c['equal'] else 'DIFFERENT'} to {c['tolerance']:g})")
    return "\n".join(lines)


def _zoom(ax: Any, front: dict[str, Any]) -> None:
    """Axes on the classical box (with a margin); points beyond it are named in a note."""
    box = front.get("classical_box")
    if not box:
        return
    xmax, ymax = 1.3 * box[_X], 1.3 * box[_Y]
    ax.set_xlim(-0.02 * xmax, xmax)
    ax.set_ylim(0.0, ymax)
    off = [f"{c} {cc['knob']}={p['value']:g} ({p[_X]['median']:.0f} %*s, "
           f"{p[_Y]['median']:.0f} rpm)"
           for c, cc in front["controllers"].items() for p in cc["points"]
           if p[_X]["median"] > xmax or p[_Y]["median"] > ymax]
    if off:
        ax.text(0.99, 0.02, "off the chart: " + "; ".join(off), transform=ax.transAxes,
                ha="right", va="bottom", fontsize=7, wrap=True)


def draw_fronts(result: dict[str, Any], out: Path) -> list[Path]:
    """fronts_<plant>.png: median points with min-max bars, one line per controller."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = []
    colors = {"neural": "tab:blue", "baseline": "tab:orange", "nmpc": "tab:green"}
    for plant, f in result["fronts"].items():
        fig, ax = plt.subplots(figsize=(7, 5))
        for ctrl, c in f["controllers"].items():
            pts = c["points"]
            x = np.array([p[_X]["median"] for p in pts])
            y = np.array([p[_Y]["median"] for p in pts])
            xerr = [x - [p[_X]["min"] for p in pts], [p[_X]["max"] for p in pts] - x]
            yerr = [y - [p[_Y]["min"] for p in pts], [p[_Y]["max"] for p in pts] - y]
            ax.errorbar(x, y, xerr=xerr, yerr=yerr, marker="o", capsize=3,
                        color=colors.get(ctrl), label=f"{ctrl} ({c['knob']}), "
                        f"HV {c['hypervolume']:.0f}")
            for p, xi, yi in zip(pts, x, y, strict=True):
                ax.annotate(f"{p['value']:g}", (xi, yi), textcoords="offset points",
                            xytext=(4, 4), fontsize=7, color=colors.get(ctrl))
        _zoom(ax, f)
        ax.set_xlabel("opacity excess over Op_ref (% * s)")
        ax.set_ylabel("transient speed RMSE (rpm)")
        ax.set_title(f"{plant} plant: medians over seeds and evaluation profiles, min-max bars")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        path = out / f"fronts_{plant}.png"
        fig.tight_layout()
        fig.savefig(path, dpi=120)
        plt.close(fig)
        paths.append(path)
    return paths
