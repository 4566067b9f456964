"""Process-wide settings: torch threads, and the progress bars every long step shows."""

from __future__ import annotations

import os

_progress = {"enabled": True}


def configure_torch(threads: int | None = None) -> None:
    """Set torch's intra-op threads (default: $GIPGRAPH_THREADS, else the machine's cores, at
    most 4; set GIPGRAPH_THREADS=1 to run jobs side by side).

    Small per-frame tensor work gains nothing from more threads and loses to their overhead.
    """
    import torch

    env = os.environ.get("GIPGRAPH_THREADS", "")
    torch.set_num_threads(threads or (int(env) if env.isdigit() and int(env) > 0 else max(1, min(4, os.cpu_count() or 1))))


def set_progress(enabled: bool) -> None:
    """Show (True, the default) or hide (`-q`) progress bars."""
    _progress["enabled"] = enabled


def progress(iterable=None, **kwargs):
    """A tqdm bar on stderr that appears only after 2 s (short steps print nothing), only on a
    terminal, and never under `-q`; it goes away when done."""
    from tqdm import tqdm

    kwargs.setdefault("delay", 2.0)
    kwargs.setdefault("leave", False)
    return tqdm(iterable, disable=None if _progress["enabled"] else True, **kwargs)
