"""Batch solving: every session file of a folder, in worker processes or on a Ray cluster.

One task per session, each worker running torch on one thread. An output that exists is
skipped unless `force`; a session that fails is reported with its one-line error and the others
go on. Worker processes read and write the files themselves; Ray tasks get the session's bytes
and return the result's (no shared filesystem needed), which the caller writes atomically.
Results do not depend on the engine: both run `pipeline.solve_session` on one torch thread.
"""

from __future__ import annotations

import logging
import os
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

SOLVED, SKIPPED, FAILED = "solved", "skipped", "failed"
log = logging.getLogger(__name__)


@dataclass(frozen=True)
class SolveOptions:
    """What `gipgraph solve` is asked to do with each session (see pipeline.solve_session)."""

    people: int | None = None
    prior: str = "network"
    method: str = "graph"
    config: str | None = None  # solver TOML path (None: the defaults)
    overrides: tuple[str, ...] = ()  # --set section.key=value
    seed: int = 0
    covariance: bool = True
    weights: str | None = None


@dataclass
class BatchItem:
    """What happened to one session of a batch."""

    name: str
    status: str  # SOLVED | SKIPPED | FAILED
    seconds: float | None = None
    people: int | None = None
    frames: int | None = None
    error: str = ""
    timings: dict = field(default_factory=dict)


def session_files(folder: str | Path) -> list[Path]:
    """The `*.h5` files of a folder, sorted by name; FileNotFoundError if there are none."""
    files = sorted(p for p in Path(folder).glob("*.h5") if p.is_file())
    if not files:
        raise FileNotFoundError(f"{folder}: no *.h5 session files")
    return files


def solve_one(session_path: str | Path, out_path: str | Path, opts: SolveOptions, name: str | None = None) -> BatchItem:
    """Solve one session file into `out_path` on one torch thread; any error becomes a FAILED
    item carrying its one-line message (the batch goes on)."""
    from gipgraph.errors import naming
    from gipgraph.graph.config import load_solver_config
    from gipgraph.io.result import write_result
    from gipgraph.pipeline import solve_session
    from gipgraph.runtime import configure_memory, configure_torch, set_progress

    configure_memory()
    configure_torch(1)
    set_progress(False)
    name = name or Path(session_path).name
    t0 = time.perf_counter()
    try:
        cfg = load_solver_config(opts.config, opts.overrides)
        with naming(session_path):
            result = solve_session(str(session_path), opts.people, opts.prior, opts.method, cfg, seed=opts.seed,
                                   covariance=opts.covariance, weights=opts.weights)
        write_result(result, out_path)
    except Exception as exc:  # noqa: BLE001 - reported per session; the batch finishes the rest
        from gipgraph.errors import one_line

        return BatchItem(name, FAILED, time.perf_counter() - t0, error=one_line(exc))
    return BatchItem(name, SOLVED, time.perf_counter() - t0, len(result.people), len(result.people[0].t),
                     timings=result.timings)


def solve_bytes(name: str, data: bytes, opts: SolveOptions) -> tuple[BatchItem, bytes | None]:
    """`solve_one` on a session given as bytes (a Ray task): (item, the result file's bytes)."""
    with tempfile.TemporaryDirectory() as tmp:
        src, out = Path(tmp) / name, Path(tmp) / f"result_{name}"
        src.write_bytes(data)
        item = solve_one(src, out, opts, name)
        item.error = item.error.replace(str(src), name)
        return item, (out.read_bytes() if item.status == SOLVED else None)


# Set for the workers before they import numpy: OpenBLAS otherwise starts a spinning thread per
# core in every worker, and 2 workers on 2 cores ran 4 sessions slower than 1 worker (29 s vs 18).
ONE_THREAD_ENV = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "GIPGRAPH_THREADS": "1"}


def _on_processes(todo: list[tuple[Path, Path]], opts: SolveOptions, jobs: int):
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor, as_completed
    from unittest import mock

    # the workers inherit os.environ as it is while they start; patch.dict restores it after
    with mock.patch.dict(os.environ, ONE_THREAD_ENV), \
            ProcessPoolExecutor(max_workers=jobs, mp_context=mp.get_context("spawn")) as pool:
        futures = [pool.submit(solve_one, src, out, opts) for src, out in todo]
        for fut in as_completed(futures):
            yield fut.result()


