"""Solver settings swept on development scenes (never the evaluation seeds or validation clips):
the runs behind the choices of imu_sigma, NETWORK_DRIFT_FRACTION and prior_check.min_scale.

    python scripts/dev_sweep.py network clips 3 ";drift_fraction=0.1;imu_sigma=0.005"
    python scripts/dev_sweep.py oracle proc 5 ";drift_fraction=0.2"

KIND: network | oracle | mean. SCENES: `clips` (pairs of the training clips of ../shared/motions,
placed 1.5-3 m apart as the real-motion study places its pairs, seeds 30001..) or `proc`
(procedural 2 people x 30 s, seeds 30001..). Each ';'-separated variant is a comma-separated
list of solver `--set` overrides ('' = the shipped config). Prints rel_rmse per scene and
mean +- std per variant. Assumes ../shared/motions beside the checkout for `clips`.

The network now states its own drift (net/infer.NETWORK_DRIFT_FRACTION, 0.3) and the solver's
drift_fraction is only the floor: `drift_fraction=0.5` or `=1.0` still reproduce those rows of
the sweep, the values below 0.3 were run with the solver's setting before that split (edit the
constant to rerun them).
"""

import sys

import numpy as np

from gipgraph.body import load_body_model
from gipgraph.graph.config import load_solver_config
from gipgraph.motion import generate_scene, load_amass
from gipgraph.motion.augment import extend_to, placed
from gipgraph.motion.clips import VALIDATION_CLIPS
from gipgraph.pipeline import Method, make_priors
from gipgraph.studies import _pair_placements, _rel_rmse_cm
from gipgraph.synth import load_noise, simulate_session

PAIRS = [("kick", "spin"), ("crawl", "cartwheel"), ("backflip", "spinkick"), ("getup_facedown", "kick")]


def scenes(which: str, n_seeds: int, body):
    seeds = range(30001, 30001 + n_seeds)
    if which == "proc":
        for seed in seeds:
            yield seed, f"procedural {seed}", generate_scene(2, 30.0, seed, body=body)
        return
    names = sorted({n for pair in PAIRS for n in pair})
    assert not set(names) & set(VALIDATION_CLIPS), "development scenes use training clips only"
    clips = {n: extend_to(load_amass(f"../shared/motions/{n}.npz"), 720) for n in names}
    for seed in seeds:
        for a, b in PAIRS:
            places = _pair_placements(np.random.default_rng(seed))
            yield seed, f"{a} + {b}", placed([clips[a], clips[b]], places, body)


def main(kind: str, which: str, n_seeds: int, variants: list[str]) -> None:
    body, noise = load_body_model(), load_noise("gipdb")
    cfgs = [load_solver_config(None, [o for o in v.split(",") if o]) for v in variants]
    rel = {v: [] for v in variants}
    for seed, name, motions in scenes(which, n_seeds, body):
        session, _ = simulate_session(motions, noise, seed, body=body)
        priors = make_priors(session, kind, seed, body)
        row = [_rel_rmse_cm(session, priors, Method.GRAPH, c, body) for c in cfgs]
        for v, r in zip(variants, row):
            rel[v].append(r)
        print(seed, name, " ".join(f"{r:.2f}" for r in row), flush=True)
    for v in variants:
        print(f"[{v}] {np.mean(rel[v]):.2f} +- {np.std(rel[v]):.2f} cm")


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2], int(sys.argv[3]), sys.argv[4].split(";"))
