"""Process-wide settings: torch and BLAS threads, torch.optim without torch._dynamo, the worker
threads of `thread_map`, the C heap's reuse of freed memory, and the progress bars every long
step shows."""

from __future__ import annotations

import contextlib
import functools
import os
import threading

_progress = {"enabled": True}


def workers() -> int:
    """Threads a job may use: $GIPGRAPH_THREADS, else the machine's cores, at most 4 (set
    GIPGRAPH_THREADS=1 to run jobs side by side)."""
    env = os.environ.get("GIPGRAPH_THREADS", "")
    return int(env) if env.isdigit() and int(env) > 0 else max(1, min(4, os.cpu_count() or 1))


def configure_torch(threads: int | None = None) -> None:
    """Set torch's intra-op threads (default: `workers()`), and let torch.optim's optimizers
    skip importing torch._dynamo (`_optimizers_uncompiled`).

    Small per-frame tensor work gains nothing from more threads and loses to their overhead.
    """
    import torch

    torch.set_num_threads(threads or workers())
    _optimizers_uncompiled()


@contextlib.contextmanager
def torch_threads(n: int):
    """A context with torch's intra-op threads set to n, and what they were put back after.
    The setting is the calling thread's once it has run torch (OpenMP's), and also the one that
    threads new to torch start from (the process's): threads side by side each set their own."""
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(before)


def _optimizers_uncompiled() -> None:
    """torch.optim.Optimizer's methods are wrapped so that their first call imports torch._dynamo
    (1.2 s here, a quarter of `gipgraph solve` of 2 people x 30 s: the pose fit's L-BFGS makes
    the first call) only to mark them as never compiled. Nothing here is compiled, so mark them
    as their own uncompiled versions, which is what that wrapper caches (torch._compile's
    `__dynamo_disable`). Only for this project's own processes (the CLI, batch workers): a
    process that compiles its own optimizer steps should not call it. Where a torch version
    wraps them otherwise, nothing changes."""
    import torch

    for name in ("add_param_group", "zero_grad", "state_dict", "load_state_dict"):
        raw = getattr(getattr(torch.optim.Optimizer, name, None), "__wrapped__", None)
        if raw is not None and not hasattr(raw, "__dynamo_disable"):
            setattr(raw, "__dynamo_disable", raw)


_pools: dict[int, object] = {}
os.register_at_fork(after_in_child=_pools.clear)  # a forked child has none of the pools' threads
_in_worker = threading.local()


def thread_map(fn, items) -> list:
    """[fn(x) for x in items], run on `workers()` threads, in order. For independent chunks of
    numpy work, which lets go of Python's lock inside its loops (chunks of a few MB: small
    ones lose more to the threads than they gain). A plain loop on one worker, for one item,
    and inside a worker (a nested call would wait on the threads it occupies)."""
    items = list(items)
    n = min(workers(), len(items))
    if n <= 1 or getattr(_in_worker, "yes", False):
        return [fn(x) for x in items]
    from concurrent.futures import ThreadPoolExecutor

    pool = _pools.get(n)
    if pool is None:
        pool = _pools[n] = ThreadPoolExecutor(n, thread_name_prefix="gipgraph", initializer=_mark_worker)
    return list(pool.map(fn, items))


def _mark_worker() -> None:
    _in_worker.yes = True


def one_blas_thread():
    """A context in which numpy's and scipy's BLAS and LAPACK run on one thread. The batch LM's
    linear algebra is many small dense blocks (a batched solve of each keyframe's sensor
    points, a banded Cholesky of the roots), which OpenBLAS's threads slow down on the 2-core
    VMs this project runs on: 8 people x 30 s (`simulate --scene 8 --duration 30 --seed 0`,
    oracle) optimised in 2.1-2.5 s with both cores' threads, 1.2-1.5 s with one."""
    return _blas_controller().limit(limits=1, user_api="blas")


@functools.cache
def _blas_controller():
    """threadpoolctl's view of the loaded BLAS libraries, found once: `threadpool_limits` scans
    the process's libraries on every call (2.7 ms here, about a fifth of a live hop's pose fit).
    numpy's and scipy's (each wheel bundles its own OpenBLAS) are loaded before it looks."""
    import importlib

    from threadpoolctl import ThreadpoolController

    for module in ("numpy", "scipy.linalg"):
        importlib.import_module(module)

    return ThreadpoolController()


# glibc's mallopt parameters
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD, _M_ARENA_MAX = -1, -3, -8


def configure_memory(mmap_mb: int = 32, trim_mb: int = 256) -> bool:
    """Let glibc keep freed memory for reuse: blocks up to mmap_mb come from its heap (not a
    fresh mapping each), and up to trim_mb of free heap stay mapped. The first touch of fresh
    memory costs ~5 ms per MB on the 2-core VMs this project runs on, and a solve over millions
    of range rows allocates and frees the same few MB thousands of times (`solve --prior oracle`
    of `simulate --scene 8 --duration 120 --seed 0`: 101 -> 53 s, the same result). One heap
    for all threads (`thread_map`'s workers each kept a heap of their own: 4 people x 30 s
    peaked 31 MB higher). False where the C library is not glibc (nothing changes)."""
    import ctypes
    import ctypes.util

    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return False
    return bool(mallopt(_M_MMAP_THRESHOLD, mmap_mb << 20) and mallopt(_M_TRIM_THRESHOLD, trim_mb << 20)
                and mallopt(_M_ARENA_MAX, 1))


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
