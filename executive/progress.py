"""Phase progress of long CLI work on stderr (rich): a spinner on the running
phase and one line per finished phase.  Off under ``--quiet`` and whenever
stderr is not a terminal, so pipes, logs and tests see nothing."""

from __future__ import annotations

import sys
from typing import TextIO

__all__ = ["Progress"]


class Progress:
    """``with Progress(enabled) as p: p.phase("graph: gvg"); ...; p.done("graph: gvg", 3.2)``."""

    def __init__(self, quiet: bool = False, stream: TextIO | None = None) -> None:
        stream = sys.stderr if stream is None else stream
        self.enabled = not quiet and stream.isatty()
        self._stream = stream
        self._console = None
        self._status = None

    def __enter__(self) -> Progress:
        if self.enabled:
            from rich.console import Console  # only when shown: rich costs ~0.1 s to import

            self._console = Console(file=self._stream)
            self._status = self._console.status("starting…")
            self._status.start()
        return self

    def __exit__(self, *exc: object) -> None:
        if self._status is not None:
            self._status.stop()

    def phase(self, text: str) -> None:
        """A phase starts: show it on the spinner."""
        if self._status is not None:
            self._status.update(f"{text}…")

    def done(self, text: str, seconds: float) -> None:
        """A phase ended after ``seconds``: print its line."""
        if self._console is not None:
            self._console.print(f"[green]✓[/green] {text} [dim]{seconds:.2f} s[/dim]", highlight=False)
