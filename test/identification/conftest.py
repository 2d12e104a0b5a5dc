"""Fixtures of the identification tests (no engine, no ROS)."""

from __future__ import annotations

import numpy as np
import pytest
from ident_synthetic import aprbs_like, known_nnoe

from diesel_ros.identification import NNOE


@pytest.fixture
def first_order_data() -> tuple[np.ndarray, np.ndarray, NNOE, float]:
    """u, noisy y of a known na=1 network, the network and the noise std."""
    net = known_nnoe()
    u = aprbs_like(800, seed=1)
    y_clean = net.simulate(u, [0.0])
    noise = 0.02
    y = y_clean + noise * np.random.default_rng(2).normal(size=y_clean.size)
    return u, y, net, noise
