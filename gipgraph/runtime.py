"""Process-wide settings for torch, applied once by the CLI and the tests."""

from __future__ import annotations

import os


def configure_torch(threads: int | None = None) -> None:
    """Set torch's intra-op threads (default: the machine's cores, at most 4).

    Small per-frame tensor work gains nothing from more threads and loses to their overhead.
    """
    import torch

    torch.set_num_threads(threads or max(1, min(4, os.cpu_count() or 1)))
