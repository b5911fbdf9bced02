"""Shared CLI plumbing: turn planner errors into one stderr line and exit 2."""

from __future__ import annotations

import functools
import sys
from typing import Callable, NoReturn, TypeVar

import typer

from planner.errors import PlannerError

__all__ = ["fail", "handles_errors"]

F = TypeVar("F", bound=Callable[..., object])


def fail(message: str, code: int = 2) -> NoReturn:
    """Print ``message`` on stderr and exit with ``code`` (2: bad input)."""
    typer.echo(f"error: {message}", err=True)
    raise typer.Exit(code)


def handles_errors(func: F) -> F:
    """Decorate a command so that PlannerError becomes a clean exit 2, no traceback."""

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        try:
            return func(*args, **kwargs)
        except PlannerError as exc:
            fail(str(exc))
        except BrokenPipeError:  # `| head` closed stdout: not an error
            sys.stderr.close()
            raise typer.Exit(0)

    return wrapper  # type: ignore[return-value]
