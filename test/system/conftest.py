"""Markers of the system tests: ``-m multihost`` selects the loop across simulated hosts."""

from __future__ import annotations

import pytest


def pytest_configure(config: pytest.Config) -> None:
    """Register the ``multihost`` marker (network namespaces, root; about 20 s a test)."""
    config.addinivalue_line(
        "markers", "multihost: the loop across two network namespaces (needs root)")
