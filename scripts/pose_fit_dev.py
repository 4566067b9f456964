"""The development runs behind gipgraph/pose_fit.py's settings: pose errors and the graph's
rel_rmse of the network prior, raw and fitted to the sensors, on motion the network never saw.

Development network: the shipped recipe without three of the seven training clips (kick, spin,
crawl), which then serve as unseen motion, so nothing is chosen on the validation clips:

    mkdir dev_clips && ln -s $PWD/../shared/motions/{backflip,cartwheel,getup_facedown,spinkick}.npz dev_clips/
    gipgraph train -o dev_s4.pt --steps 2000 --hidden 256 --scenes 60 --clips dev_clips --export dev.pt

Then (each ';'-separated variant is a comma-separated list of `--set pose.KEY=VALUE` overrides
without the `pose.`, '' = the defaults; `net` is the raw prior, `bones` step 1 alone):

    python scripts/pose_fit_dev.py dev.pt kick+spin,crawl+kick,spin+crawl 30001,30002 ";angle_sigma_deg=90" graph
    python scripts/pose_fit_dev.py dev.pt proc 30001,30002,30003,30004 ";fit_shape=false" graph

A sixth argument names the noise preset (default gipdb), with overrides after a colon as in
scripts/noise_presets.py (`gipdb:imu.mount_rot_deg=5;imu.mount_offset_m=0.01`):

    python scripts/pose_fit_dev.py dev.pt kick+spin,crawl+kick,spin+crawl 30001,30002 "" graph realistic

A seventh, '|'-separated, gives solver variants for the graph, each a comma-separated list of
`--set KEY=VALUE` overrides ('' = the defaults; one rel_rmse column each):

    python scripts/pose_fit_dev.py dev.pt kick+spin 30001 "" graph gipdb "|range_quantile=0.5"

SCENES: pairs of clips of ../shared/motions played to 12 s and placed as the real-motion study
places them, or `proc` (procedural, 2 people x 30 s; `procD` with every sensor misaligned on its
bone by rotations of std D deg). Prints per scene, then mean +- std per
variant: SIP error, angle error (deg), joint error (cm), graph rel_rmse (cm; with `graph`, one per
solver variant), fit s,
the share of the sensor offsets' errors inside their sigma (`evaluation.prior_calibration`).
"""

import sys
import time

import numpy as np

from gipgraph.body import load_body_model
from gipgraph.evaluation import evaluate_priors, prior_calibration
from gipgraph.graph.config import PoseFitConfig, load_solver_config
from gipgraph.motion import generate_scene, load_amass
from gipgraph.motion.augment import extend_to, placed
from gipgraph.motion.clips import VALIDATION_CLIPS
from gipgraph.net.infer import network_priors
from gipgraph.pipeline import Method
from gipgraph.pose_fit import fitted_priors
from gipgraph.studies import _pair_placements, _rel_rmse_cm
from gipgraph.synth import load_noise_spec, simulate_session
from gipgraph.synth.mount import SensorMount


def motions(names: tuple[str, ...], seed: int, body):
    if names[0].startswith("proc"):
        return generate_scene(2, 30.0, seed, body=body)
    assert not set(names) & set(VALIDATION_CLIPS), "development scenes never use the validation clips"
    clips = [extend_to(load_amass(f"../shared/motions/{n}.npz"), 720) for n in names]
    places = _pair_placements(np.random.default_rng(seed))
    return placed(clips, places, body)


def mounts(names: tuple[str, ...], seed: int) -> list | None:
    """`procD`: every sensor misaligned on its bone by rotations of std D deg (SensorMount.draw)."""
    deg = float(names[0][4:] or 0) if names[0].startswith("proc") else 0.0
    rng = np.random.default_rng(seed)
    return [SensorMount.draw(rng, deg, 0.0) for _ in range(2)] if deg else None


def main(weights: str, scenes: list[tuple[str, ...]], seeds: list[int], specs: list[str], graph: bool,
         noise: str = "gipdb", solvers: tuple[str, ...] = ("",)) -> None:
    body = load_body_model()
    cfgs = [load_solver_config(None, [o for o in s.split(",") if o]) for s in solvers]
    noise_model = load_noise_spec(noise)
    variants = {"net": PoseFitConfig(enabled=False), "bones": PoseFitConfig(fit=False)}
    variants.update({f"fit {s}": load_solver_config(None, [f"pose.{o}" for o in s.split(",") if o]).pose
                     for s in specs})
    acc: dict[str, list] = {}
    for seed in seeds:
        for names in scenes:
            session, _ = simulate_session(motions(names, seed, body), noise_model, seed, body=body,
                                          mounts=mounts(names, seed))
            raw = network_priors(session, body, weights)
            row = {}
            for name, pc in variants.items():
                t0 = time.perf_counter()
                priors = fitted_priors(raw, session, body, pc)
                fit_s = time.perf_counter() - t0
                m = evaluate_priors(priors, session, body)["mean"]
                rel = [_rel_rmse_cm(session, priors, Method.GRAPH, cfg, body) if graph else np.nan for cfg in cfgs]
                cal = [prior_calibration(p, who, body, cfgs[0])["off"][0] for p, who in zip(priors, session.people)]
                off = float(np.mean(cal))
                row[name] = [m["sip_err_deg"], m["angle_err_deg"], m["joint_err_cm"], *rel, fit_s, off]
                acc.setdefault(name, []).append(row[name])
            print(seed, "+".join(names), " | ".join(f"{k}: " + " ".join(f"{x:.2f}" for x in v) for k, v in row.items()),
                  flush=True)
    rels = " ".join(f"rel_rmse_cm[{s}]" for s in solvers)
    print(f"variant: sip_err_deg angle_err_deg joint_err_cm {rels} fit_s offsets_in_1_sigma")
    for name, v in acc.items():
        v = np.array(v)
        print(f"{name:24s}", " ".join(f"{m:.2f} +- {s:.2f}" for m, s in zip(v.mean(0), v.std(0))))


if __name__ == "__main__":
    main(sys.argv[1], [tuple(a.split("+")) for a in sys.argv[2].split(",")], [int(s) for s in sys.argv[3].split(",")],
         sys.argv[4].split(";") if len(sys.argv) > 4 else [""], len(sys.argv) > 5 and sys.argv[5] == "graph",
         sys.argv[6] if len(sys.argv) > 6 else "gipdb", tuple(sys.argv[7].split("|")) if len(sys.argv) > 7 else ("",))
