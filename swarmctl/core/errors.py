"""The one root of swarmctl's errors: its message as lines and the command line's exit code; the CLI
handles this one type (docs/architecture.md#errors)."""

from __future__ import annotations

from collections.abc import Sequence


class SwarmctlError(Exception):
    """An error of swarmctl: ``lines`` (one per problem) and the exit ``code`` of the command line."""

    #: The command line's exit code: 2 bad input, 1 results that are not what swarmctl wrote.
    code: int = 2

    def __init__(self, lines: str | Sequence[str] = ()):
        self._lines = [lines] if isinstance(lines, str) else list(lines)
        super().__init__("\n".join(self._lines))

    @property
    def lines(self) -> list[str]:
        """One line per problem; a subclass whose other base builds the message (YAML's) gives its text's lines."""
        lines = getattr(self, "_lines", None)
        return lines if lines is not None else str(self).splitlines()


class BadInput(SwarmctlError, ValueError):
    """Bad input to a public function (a figure name, a benchmark, a dataset, a scheduler, a view): also
    the ``ValueError`` its Python callers catch."""
