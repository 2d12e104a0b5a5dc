"""Soak: the real-time closed loop for a long run beside a CPU hog per core (``make soak``).

An ECU-style loop must hold its Ts sample for hours on a machine that does other things.
This runs the deployed topology (one process per node: engine in realtime, reference,
a controller, the recorder; the graph of :func:`diesel_ros.system.loop.loop_parameters`,
as ``ros2 launch diesel_ros closed_loop.launch.py`` starts it) for ``duration`` s of
engine time, beside one plain busy loop per core that this module starts and stops
itself (each also ends on its own after a bound, so a killed soak leaves no hog behind).
A monitor node in this process watches /clock and the engine's /engine/diagnostics/*;
the resident memory of each node process is read from /proc every ``rss_period`` s.

At the end the bag is read back and the soak reports, in ``soak.json`` and ``soak.png``
(over engine time): the samples recorded per topic against the samples expected (every
k in 0..N-1), the commands that arrived late (the engine's count, and the bag's view: a
late command is filed one sample late, so one sample has no command and the next two),
watchdog episodes, overruns, the largest gap between samples (wall s between /clock
messages as the monitor received them: an upper bound of the engine's, since the monitor
is loaded too), and each node's RSS at 1 min and at the end (VmRSS, and RssAnon, its
private part, which the growth criterion uses: see :func:`rss_mb`). It passes when every sample
of the engine's topics is in the bag (the command and the references are counted, not
required: a lagging driver's answer is filed a sample late, and it may answer two samples
with one command), the recorder lost nothing, and every node's RSS grew under
``max_rss_growth`` from 1 min to the end.

    python -m diesel_ros.system.soak --duration 1800 --out runs/soak
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import struct
import subprocess
import sys
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

__all__ = ["SoakConfig", "SoakError", "main", "run_soak", "summarise"]

#: A plain busy loop that ends by itself after argv[1] s (the soak also stops it).
HOG = ("import sys, time\n"
       "end = time.monotonic() + float(sys.argv[1])\n"
       "while time.monotonic() < end:\n"
       "    pass\n")

_INT64 = struct.Struct("<4xq")
_NS = 1_000_000_000


class SoakError(RuntimeError):
    """The soak could not run to its end (a node died, the loop stalled, bad options)."""


@dataclass
class SoakConfig:
    """One soak run; defaults are the 30-minute soak of docs/FAULTS.md."""

    out: Path  #: directory for soak.json, soak.png, the bag and the node logs
    duration: float = 1800.0  #: engine time, s
    hogs: int = field(default_factory=lambda: os.cpu_count() or 1)  #: busy processes
    controller: str = "neural"  #: who drives the pump (the launch file's default)
    rss_period: float = 10.0  #: wall s between two reads of /proc/PID/status
    first_rss_at: float = 60.0  #: engine s of the reference RSS reading ("at 1 min")
    max_rss_growth: float = 0.10  #: from first_rss_at to the end, per node
    stall_timeout: float = 120.0  #: wall s without a new sample before giving up
    force: bool = False  #: replace an existing ``out``

    def check(self) -> None:
        """Refuse options the soak cannot run with, before anything starts."""
        if not (10.0 <= self.duration <= 7 * 24 * 3600.0):
            raise SoakError(f"--duration must be 10 s .. 7 days of engine time, "
                            f"got {self.duration:g}")
        if not (0 <= self.hogs <= 256):
            raise SoakError(f"--hogs must be 0 .. 256, got {self.hogs}")
        if self.first_rss_at >= self.duration:
            raise SoakError(f"the first RSS reading (at {self.first_rss_at:g} s) must come "
                            f"before the end ({self.duration:g} s)")
        if self.out.exists() and not self.force:
            raise SoakError(f"--out {self.out} exists; choose a new directory or pass --force")


def rss_mb(pid: int, field: str = "VmRSS") -> float | None:
    """A memory figure of process ``pid`` from /proc/PID/status in MiB; None once it is gone.

    ``VmRSS`` is the resident set; ``RssAnon`` its private part (heap, stacks), the one a
    leak grows: the file-backed rest (shared libraries) is what the kernel drops first
    when the machine reclaims memory, so VmRSS can fall by half while nothing was freed.
    """
    try:
        text = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return None
    for line in text.splitlines():
        if line.startswith(field + ":"):
            return int(line.split()[1]) / 1024.0
    return None


def _memory(pid: int) -> tuple[float, float] | None:
    """(VmRSS, RssAnon) of ``pid`` in MiB, None once it is gone."""
    rss, anon = rss_mb(pid), rss_mb(pid, "RssAnon")
    return None if rss is None or anon is None else (rss, anon)


def _load() -> list[float]:
    return [round(x, 2) for x in os.getloadavg()]


def _monitor_class() -> type:
    """The monitor node (defined here so importing this module needs no rclpy)."""
    from rclpy.node import Node
    from rosgraph_msgs.msg import Clock as ClockMsg
    from std_msgs.msg import Float64, Int64

    from diesel_ros import topics
    from diesel_ros.nodes.qos import SAMPLE_QOS

    class SoakMonitor(Node):
        """Wall time each sample's /clock arrived, the engine's counters as they change."""

        def __init__(self, **kwargs: Any) -> None:
            super().__init__("soak_monitor", **kwargs)
            self.arrivals: list[tuple[int, float]] = []  # (k, monotonic s), repeats dropped
            self.speeds = 0
            self.diagnostics: dict[str, list[tuple[int, int]]] = {
                t: [] for t in topics.ENGINE_DIAGNOSTICS}  # topic -> (newest k, count)
            self._ts_ns = 0
            self.create_subscription(ClockMsg, topics.CLOCK, self._on_clock, SAMPLE_QOS)
            # an observer of the outputs: the engine waits for it before sample 0
            self.create_subscription(Float64, topics.SPEED, self._on_speed, SAMPLE_QOS)
            for topic, series in self.diagnostics.items():
                self.create_subscription(
                    Int64, topic, lambda m, s=series: s.append((self.k, int(m.data))),
                    SAMPLE_QOS)

        def set_sample_time(self, ts: float) -> None:
            self._ts_ns = round(ts * _NS)

        @property
        def k(self) -> int:
            """Newest sample seen (-1 before the first)."""
            return self.arrivals[-1][0] if self.arrivals else -1

        def _on_clock(self, msg: Any) -> None:
            k = round((msg.clock.sec * _NS + msg.clock.nanosec) / self._ts_ns)
            if not self.arrivals or k != self.arrivals[-1][0]:
                self.arrivals.append((k, time.monotonic()))

        def _on_speed(self, _msg: Any) -> None:
            self.speeds += 1

        def latest(self, topic: str) -> int:
            series = self.diagnostics[topic]
            return series[-1][1] if series else 0

    return SoakMonitor


def _start_hogs(n: int, bound_s: float) -> list[subprocess.Popen[bytes]]:
    return [subprocess.Popen([sys.executable, "-c", HOG, f"{bound_s:.0f}"],
                             stdin=subprocess.DEVNULL) for _ in range(n)]


def _stop(procs: dict[str, subprocess.Popen[bytes]], sig: int = signal.SIGINT,
          wait_s: float = 20.0) -> dict[str, int | None]:
    """Signal every process, then wait; one that does not end is killed (code None)."""
    for p in procs.values():
        if p.poll() is None:
            p.send_signal(sig)
    codes: dict[str, int | None] = {}
    for name, p in procs.items():
        try:
            codes[name] = p.wait(timeout=wait_s)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()
            codes[name] = None
    return codes


def run_soak(cfg: SoakConfig) -> dict[str, Any]:
    """Run the soak ``cfg`` describes; the report (also written to ``cfg.out/soak.json``)."""
    cfg.check()
    from diesel_ros.nodes.options import EngineMode
    from diesel_ros.system.loop import (
        LoopSpec,
        at_rest,
        load_profile,
        loop_parameters,
        model_timing,
    )
    from diesel_ros.system.processes import executable, ros_args
    from diesel_ros.system.session import LocalSession
    from diesel_ros.system.share import default_model

    if cfg.out.exists():
        shutil.rmtree(cfg.out)
    logs = cfg.out / "logs"
    logs.mkdir(parents=True)
    model = default_model()
    delay, ts = model_timing(model)
    profile = load_profile("")
    n = round(cfg.duration / ts)
    spec = LoopSpec(n_samples=n, controller=cfg.controller, model=model, mode=EngineMode.REALTIME,
                    repeat=True, bag=cfg.out / "bag", sample_time=ts, delay=delay,
                    observers=1, start_delay=1.0, label="soak",
                    **at_rest(profile, cfg.controller))
    params = loop_parameters(spec)
    engine_params = params.pop("engine")
    report: dict[str, Any] = {
        "command": " ".join([Path(sys.argv[0]).name, *sys.argv[1:]]),
        "duration_s": cfg.duration, "sample_time_s": ts, "samples_expected": n,
        "controller": cfg.controller, "hogs": cfg.hogs, "cpus": os.cpu_count(),
        "load_at_start": _load(),
    }
    hogs = _start_hogs(cfg.hogs, cfg.duration * 2 + 600)
    nodes: dict[str, subprocess.Popen[bytes]] = {}
    rss: dict[str, list[tuple[float, ...]]] = {}  # node -> (engine s, VmRSS, RssAnon MiB)
    try:
        with LocalSession() as session:
            monitor = session.add(_monitor_class())
            monitor.set_sample_time(ts)
            for name, node_params in [*params.items(), ("engine", engine_params)]:
                if name == "engine":
                    time.sleep(1.0)  # let the subscribers come up before the engine counts
                log = (logs / f"{name}.log").open("wb")
                nodes[name] = subprocess.Popen([executable(name), *ros_args(node_params)],
                                               stdout=log, stderr=subprocess.STDOUT,
                                               stdin=subprocess.DEVNULL)
                log.close()
            rss = {name: [] for name in nodes}
            t_start = time.monotonic()
            _watch(cfg, session, monitor, nodes, rss, n, ts, t_start)
            report["wall_s"] = round(time.monotonic() - t_start, 1)
            session.drain()
            time.sleep(2.0)  # the recorder takes the last sample's messages
            for name, p in nodes.items():
                value = _memory(p.pid)
                if value is not None:
                    rss[name].append((monitor.k * ts, *value))
            report["load_at_end"] = _load()
            report["exit_codes"] = _stop(nodes)
            arrivals = list(monitor.arrivals)
            diagnostics = {t: list(s) for t, s in monitor.diagnostics.items()}
    finally:
        _stop(nodes, wait_s=5.0)
        _stop({f"hog{i}": h for i, h in enumerate(hogs)}, sig=signal.SIGTERM, wait_s=5.0)
    # what was measured, kept before it is summarised (``--summarise`` redoes the rest)
    (cfg.out / "series.json").write_text(json.dumps(
        {"report": report, "arrivals": arrivals, "diagnostics": diagnostics, "rss": rss}))
    return summarise(cfg)


def summarise(cfg: SoakConfig) -> dict[str, Any]:
    """Read a finished soak's series.json and bag; write soak.json and soak.png."""
    try:
        series = json.loads((cfg.out / "series.json").read_text())
    except (OSError, ValueError) as exc:
        raise SoakError(f"{cfg.out} holds no readable series.json of a soak: {exc}") from None
    report: dict[str, Any] = series["report"]
    n, ts = int(report["samples_expected"]), float(report["sample_time_s"])
    arrivals = [(int(k), float(t)) for k, t in series["arrivals"]]
    diagnostics = {t: [(int(k), int(c)) for k, c in v] for t, v in series["diagnostics"].items()}
    rss = {name: [tuple(float(x) for x in r) for r in v] for name, v in series["rss"].items()}
    report.update(_summarise(cfg, cfg.out / "bag", n, ts, arrivals, diagnostics, rss,
                             report.get("exit_codes", {})))
    (cfg.out / "soak.json").write_text(json.dumps(report, indent=2) + "\n")
    _figure(cfg.out / "soak.png", ts, arrivals, diagnostics, rss, report)
    return report


