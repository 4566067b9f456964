"""Which errors are the user's (bad input, option or config: exit 2, one line) and which are
ours (exit 1), for the CLI and the batch runner alike."""

from __future__ import annotations


def input_errors() -> tuple[type[BaseException], ...]:
    """The error types that mean bad input; each message names the file, key or option."""
    from gipgraph.config import ConfigError
    from gipgraph.io.errors import FileFormatError
    from gipgraph.motion.amass import MotionFileError
    from gipgraph.net.checkpoint import WeightsError
    from gipgraph.synth.faults import FaultSpecError
    from gipgraph.viz.view import ViewerMissing

    return FileFormatError, ConfigError, MotionFileError, WeightsError, FaultSpecError, ViewerMissing, FileNotFoundError


def one_line(exc: BaseException) -> str:
    """An error as one line: bad input as its message, anything else marked as internal."""
    text = " ".join(str(exc).split())
    if isinstance(exc, input_errors()):
        return text
    return f"internal error: {type(exc).__name__}: {text}"
