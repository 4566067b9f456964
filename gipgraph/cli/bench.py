"""`gipgraph bench`: solve time and peak memory against sequence length and people; with
`--batch N`, the wall time of solving a folder of N sessions with 1 and 2 worker processes.

Each cell simulates one procedural session (gipdb noise, oracle prior), then solves it with
every method (graph: batch LM; isam2: the online tracker replayed frame by frame, with the 95th
percentile of its per-frame update time; lbfgs: the paper's) in a fresh child process (timing the fastest of a few runs) whose resident high-water mark is reset just before the
solve, so the peak memory is the method's own (Linux /proc; elsewhere ru_maxrss of the child),
the session and priors included; `added MB` is that peak less the resident size just before the
solve: what the method itself holds (an online tracker's growth with the session's length); and
beside them each method's accuracy, the mean rel_rmse of its last run against the truth.
"""

from __future__ import annotations

import multiprocessing as mp
import resource
import tempfile
from pathlib import Path

from gipgraph.tables import Table


def _solve_child(session_path: str, method: str, repeat: int, queue, overrides: tuple[str, ...] = ()) -> None:
    import time

    from gipgraph.body import load_body_model
    from gipgraph.evaluation import evaluate_result
    from gipgraph.graph.config import load_solver_config
    from gipgraph.io.session import read_session
    from gipgraph.pipeline import Method, make_priors, make_result, solve
    from gipgraph.runtime import configure_memory, configure_torch

    configure_memory()
    configure_torch()
    session = read_session(session_path)
    body = load_body_model()
    priors = make_priors(session, "oracle", 0, body)
    cfg = load_solver_config(None, overrides)
    _reset_peak()
    before = _rss_mb()
    times = []
    for _ in range(repeat):  # the fastest of `repeat` runs: this machine's timings wander by ~30 %
        t = time.perf_counter()
        sol = solve(session, priors, Method(method), cfg, covariance=False)
        times.append(sol.stats.get("graph_s", time.perf_counter() - t))
    peak = _peak_mb()
    rel = evaluate_result(make_result(priors, sol, Method(method), cfg), session, body, with_pose=False)
    queue.put({"graph_s": min(times), "peak_mb": peak, "added_mb": peak - before, "ranges": sol.stats.get("ranges_used"),
               "update_ms_p95": sol.stats.get("update_ms_p95"), "rel_rmse_cm": rel["mean"]["rel_rmse_cm"]})


def _reset_peak() -> None:
    """Reset the kernel's resident high-water mark (Linux), so the peak is the solve's own."""
    try:
        Path("/proc/self/clear_refs").write_text("5")
    except OSError:
        pass


def _status_mb(field: str) -> float | None:
    """A memory field of /proc/self/status (VmRSS, VmHWM) in MB; None off Linux."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith(f"{field}:"):
                return float(line.split()[1]) / 1024.0
    except OSError:
        pass
    return None


def _rss_mb() -> float:
    """Resident MB now (Linux; elsewhere 0: the 'added' column then is the peak)."""
    return _status_mb("VmRSS") or 0.0


def _peak_mb() -> float:
    """Resident high-water mark in MB (Linux), else ru_maxrss."""
    peak = _status_mb("VmHWM")
    return peak if peak is not None else resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _with(overrides: tuple[str, ...]) -> str:
    """A table title's note of the solver keys set for every cell (bench --set)."""
    return f"; --set {', '.join(overrides)}" if overrides else ""


def _run_child(session_path: str, method: str, repeat: int, overrides: tuple[str, ...] = ()) -> dict:
    ctx = mp.get_context("spawn")
    queue = ctx.Queue()
    proc = ctx.Process(target=_solve_child, args=(session_path, method, repeat, queue, overrides))
    proc.start()
    out = queue.get()
    proc.join()
    return out


def _scene_file(path, people: int, seconds: float, seed: int, room_m: float = 10.0) -> None:
    """A procedural session (gipdb noise) written to `path`: what every bench cell solves."""
    from gipgraph.io.session import write_session
    from gipgraph.motion import generate_scene
    from gipgraph.synth import load_noise, simulate_session

    session, _ = simulate_session(generate_scene(people, seconds, seed, room_m=room_m), load_noise("gipdb"), seed)
    write_session(session, path)