def _watch(cfg: SoakConfig, session: Any, monitor: Any,
           nodes: dict[str, subprocess.Popen[bytes]], rss: dict[str, list[tuple[float, ...]]],
           n: int, ts: float, t_start: float) -> None:
    """Spin the monitor until sample n-1 arrives; read RSS; fail on a dead node or a stall."""
    from diesel_ros import topics
    from diesel_ros.interrupt import safe_point

    next_rss = next_log = time.monotonic()
    last_k, last_progress = -1, time.monotonic()
    while monitor.k < n - 1:
        safe_point()
        session.executor.spin_once(timeout_sec=0.05)
        now = time.monotonic()
        if monitor.k != last_k:
            last_k, last_progress = monitor.k, now
        elif now - last_progress > cfg.stall_timeout:
            raise SoakError(f"no engine sample for {cfg.stall_timeout:g} s (last k = {last_k}); "
                            f"see {cfg.out / 'logs'}")
        dead = {name: p.returncode for name, p in nodes.items() if p.poll() is not None}
        if dead:
            raise SoakError(f"node process(es) exited during the soak: {dead}; "
                            f"see {cfg.out / 'logs'}")
        if now >= next_rss and monitor.k >= 0:
            next_rss = now + cfg.rss_period
            for name, p in nodes.items():
                value = _memory(p.pid)
                if value is not None:
                    rss[name].append((monitor.k * ts, *value))
        if now >= next_log:
            next_log = now + 60.0
            print(f"soak: sample {max(monitor.k, 0)}/{n} after {now - t_start:.0f} s wall; "
                  f"late commands {monitor.latest(topics.LATE_COMMANDS)}, unanswered "
                  f"{monitor.latest(topics.UNANSWERED_SAMPLES)}, stale episodes "
                  f"{monitor.latest(topics.STALE_EPISODES)}, overruns "
                  f"{monitor.latest(topics.OVERRUNS)}; load {_load()}", flush=True)


