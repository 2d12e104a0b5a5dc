"""Packages whose public names are imported on first use (PEP 562), not with the package.

A node process imports one corner of a package (the recorder the bag writer, the engine
the limp-home governor) but ``import diesel_ros.bag.writer`` runs ``diesel_ros/bag/
__init__.py`` first, and an ``__init__`` that imports every submodule hands each node the
whole package: rosbags' readers in the recorder, numba and the controller's kernels in
the engine. On two shared cores that is the loop's start-up. A package that calls
:func:`make_lazy` keeps its ``from package import Name`` API, type checkers see its names
through ``if TYPE_CHECKING:`` imports, and each submodule is imported when one of its
names is first read.
"""

from __future__ import annotations

import importlib
import sys
import types
from collections.abc import Mapping

__all__ = ["LazyPackage", "make_lazy"]


class LazyPackage(types.ModuleType):
    """A package module that imports the submodule defining a name when it is first read.

    An exported name that is also a submodule's (``diesel_ros.bag.recover``, the function
    in the module of that name) stays the exported object when the import system binds the
    submodule to the package, as the eager ``from .recover import recover`` had it.
    """

    def _sources(self) -> dict[str, str]:
        sources: dict[str, str] = self.__dict__.get("_lazy_sources", {})
        return sources

    def __getattr__(self, name: str) -> object:
        module = self._sources().get(name)
        if module is None:
            raise AttributeError(f"module {self.__name__!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(f"{self.__name__}.{module}"), name)
        types.ModuleType.__setattr__(self, name, value)  # read once, then a plain attribute
        return value

    def __setattr__(self, name: str, value: object) -> None:
        if isinstance(value, types.ModuleType) and self._sources().get(name) == name:
            value = getattr(value, name)
        super().__setattr__(name, value)

    def __dir__(self) -> list[str]:
        return sorted(set(self.__dict__) | set(self._sources()))


def make_lazy(package: str, sources: Mapping[str, str]) -> None:
    """Make ``package`` (its ``__name__``) import ``name`` from ``sources[name]`` on first use.

    ``sources`` maps every public name to the submodule (relative, no dot) defining it.
    """
    module = sys.modules[package]
    module.__dict__["_lazy_sources"] = dict(sources)
    module.__class__ = LazyPackage
