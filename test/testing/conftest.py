"""Load the diesel_ros pytest plugin for these tests, once.

Once diesel_ros is installed with its ``pytest11`` entry point the plugin is already
registered; in a checkout without it (``make pytest`` does not reinstall) it is registered
here. ``pytest_plugins`` would not do: pytest refuses it outside the top-level conftest.
"""

from __future__ import annotations

import pytest

import diesel_ros.testing as plugin


def pytest_configure(config: pytest.Config) -> None:
    if not config.pluginmanager.is_registered(plugin):
        config.pluginmanager.register(plugin, "diesel_ros.testing")
