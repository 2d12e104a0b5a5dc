"""The realtime loop across two simulated hosts, with faults.

Two Linux network namespaces joined by a veth pair stand for two machines: host A runs
the engine (realtime) and the recorder, host B the reference and the controller (the
neural one, or the baseline). DDS discovers across the veth with
``ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET`` and a multicast route, set only inside the
namespaces, over UDP only (no shared-memory shortcut between the "hosts"). Each test
injects one fault (the link down for 3 s, the controller frozen by SIGSTOP for 3 s, the
controller killed and restarted from its saved weights) and then checks what an ECU
engineer expects: the engine kept stepping, the bag on A is closed with contiguous engine
samples, the applied command stayed finite in [0, 1], the speed within 500-2600 rpm, the
loop tracks its reference within 50 rpm again within 5 s, and every process exits 0 on
SIGINT. The namespaces, their addresses (10.213.x.y/30) and the veth exist only for the
test and are deleted in a ``finally``, whatever happens. Needs root (``ip netns``);
skipped, with the reason, elsewhere. Select with ``-m multihost``.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest

from diesel_ros import topics
from diesel_ros.bag import read_signals
from diesel_ros.system.launching import node_environment
from diesel_ros.system.loop import LoopSpec, loop_parameters, model_timing, pump_for_speed
from diesel_ros.system.processes import ros_args

pytestmark = pytest.mark.multihost

ROOT = Path(__file__).resolve().parents[2]
MODEL = ROOT / "models" / "default"
TS = 0.1
#: The speed reference: 1000 rpm, a step to 1300 rpm at 2 s, then held.
PROFILE = ("sample_time: 0.1\ninitial_speed: 1000\nsegments:\n  - {hold: 2}\n"
           "  - {step: 1300, hold: 600}\n")
SETTLED_RPM = 1300.0
TRACK_RPM = 50.0
RECOVER_S = 5.0
FAULT_S = 3.0


def _ip(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(["ip", *args], capture_output=True, text=True, timeout=10)


def _netns_unavailable() -> str | None:
    """Why the test cannot make namespaces here, or None when it can."""
    if os.geteuid() != 0:
        return "needs root to create network namespaces (ip netns)"
    if shutil.which("ip") is None:
        return "the ip command (iproute2) is not installed"
    probe = f"drprobe{os.getpid() % 100000}"
    made = _ip("netns", "add", probe)
    if made.returncode:
        return f"ip netns add fails here: {made.stderr.strip()}"
    _ip("netns", "del", probe)
    return None


@dataclass
class Hosts:
    """Two namespaces A and B on a veth pair, the only place their addresses exist."""

    tag: str = field(default_factory=lambda: f"{os.getpid() % 10000}")
    procs: list[subprocess.Popen[str]] = field(default_factory=list)

    @property
    def names(self) -> tuple[str, str]:
        return f"drA{self.tag}", f"drB{self.tag}"

    @property
    def veths(self) -> tuple[str, str]:
        return f"drva{self.tag}", f"drvb{self.tag}"

    def create(self) -> None:
        (a, b), (va, vb) = self.names, self.veths
        subnet = 4 * (int(self.tag) % 60)
        steps = [("netns", "add", a), ("netns", "add", b),
                 ("link", "add", va, "type", "veth", "peer", "name", vb),
                 ("link", "set", va, "netns", a), ("link", "set", vb, "netns", b)]
        for ns, dev, host in ((a, va, 1), (b, vb, 2)):
            steps += [("-n", ns, "addr", "add", f"10.213.{subnet}.{host}/30", "dev", dev),
                      ("-n", ns, "link", "set", "lo", "up"),
                      ("-n", ns, "link", "set", dev, "up"),
                      ("-n", ns, "route", "add", "224.0.0.0/4", "dev", dev)]
        for step in steps:
            done = _ip(*step)
            if done.returncode:
                raise RuntimeError(f"ip {' '.join(step)}: {done.stderr.strip()}")

    def link(self, up: bool) -> None:
        """Cut or restore the link; restoring puts back the routes the cut removed.

        The kernel drops every route through a device that goes down (the multicast
        route with them) and gives back only the subnet's own when it comes up.
        """
        a, va = self.names[0], self.veths[0]
        done = _ip("-n", a, "link", "set", va, "up" if up else "down")
        assert done.returncode == 0, done.stderr
        if up:
            _ip("-n", a, "route", "replace", "224.0.0.0/4", "dev", va)

    def start(self, host: int, name: str, params: dict[str, object],
              log: Path, extra_env: dict[str, str] | None = None) -> subprocess.Popen[str]:
        """Run node ``name`` of the working tree inside namespace A (0) or B (1).

        ``extra_env``: what a launch gives that node's process (launching.node_environment).
        """
        env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="SUBNET",
                   FASTDDS_BUILTIN_TRANSPORTS="UDPv4", PYTHONUNBUFFERED="1",
                   PYTHONPATH=str(ROOT), **(extra_env or {}))
        env.pop("ROS_STATIC_PEERS", None)
        cmd = ["ip", "netns", "exec", self.names[host], sys.executable, "-m",
               f"diesel_ros.nodes.{name}", *ros_args(params)]
        proc = subprocess.Popen(cmd, env=env, cwd=ROOT, stdout=log.open("w"),
                                stderr=subprocess.STDOUT, text=True)
        self.procs.append(proc)
        return proc

    def destroy(self) -> None:
        for proc in self.procs:
            if proc.poll() is None:
                proc.send_signal(signal.SIGCONT)
                proc.kill()
                proc.wait(timeout=10)
        for ns in self.names:
            _ip("netns", "del", ns)  # takes its end of the veth (and so both) with it


@pytest.fixture
def hosts() -> Iterator[Hosts]:
    reason = _netns_unavailable()
    if reason:
        pytest.skip(reason)
    made = Hosts()
    try:
        made.create()
        yield made
    finally:
        made.destroy()


def _wait_log(log: Path, text: str, timeout: float) -> float:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if text in log.read_text(errors="replace"):
            return time.monotonic()
        time.sleep(0.05)
    raise AssertionError(f"{log.name} never said {text!r}:\n{log.read_text()[-3000:]}")


@dataclass
class Run:
    """One multi-host loop: its parameters, processes, logs and the bag on A."""

    hosts: Hosts
    controller: str
    work: Path
    procs: dict[str, subprocess.Popen[str]] = field(default_factory=dict)

    @property
    def bag(self) -> Path:
        return self.work / "bag"

    def log(self, name: str) -> Path:
        return self.work / f"{name}.log"

    mode: str = "realtime"
    n_samples: int = 0

    def params(self) -> dict[str, dict[str, object]]:
        profile = self.work / "profile.yaml"
        profile.write_text(PROFILE)
        t0 = pump_for_speed(1000.0, TS)
        start = "initial_integral" if self.controller == "baseline" else "network.init_command"
        spec = LoopSpec(controller=self.controller, model=MODEL, mode=self.mode,
                        bag=self.bag, profile_file=str(profile), eta_op=0.2,
                        delay=model_timing(MODEL)[0], initial_pump_position=t0,
                        controller_params={start: t0}, start_delay=1.0,
                        n_samples=self.n_samples)
        params = loop_parameters(spec)
        if self.controller == "neural":
            params["controller"]["weights"] = str(self.work / "weights")
        return params

    def start(self) -> float:
        """Start the four nodes; the wall time of the engine's sample 0."""
        params = self.params()
        self._params = params
        node = "controller" if self.controller == "neural" else "baseline"
        self._env = node_environment(params)
        for host, name in ((0, "recorder"), (1, "reference"), (1, node), (0, "engine")):
            self.procs[name] = self.hosts.start(host, name, params[name], self.log(name),
                                                self._env.get(name))
        started = "realtime loop started" if self.mode == "realtime" else "engine started"
        return _wait_log(self.log("engine"), started, timeout=60.0)

    def restart_controller(self) -> float:
        """Start the neural controller again, from the same saved weights.

        The wall time the engine has its commands back: the restart's end, however long
        the new process took to start and answer on a loaded machine.
        """
        log = self.log("controller2")
        self.procs["controller2"] = self.hosts.start(1, "controller",
                                                     self._params["controller"], log,
                                                     self._env.get("controller"))
        _wait_log(log, "controller started", timeout=60.0)
        return _wait_log(self.log("engine"), "pump command back", timeout=60.0)

    def stop(self) -> dict[str, int | None]:
        """SIGINT to every node still running; their exit codes."""
        for proc in self.procs.values():
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
        codes = {}
        for name, proc in self.procs.items():
            try:
                codes[name] = proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                codes[name] = None
        return codes


