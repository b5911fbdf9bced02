"""SIGINT/SIGTERM as a stop event: the one place a mission process turns a signal into a clean stop.

Every long-running process (supervisor, agent, router, recorder, view, ``start``) runs until an
event is set; the signal handler only sets it, so the process leaves through its ``with`` scopes
and its files and sessions close normally. Handlers can only be installed from the main thread;
when a test drives a ``main()`` from another thread, the event is returned untouched and the test
sets it itself.
"""
from __future__ import annotations

import contextlib
import faulthandler
import signal
import sys
import threading
import time
from collections.abc import Iterator
from typing import Any

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)

Handlers = dict[int, Any]
"""The handlers a call replaced, by signal number, for :func:`restore_signals`."""


def set_on_signals(*events: threading.Event) -> Handlers:
    """Set each of ``events`` on SIGINT or SIGTERM; return the replaced handlers ({} off the main thread)."""
    if threading.current_thread() is not threading.main_thread():
        return {}

    def on_signal(signum: int, frame: Any) -> None:  # noqa: ARG001
        for event in events:
            event.set()

    return {s: signal.signal(s, on_signal) for s in STOP_SIGNALS}


def restore_signals(old: Handlers) -> None:
    """Put back the handlers :func:`set_on_signals` replaced."""
    for signum, handler in old.items():
        signal.signal(signum, handler)


def stop_on_signals(stop: threading.Event | None = None) -> threading.Event:
    """Return ``stop`` (a new event if None), set by SIGINT or SIGTERM for the rest of the process."""
    stop = stop if stop is not None else threading.Event()
    set_on_signals(stop)
    return stop


STALL_SECONDS = 10.0
"""How long a stopping process may take before :func:`stall_report` dumps its threads' stacks."""


@contextlib.contextmanager
def stall_report(what: str, seconds: float = STALL_SECONDS) -> Iterator[None]:
    """Dump every thread's stack to stderr if the body (``what``: a process's shutdown) is still
    running after ``seconds``, and say how long it took.

    A process that was asked to stop has to stop; when one does not, its log says where it
    waits.  ``faulthandler``'s watchdog is a C thread, so it fires even while the thread that
    waits holds the interpreter lock.  Without a real stderr file descriptor (a test that
    captured it) the body runs unwatched."""
    start = time.monotonic()
    try:
        faulthandler.dump_traceback_later(seconds, repeat=False, file=sys.stderr, exit=False)
        watched = True
    except (AttributeError, ValueError, OSError):  # io.UnsupportedOperation is an OSError
        watched = False
    try:
        yield
    finally:
        if watched:
            faulthandler.cancel_dump_traceback_later()
        took = time.monotonic() - start
        if took > seconds:
            print(f"{what} took {took:.1f} s (the threads' stacks at {seconds:g} s are above)"
                  if watched else f"{what} took {took:.1f} s", file=sys.stderr, flush=True)


__all__: list[str] = ["STOP_SIGNALS", "Handlers", "set_on_signals", "restore_signals", "stop_on_signals",
                      "STALL_SECONDS", "stall_report"]
