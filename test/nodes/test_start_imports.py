"""What a node imports before it can serve: none of the heavy libraries it does not use.

Every Python process of ``ros2 launch diesel_ros closed_loop.launch.py`` shares two cores
while starting, so a library imported at start and not needed there (scipy for one BLAS
call, rosbags' readers in the recorder, torch, matplotlib) delays the loop's first sample
for every node. Each node is constructed in a fresh interpreter, as ``ros2 run`` starts
it, and the modules it then holds are checked; the time it takes is not (the machine is
shared: the start-up figure is in docs/BENCHMARKS.md, from diesel_ros/benchmarks/startup.py).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

import diesel_ros
from diesel_ros.system import launching

#: Never needed to start a node: fitting, figures, the cluster, the bag readers.
NEVER = ("torch", "matplotlib", "dask", "distributed", "rosbags", "ruamel", "tqdm")

#: node module, class, ROS arguments, what it may not hold on top of NEVER once built;
#: "controller-realtime" is the controller as a realtime launch starts it
#: (launching.node_environment: its numpy reference, no numba).
CASES = {
    "engine-realtime": ("engine", "EngineNode", ["-p", "mode:=realtime"],
                        ("scipy", "numba", "casadi")),
    "reference": ("reference", "ReferenceNode", [], ("scipy", "numba", "casadi")),
    "baseline": ("baseline", "BaselineNode", [], ("scipy", "numba", "casadi")),
    # compiled kernels: numba, which imports scipy itself (its version check at import)
    "controller": ("controller", "ControllerNode", [], ("casadi",)),
    "controller-realtime": ("controller", "ControllerNode", [], ("scipy", "casadi", "numba")),
    "nmpc": ("nmpc", "NmpcNode", [], ("scipy",)),
    "recorder": ("recorder", "Recorder", ["-p", "output:={tmp}/bag"],
                 ("scipy", "numba", "casadi")),
}

CODE = """
import importlib, json, sys
import rclpy
module, cls, args = sys.argv[1], sys.argv[2], sys.argv[3:]
mod = importlib.import_module("diesel_ros.nodes." + module)
rclpy.init(args=["node", "--ros-args", *args])
node = getattr(mod, cls)()
print(json.dumps(sorted({m.split(".")[0] for m in sys.modules})))
node.destroy_node()
rclpy.shutdown()
"""


@pytest.mark.parametrize("case", sorted(CASES))
def test_node_starts_without_the_libraries_it_does_not_use(case: str, tmp_path: Path) -> None:
    module, cls, args, forbidden = CASES[case]
    args = [a.format(tmp=tmp_path) for a in args]
    tree = str(Path(diesel_ros.__file__).resolve().parent.parent)  # this diesel_ros
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([tree, os.environ.get("PYTHONPATH", "")]))
    if case == "controller-realtime":
        params = launching.closed_loop_parameters(
            {name: default for name, (default, _) in launching.CLOSED_LOOP_ARGUMENTS.items()})
        env.update(launching.node_environment(params)["controller"])
    done = subprocess.run([sys.executable, "-c", CODE, module, cls, *args], env=env,
                          capture_output=True, text=True, timeout=240, cwd=tmp_path)
    assert done.returncode == 0, done.stderr[-3000:]
    loaded = set(json.loads(done.stdout.strip().splitlines()[-1]))
    assert "rclpy" in loaded  # the probe itself works
    assert not loaded & set(NEVER + forbidden), (
        f"{module} holds {sorted(loaded & set(NEVER + forbidden))} once constructed")