def _bag_counts(bag: Path, wanted: tuple[str, ...], ts: float
                ) -> tuple[dict[str, Counter[int]], dict[str, list[tuple[int, int]]],
                           dict[str, dict[int, float]]]:
    """Per topic, messages per sample k; the diagnostics' (k, count); first command values.

    The last: sample k -> the first /engine/pump_position and applied value filed under k.
    """
    from diesel_ros import topics
    from diesel_ros.bag.cdr import decode_float64
    from diesel_ros.bag.reader import iter_raw

    values: dict[str, dict[int, float]] = {topics.PUMP_POSITION: {},
                                           topics.APPLIED_PUMP_POSITION: {}}
    ts_ns = round(ts * _NS)
    per_k: dict[str, Counter[int]] = {t: Counter() for t in wanted}
    diag: dict[str, list[tuple[int, int]]] = {t: [] for t in topics.ENGINE_DIAGNOSTICS}
    last: dict[str, bytes] = {}
    for msg in iter_raw(bag):
        k = round(msg.log_time_ns / ts_ns)
        if msg.topic in per_k:
            if not (k == 0 and last.get(msg.topic) == msg.data):  # sample 0's re-sends
                per_k[msg.topic][k] += 1
            last[msg.topic] = msg.data
        if msg.topic in values:
            values[msg.topic].setdefault(k, decode_float64(msg.data))
        elif msg.topic in diag:
            diag[msg.topic].append((k, _INT64.unpack_from(msg.data)[0]))
    return per_k, diag, values