def _saved_weights(directory: Path) -> None:
    """A controller saved to disk, as a previous run would have left it."""
    from diesel_ros.control import NeuralController, NeuralDirectModel, save_controller
    from diesel_ros.control.controller import ControllerConfig
    from diesel_ros.control.network import NetworkConfig
    from diesel_ros.identification import load_model

    net = NetworkConfig(init_command=pump_for_speed(1000.0, TS))
    controller = NeuralController(NeuralDirectModel(load_model(MODEL)),
                                  ControllerConfig(network=net, eta_op=0.2))
    save_controller(controller, directory)


def _check(run: Run, codes: dict[str, int | None], fault_end_s: float,
           stopped_s: float) -> None:
    """Everything the engineer expects after a fault, read from the bag on host A."""
    logs = {name: run.log(name).read_text(errors="replace") for name in run.procs}
    assert all(code == 0 for code in codes.values()), (codes, logs)
    for name, text in logs.items():
        assert "Traceback" not in text, (name, text)
    engine_topics = [*topics.ENGINE_OUTPUTS, topics.APPLIED_PUMP_POSITION]
    data = read_signals(run.bag, topics=engine_topics)  # closed, contiguous, or it raises
    speed, applied = data.signals["speed"], data.signals["applied_pump_position"]
    n = data.n_samples
    assert data.start_index == 0 and n >= (stopped_s - fault_end_s) / TS
    assert np.all(np.isfinite(applied)) and applied.min() >= 0.0 and applied.max() <= 1.0
    assert speed.min() >= 500.0 and speed.max() <= 2600.0, (speed.min(), speed.max())
    # sample k is k Ts after sample 0 in real time: the fault ended about here
    k_end = n - round((stopped_s - fault_end_s) / TS)
    k_back = k_end + round(RECOVER_S / TS)
    assert k_back < n - 5, (k_end, n)
    error = np.abs(speed[k_back:] - SETTLED_RPM)
    assert error.max() <= TRACK_RPM, (error.max(), speed[k_end:].round(0).tolist())


