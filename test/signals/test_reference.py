import numpy as np
import pytest

from diesel_ros.signals.reference import (
    ProfileError,
    ReferenceProfile,
    acceleration_profile,
    transient_mask,
)

SPEC = {
    "sample_time": 0.1,
    "initial_speed": 1000,
    "segments": [{"hold": 1}, {"step": 1600, "hold": 2}, {"ramp": 2000, "duration": 1, "hold": 1}],
    "opacity": {"limit": 2.0, "transient_limit": 0.5, "transient_window": 0.5},
}


def test_holds_steps_and_ramps_on_the_sample_grid():
    p = ReferenceProfile.from_dict(SPEC)
    assert p.n_samples == 10 + 20 + 10 + 10 + 1
    assert p.speed(9) == 1000.0 and p.speed(10) == 1600.0  # step at t = 1 s
    assert p.speed(30) == 1600.0 and p.speed(35) == pytest.approx(1800.0)
    assert p.speed(40) == 2000.0 and p.speed(p.n_samples - 1) == 2000.0
    assert p.speed(-3) == 1000.0 and p.speed(10_000) == 2000.0  # held outside
    assert p.duration == pytest.approx(5.0)


def test_opacity_constraint_is_lower_in_transients_and_known_ahead():
    p = ReferenceProfile.from_dict(SPEC)
    assert p.opacity(9) == 2.0
    assert p.opacity(10) == 0.5 and p.opacity(15) == 0.5 and p.opacity(16) == 2.0
    assert p.opacity(31) == 0.5 and p.opacity(45) == 0.5 and p.opacity(46) == 2.0
    assert p.opacity(10_004) == p.opacity(p.n_samples - 1)
    assert p.is_transient(12) and not p.is_transient(20)
    np.testing.assert_array_equal(p.opacity_array()[:11], [2.0] * 10 + [0.5])


def test_yaml_text_file_and_round_trip(tmp_path):
    text = """
    initial_speed: 1000
    segments:
      - hold: 2
      - {step: 1600, hold: 3}
    opacity: {limit: 1.5}
    """
    p = ReferenceProfile.from_yaml(text)
    assert p.speed(20) == 1600.0 and p.opacity(0) == 1.5 and p.opacity(20) == 1.5
    f = tmp_path / "prof.yaml"
    f.write_text(text)
    assert ReferenceProfile.from_yaml(f).n_samples == p.n_samples
    q = ReferenceProfile.from_dict(p.as_dict())
    np.testing.assert_array_equal(q.speed_array(), p.speed_array())
    np.testing.assert_array_equal(q.opacity_array(), p.opacity_array())


@pytest.mark.parametrize(
    ("spec", "match"),
    [
        ({"segments": [{"hold": 1}]}, "initial_speed"),
        ({"initial_speed": 1000}, "segments"),
        ({"initial_speed": 1000, "segments": []}, "at least one"),
        ({"initial_speed": 1000, "segments": [{"hold": -1}]}, r"segments\[0\].hold"),
        ({"initial_speed": 1000, "segments": [{"hold": 1}, {"step": "fast"}]}, r"segments\[1\]"),
        ({"initial_speed": 1000, "segments": [{"ramp": 1500}]}, "duration"),
        ({"initial_speed": 1000, "segments": [{"step": 1500, "ramp": 1600, "duration": 1}]},
         "either"),
        ({"initial_speed": 1000, "segments": [{"jump": 1500}]}, "unknown keys"),
        ({"initial_speed": 1000, "segments": [{"hold": 1}], "speed": 3}, "unknown keys"),
        ({"initial_speed": 1000, "segments": [{"hold": 1}], "opacity": {"lim": 1}}, "opacity"),
        ({"initial_speed": float("nan"), "segments": [{"hold": 1}]}, "finite"),
        ({"initial_speed": 1000, "sample_time": 0, "segments": [{"hold": 1}]}, "sample_time"),
        ({"initial_speed": 1000, "segments": [{"hold": 0.01}]}, "two samples"),
    ],
)
def test_validation_names_the_problem(spec, match):
    with pytest.raises(ProfileError, match=match):
        ReferenceProfile.from_dict(spec)


def test_bad_yaml_and_missing_file_are_profile_errors(tmp_path):
    with pytest.raises(ProfileError):
        ReferenceProfile.from_yaml("segments: [unclosed")
    with pytest.raises(ProfileError, match="cannot read"):
        ReferenceProfile.from_yaml(tmp_path / "none.yaml")
    assert not issubclass(ProfileError, ReferenceError)


def test_transient_mask_and_figure_11_profile():
    mask = transient_mask(np.array([1.0, 1.0, 2.0, 3.0, 3.0, 3.0, 3.0, 2.0]), 2)
    np.testing.assert_array_equal(mask, [0, 0, 1, 1, 1, 1, 0, 0])
    p = acceleration_profile()
    assert p.speed(0) == 1000.0 and p.speed(40) == 1600.0 and p.speed(100) == 2000.0