def _summarise(cfg: SoakConfig, bag: Path, n: int, ts: float,
               arrivals: list[tuple[int, float]],
               diagnostics: dict[str, list[tuple[int, int]]],
               rss: dict[str, list[tuple[float, ...]]],
               report_codes: dict[str, int | None]) -> dict[str, Any]:
    """The figures of the report and whether the soak passed."""
    import numpy as np

    from diesel_ros import topics
    from diesel_ros.system.loop import RECORDED

    per_k, bag_diag, values = _bag_counts(bag, RECORDED, ts)
    asked, applied = values[topics.PUMP_POSITION], values[topics.APPLIED_PUMP_POSITION]
    expected = set(range(n))
    # The engine's own topics are filed by the sample they belong to: all n must be there.
    # The others (command, references) are filed by the sample current when they were
    # sent: a late one lands a sample later, so what must be there is n messages.
    engine_topics = (*topics.ENGINE_OUTPUTS, topics.APPLIED_PUMP_POSITION)
    recorded = {t: len(expected & set(c)) for t, c in per_k.items() if t in engine_topics}
    messages = {t: min(c[0], 1) + sum(v for k, v in c.items() if 0 < k < n)
                for t, c in per_k.items() if t not in engine_topics}
    filed_later = {t: sum(1 for k in range(1, n) if per_k[t][k] == 0) for t in messages}
    from diesel_ros.bag.metadata import LOST_KEY, custom_data_of, load_metadata_file

    lost = int(custom_data_of(load_metadata_file(bag)).get(LOST_KEY, "0") or 0)
    pump = per_k[topics.PUMP_POSITION]
    k_arr = np.array([k for k, _ in arrivals], dtype=float)
    t_arr = np.array([t for _, t in arrivals])
    gaps = np.diff(t_arr) if len(t_arr) > 1 else np.zeros(1)
    skipped = np.diff(k_arr) if len(k_arr) > 1 else np.ones(1)
    live = {t.rsplit("/", 1)[-1]: (s[-1][1] if s else 0) for t, s in diagnostics.items()}
    # the bag's last count of each (what any run's bag holds), else what the monitor saw
    final = {t.rsplit("/", 1)[-1]: s[-1][1] for t, s in bag_diag.items() if s}
    final = {**live, **final}
    memory: dict[str, dict[str, float]] = {}
    for name, series in rss.items():
        first = next((r for r in series if r[0] >= cfg.first_rss_at), None)
        if first is None:
            continue
        end = series[-1]
        # the criterion: private memory where it was read (RssAnon), else the whole VmRSS
        col = 2 if len(first) > 2 else 1
        memory[name] = {"at_1min_mb": round(first[1], 1), "at_end_mb": round(end[1], 1),
                        "max_mb": round(max(r[1] for r in series), 1),
                        "rss_growth": round(end[1] / first[1] - 1.0, 4),
                        "growth": round(end[col] / first[col] - 1.0, 4)}
        if col == 2:
            memory[name].update(anon_at_1min_mb=round(first[2], 1),
                                anon_at_end_mb=round(end[2], 1))
    failures = [f"{t}: {n - r} of {n} samples missing" for t, r in recorded.items() if r < n]
    failures += [f"the recorder lost {lost} message(s)"] if lost else []
    failures += [f"{name} exited {code} on SIGINT" for name, code in
                 report_codes.items() if code != 0]
    failures += [f"{name}: private RSS grew {m['growth']:.1%} from 1 min to the end"
                 for name, m in memory.items() if m["growth"] >= cfg.max_rss_growth]
    failures += [f"{name} ended the soak without an RSS reading at "
                 f"{cfg.first_rss_at:g} s" for name in rss if name not in memory]
    return {
        "samples_recorded": recorded,
        "messages_recorded": messages,
        "samples_without_own_message": filed_later,
        # a driver that falls behind may answer two samples with one command (its
        # SampleGate keeps the newest value of a topic repeated before a sample completes)
        "command_messages_short_of_samples": n - messages[topics.PUMP_POSITION],
        "recorder_lost_messages": lost,
        "late_commands": final.get("late_commands", 0),
        "unanswered_samples": final.get("unanswered_samples", 0),
        "stale_episodes": final.get("stale_episodes", 0),
        "overruns": final.get("overruns", 0),
        "diagnostics_seen_live": live,
        # in the bag a late command is filed under the next sample: k has none, k+1 two
        "bag_samples_without_command": sum(1 for k in range(1, n) if pump[k] == 0),
        "bag_samples_with_two_commands": sum(1 for k in range(1, n) if pump[k] >= 2),
        # the engine applied something else than the command the bag files under k
        "bag_samples_applied_not_their_command": sum(
            1 for k in range(1, n) if k in asked and applied.get(k) != asked[k]),
        "max_gap_between_samples_s": round(float(gaps.max()), 4),
        "gap_p99_s": round(float(np.percentile(gaps, 99)), 4),
        "max_samples_skipped_at_monitor": int(skipped.max()) - 1,
        "samples_seen_by_monitor": len(arrivals),
        "rss": memory,
        "max_rss_growth": cfg.max_rss_growth,
        "failures": failures,
        "passed": not failures,
    }


