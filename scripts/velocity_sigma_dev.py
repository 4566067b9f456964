"""The development runs behind net/infer.py's NETWORK_VEL_BIAS and NETWORK_DRIFT_FRACTION: how
the network prior's displacement sigmas, as the graph gets them per keyframe step, cover its
errors (fraction inside 1 sigma), and the graph's rel_rmse, on motion the network never saw and
on procedural motion.

The development network of scripts/pose_fit_dev.py (the shipped recipe without kick, spin and
crawl, which then serve as unseen motion; nothing runs on the validation clips):

    python scripts/velocity_sigma_dev.py dev.pt kick+spin,crawl+kick,spin+crawl,proc 30001,30002 \
        "0,0.3;1,0.02;1,0.1;1,0.3"

Each ';'-separated variant is "VEL_BIAS,DRIFT_FRACTION" (m/s per rad, fraction). Prints per scene,
then per variant and scene kind (clips / proc), mean +- std: the velocity's 1-sigma share per
keyframe step (`evaluation.prior_calibration`), the same over 5 and 25 steps (the sum of the steps'
errors against the root-sum-square of their sigmas, as independent steps add up in the graph),
and the graph's rel_rmse. Per scene kind also what MC dropout would say (8 passes with the
network's dropout on): the median spread of a keyframe step's displacement and its median error
per axis, cm; and per scene the median error speed of a step (m/s, the norm) beside the median
angle between the network's sensor bones and their IMUs (deg), which NETWORK_VEL_BIAS scales.
"""

import dataclasses
import sys

import numpy as np
import torch

from gipgraph.body import load_body_model
from gipgraph.evaluation import prior_calibration
from gipgraph.graph.config import load_solver_config
from gipgraph.graph.problem import make_keyframes, motion_terms
from gipgraph.net import infer
from gipgraph.net.data import person_features
from gipgraph.net.infer import context_window, estimate, load_estimator, mirror_averaged, network_priors
from gipgraph.rotations import quat_to_matrix
from gipgraph.pipeline import Method
from gipgraph.pose_fit import fitted_priors
from gipgraph.studies import _rel_rmse_cm
from gipgraph.synth import load_noise, simulate_session

sys.path.insert(0, "scripts")
from pose_fit_dev import motions  # noqa: E402


def variant(priors, bias: float, drift: float):
    """The priors as if NETWORK_VEL_BIAS were `bias` and NETWORK_DRIFT_FRACTION `drift`."""
    return [dataclasses.replace(p, vel_bias_sigma=p.vel_bias_sigma * bias / infer.NETWORK_VEL_BIAS,
                                drift_fraction=np.full(len(p.t), drift)) for p in priors]


def step_errors(prior, person, cfg):
    """(keyframe frames, the steps' displacement errors (K-1, 3), their sigmas (K-1,)) as the graph gets them."""
    idx = np.clip(np.searchsorted(person.truth.t, prior.t), 0, len(person.truth.t) - 1)
    frames = make_keyframes([prior], cfg.keyframe_hz).frames[0]
    disp, sigma = motion_terms(prior, frames, cfg)
    return frames, disp - np.diff(person.truth.trans[idx][frames], axis=0), sigma


def inside(err, sigma, steps: int) -> float:
    """Share of the per-axis errors summed over `steps` consecutive steps inside their root-sum-square sigma."""
    if len(err) < steps:
        return np.nan
    e = np.concatenate([np.zeros((1, 3)), np.cumsum(err, axis=0)])
    v = np.concatenate([[0.0], np.cumsum(sigma**2)])
    return float(np.mean(np.abs(e[steps:] - e[:-steps]) <= np.sqrt(v[steps:] - v[:-steps])[:, None]))


