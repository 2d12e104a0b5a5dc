"""Reference profile YAML (``--profile``, the reference node's ``profile_file``) fuzzed.

Each case ends in a :class:`ReferenceProfile` whose arrays are finite and of the length
its segments say, or one :class:`ProfileError`: never a YAML, Unicode or memory error.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import yaml
from fuzzing import case_limits, examples
from hypothesis import example, given, settings
from hypothesis import strategies as st

from diesel_ros.signals import ProfileError, ReferenceProfile

SCALARS = st.one_of(
    st.none(), st.booleans(), st.integers(-10**6, 10**20),
    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=5),
    st.sampled_from([0, 1e-300, 1e300, 1e9, -1, 0.1, 1000, 1600, "1e3", ".inf", [], {}]))
SEGMENT_KEYS = st.sampled_from(["hold", "step", "ramp", "duration", "rampp", "x"])
TOP_KEYS = st.sampled_from(["sample_time", "initial_speed", "segments", "opacity", "extra"])
OPACITY_KEYS = st.sampled_from(["limit", "transient_limit", "transient_window", "lim"])
SEGMENTS = st.lists(st.one_of(st.dictionaries(SEGMENT_KEYS, SCALARS, max_size=3), SCALARS),
                    max_size=4)


@st.composite
def profile_documents(draw: st.DrawFn) -> object:
    """A mapping shaped like a profile, its keys and values drawn from near the real ones."""
    doc: dict[str, object] = {"initial_speed": draw(st.one_of(SCALARS, st.just(1000))),
                              "segments": draw(st.one_of(SEGMENTS, SCALARS))}
    for key in draw(st.lists(TOP_KEYS, max_size=3)):
        doc[key] = draw(SCALARS)
    if draw(st.booleans()):
        doc["opacity"] = draw(st.one_of(st.dictionaries(OPACITY_KEYS, SCALARS, max_size=3),
                                        SCALARS))
    return doc


def _check(path: Path) -> None:
    with case_limits():
        try:
            profile = ReferenceProfile.from_yaml(path)
        except ProfileError as exc:
            assert str(exc).strip(), "an empty message says nothing"
            return
        speed = profile.speed_array()
    assert speed.size == profile.n_samples >= 2
    assert np.all(np.isfinite(speed)) and np.all(np.isfinite(profile.opacity_array()))
    assert np.all(speed > 0)


@examples(120)
@given(doc=profile_documents())
# what the fuzzer found: numpy asked for 75 GiB, or for more elements than it can index
@example(doc={"initial_speed": 1000, "segments": [{"hold": 1e9}]})
@example(doc={"initial_speed": 1000, "sample_time": 1e-300, "segments": [{"hold": 1}]})
@example(doc={"initial_speed": 1000, "sample_time": 1e-300, "segments": [{"hold": 3e-300}],
              "opacity": {"transient_window": 1e300}})
def test_generated_profile_documents_build_or_are_refused(tmp_path: Path, doc: object) -> None:
    path = tmp_path / "profile.yaml"
    path.write_text(yaml.safe_dump(doc, allow_unicode=True))
    _check(path)


@examples(60)
@given(data=st.one_of(st.binary(max_size=200), st.text(max_size=60).map(str.encode),
                      st.sampled_from([b"\xff\xfe", b"[" * 5000, b"[" * 50000, b"{a: " * 3000,
                                       b"&a [*a]", b"segments: !!python/object:os.system x",
                                       b"\x00", b"initial_speed: 1000\nsegments: [{hold: 1e9}]",
                                       b"sample_time: 1e-300\ninitial_speed: 1\nsegments: "
                                       b"[{hold: 1}]"])))
def test_arbitrary_bytes_build_or_are_refused(tmp_path: Path, data: bytes) -> None:
    path = tmp_path / "profile.yaml"
    path.write_bytes(data)
    _check(path)


@examples(3)
@given(data=st.binary(min_size=1, max_size=64).map(lambda b: b"\xff" + b))
def test_loop_with_a_binary_profile_prints_one_error_line(tmp_path: Path, data: bytes,
                                                          capsys) -> None:
    """``diesel-ros loop --profile FILE`` on a binary file: one ``error:`` line, exit 2."""
    from diesel_ros.cli import main

    path = tmp_path / "profile.yaml"
    path.write_bytes(data)
    capsys.readouterr()
    with case_limits(60):
        code = main(["loop", "--profile", str(path), "--controller", "baseline"])
    err = capsys.readouterr().err
    assert code == 2 and "Traceback" not in err, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and "UTF-8" in lines[0], lines


@settings(max_examples=1)  # a process start costs seconds: one seed under either profile
@given(data=st.binary(min_size=1, max_size=64).map(lambda b: b"\xff" + b))
def test_the_diesel_ros_process_on_a_binary_profile_exits_2(tmp_path: Path, data: bytes) -> None:
    """The issue's reproduction as a process: ``diesel-ros loop --profile BINARY``."""
    import subprocess
    import sys

    path = tmp_path / "profile.bin"
    path.write_bytes(data)
    done = subprocess.run([sys.executable, "-m", "diesel_ros", "loop", "--profile", str(path)],
                          capture_output=True, text=True, timeout=120, check=False)
    assert done.returncode == 2 and "Traceback" not in done.stderr, done.stderr
    errors = [line for line in done.stderr.splitlines() if line.startswith("error: ")]
    assert len(errors) == 1 and str(path) in errors[0], done.stderr
