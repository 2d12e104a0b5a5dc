import numpy as np
import pytest

from diesel_ros.control.errors import ControlConfigError
from diesel_ros.control.network import ControllerNetwork, NetworkConfig


def test_71_weights_for_10_hidden_units():
    assert ControllerNetwork().n_weights == 71


def test_gradient_matches_finite_differences():
    net = ControllerNetwork(NetworkConfig(hidden=7, seed=3))
    x = np.array([1600.0, 1250.0, 1230.0, 1.0, 4.0])
    u, g = net.output_and_gradient(x)
    assert u == pytest.approx(net.output(x))
    w0 = net.w.copy()
    fd = np.empty_like(w0)
    for i in range(len(w0)):
        for sign in (1, -1):
            net.w[:] = w0
            net.w[i] += sign * 1e-6
            fd[i] = (fd[i] if sign == -1 else 0.0) + sign * net.output(x)
        fd[i] /= 2e-6
    net.w[:] = w0
    np.testing.assert_allclose(g, fd, rtol=1e-6, atol=1e-8)


def test_initial_law_is_a_sensible_command():
    cfg = NetworkConfig(init_command=0.3, init_gain=0.5, init_feedforward=0.0)
    net = ControllerNetwork(cfg)
    at_ref = net.output([1500.0, 1500.0, 1500.0, 1.0, 0.0])
    below = net.output([1500.0, 1250.0, 1250.0, 1.0, 0.0])  # 0.5 normalised below
    assert at_ref == pytest.approx(0.3, abs=0.05)
    assert below - at_ref == pytest.approx(0.25, abs=0.06)


def test_seeded_init_is_repeatable_and_weights_are_checked():
    a, b = ControllerNetwork(NetworkConfig(seed=5)), ControllerNetwork(NetworkConfig(seed=5))
    np.testing.assert_array_equal(a.w, b.w)
    with pytest.raises(ControlConfigError):
        a.set_weights(np.ones(3))
    with pytest.raises(ControlConfigError):
        a.set_weights(np.full(71, np.nan))
    with pytest.raises(ControlConfigError):
        NetworkConfig(hidden=0)


def test_extended_inputs_have_their_own_weights_and_gradient():
    net = ControllerNetwork(NetworkConfig(inputs="extended", seed=2))
    assert net.n_inputs == 8 and net.n_weights == 101
    assert ControllerNetwork.weight_count(10, 8) == 101
    x = np.array([1600.0, 1250.0, 1230.0, 1.0, 4.0, 0.2, 190.0, 0.45])
    u, g = net.output_and_gradient(x)
    assert u == pytest.approx(net.output(x))
    w0 = net.w.copy()
    fd = np.empty_like(w0)
    for i in range(len(w0)):
        net.w[:] = w0
        net.w[i] += 1e-6
        up = net.output(x)
        net.w[i] -= 2e-6
        fd[i] = (up - net.output(x)) / 2e-6
    net.w[:] = w0
    np.testing.assert_allclose(g, fd, rtol=1e-6, atol=1e-8)
    # the air path does move the command (the inputs are used, not padded)
    assert net.output(x) != net.output(np.r_[x[:5], 0.4, 250.0, 0.1])
    with pytest.raises(ControlConfigError, match="inputs"):
        NetworkConfig(inputs="all")