def _engine_said_stale(run: Run) -> None:
    text = run.log("engine").read_text(errors="replace")
    assert "pump command stale" in text and "pump command back" in text, text[-3000:]


@pytest.fixture
def work() -> Iterator[Path]:
    path = Path(tempfile.mkdtemp(prefix="multihost."))
    try:
        yield path
    finally:
        shutil.rmtree(path, ignore_errors=True)


def _run(hosts: Hosts, work: Path, controller: str) -> Run:
    if controller == "neural":
        _saved_weights(work / "weights")
    return Run(hosts, controller, work)


@pytest.mark.parametrize("controller", ["neural", "baseline"])
def test_link_down_for_3_s(hosts: Hosts, work: Path, controller: str) -> None:
    run = _run(hosts, work, controller)
    run.start()
    time.sleep(6.0)
    hosts.link(up=False)
    time.sleep(FAULT_S)
    hosts.link(up=True)
    fault_end = time.monotonic()
    time.sleep(RECOVER_S + 2.0)
    stopped = time.monotonic()
    _check(run, run.stop(), fault_end, stopped)
    _engine_said_stale(run)


#: Linux x86-64 system calls a thread waits in (futex, poll, ppoll, select, pselect6,
#: epoll_wait, epoll_pwait, nanosleep, clock_nanosleep): an executor with nothing to do.
_WAITING_SYSCALLS = {"202", "7", "271", "23", "270", "232", "281", "35", "230"}