def run_bench(lengths: list[float], people: list[int], methods: list[str], seed: int, repeat: int = 3,
              overrides: tuple[str, ...] = ()) -> Table:
    from gipgraph.runtime import progress

    rows = []
    grid = [(n, length) for n in people for length in lengths]
    with tempfile.TemporaryDirectory() as tmp:
        for n, length in progress(grid, desc="bench", unit="cell", delay=0.0):
            path = str(Path(tmp) / f"s{n}_{length}.h5")
            _scene_file(path, n, length, seed, room_m=10.0 + n)
            cells = {m: _run_child(path, m, repeat if n * length <= 240 else 1, overrides) for m in methods}
            row = [n, length, cells[methods[0]]["ranges"]]
            for m in methods:
                row += [cells[m]["graph_s"], cells[m]["peak_mb"], cells[m]["added_mb"]] + \
                    ([cells[m]["update_ms_p95"]] if m == "isam2" else []) + [cells[m]["rel_rmse_cm"]]
            rows.append(row)
    headers = ["people", "seconds", "ranges"] + [h for m in methods for h in (f"{m} s", f"{m} peak MB", f"{m} added MB")
                                                 + (("isam2 update p95 ms",) if m == "isam2" else ())
                                                 + (f"{m} rel_rmse cm",)]
    return Table(headers, rows, f"Solve time (graph part; fastest of {repeat} runs where people x seconds <= 240, "
                 f"else one) and peak resident memory, oracle prior, gipdb noise{_with(overrides)}", digits=3)


def run_live_bench(lengths: list[float], people: list[int], seed: int, overrides: tuple[str, ...] = ()) -> Table:
    """`gipgraph bench --live`: the live pipeline (LivePriors, the shipped network, into a
    GroupTracker) on each cell's recording, replayed as fast as it goes: seconds of compute in
    the network and in the tracker, the real-time factor (seconds of data per second of
    compute; >= 1 keeps up), and what one step of each costs (a hop of frames through the
    network and the pose fit; a tracker update): how far the live output can fall behind."""
    from gipgraph.body import load_body_model
    from gipgraph.graph.config import load_solver_config
    from gipgraph.io.session import read_session
    from gipgraph.pipeline import solve_live
    from gipgraph.runtime import progress

    body, rows = load_body_model(), []
    with tempfile.TemporaryDirectory() as tmp:
        for n, length in progress([(n, x) for n in people for x in lengths], desc="bench live", unit="cell", delay=0.0):
            path = str(Path(tmp) / f"s{n}_{length}.h5")
            _scene_file(path, n, length, seed, room_m=10.0 + n)
            stats = solve_live(read_session(path), body, load_solver_config(None, overrides), covariance=False)[1].stats
            net, graph = stats["network_s"], stats["graph_s"]
            rows.append([n, length, net, graph, length / (net + graph), stats["network_step_ms_p95"],
                         stats["network_step_ms_max"], stats["update_ms_p95"]])
    return Table(["people", "seconds", "network s", "tracker s", "real-time factor", "network step p95 ms",
                  "network step max ms", "tracker update p95 ms"], rows,
                 f"Live pipeline (network + tracker, hop 10 frames), shipped weights, gipdb noise{_with(overrides)}",
                 digits=3)


def run_batch_bench(sessions: int, jobs: list[int], seconds: float, seed: int, repeat: int = 3,
                    overrides: tuple[str, ...] = ()) -> Table:
    """`gipgraph bench --batch N`: wall time of `solve DIR` (network prior, graph) on N
    two-person sessions with each worker count, the fastest of `repeat` runs (worker start-up
    included), and its ratio to the first count's."""
    import time

    from gipgraph.batch import SolveOptions, solve_folder
    from gipgraph.runtime import progress

    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp) / "sessions"
        folder.mkdir()
        for k in range(sessions):
            _scene_file(folder / f"s{k}.h5", 2, seconds, seed + k)
        best = {}
        for _ in progress(range(repeat), desc="bench batch", unit="round", delay=0.0):
            for n in jobs:  # alternating, so a slow spell of the machine hits every count alike
                t = time.perf_counter()
                solve_folder(folder, Path(tmp) / f"out{n}", SolveOptions(overrides=overrides, covariance=False),
                             jobs=n, force=True)
                best[n] = min(best.get(n, float("inf")), time.perf_counter() - t)
    rows = [[n, best[n], best[n] / best[jobs[0]]] for n in jobs]
    return Table(["jobs", "wall s", f"ratio to {jobs[0]} job{'s' if jobs[0] > 1 else ''}"], rows,
                 f"solve DIR: {sessions} sessions of 2 people x {seconds:g} s, network prior, graph, no covariances; "
                 f"fastest of {repeat} runs{_with(overrides)}", digits=3)
