"""``make bench``: speed figures measured side by side in one run (docs/BENCHMARKS.md).

Every figure is a ratio against a reference measured in the same run on the same
machine (a bare ping-pong, a bare mcap writer, scipy's MINPACK, bare numpy), because
absolute numbers on a shared 2-core machine are noise.
"""
