"""Which errors are the user's (bad input, option or config: exit 2, one line) and which are
ours (exit 1), for the CLI and the batch runner alike.

The library raises `SessionError` for a recording that reads fine but cannot serve the job
asked of it (a person with no ranges, no truth where truth is needed, a rate the live network
does not run at): it names the field, not the file, which the library may never have seen.
Whoever opened the file (the CLI, the batch runner) adds its name with `naming(path)`.
"""

from __future__ import annotations

from contextlib import contextmanager
from pathlib import Path
from typing import Iterator


class SessionError(ValueError):
    """A session that cannot be used for this job: `field` (e.g. "/people/p2/truth") and why."""

    def __init__(self, field: str, problem: str) -> None:
        super().__init__(f"{field}: {problem}")
        self.field, self.problem = field, problem


@contextmanager
def naming(path: str | Path) -> Iterator[None]:
    """Inside, a SessionError becomes the FileFormatError of `path` ("file: field: problem")."""
    from gipgraph.io.errors import FileFormatError

    try:
        yield
    except SessionError as exc:
        raise FileFormatError(path, exc.field, exc.problem) from None


def input_errors() -> tuple[type[BaseException], ...]:
    """The error types that mean bad input; each message names the file, key or option."""
    from gipgraph.config import ConfigError
    from gipgraph.io.errors import FileFormatError
    from gipgraph.motion.amass import MotionFileError
    from gipgraph.net.checkpoint import WeightsError
    from gipgraph.synth.faults import FaultSpecError
    from gipgraph.viz.view import ViewerMissing

    return (FileFormatError, SessionError, ConfigError, MotionFileError, WeightsError, FaultSpecError, ViewerMissing,
            FileNotFoundError)


def one_line(exc: BaseException) -> str:
    """An error as one line: bad input as its message, anything else marked as internal."""
    text = " ".join(str(exc).split())
    if isinstance(exc, input_errors()):
        return text
    return f"internal error: {type(exc).__name__}: {text}"
