"""Run independent NNOE fits on several cores, deterministically.

Each job carries its own data, structure and seed, so its result does not depend on
which worker runs it or in what order jobs finish: running on one core or many gives the
same models. Workers are started with the ``spawn`` method (torch, which the control
package imports, is not fork-safe) and with the BLAS/OpenMP thread pools pinned to one
thread, so that two workers on two cores do not oversubscribe them. The thread limits
have to be in the environment before numpy loads in the child, hence the environment is
set around the moment the pool starts its processes.
"""

from __future__ import annotations

import multiprocessing
import os
import sys
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import Future, ProcessPoolExecutor, as_completed
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .nnoe import NNOE, clone

_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


@dataclass
class FitJob:
    """One NNOE fit: the data and an unfitted model to train; ``tag`` travels with it.

    The model is a template: :func:`run_fit` trains a :func:`~.nnoe.clone` of it, so the
    job's own model stays unfitted whether the fit runs here or in a worker.
    """

    u: np.ndarray
    y: np.ndarray
    model: NNOE
    max_iter: int = 100
    tag: Any = field(default=None)


@dataclass
class FitOutcome:
    """A fitted model (or the error message of a fit that failed) for one job."""

    tag: Any
    model: NNOE | None
    error: str | None = None


def run_fit(job: FitJob) -> FitOutcome:
    """Fit one job; failures come back as messages so one bad candidate stops nothing."""
    model = clone(job.model)
    try:
        model.fit(job.u, job.y, max_iter=job.max_iter)
    except (ValueError, FloatingPointError, np.linalg.LinAlgError) as exc:
        return FitOutcome(job.tag, None, f"{type(exc).__name__}: {exc}")
    return FitOutcome(job.tag, model)


def _worker_init() -> None:
    """Belt and braces: if torch is loaded in a worker, keep it to one thread too."""
    torch = sys.modules.get("torch")
    if torch is not None:
        torch.set_num_threads(1)


@contextmanager
def _single_threaded_children() -> Iterator[None]:
    saved = {name: os.environ.get(name) for name in _THREAD_VARS}
    os.environ.update({name: "1" for name in _THREAD_VARS})
    try:
        yield
    finally:
        for name, value in saved.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value


class FitPool:
    """A pool of worker processes for :class:`FitJob` batches (in-process when 1 worker).

    Use as a context manager; :meth:`map` may be called several times (the selection's
    two phases reuse the same workers).

    Args:
        n_workers: processes (1: fits run in this process, no pool is started).
    """

    def __init__(self, n_workers: int = 2) -> None:
        if n_workers < 1:
            raise ValueError(f"n_workers must be >= 1, got {n_workers}")
        self.n_workers = int(n_workers)
        self._executor: ProcessPoolExecutor | None = None

    def __enter__(self) -> FitPool:
        return self

    def __exit__(self, *exc: object) -> None:
        if self._executor is not None:
            self._executor.shutdown(wait=True, cancel_futures=True)
            self._executor = None

    def map(
        self, jobs: Sequence[FitJob], on_done: Callable[[FitOutcome], None] | None = None
    ) -> list[FitOutcome]:
        """Run ``jobs``; returns outcomes in job order; ``on_done`` sees each as it ends."""
        if self.n_workers == 1 or len(jobs) <= 1:
            outcomes = []
            for job in jobs:
                outcome = run_fit(job)
                if on_done is not None:
                    on_done(outcome)
                outcomes.append(outcome)
            return outcomes
        # Submit the longest jobs first so the last core is not left with a big one.
        order = sorted(range(len(jobs)), key=lambda i: -_cost(jobs[i]))
        with _single_threaded_children():
            if self._executor is None:
                self._executor = ProcessPoolExecutor(
                    max_workers=self.n_workers,
                    mp_context=multiprocessing.get_context("spawn"),
                    initializer=_worker_init,
                )
            futures: dict[Future[FitOutcome], int] = {
                self._executor.submit(run_fit, jobs[i]): i for i in order
            }
        results: list[FitOutcome | None] = [None] * len(jobs)
        for future in as_completed(futures):
            outcome = future.result()
            results[futures[future]] = outcome
            if on_done is not None:
                on_done(outcome)
        return [r for r in results if r is not None]


def _cost(job: FitJob) -> float:
    """Rough relative cost of a job: samples x (parameters) x restarts."""
    m = job.model
    return float(len(job.y)) * (int(m.hidden) * (m.n_regressors + 2)) * int(m.restarts)