def _on_ray(todo: list[tuple[Path, Path]], opts: SolveOptions, address: str):
    """Ray tasks (one CPU each) on the cluster at `address` ("local": start one here, or use
    the one this process already joined)."""
    try:
        import ray
    except ImportError:
        raise FileNotFoundError("--ray: the ray package is not installed (pip install 'gipgraph[ray]')") from None
    from gipgraph.io.atomic import atomic_path

    if not ray.is_initialized():
        ray.init(address=None if address == "local" else address, log_to_driver=False)
    task = ray.remote(num_cpus=1, runtime_env={"env_vars": ONE_THREAD_ENV})(solve_bytes)
    pending = {task.remote(src.name, src.read_bytes(), opts): out for src, out in todo}
    while pending:
        done, _ = ray.wait(list(pending), num_returns=1)
        out = pending.pop(done[0])
        item, data = ray.get(done[0])
        if data is not None:
            with atomic_path(out) as tmp:
                Path(tmp).write_bytes(data)
        yield item


def solve_folder(folder: str | Path, out_dir: str | Path, opts: SolveOptions = SolveOptions(), jobs: int = 1,
                 ray: str | None = None, force: bool = False) -> list[BatchItem]:
    """Solve every session of `folder` into `out_dir/<name>.h5`: `jobs` worker processes, or
    Ray tasks when `ray` is an address ("local" for a cluster on this machine). Items come back
    in file-name order."""
    from gipgraph.runtime import progress

    from gipgraph.io.errors import FileFormatError

    files = session_files(folder)
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise FileFormatError(out, "-o", "exists and is not a folder (solving a folder writes one result per session)")
    out.mkdir(parents=True, exist_ok=True)
    items = {f.name: BatchItem(f.name, SKIPPED) for f in files if (out / f.name).exists() and not force}
    todo = [(f, out / f.name) for f in files if f.name not in items]
    if todo:
        engine = _on_ray(todo, opts, ray) if ray else _on_processes(todo, opts, max(1, jobs))
        for item in progress(engine, total=len(todo), desc="sessions", unit="session", delay=0.0):
            items[item.name] = item
            log.info("%s: %s in %.1f s %s", item.name, item.status, item.seconds or 0.0, item.error)
    return [items[f.name] for f in files]


def evaluate_folder(results: str | Path, truth: str | Path, body=None) -> dict:
    """Metrics of every result in `results` against the session of the same name in `truth`:
    {"sessions": {name: eval --json of it}, "mean": {...}, "std": {...}} where mean and std run
    over sessions (each session's own mean over people), metrics that are null skipped."""
    from gipgraph.body import load_body_model
    from gipgraph.errors import naming
    from gipgraph.evaluation import evaluate_result
    from gipgraph.metrics import mean_std

    body = body or load_body_model()
    files = session_files(results)
    missing = [f.name for f in files if not (Path(truth) / f.name).is_file()]
    if missing:
        raise FileNotFoundError(f"{Path(truth) / missing[0]}: no session for result {Path(results) / missing[0]}")
    sessions = {}
    for f in files:
        with naming(Path(truth) / f.name):
            sessions[f.name] = evaluate_result(f, Path(truth) / f.name, body)

    keys = [k for k in next(iter(sessions.values()))["mean"] if k != "dist_err_cm"]
    cells = {k: mean_std(m["mean"][k] for m in sessions.values()) for k in keys}
    horizons = next(iter(sessions.values()))["mean"]["dist_err_cm"]
    dist = {s: mean_std(m["mean"]["dist_err_cm"][s] for m in sessions.values()) for s in horizons}
    return {"sessions": sessions,
            "mean": {**{k: c[0] for k, c in cells.items()}, "dist_err_cm": {s: c[0] for s, c in dist.items()}},
            "std": {**{k: c[1] for k, c in cells.items()}, "dist_err_cm": {s: c[1] for s, c in dist.items()}}}