def _freeze_while_waiting(proc: subprocess.Popen[bytes], tries: int = 200) -> None:
    """SIGSTOP ``proc`` at a moment its main thread waits, not inside a callback.

    Frozen in the middle of answering a sample, a driver finishes that answer after the
    freeze and counts its silence from then: from its side there was no gap, and it says
    nothing (rightly: it cannot tell its own freeze from a slow sample); the likeliest
    reading of a run whose controller logged no gap at all. The freeze this test means is
    the idle node's.
    """
    for _ in range(tries):
        proc.send_signal(signal.SIGSTOP)
        time.sleep(0.005)
        call = Path(f"/proc/{proc.pid}/syscall").read_text().split()[:1]
        if call and call[0] in _WAITING_SYSCALLS:
            return
        proc.send_signal(signal.SIGCONT)
        time.sleep(0.01)
    raise AssertionError(f"the controller was never caught waiting in {tries} tries")


def test_controller_frozen_for_3_s(hosts: Hosts, work: Path) -> None:
    run = _run(hosts, work, "neural")
    run.start()
    time.sleep(6.0)
    frozen = run.procs["controller"]
    _freeze_while_waiting(frozen)
    time.sleep(FAULT_S)
    frozen.send_signal(signal.SIGCONT)
    fault_end = time.monotonic()
    time.sleep(RECOVER_S + 2.0)
    stopped = time.monotonic()
    _check(run, run.stop(), fault_end, stopped)
    _engine_said_stale(run)
    assert "engine samples back after" in run.log("controller").read_text()


def test_controller_killed_and_restarted_from_its_weights(hosts: Hosts, work: Path) -> None:
    run = _run(hosts, work, "neural")
    run.start()
    time.sleep(6.0)
    killed = run.procs.pop("controller")
    killed.send_signal(signal.SIGKILL)
    assert killed.wait(timeout=10) == -signal.SIGKILL
    # Restarted once the engine has noticed (its watchdog: command_timeout 0.5 s), as a
    # supervisor would after a crash: a restart quicker than the timeout is no fault.
    _wait_log(run.log("engine"), "pump command stale", timeout=30.0)
    fault_end = run.restart_controller()
    time.sleep(RECOVER_S + 3.0)
    stopped = time.monotonic()
    _check(run, run.stop(), fault_end, stopped)
    _engine_said_stale(run)


def test_lockstep_link_down_pauses_and_loses_nothing(hosts: Hosts, work: Path) -> None:
    """Lockstep across hosts: a cut stops the loop, which then resumes, every sample kept."""
    run = Run(hosts, "baseline", work, mode="lockstep", n_samples=2500)
    run.start()
    time.sleep(4.0)
    hosts.link(up=False)
    time.sleep(FAULT_S)
    assert "reached max_samples" not in run.log("engine").read_text()  # cut mid-run
    hosts.link(up=True)
    _wait_log(run.log("engine"), "reached max_samples", timeout=120.0)
    time.sleep(1.0)
    codes = run.stop()
    assert all(code == 0 for code in codes.values()), codes
    data = read_signals(run.bag)  # every recorded topic, commands and references too
    assert data.start_index == 0 and data.n_samples == 2500
    applied, asked = data.signals["applied_pump_position"], data.signals["pump_position"]
    np.testing.assert_array_equal(applied, asked)  # lockstep applies what was asked
    assert data.signals["speed"].min() >= 500.0 and data.signals["speed"].max() <= 2600.0
    assert "stale" not in run.log("engine").read_text()  # lockstep has no watchdog
