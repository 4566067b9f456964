"""Which part of the network prior's sensor offsets costs the graph most under a noise preset:
each person's offsets swapped, in part, for the truth (the sensors as mounted), the rest kept.

    python scripts/offset_swap.py 30001,30002,30003,30004 realistic 5,0.01
    python scripts/offset_swap.py 30001,30002,30003,30004 gipdb 0,0

SEEDS (development seeds only: 2 people x 20 s procedural), PRESET (noise_presets.py's syntax),
MOUNTS "ROT_DEG,SHIFT_M" (every sensor turned and shifted on its bone, drawn here so that the
truth knows them). Variants, rel_rmse cm of the graph: `net` the priors as the solver makes them
(clock estimate and pose fit included); `true_off` every offset true; `true_rel` each frame's set
true about the prior's own centroid; `true_orient` the prior's set turned onto the truth's
orientation (the rotation that best takes one centred set onto the other, per frame);
`true_shape` the truth's set turned onto the prior's orientation; `true_yaw` the prior's set
turned by the vertical part of that per-frame rotation alone (what a heading per person and
frame could at best give); `true_motion` the offsets kept and the root's path true instead (the
prior's and the pelvis IMU's); `const_orient` the prior's offsets turned about the root by the
one rotation that best takes them onto the truth over all frames (what one turn per person could
at best give); `const_root` the same in the root's frame, which turns with the person (what
knowing the pelvis sensor's mount could at best give); `root_shift` each sensor's offset moved
by its error's mean over the scene in the root's frame (what a constant correction per sensor
could at best give), `root_shift_4s` the same per 4 s; `only_SENSOR` that sensor's offset true,
the others the prior's; `but_SENSOR` every offset true but that one.
Also prints the size of the per-frame rotation (median and 90th percentile, its vertical and
tilt parts) and of the constant ones, and how much of the offsets' error persists: its rms about
each frame's centroid, and the rms of its mean over the scene in the root's frame. A fourth
argument sets solver keys (`KEY=VALUE;...`, may be empty), a fifth the variants to run
(comma-separated; default the first nine).
"""

import dataclasses
import sys

import numpy as np

from gipgraph.constants import SENSOR_NAMES


