"""Process-wide settings for torch, applied once by the CLI and the tests."""

from __future__ import annotations

import os


def configure_torch(threads: int | None = None) -> None:
    """Set torch's intra-op threads (default: $GIPGRAPH_THREADS, else the machine's cores, at
    most 4; set GIPGRAPH_THREADS=1 to run jobs side by side).

    Small per-frame tensor work gains nothing from more threads and loses to their overhead.
    """
    import torch

    env = os.environ.get("GIPGRAPH_THREADS", "")
    torch.set_num_threads(threads or (int(env) if env.isdigit() and int(env) > 0 else max(1, min(4, os.cpu_count() or 1))))
