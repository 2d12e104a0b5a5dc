"""One BLAS thread for code that solves many small dense systems (the NNOE fits)."""

from __future__ import annotations

from contextlib import AbstractContextManager, nullcontext


def one_blas_thread() -> AbstractContextManager[object]:
    """BLAS on one thread while NNOEs train (nothing changes without threadpoolctl).

    Their LM systems are small (p x p, p < 100), where a second thread costs far more
    than it brings (26 x 26 eigh: 0.1 ms on one thread, 5 ms on two busy cores, measured).
    """
    try:
        from threadpoolctl import threadpool_limits  # type: ignore[import-untyped,import-not-found,unused-ignore]
    except ImportError:
        return nullcontext()
    limits: AbstractContextManager[object] = threadpool_limits(1, user_api="blas")
    return limits
