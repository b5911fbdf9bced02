"""Make the repository root importable, so tests can ``from tests.common import ...``; and the
``cores`` fixture, which runs a CPU-bound check over many seeded inputs on every core."""

from __future__ import annotations

import concurrent.futures
import multiprocessing
import os
import sys
import warnings
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator

import pytest

_ROOT = str(Path(__file__).resolve().parent.parent)
if _ROOT not in sys.path:
    sys.path.insert(0, _ROOT)


def _strict_warnings() -> None:
    """In each worker: a warning is an error, as pytest's ``filterwarnings = error`` makes it here."""
    warnings.simplefilter("error")


@pytest.fixture(scope="session")
def cores() -> Iterator[Callable[[Callable[[Any], Any], Iterable[Any]], list[Any]]]:
    """``cores(fn, items)``: ``[fn(x) for x in items]``, in order, computed on one worker process per
    core (``fn`` a module-level function, ``items`` picklable).

    For the planner's pure, CPU-bound property checks over hundreds of seeded fields: nothing else
    runs while such a test does, so on the 2 cores of CI it takes half the time.  The pool starts
    on first use (``spawn``: a clean interpreter, no threads or sessions inherited from the tests
    run before) and is shut down, its workers joined, when the session ends.  One core: in-process.
    """
    n = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    if n < 2:
        yield lambda fn, items: [fn(x) for x in items]
        return
    with concurrent.futures.ProcessPoolExecutor(n, mp_context=multiprocessing.get_context("spawn"),
                                                initializer=_strict_warnings) as pool:
        yield lambda fn, items: list(pool.map(fn, items))