def mc_dropout(session, priors, weights: str, cfg, passes: int = 8) -> tuple[float, float]:
    """(median spread, median |error|) per axis of the keyframe steps' displacement, cm, over
    `passes` runs of the network with its dropout on."""
    model, ck = load_estimator(weights)
    batch = np.stack([person_features(p, own)[0] for p, own in zip(session.people, session.own_ranges())])
    model.train()
    torch.manual_seed(0)
    runs = [estimate(model, batch, context_window(ck), mirror_averaged(ck)).vel for _ in range(passes)]
    model.eval()
    spread, error = [], []
    for k, (prior, person) in enumerate(zip(priors, session.people)):
        root = quat_to_matrix(person.ori.astype(np.float64))[:, 5]
        dt = np.diff(prior.t, prepend=prior.t[0])[:, None]
        frames, err, _ = step_errors(prior, person, cfg)
        trans = [np.cumsum(np.einsum("nij,nj->ni", root, v[k]) * dt, axis=0)[frames] for v in runs]
        spread.append(np.std(np.diff(trans, axis=1), axis=0).ravel())
        error.append(np.abs(err).ravel())
    return float(np.median(np.concatenate(spread)) * 100), float(np.median(np.concatenate(error)) * 100)


def main(weights: str, scenes: list[tuple[str, ...]], seeds: list[int], specs: list[tuple[float, float]]) -> None:
    body, cfg = load_body_model(), load_solver_config()
    acc: dict[tuple, list] = {}
    for seed in seeds:
        for names in scenes:
            session, _ = simulate_session(motions(names, seed, body), load_noise("gipdb"), seed, body=body)
            fitted = fitted_priors(network_priors(session, body, weights), session, body, cfg.pose)
            kind = "proc" if names == ("proc",) else "clips"
            acc.setdefault(("mc", kind), []).append(mc_dropout(session, fitted, weights, cfg))
            speed = [np.linalg.norm(step_errors(p, person, cfg)[1], axis=1) * cfg.keyframe_hz
                     for p, person in zip(fitted, session.people)]
            angle = np.degrees(np.concatenate([p.vel_bias_sigma for p in fitted]) / infer.NETWORK_VEL_BIAS)
            acc.setdefault(("misread", "+".join(names)), []).append((np.median(np.concatenate(speed)), np.median(angle)))
            cells = []
            for bias, drift in specs:
                priors = variant(fitted, bias, drift)
                cal = np.mean([prior_calibration(p, person, body, cfg)["vel"][0] for p, person in zip(priors, session.people)])
                steps = [step_errors(p, person, cfg)[1:] for p, person in zip(priors, session.people)]
                longer = [np.nanmean([inside(e, s, h) for e, s in steps]) for h in (5, 25)]
                rel = _rel_rmse_cm(session, priors, Method.GRAPH, cfg, body)
                acc.setdefault((bias, drift, kind), []).append((cal, *longer, rel))
                cells.append(f"{bias:g},{drift:g}: {cal:.2f} {rel:.2f}")
            print(seed, "+".join(names), " | ".join(cells), flush=True)
    print("variant kind: vel 1-sigma share per step, over 5 steps, over 25 steps, rel_rmse_cm")
    for key, v in acc.items():
        v = np.array(v)
        if key[0] == "mc":
            print(f"MC dropout {key[1]:5s}: step spread {np.mean(v[:, 0]):.2f} cm, step error {np.mean(v[:, 1]):.2f} cm")
            continue
        if key[0] == "misread":
            print(f"{key[1]:16s} step error {np.mean(v[:, 0]):.2f} m/s at a bone-IMU angle of {np.mean(v[:, 1]):.1f} deg")
            continue
        print(f"{key[0]:g},{key[1]:g} {key[2]:5s}", " ".join(f"{m:.2f} +- {s:.2f}" for m, s in zip(np.nanmean(v, 0), np.nanstd(v, 0))))


if __name__ == "__main__":
    main(sys.argv[1], [tuple(a.split("+")) for a in sys.argv[2].split(",")], [int(s) for s in sys.argv[3].split(",")],
         [tuple(float(x) for x in s.split(",")) for s in sys.argv[4].split(";")])
