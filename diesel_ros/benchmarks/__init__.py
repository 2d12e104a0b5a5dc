"""``make bench``: speed figures measured side by side in one run (docs/BENCHMARKS.md).

Every figure is a ratio against a reference measured in the same run on the same
machine (a bare ping-pong, a bare mcap writer, scipy's MINPACK, bare numpy), because
absolute numbers on a shared 2-core machine are noise.
"""

#: The code whose speed docs/BENCHMARKS.md reports: a commit that changes any of these
#: after the one the file names makes its figures stale (test/test_benchmarks_file.py).
BENCHMARKED_PATHS: tuple[str, ...] = (
    "diesel_ros/benchmarks",
    "diesel_ros/engine",
    "diesel_ros/nnsysid",
    "diesel_ros/fitting",
    "diesel_ros/control",
    "diesel_ros/bag/writer.py",
    "diesel_ros/lockstep.py",
    "diesel_ros/nodes",
    "diesel_ros/system/session.py",
    "diesel_ros/system/compare.py",
    "diesel_ros/system/compare_jobs.py",
)

#: The sections every docs/BENCHMARKS.md must hold, one per figure the docs quote.
SECTIONS: tuple[str, ...] = (
    "physics core",
    "lockstep vs ping-pong (two processes)",
    "lockstep recorded (lossless) vs unrecorded, one process",
    "recorder vs bare mcap writer",
    "NNOE fit vs scipy MINPACK",
    "NNOE plain API vs OPENBLAS_NUM_THREADS=1, NNSYSID case",
    "NNOE plain API vs NNSYSID nnoe in Octave (NNSYSID_DIR), NNSYSID case",
    "fit nnoe vs deep, shipped bags",
    "fit nnoe vs deep, Wiener-Hammerstein",
    "controller step vs bare eq. (21)",
    "NMPC solve per sample (shipped model, H = 10)",
    "realtime mode 100 Hz",
    "start-up: nodes vs a bare rclpy node; ros2 launch to the first sample",
    "compare --quick wall time vs its runs' own time",
)
