"""The network prior: the trained estimator run on each person's IMU and same-person ranges.

Whole sequences go through in one pass (FFT convolution), all people of a session in one batch
when their lengths agree. Outputs become a PersonPrior: pose (root from the pelvis IMU), root
translation integrated from the predicted velocity, sensor offsets and their sigmas from the
predicted variances, contacts, and foot offsets from forward kinematics of the predicted pose.
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import numpy as np

from gipgraph.constants import FOOT_JOINTS, WORKING_FPS
from gipgraph.geometry import floor_height, runs_at
from gipgraph.graph.config import SolverConfig
from gipgraph.inertial import with_imu
from gipgraph.net.output import NetOutput
from gipgraph.pose_fit import misreading_deg, with_imu_bones
from gipgraph.priors import PersonPrior
from gipgraph.rotations import matrix_to_aa

DEFAULT_WEIGHTS = Path(__file__).resolve().parent / "weights" / "default.pt"


@lru_cache(maxsize=4)
def load_estimator(path: str | None = None):
    """(model in eval mode, checkpoint dict) from a `gipgraph train` checkpoint, kept per path."""
    return read_estimator(path)


def read_estimator(path: str | None = None):
    """`load_estimator` without the cache: read the file every time (for code that rewrites it)."""
    from gipgraph.net.checkpoint import load_checkpoint
    from gipgraph.net.model import NetConfig, PoseEstimator

    ck = load_checkpoint(Path(path) if path else DEFAULT_WEIGHTS)
    model = PoseEstimator(NetConfig(**ck["net_config"]))
    model.load_state_dict(ck["model"])
    return model.eval(), ck


def context_window(ck: dict) -> int | None:
    """Frames of context the checkpoint was trained on (its training window)."""
    return (ck.get("train_config") or {}).get("window")


def predict(model, x: np.ndarray, window: int | None = None) -> NetOutput:
    """x (P, N, 96) -> network outputs as numpy (P, N, .).

    With `window`, the sequence goes through in overlapping windows of that many frames (each
    window's first half only warms the state up, except at the start) instead of in one pass. A
    network trained on short windows has never seen its convolution kernels' long tails: on
    30 s held-out scenes, one pass left a root-velocity error of 0.095 m/s per frame where
    windows of the training length left 0.047 (`gipgraph study network` measures the effect).
    """
    import torch

    def run(chunk):
        with torch.no_grad():
            out = model(torch.as_tensor(chunk, dtype=torch.float32))
        return out.map(lambda v: v.numpy().astype(np.float64))

    n = x.shape[1]
    if window is None or n <= window:
        return run(x)
    warm = window // 2
    stride = window - warm
    # Window k reads frames [k * stride, k * stride + window) and writes its last `stride` of
    # them (window 0 writes all). Every window goes in one batch; the last one is zero-padded
    # at its end, which changes nothing before the padding (causal model).
    count = 1 + int(np.ceil((n - window) / stride))
    lows = [k * stride for k in range(count)]
    chunks = [np.pad(x[:, lo:lo + window], ((0, 0), (0, max(0, lo + window - n)), (0, 0))) for lo in lows]
    out = run(np.concatenate(chunks, axis=0))
    p = x.shape[0]
    # what each window writes: frames lo + first .. lo + last, one after the other in time
    spans = [(w, 0 if w == 0 else warm, min(window, n - lo)) for w, lo in enumerate(lows)]
    pieces = [out.map(lambda v, w=w, a=a, b=b: v[w * p:(w + 1) * p, a:b]) for w, a, b in spans]
    return NetOutput.combine(lambda *vs: np.concatenate(vs, axis=1), *pieces)


def mirror_averaged(ck: dict) -> bool:
    """Whether a checkpoint is run on each input and its mirror image (net/mirror.py): those
    trained on mirror-augmented data (`TrainConfig.mirror_tta`, default since the real-motion
    work; older checkpoints lack the key and run plainly)."""
    return bool((ck.get("train_config") or {}).get("mirror_tta", False))


def estimate(model, x: np.ndarray, window: int | None = None, mirror: bool = False) -> NetOutput:
    """Outputs for x (P, N, 96): `predict`, or with `mirror` (a checkpoint's `mirror_averaged`)
    the average over x and its mirror image (net/mirror.py)."""
    if mirror:
        from gipgraph.net.mirror import predict_mirrored

        return predict_mirrored(model, x, window)
    return predict(model, x, window)


def network_local(ori: np.ndarray, out: NetOutput) -> np.ndarray:
    """(N, 24, 3, 3) the network's local rotations: the pelvis sensor's orientation (ori (N, 6,
    3, 3)) at the root, the rest its outputs'."""
    return np.concatenate([ori[:, 5][:, None], _local_rotations(out.rot)], axis=1)


def _local_rotations(rot6d: np.ndarray) -> np.ndarray:
    import torch

    from gipgraph.net.model import six_d_to_matrix

    return six_d_to_matrix(torch.tensor(rot6d.reshape(len(rot6d), 23, 6))).numpy()


# The network's velocity errs in proportion to the motion where the motion is unlike its
# training data, which per-frame sigmas cannot say: its displacement priors state this drift
# fraction (PersonPrior.drift_fraction). Chosen on development scenes only, with the pelvis IMU's
# second differences in the graph (network prior, gipdb; rel_rmse cm at 0.02 / 0.1 / 0.2 / 0.3 /
# 0.5 / 1.0): pairs of real training clips, seeds 30001-30003: 12.03 / 10.05 / 9.01 / 8.55 / 8.22 /
# 8.13; procedural, seeds 30001-30005: 5.80 / 5.54 / 5.37 / 5.33 / 5.26 / -. The oracle prior, whose
# drift is what it says, loses at larger values (4.44 / 4.74 / 5.08 at 0.02 / 0.1 / 0.2): hence a
# property of the prior, not of the solver.
NETWORK_DRIFT_FRACTION = 0.3

# The network's velocity goes wrong for a while where it misreads the motion, and how badly it
# misreads it shows where the IMUs measure the pose outright: the mean angle between its sensor
# bones (forearms, shins, head) and their IMUs' orientations (its own variance and MC dropout stay
# small there). The persistent velocity sigma (PersonPrior.vel_bias_sigma) is this many m/s per
# radian of that angle. Chosen on development data only (scripts/velocity_sigma_dev.py: the
# development network, pairs of its unseen clips and procedural scenes, seeds 30001-30002,
# docs/real_motion.md): a keyframe step's error 0.62-0.78 m/s at a median angle of 15-24 deg on the
# clips, 0.11 m/s at 2.4 deg on procedural motion; 1 m/s per rad with the drift fraction kept at
# 0.3 put 70 % of the clips' step errors inside 1 sigma (35 % before) and gave the lowest
# rel_rmse on both kinds of scene (14.67 / 5.83 cm against 15.38 / 5.97 before).
NETWORK_VEL_BIAS = 1.0  # m/s per rad

# The network's foot contacts are taken only at frames where it misreads the motion by less than
# this (the angle above, per frame). On motion it knows that angle is a few degrees; on motion it
# does not (12-24 deg on the development network's unseen clips) its contacts go wrong: a third of
# a crawl's frames called contacts where the feet drag (3 % true), a kick's standing foot missed.
NETWORK_CONTACT_GATE_DEG = 10.0


def to_prior(pid: str, t: np.ndarray, ori: np.ndarray, out: NetOutput, body,
             sigma_scale: dict[str, float] | None = None, starts: np.ndarray | None = None,
             imu_bones: bool = False, local: np.ndarray | None = None) -> PersonPrior:
    """Network outputs of one person (N, .) -> PersonPrior in the person's own frame; predicted
    sigmas are multiplied by the checkpoint's validation temperature `sigma_scale`; the
    displacements state NETWORK_DRIFT_FRACTION and NETWORK_VEL_BIAS's persistent error.
    starts: the rows where a sequence begins, for several people's frames stacked in one call
    (each sequence's trans starts at 0, and `cut` splits them); default one sequence.
    imu_bones: the pose with its sensor bones turned to their IMU orientations (step 1 of the
    pose fit, gipgraph/pose_fit.py: what the live pipeline emits), turned before the pose is made
    axis-angle, not after (8 people x 30 s live: one conversion and one body pass less a hop).
    local: `network_local(ori, out)`, where the caller has it."""
    n = len(t)
    starts = np.zeros(1, dtype=np.int64) if starts is None else np.asarray(starts, dtype=np.int64)
    scale = sigma_scale or {"off": 1.0, "vel": 1.0}
    root = ori[:, 5]  # (N, 3, 3) pelvis sensor = root joint orientation
    local = network_local(ori, out) if local is None else local  # (N, 24, 3, 3)
    pose = matrix_to_aa(with_imu_bones(local, ori) if imu_bones else local)
    j0 = body.rest_joints()[0]  # world root joint = trans + J0 (mean shape)
    off = np.einsum("nij,nsj->nsi", root, out.off.reshape(n, 6, 3)) + j0
    off_sigma = scale["off"] * np.sqrt(np.exp(out.off_logvar).reshape(n, 6, 3).mean(axis=2))
    vel = np.einsum("nij,nj->ni", root, out.vel)
    dt = np.diff(t, prepend=t[0])
    dt[starts] = 0.0
    trans = np.cumsum(vel * dt[:, None], axis=0)
    trans -= np.repeat(trans[starts], np.diff(np.append(starts, n)), axis=0)
    disp_sigma = scale["vel"] * np.sqrt(np.exp(out.vel_logvar).mean(axis=1)) * dt
    joints = body.joints_np(pose)  # (N, 24, 3) minus the root translation, world
    misread = misreading_deg(local, ori)  # (N,) deg
    contacts = (out.contact > 0.0) & (misread < NETWORK_CONTACT_GATE_DEG)[:, None]
    vel_bias_sigma = NETWORK_VEL_BIAS * np.radians(misread)
    return PersonPrior(pid, t, pose, trans, off, off_sigma, disp_sigma, contacts,
                       joints[:, list(FOOT_JOINTS)], floor_height(joints),
                       drift_fraction=np.full(n, NETWORK_DRIFT_FRACTION), vel_bias_sigma=vel_bias_sigma)


def _at_rate(person, fps: float, gap_s: float = SolverConfig.gap_s):
    """The person (a session's PersonData) with its IMU stream on a uniform clock at `fps`
    (orientations by slerp, accelerations linearly), or the person itself when its clock already
    runs at `fps` (`geometry.runs_at`). Each run of frames between gaps (steps over `gap_s`, the
    solver's) gets a clock of its own, so that nothing is made up across a gap (a 60 Hz stream
    reaches the network with its gaps closed up, and so does this one)."""
    import dataclasses

    from scipy.spatial.transform import Rotation

    from gipgraph.rotations import matrix_to_quat, quat_to_matrix, resample_rotvecs

    t = person.t
    if runs_at(t, fps):
        return person
    cuts = np.flatnonzero(np.diff(t) > gap_s) + 1
    grid = np.concatenate([t[a] + np.arange(int(np.floor((t[b - 1] - t[a]) * fps)) + 1) / fps
                           for a, b in zip(np.r_[0, cuts], np.r_[cuts, len(t)])])
    rotvec = Rotation.from_matrix(quat_to_matrix(person.ori.astype(np.float64)).reshape(-1, 3, 3)).as_rotvec()
    mats = Rotation.from_rotvec(resample_rotvecs(t, rotvec.reshape(len(t), 6, 3), grid).reshape(-1, 3)).as_matrix()
    acc = np.stack([np.interp(grid, t, col) for col in person.acc.reshape(len(t), -1).T], axis=1)
    return dataclasses.replace(person, t=grid, ori=matrix_to_quat(mats.reshape(len(grid), 6, 3, 3)),
                               acc=acc.reshape(len(grid), 6, 3))


def _to_clock(out: NetOutput, t_from: np.ndarray, t_to: np.ndarray) -> NetOutput:
    """Network outputs (N, C) from one clock to another, linearly per channel."""
    if len(t_from) == len(t_to) and np.array_equal(t_from, t_to):
        return out
    return out.map(lambda v: np.stack([np.interp(t_to, t_from, col) for col in v.T], axis=1))


def network_priors(session, body, weights: str | None = None, gap_s: float = SolverConfig.gap_s) -> list[PersonPrior]:
    """Priors of every person of the session, with their pelvis IMU's root motion (`imu_trans`).
    IMU streams at another rate than the network's (WORKING_FPS, 60 Hz) are resampled to it for
    the network (`_at_rate`, not across steps over `gap_s`) and its outputs interpolated back to
    the person's own clock (GIP-DB records at 104 Hz)."""
    from gipgraph.net.data import person_features
    from gipgraph.rotations import quat_to_matrix

    model, ck = load_estimator(weights)
    streams = [_at_rate(person, WORKING_FPS, gap_s) for person in session.people]
    feats = [person_features(stream, own)[0] for stream, own in zip(streams, session.own_ranges())]
    n = max(len(x) for x in feats)
    # One batch for everybody: zero-padding at the end changes nothing before it (causal model).
    batch = np.stack([np.pad(x, ((0, n - len(x)), (0, 0))) for x in feats])
    out = estimate(model, batch, context_window(ck), mirror_averaged(ck))
    priors = []
    for k, (person, stream, x) in enumerate(zip(session.people, streams, feats)):
        own = _to_clock(out.map(lambda v, k=k, n=len(x): v[k, :n]), stream.t, person.t)
        ori = quat_to_matrix(person.ori.astype(np.float64))
        priors.append(to_prior(person.id, person.t, ori, own, body, ck.get("sigma_scale")))
    return with_imu(priors, session)


def mean_pose_priors(session, body, weights: str | None = None) -> list[PersonPrior]:
    """The honest pose baseline: the training set's mean pose under the pelvis IMU's orientation,
    standing still (zero velocity), sensor offsets from that pose."""
    from gipgraph.net.data import person_features
    from gipgraph.net.features import rot_to_6d

    _, ck = load_estimator(weights)
    priors = []
    for person, own in zip(session.people, session.own_ranges()):
        _, ori = person_features(person, own)
        n = len(person.t)
        mean = np.broadcast_to(rot_to_6d(ck["mean_pose"][1:]).reshape(1, -1), (n, 138))
        pose = matrix_to_aa(np.concatenate([ori[:, 5][:, None], _local_rotations(mean)], axis=1))
        st = body.forward_np(pose, None, None, mesh=False)
        out = NetOutput(off=np.einsum("nji,nsj->nsi", ori[:, 5], st.sensors - st.joints[:, :1]).reshape(n, 18),
                        off_logvar=np.full((n, 18), np.log(0.1**2)), rot=mean, vel=np.zeros((n, 3)),
                        vel_logvar=np.full((n, 3), np.log(0.5**2)), contact=np.ones((n, 2)))
        priors.append(to_prior(person.id, person.t, ori, out, body))
    return with_imu(priors, session)
