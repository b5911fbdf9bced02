"""Phase progress of long CLI work on stderr (rich): a spinner on the running
phase and one line per finished phase.  Off under ``--quiet`` and whenever
stderr is not a terminal, so pipes, logs and tests see nothing."""

from __future__ import annotations

import sys
from typing import TextIO

__all__ = ["Progress", "PHASE_PREFIX", "phase_line", "PhaseTail"]

PHASE_PREFIX = "[supervisor] phase: "
"""Start of the lines a supervisor writes to stderr as each set-up phase ends (``phase_line``):
``start`` reads them from the supervisor's log and shows them (``PhaseTail``)."""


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


def phase_line(text: str, seconds: float) -> str:
    """The stderr line of a finished phase: ``PHASE_PREFIX`` + text + seconds."""
    return f"{PHASE_PREFIX}{text} {seconds:.2f} s"


class PhaseTail:
    """Follows a child's log file and shows each finished phase line (``phase_line``) on ``progress``."""

    def __init__(self, path: str, progress: Progress) -> None:
        self.path = path
        self.progress = progress
        self._pos = 0

    def poll(self) -> int:
        """Show the phase lines written since the last call (whole lines only); returns how many."""
        try:
            with open(self.path, "rb") as f:
                f.seek(self._pos)
                data = f.read()
        except OSError:
            return 0
        end = data.rfind(b"\n") + 1
        self._pos += end
        shown = 0
        for line in data[:end].decode("utf-8", "replace").splitlines():
            if not line.startswith(PHASE_PREFIX):
                continue
            text, secs, unit = (line[len(PHASE_PREFIX):].rsplit(" ", 2) + ["", ""])[:3]
            try:
                seconds = float(secs)
            except ValueError:
                continue
            if unit == "s":
                self.progress.done(text, seconds)
                shown += 1
        return shown
