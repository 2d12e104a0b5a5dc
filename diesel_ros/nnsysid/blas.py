"""One BLAS thread for the small dense systems of the NNOE fits, decided by the library.

An NNOE fit solves thousands of p x p systems (p < 100; 26 for NNSYSID's test case). At
that size OpenBLAS's second thread costs far more than it brings, and on busy cores far
more still (a 26 x 26 eigh: 0.1 ms on one thread, 5 ms on two busy cores, measured). So
the engine's entry points (``NNOE.fit``, :func:`~.marquardt.marquardt`, the FPE's
effective parameters, both structure selections) run under :func:`one_blas_thread`,
whoever calls them: a user of the plain Python API gets the speed the command line gets.
The caller's own limits come back when the outermost of these calls returns.

Nested calls (a selection fits NNOEs, each runs LM) cost nothing: only the outermost
one changes the limits, and it is the only one that restores them.
"""

from __future__ import annotations

import functools
import sys
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any, ParamSpec, TypeVar

from threadpoolctl import ThreadpoolController

__all__ = ["on_one_blas_thread", "one_blas_thread"]

P = ParamSpec("P")
R = TypeVar("R")

_lock = threading.Lock()
_depth = 0
_limiter: Any = None
# threadpoolctl scans the loaded libraries when a controller is made (about 2 ms); the
# scan is kept while no module was imported since (a new BLAS arrives with a module).
_controller: tuple[int, Any] | None = None


def _blas() -> Any:
    global _controller
    if _controller is None or _controller[0] != len(sys.modules):
        _controller = (len(sys.modules), ThreadpoolController())
    return _controller[1]


@contextmanager
def one_blas_thread() -> Iterator[None]:
    """BLAS limited to one thread inside the block; the previous limits restored after.

    Re-entrant and safe across Python threads: the limit is process-wide, so it is set
    when the first block opens and lifted when the last one closes.
    """
    global _depth, _limiter
    with _lock:
        if _depth == 0:
            _limiter = _blas().limit(limits=1, user_api="blas")
        _depth += 1
    try:
        yield
    finally:
        with _lock:
            _depth -= 1
            if _depth == 0:
                _limiter.restore_original_limits()
                _limiter = None


def on_one_blas_thread(fn: Callable[P, R]) -> Callable[P, R]:
    """Decorator: ``fn`` runs inside :func:`one_blas_thread`."""

    @functools.wraps(fn)
    def wrapper(*args: P.args, **kwargs: P.kwargs) -> R:
        with one_blas_thread():
            return fn(*args, **kwargs)

    return wrapper