def best_rotations(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(N, 3, 3) per frame the rotation r with |r a - b|^2 least, a and b (N, S, 3) about the origin."""
    u, _, vt = np.linalg.svd(np.einsum("nsi,nsj->nij", a, b))
    u[:, :, -1] *= np.sign(np.linalg.det(u @ vt))[:, None]
    return np.swapaxes(u @ vt, -1, -2)


def heading_part(r: np.ndarray) -> np.ndarray:
    """(N, 3, 3) the turn about the vertical of each rotation r (N, 3, 3): the heading that best
    matches its horizontal 2 x 2 block."""
    from gipgraph.rotations import rot_z

    return rot_z(np.arctan2(r[:, 1, 0] - r[:, 0, 1], r[:, 0, 0] + r[:, 1, 1]))


KINDS = ("net", "true_off", "true_rel", "true_orient", "true_shape", "true_yaw", "true_motion", "const_orient",
         "const_root")
MORE_KINDS = ("root_shift", "root_shift_4s") + tuple(f"{w}_{n}" for w in ("only", "but") for n in SENSOR_NAMES)


def window_means(x: np.ndarray, frames: int) -> np.ndarray:
    """x (N, ...) with each run of `frames` frames (the last one shorter) replaced by its mean."""
    return np.concatenate([np.broadcast_to(x[i:i + frames].mean(axis=0), x[i:i + frames].shape)
                           for i in range(0, len(x), frames)])


def main(seeds: list[int], preset: str, rot_deg: float, shift_m: float, sets: list[str],
         kinds: tuple[str, ...] = KINDS) -> None:
    from scipy.spatial.transform import Rotation

    from gipgraph.body import load_body_model
    from gipgraph.graph.config import load_solver_config
    from gipgraph.motion import generate_scene
    from gipgraph.pipeline import Method, synchronised_priors
    from gipgraph.rotations import aa_to_matrix
    from gipgraph.runtime import configure_torch
    from gipgraph.studies import _rel_rmse_cm
    from gipgraph.synth import load_noise_spec, simulate_session
    from gipgraph.synth.mount import SensorMount, mounted

    configure_torch()
    body, cfg, noise = load_body_model(), load_solver_config(None, sets), load_noise_spec(preset)
    acc: dict[str, list[float]] = {}
    for seed in seeds:
        motions = generate_scene(2, 20.0, seed, body=body)
        rng = np.random.default_rng(seed + 7)
        mounts = [SensorMount.draw(rng, rot_deg, shift_m) for _ in motions]
        session, _ = simulate_session(motions, noise, seed, body=body, mounts=mounts)
        synced, priors, _ = synchronised_priors(session, "network", 0, body, None, cfg)
        truth, paths = [], []
        for who, m in zip(session.people, mounts):
            tr = who.truth
            st = body.forward_np(tr.pose.astype(np.float64), tr.trans.astype(np.float64),
                                 tr.betas.astype(np.float64), mesh=False)
            truth.append(mounted(m, st.sensor_rots, st.sensors)[1] - tr.trans[:, None])
            paths.append(tr.trans - tr.trans[0])

        # every person's offsets under each kind, and the turns behind them, made once per scene
        offsets = []
        for p, true in zip(priors, truth):
            own = p.sensor_offsets
            mid, true_mid = own.mean(axis=1, keepdims=True), true.mean(axis=1, keepdims=True)
            a, b = own - mid, true - true_mid
            turn = best_rotations(a, b)  # b ~ turn a, per frame
            # one rotation over every frame, about the root, in the world frame
            whole = best_rotations(own.reshape(1, -1, 3), true.reshape(1, -1, 3))[0]
            # and one in the root's frame, which turns with the person: a constant pelvis mount
            root = aa_to_matrix(p.pose[:, 0])
            body_own, body_true = (np.einsum("nji,nsj->nsi", root, x) for x in (own, true))
            in_root = best_rotations(body_own.reshape(1, -1, 3), body_true.reshape(1, -1, 3))[0]
            offsets.append({"net": own, "true_off": true, "true_rel": b + mid,
                            "true_orient": np.einsum("nij,nsj->nsi", turn, a) + mid,
                            "true_shape": np.einsum("nji,nsj->nsi", turn, b) + mid,
                            "true_yaw": np.einsum("nij,nsj->nsi", heading_part(turn), a) + mid,
                            "const_orient": own @ whole.T,
                            "const_root": np.einsum("nij,nsj->nsi", root, body_own @ in_root.T)})
            err = body_true - body_own  # in the prior's root frame
            for kind, shift in (("root_shift", err.mean(axis=0)), ("root_shift_4s", window_means(err, 240))):
                offsets[-1][kind] = np.einsum("nij,nsj->nsi", root, body_own + shift)
            for j, name in enumerate(SENSOR_NAMES):
                offsets[-1][f"only_{name}"], offsets[-1][f"but_{name}"] = own.copy(), true.copy()
                offsets[-1][f"only_{name}"][:, j], offsets[-1][f"but_{name}"][:, j] = true[:, j], own[:, j]
            centred = (own - mid) - (true - true_mid)
            print(f"  {p.id}: offset error about the centroid rms {100 * np.sqrt(np.mean(np.sum(centred**2, axis=2))):.2f}"
                  f" cm, its scene mean in the root frame rms "
                  f"{100 * np.sqrt(np.mean(np.sum(np.einsum('nji,nsj->nsi', root, centred).mean(axis=0)**2, axis=1))):.2f}")
            rv = np.degrees(Rotation.from_matrix(turn).as_rotvec())
            size = np.linalg.norm(rv, axis=1)
            print(f"  {p.id}: turn deg median {np.median(size):.2f}, p90 {np.quantile(size, 0.9):.2f}, "
                  f"vertical rms {np.sqrt(np.mean(rv[:, 2] ** 2)):.2f}, tilt rms "
                  f"{np.sqrt(np.mean(rv[:, :2] ** 2)):.2f}")
            for kind, r in (("const_orient", whole), ("const_root", in_root)):
                print(f"  {p.id}: {kind} turn {np.degrees(np.linalg.norm(Rotation.from_matrix(r).as_rotvec())):.2f} deg")

        def swapped(kind: str) -> list:
            if kind == "true_motion":
                return [dataclasses.replace(p, trans=path, imu_trans=path) for p, path in zip(priors, paths)]
            return [dataclasses.replace(p, sensor_offsets=off[kind]) for p, off in zip(priors, offsets)]

        row = {k: _rel_rmse_cm(synced, swapped(k), Method.GRAPH, cfg, body) for k in kinds}
        for k, v in row.items():
            acc.setdefault(k, []).append(v)
        print(seed, " ".join(f"{k} {v:.2f}" for k, v in row.items()), flush=True)
    for k, v in acc.items():
        print(f"{k:12s} {np.mean(v):.2f} +- {np.std(v):.2f}")


if __name__ == "__main__":
    rot, shift = (float(x) for x in sys.argv[3].split(","))
    chosen = tuple(sys.argv[5].split(",")) if len(sys.argv) > 5 else KINDS
    unknown = [k for k in chosen if k not in KINDS + MORE_KINDS]
    if unknown:
        sys.exit(f"offset_swap.py: unknown variant {unknown[0]!r} (known: {', '.join(KINDS + MORE_KINDS)})")
    main([int(s) for s in sys.argv[1].split(",")], sys.argv[2], rot, shift,
         [x for x in sys.argv[4].split(";") if x] if len(sys.argv) > 4 else [], chosen)