def _figure(path: Path, ts: float, arrivals: list[tuple[int, float]],
            diagnostics: dict[str, list[tuple[int, int]]],
            rss: dict[str, list[tuple[float, ...]]], report: dict[str, Any]) -> None:
    """Three panels over engine time: lag behind the wall clock, the counters, RSS."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    fig, axes = plt.subplots(3, 1, figsize=(9, 9), sharex=True)
    if arrivals:
        k = np.array([a[0] for a in arrivals], dtype=float)
        t = np.array([a[1] for a in arrivals])
        i1 = int(np.searchsorted(k, 1))  # the timer starts with the driver's first answer
        i1 = min(i1, len(k) - 1)
        lag = (t - t[i1]) - (k - k[i1]) * ts
        axes[0].plot(k * ts / 60.0, lag * 1e3, lw=0.6,
                     label="arrival of /clock k - k*Ts, from sample 1 (monitor)")
        gaps = np.diff(t, prepend=t[0])
        axes[0].plot(k * ts / 60.0, gaps * 1e3, lw=0.4, alpha=0.6,
                     label="gap to previous sample")
    axes[0].set_ylabel("ms")
    axes[0].set_title(f"soak: {report['samples_expected']} samples beside {report['hogs']} "
                      f"CPU hog(s); engine samples in the bag: "
                      f"{min(report['samples_recorded'].values())}")
    axes[0].legend(loc="upper left", fontsize=8)
    for topic, counts in diagnostics.items():
        if counts:
            axes[1].step([c[0] * ts / 60.0 for c in counts], [c[1] for c in counts],
                         where="post", label=topic.rsplit("/", 1)[-1])
    axes[1].set_ylabel("count (cumulative)")
    axes[1].legend(loc="upper left", fontsize=8)
    for i, (name, series) in enumerate(rss.items()):
        if series:
            color = f"C{i}"
            axes[2].plot([s[0] / 60.0 for s in series], [s[1] for s in series], color=color,
                         label=f"{name} VmRSS")
            if len(series[0]) > 2:
                axes[2].plot([s[0] / 60.0 for s in series], [s[2] for s in series],
                             color=color, ls="--", label=f"{name} RssAnon")
    axes[2].set_ylabel("MiB")
    axes[2].set_xlabel("engine time, min")
    axes[2].legend(loc="upper left", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    """``python -m diesel_ros.system.soak``: run one soak, print the report, exit 0 if passed."""
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--duration", type=float, default=1800.0, help="engine time, s")
    parser.add_argument("--out", type=Path, default=Path("runs/soak"))
    parser.add_argument("--hogs", type=int, default=os.cpu_count() or 1,
                        help="busy processes beside the loop (default: one per core)")
    parser.add_argument("--controller", default="neural",
                        help="who drives the pump (neural, baseline, nmpc)")
    parser.add_argument("--force", action="store_true", help="replace an existing --out")
    parser.add_argument("--summarise", action="store_true",
                        help="only redo soak.json and soak.png from the soak in --out")
    args = parser.parse_args(argv)
    from diesel_ros.ros_env import localhost_environment

    localhost_environment(claim=True)
    cfg = SoakConfig(out=args.out, duration=args.duration, hogs=args.hogs,
                     controller=args.controller, force=args.force)
    try:
        report = summarise(cfg) if args.summarise else run_soak(cfg)
    except (SoakError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(json.dumps(report, indent=2))
    print(f"written {cfg.out / 'soak.json'} and {cfg.out / 'soak.png'}")
    if not report["passed"]:
        print("soak FAILED: " + "; ".join(report["failures"]), file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
