"""The default reference profile is config/profiles/fig11.yaml, with the paper's values."""

from __future__ import annotations

import numpy as np

from diesel_ros.share import default_profile
from diesel_ros.signals.reference import ReferenceProfile, acceleration_profile

#: Figure 11 of the paper, as the in-code default held it before it moved to the YAML file.
FIG11 = {"initial_speed": 1000.0,
         "segments": [{"hold": 4.0}, {"step": 1600.0, "hold": 6.0},
                      {"step": 2000.0, "hold": 6.0}]}


def _same(a: ReferenceProfile, b: ReferenceProfile) -> None:
    assert a.as_dict() == b.as_dict()
    assert np.array_equal(a.speed_array(), b.speed_array())
    assert np.array_equal(a.opacity_array(), b.opacity_array())
    assert [a.is_transient(k) for k in range(a.n_samples)] == \
        [b.is_transient(k) for k in range(b.n_samples)]


def test_the_default_is_the_shipped_fig11_file() -> None:
    assert default_profile().name == "fig11.yaml" and default_profile().is_file()
    _same(acceleration_profile(), ReferenceProfile.from_yaml(default_profile()))


def test_values_identical_to_the_former_in_code_copy() -> None:
    for ts, limit in ((0.1, 1.0), (0.05, 2.5)):
        expected = ReferenceProfile.from_dict(
            {**FIG11, "sample_time": ts, "opacity": {"limit": limit}})
        _same(acceleration_profile(sample_time=ts, opacity_limit=limit), expected)
    assert acceleration_profile().n_samples == 161
