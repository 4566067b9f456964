"""`gipgraph demo`: a built-in two-person scene, simulated, solved, evaluated and plotted.

The scene is procedural seed DEMO_SEED, an evaluation seed (no network trained on it). Runs on
the generated stand-in body model (not SMPL): the shipped network prior with the batch
graph, the online tracker (iSAM2) and the paper's L-BFGS, and the oracle prior with the graph and alone;
`trajectories.png` puts them side by side, `plot.png` is `gipgraph plot` of the first and
`view.rrd` its `gipgraph view` recording (where the optional rerun-sdk is installed, as
`make demo` does).
"""

from __future__ import annotations

import sys
from pathlib import Path

from gipgraph.cli import commands
from gipgraph.constants import DEMO_SEED
from gipgraph.viz.view import ViewerMissing


RUNS = (("network", "graph"), ("network", "isam2"), ("network", "lbfgs"), ("oracle", "graph"), ("oracle", "none"))


def run_demo(out_dir: str) -> str:
    from gipgraph.net.infer import DEFAULT_WEIGHTS

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    session, lines, results = str(out / "session.h5"), [], []
    lines.append(commands.simulate([], 2, 30.0, "gipdb", DEMO_SEED, session, 10.0).text())
    for prior, method in RUNS:
        if prior == "network" and not DEFAULT_WEIGHTS.is_file():
            lines.append(f"(no shipped network weights at {DEFAULT_WEIGHTS}: skipping --prior network)")
            continue
        result = str(out / f"result_{prior}_{method}.h5")
        lines.append(commands.solve_file(session, result, None, prior, method, None, 0))
        lines.append(commands.evaluate_files(result, session, str(out / f"metrics_{prior}_{method}.json")))
        results.append(result)
    plot = out / "trajectories.png"
    plot_results(session, results, plot)
    lines.append(f"plot: {plot}")
    lines.append(commands.plot(results[0], session, str(out / "plot.png")))  # gipgraph plot of the first run
    try:
        viewer = Path(sys.executable).with_name("rerun")  # the rerun-sdk's viewer, beside this Python
        lines.append(commands.view(results[0], session, str(out / "view.rrd"), None, 30.0, False)
                     + f"   (open with: {viewer if viewer.exists() else 'rerun'} {out / 'view.rrd'})")
    except ViewerMissing as exc:
        lines.append(f"(no view.rrd: {exc})")
    lines.append("(body model: generated stand-in, not SMPL; oracle prior = truth + prior noise)")
    return "\n\n".join(lines)


def plot_results(session_path: str, result_paths: list[str], png: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from gipgraph.io.result import read_result
    from gipgraph.io.session import read_session

    session = read_session(session_path)
    fig, axes = plt.subplots(1, len(result_paths), figsize=(5 * len(result_paths), 5), squeeze=False)
    for ax, path in zip(axes[0], result_paths):
        res = read_result(path)
        first = res.people[0]
        shift = session.people[0].truth.trans[0] - first.trans[0]
        for k, (p, s) in enumerate(zip(res.people, session.people)):
            c = f"C{k}"
            ax.plot(s.truth.trans[:, 0], s.truth.trans[:, 1], color=c, lw=1, ls="--", label=f"{p.id} truth")
            ax.plot(p.trans[:, 0] + shift[0], p.trans[:, 1] + shift[1], color=c, lw=1.5, label=f"{p.id} {res.method}")
        ax.set_title(f"--prior {res.prior} --method {res.method}")
        ax.set_aspect("equal")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(png, dpi=80)
    plt.close(fig)
