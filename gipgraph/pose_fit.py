"""Each person's pose fitted to what their own sensors measure.

A network guesses the whole pose, and on motion unlike its training data it guesses badly; but
the sensors measure parts of the pose outright. Two steps, per person and frame:

1. **The IMU's bones.** A sensor's orientation is its bone's global rotation (shared/FORMATS.md:
   joints 18, 19, 4, 5, 15, 0, the wrist sensors taking the forearm's): the forearms, shins and
   head take the measured rotation, their parents keep the guessed one, their children (hands,
   feet) their guessed local rotation.
2. **The same-person ranges.** The hips and shoulders (`FIT_JOINTS`, the joints of the SIP error)
   carry no sensor, but they place the knees and elbows, and so the knee and wrist sensors
   whose distances to the pelvis, the head and each other the radios measure. Their global
   rotations G_k = Exp(d_k) G_k^guess (per frame) and the body shape beta (per person) minimise

       sum_rows rho((|s_a - s_b| - d) / range_sigma)             (Huber, every same-person range)
     + sum_k |d_k|^2 / (2 angle_sigma^2)                          (the guess, as a prior)
     + sum_k |Exp(d_k)^T u_k - w_k|^2 / (2 hinge_sigma^2)         (knees and elbows bend on one axis)
     + sum_k |d_k(n+1) - d_k(n)|^2 / (2 smooth_sigma^2 dt)         (a random walk between frames)
     + |beta|^2 / (2 shape_sigma^2)                               (SMPL's shape prior)

   while every other joint keeps its global rotation (the forearm stays what its IMU says). The
   hinge term: a knee's local rotation G_hip^T G_shin keeps its axis a (HINGE_AXES) fixed iff
   Exp(d)^T u = w with u = G_shin a and w = G_hip^guess a. Under a measured shin that leaves the
   hip one free angle, which the ranges (and the guess) pick. The shape matters as much: fitted
   to the mean body's sensors, people of other shapes get bent joints (docs/pipeline.md has the
   figures).
   Optionally (`shift_fit_sigma_m`, off by default: config.py has why), with the pose then held,
   each sensor's shift off its model point (a strap sits a centimetre or two away from where the
   model puts it, a constant o_s in its IMU's frame) is fitted to the same rows, s_a + G_a o_a,
   with a Gaussian prior on o; the graph's sensor offsets include it. Fitted together with the
   pose, the shifts made the pose worse (the development network's unseen clips: SIP 10.2 ->
   17.7 deg).
   By default (`acc_sigma_m`, 0 switches it off: config.py has the measurements) the IMUs'
   accelerations join the sum: each bone sensor's free acceleration less the pelvis sensor's,
   integrated twice over frames n - L .. n + L (`sensor_motion`), is what its position from the
   pelvis sensor, q = s - s_pelvis, moved in that time,

     + sum_n rho((q(n+L) - 2 q(n) + q(n-L) - m(n)) / acc_sigma)  (Huber, per axis; L = acc_lag)

   A hip or shoulder guessed wrong moves its knee or wrist sensor otherwise than its
   accelerometer measured, on any motion, where the ranges bound only the distances. Where the
   accelerations are themselves second differences of positions over +- k frames
   (`acc_smooth`, the convention of IMU data synthesised from motion capture: k = 4 at 60 Hz),
   they are the second differences of the positions smoothed by a triangle of 2k - 1 frames,
   and q is smoothed the same way: fitted as if they were the instantaneous accelerations, the
   limbs' swing came out smaller than it is and the sensors about a centimetre low.
   The spine, neck and collars (`TORSO`) carry no sensor either, but the shoulders and the head
   hang from them. With `torso_sigma_deg` (on by default; config.py has the measurements) their
   global rotations turn together by one more correction per frame, Exp(d_T) G_k^guess, with a
   prior and the same random walk as the others':

     + |d_T|^2 / (2 torso_sigma^2) + |d_T(n+1) - d_T(n)|^2 / (2 smooth_sigma^2 dt)

   On motion the network knows its torso is the better one; on motion it does not, the torso it
   guesses bends the shoulders and the head out of place, and the head's and wrists'
   accelerations against the pelvis say by how much (before the accelerations' term, a torso
   fitted to the ranges alone made unseen motion worse: docs/realistic_noise.md). Which of the
   two a frame is, the network's misreading says (`misreading_deg`: the mean angle between its
   sensor bones and their IMUs, a few degrees on motion it knows, 15-25 on motion it does not):
   with `torso_gate_deg` the torso's prior sigma is torso_sigma times min(1, m / torso_gate_deg)
   (at least TORSO_GATE_FLOOR of it: `torso_shares`), m that angle averaged over about a second.

Linear blend skinning makes this cheap: without pose correctives a sensor point is linear in the
joints' global rotations, s = J_0 + sum_k G_k c_k with c_k fixed by the rest pose
(`skin_coefficients`) and linear in the shape (`ShapeBasis`), so a fitted joint moves the sensors
by (Exp(d_k) - I) G_k c_k(beta). A real SMPL
file's pose correctives move its vertices by millimetres; they are left out of the fit.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from gipgraph.constants import FOOT_JOINTS, SENSOR_ORIENTATION_JOINTS, SIP_JOINTS, SMPL_PARENTS, WORKING_FPS
from gipgraph.geometry import floor_height, frames_spanning, nearest_index
from gipgraph.graph.config import PoseFitConfig
from gipgraph.inertial import INERTIAL_SENSORS, PELVIS, body_inertial_trans  # PELVIS: the last sensor, after the bone sensors
from gipgraph.rotations import aa_to_matrix, geodesic_deg, global_rotations, matrix_to_aa, moving_average
from gipgraph.runtime import one_blas_thread, thread_map, torch_threads

FIT_JOINTS: tuple[int, ...] = SIP_JOINTS  # hips and shoulders
# The hinge below each fitted joint (knees, elbows: SMPL 4, 5, 18, 19) and its axis in the joint's
# own frame: a knee bends about x, an elbow about y (SMPL's rest frame; the real clips of
# shared/motions and the procedural generator bend them about exactly these axes).
HINGES: tuple[int, ...] = (4, 5, 18, 19)
HINGE_AXES = np.array([[1.0, 0, 0], [1.0, 0, 0], [0, 1.0, 0], [0, 1.0, 0]])
FIT_CHUNK = 3600  # frames per fit (60 s at 60 Hz)
# The spine, neck and collars: no sensor, but the shoulders and the head hang from them. With
# cfg.torso_sigma_deg they turn together, by one correction per frame (the module docstring).
TORSO: tuple[int, ...] = (3, 6, 9, 12, 13, 14)
IMU_BONES: tuple[int, ...] = SENSOR_ORIENTATION_JOINTS[:5]  # forearms, shins, head (the root is already the pelvis IMU's)


def skin_coefficients(rest_joints: np.ndarray, sensor_rest: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """(6, 24, 3) c such that sensor s = J_0 + sum_k G_k c[s, k] for global rotations G (24, 3, 3).

    rest_joints (24, 3), sensor_rest (6, 3): the rest pose; weights (6, 24): the sensors' skinning
    weights. Each vertex is sum_j w_j (G_j (v - J_j) + p_j), and each joint p_j = J_0 plus
    G_parent(a) (J_a - J_parent(a)) over the bones a on its path from the root.
    """
    c = weights[:, :, None] * (sensor_rest[:, None] - rest_joints[None])
    for j in range(24):
        a = j
        while SMPL_PARENTS[a] >= 0:
            parent = SMPL_PARENTS[a]
            c[:, parent] += weights[:, j, None] * (rest_joints[a] - rest_joints[parent])
            a = parent
    return c


@dataclass(frozen=True)
class ShapeBasis:
    """Skinning coefficients of the sensors as a function of body shape: c(beta) = c + beta . dc
    (SMPL's joints and vertices are linear in beta, so is `skin_coefficients`)."""

    c: np.ndarray  # (6, 24, 3) the mean shape
    dc: np.ndarray  # (B, 6, 24, 3) per shape coefficient
    root: np.ndarray  # (3,) the mean shape's root joint
    droot: np.ndarray  # (B, 3) the root joint's change per shape coefficient

    def at(self, betas: np.ndarray | None) -> np.ndarray:
        """(6, 24, 3) the coefficients of shape `betas` (B,) (None: the mean)."""
        return self.c if betas is None else self.c + np.einsum("i,isja->sja", betas, self.dc)

    def sensors(self, glob: np.ndarray, betas: np.ndarray | None = None) -> np.ndarray:
        """(N, 6, 3) sensor points minus the translation of shape `betas` (None: the mean) at
        global rotations glob (N, 24, 3, 3): that shape's root joint (a real SMPL's pelvis moves
        with the shape by centimetres) plus the rotated coefficients."""
        root = self.root if betas is None else self.root + betas @ self.droot
        return root + np.einsum("nkab,skb->nsa", glob, self.at(betas))


def shape_basis(body) -> ShapeBasis:
    """The body model's `ShapeBasis` (its sensor vertices, all its shape directions)."""
    smpl = body.smpl
    ids = body.sensor_vertices
    weights = smpl.lbs_weights[ids].double().numpy()
    dirs = smpl.shapedirs[ids].double().numpy()  # (6, 3, B)
    rest = body.rest_joints()
    c = skin_coefficients(rest, smpl.v_template[ids].double().numpy(), weights)
    moved = [body.rest_joints(np.eye(dirs.shape[-1])[i]) - rest for i in range(dirs.shape[-1])]
    dc = np.stack([skin_coefficients(d, dirs[..., i], weights) for i, d in enumerate(moved)])
    return ShapeBasis(c, dc, rest[0], np.stack([d[0] for d in moved]))


def with_imu_bones(local: np.ndarray, ori: np.ndarray) -> np.ndarray:
    """Local rotations (N, 24, 3, 3) whose sensor bones have their IMU's global rotation
    (ori (N, 6, 3, 3), sensor columns in SENSOR_NAMES order); every other local rotation kept."""
    local = local.copy()
    glob = global_rotations(local, SMPL_PARENTS)
    for s, j in enumerate(IMU_BONES):
        local[:, j] = np.swapaxes(glob[:, SMPL_PARENTS[j]], -1, -2) @ ori[:, s]
    return local


def bone_to_imu(local: np.ndarray, ori: np.ndarray) -> np.ndarray:
    """(N, 5, 3, 3) bone^T IMU of each sensor bone (forearms, shins, head): the rotation from the
    bone that local rotations (N, 24, 3, 3) give it to its IMU's orientation (ori (N, 6, 3, 3));
    the identity where the two agree."""
    bones = global_rotations(local, SMPL_PARENTS)[:, list(IMU_BONES)]  # (N, 5, 3, 3)
    return np.swapaxes(bones, -1, -2) @ ori[:, :5]


TORSO_GATE_FLOOR = 0.1  # the least share of torso_sigma_deg the gate leaves (pose.torso_gate_deg)


def misreading_deg(local: np.ndarray, ori: np.ndarray) -> np.ndarray:
    """(N,) how far a pose misreads the motion: the mean angle (deg) between its sensor bones
    (local rotations (N, 24, 3, 3)) and their IMUs (ori (N, 6, 3, 3))."""
    return geodesic_deg(bone_to_imu(local, ori), np.eye(3)).mean(axis=1)


MOUNT_TAU_S = 1.0  # s: how long the network's error on a bone stays correlated (one sample per this)


def estimate_mounts(local: np.ndarray, ori: np.ndarray, t: np.ndarray, sigma_deg: float) -> np.ndarray:
    """(5, 3, 3) how each bone sensor sits on its bone (IMU = bone @ M), from the guessed pose's
    local rotations (N, 24, 3, 3) and the IMU orientations ori (N, 6, 3, 3) over times t (N,).

    Per sensor the mean rotation of bone^T IMU over the frames (the guess errs around the truth;
    a mount is constant), shrunk toward none as a Gaussian prior of std sigma_deg on the mount
    meets a mean of (duration / MOUNT_TAU_S) samples with the frames' scatter about it: a guess
    that is wrong in one direction for long stretches (unfamiliar motion) scatters, and is
    believed less."""
    from scipy.spatial.transform import Rotation

    rel = bone_to_imu(local, ori)
    rel = rel[np.isfinite(rel).all(axis=(1, 2, 3))]
    n_eff, prior = max(1.0, (t[-1] - t[0]) / MOUNT_TAU_S), np.radians(sigma_deg) ** 2
    out = np.broadcast_to(np.eye(3), (5, 3, 3)).copy()
    for s in range(5 if len(rel) else 0):
        frames = Rotation.from_matrix(rel[:, s])
        mean = frames.mean()
        scatter = np.mean((frames * mean.inv()).magnitude() ** 2)  # rad^2
        out[s] = Rotation.from_rotvec(mean.as_rotvec() * prior / (prior + scatter / n_eff)).as_matrix()
    return out


def to_local(glob: np.ndarray) -> np.ndarray:
    """Global rotations (N, 24, 3, 3) -> local ones."""
    parents = np.swapaxes(glob[:, [max(p, 0) for p in SMPL_PARENTS]], -1, -2)
    local = parents @ glob
    local[:, 0] = glob[:, 0]
    return local


def fit_joints(glob: np.ndarray, t: np.ndarray, ranges, shape: ShapeBasis, cfg: PoseFitConfig,
               betas: np.ndarray | None = None, walk_from: tuple[np.ndarray, float] | None = None,
               iterations: int | None = None, acc: np.ndarray | None = None,
               torso_scale: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(global rotations (N, 24, 3, 3) with FIT_JOINTS fitted, and with cfg.torso_sigma_deg the
    TORSO turned, the body shape betas (B,), each sensor's shift off its model point (N, 6, 3),
    world frame) to the same-person ranges (t, sensor a, sensor b, d) (step 2 of the module
    docstring); glob the rotations to start from, t (N,) the frames' times; `betas` given: that
    shape, held fixed. The shifts are zero unless `cfg.shift_fit_sigma_m`. `walk_from`: (the
    corrections d (F, 3) of the frame before these, or (F + 1, 3) with the torso's d_T last, and
    its time): the random walk starts from it, and so does the search (`fitted_corrections`
    gives a fit's; the frames that follow a fit are fitted on from it). `iterations`: L-BFGS's
    (default cfg.iterations). `torso_scale` (N,): the torso's prior sigma per frame as a share
    of cfg.torso_sigma_deg (`fit_pose`'s gate), or None: all of it."""
    import torch
    from smplx.lbs import batch_rodrigues

    rt, ra, rb, rd = ranges
    n, fk, nb = len(glob), len(FIT_JOINTS), len(shape.dc)
    if n < (1 if walk_from is not None else 2):
        return glob, np.zeros(nb) if betas is None else betas, np.zeros((n, len(SENSOR_ORIENTATION_JOINTS), 3))
    T = lambda x: torch.as_tensor(x, dtype=torch.float64)  # noqa: E731
    frame = torch.as_tensor(nearest_index(t, rt))
    ra, rb, rd = torch.as_tensor(ra), torch.as_tensor(rb), T(rd)
    fit = list(FIT_JOINTS)
    torso = list(TORSO) if cfg.torso_sigma_deg > 0 else []  # turned together by Exp(d_T)
    rest = [k for k in range(len(SMPL_PARENTS)) if k not in fit and k not in torso]
    g = T(glob[:, fit])  # (N, F, 3, 3)
    # sensors minus J_0 = sum_{k not fitted} G_k c_k(beta) + sum_{k fitted} Exp(d_k) G_k c_k(beta),
    # c linear in beta. Sums over joints of R_k x_sk as matmuls: torch.einsum costs ~0.3 ms a
    # call on small tensors. Coefficients x (6, K, 3) go in as (3K, 6); a sum over all K is one
    # product of the rotations side by side (N, 3, 3K) and x, a single mm whose backward to x
    # (the shape) is one more. (Formed as the guess's sensors plus (Exp(d_k) - I) times a lever
    # per frame, the levers' gradient was a batched product per frame: 2 people x 30 s took
    # 10.3 s of CPU against 7.1.)
    G, c, dc = T(glob), T(shape.c), T(shape.dc)
    along = lambda x: x.permute(1, 2, 0).reshape(-1, x.shape[0])  # noqa: E731  (6, K, 3) -> (3K, 6)
    side = lambda r: r.permute(0, 2, 1, 3).reshape(len(r), 3, -1)  # noqa: E731  (N, K, 3, 3) -> (N, 3, 3K)
    shaped = lambda b, d: (b @ d.reshape(nb, -1)).reshape(d.shape[1:])  # noqa: E731  sum_i beta_i d_i
    rows = side(G[:, rest])  # (N, 3, 3(24 - F))
    # What the shape adds, sum_i beta_i dc_ik, is formed from the shape's sum (6, K, 3) each
    # call, not read from the sensors of every shape direction (B, N, 6, 3).
    c_rest, c_fit, dc_rest, dc_fit = c[:, rest], c[:, fit], dc[:, :, rest], dc[:, :, fit]
    rows_torso, c_torso, dc_torso = side(G[:, torso]), c[:, torso], dc[:, :, torso]
    # hinge axis of each child as its own bone holds it (u) and as the fitted joint does (w): the
    # child's local rotation R_k^T G_child keeps its axis iff Exp(d)^T u = w
    u = T(np.einsum("nkab,kb->nka", glob[:, list(HINGES)], HINGE_AXES))[..., None]  # (N, F, 3, 1)
    w = T(np.einsum("nkab,kb->nka", glob[:, fit], HINGE_AXES))[..., None]  # (N, F, 3, 1)
    dt = T(np.maximum(np.diff(t), 1e-3))[:, None, None]  # (N-1, 1, 1)
    angle, smooth, hinge = (np.radians(x) for x in (cfg.angle_sigma_deg, cfg.smooth_sigma_deg, cfg.hinge_sigma_deg))
    torso_sigma = np.radians(cfg.torso_sigma_deg)
    if torso_scale is not None:
        torso_sigma = T(torso_sigma * np.asarray(torso_scale, dtype=np.float64))[:, None]  # (N, 1)
    delta = torch.zeros(n, fk, 3, dtype=torch.float64)
    delta_torso = torch.zeros(n, 3, dtype=torch.float64)
    before = before_torso = None  # where the walks start: the frame before these, if any
    if walk_from is not None:
        before, dt0 = T(walk_from[0]), T(max(float(t[0] - walk_from[1]), 1e-3))
        carried = bool(torso) and len(before) > fk  # the torso's d_T, where the frame before had one
        before, before_torso = before[:fk], before[fk] if carried else torch.zeros(3, dtype=torch.float64)
        delta[:], delta_torso[:] = before, before_torso
    delta.requires_grad_(True)
    delta_torso.requires_grad_(bool(torso))
    free_shape = cfg.fit_shape and betas is None
    betas = torch.zeros(nb, dtype=torch.float64) if betas is None else T(betas)
    betas.requires_grad_(free_shape)
    # Each sensor's shift off its model point (a strap sits a centimetre or two away), constant
    # in its IMU's frame over the chunk: G_s o_s in the world. Fitted after the pose, with the
    # pose held (fitted together, the pose came out worse: module docstring).
    shifted = cfg.shift_fit_sigma_m > 0
    shift = torch.zeros(len(SENSOR_ORIENTATION_JOINTS), 3, dtype=torch.float64)
    Gs = G[:, list(SENSOR_ORIENTATION_JOINTS)]  # (N, 6, 3, 3)
    lbfgs = lambda params, steps: torch.optim.LBFGS(params, max_iter=steps, history_size=cfg.lbfgs_history,  # noqa: E731
                                                    line_search_fn="strong_wolfe")
    opt = lbfgs([delta] + [delta_torso] * bool(torso) + [betas] * free_shape, iterations or cfg.iterations)

    def unfitted_and_coefficients():
        """(the sensors' sum over the joints not fitted (N, 3, 6), the fitted joints'
        coefficients (3F, 6)) at the shape betas."""
        return rows @ along(c_rest + shaped(betas, dc_rest)), along(c_fit + shaped(betas, dc_fit))

    def torso_sensors():
        """(N, 3, 6) the torso joints' share of the sensors at the shape betas."""
        return rows_torso @ along(c_torso + shaped(betas, dc_torso))

    held = None if free_shape else unfitted_and_coefficients()  # a held shape: formed once
    held_torso = None if free_shape or not torso else torso_sensors()
    moved = None  # the accelerations' term: none where it is off or the frames are too few for one window
    if acc is not None and cfg.acc_sigma_m > 0:
        motion, usable = sensor_motion(acc, t, cfg.acc_lag, cfg.acc_smooth)
        if len(motion):
            moved, moving = T(motion), T(usable.astype(np.float64))[..., None]  # (M, 5, 3), (M, 5, 1)
            lag, smoothing = cfg.acc_lag, T(smoothing_weights(cfg.acc_smooth))

    def walked(d, start):
        """sum_n |d(n+1) - d(n)|^2 / dt (and |d(0) - start|^2 / dt0 after a frame before) of
        corrections d (N, ...): a random walk's cost times 2 smooth^2."""
        steps = dt if d.dim() == 3 else dt[:, :, 0]  # (N-1, 1, 1) for the hips', (N-1, 1) for the torso's
        total = ((d[1:] - d[:-1]) ** 2 / steps).sum()
        return total if walk_from is None else total + ((d[0] - start) ** 2).sum() / dt0

    def huber(r):  # Huber's rho at cfg.huber_k of each whitened residual r
        a = r.abs()
        return torch.where(a < cfg.huber_k, 0.5 * r**2, cfg.huber_k * (a - 0.5 * cfg.huber_k))

    def cost():
        for v in (delta, betas, shift, delta_torso):
            v.grad = None
        rot = batch_rodrigues(delta.reshape(-1, 3)).reshape(n, fk, 3, 3)  # (N, F, 3, 3)
        unfitted, coefficients = held or unfitted_and_coefficients()
        s = unfitted + side(rot @ g) @ coefficients
        prior_torso = 0.0
        if torso:  # the torso's share turned by its correction, the guess as a prior, a random walk
            s = s + batch_rodrigues(delta_torso) @ (torso_sensors() if held_torso is None else held_torso)
            walk_torso = walked(delta_torso, before_torso)  # (formed first: autograd sums in that order)
            prior_torso = (delta_torso**2 / (2 * torso_sigma**2)).sum() + walk_torso / (2 * smooth**2)
        s = s.transpose(-1, -2)  # (N, 6, 3)
        prior_shift = 0.0
        if shifted:
            s = s + (Gs @ shift[..., None])[..., 0]
            prior_shift = (shift**2).sum() / (2 * cfg.shift_fit_sigma_m**2)
        r = (torch.linalg.norm(s[frame, ra] - s[frame, rb], dim=-1) - rd) / cfg.range_sigma  # (M,)
        walk = walked(delta, before) / (2 * smooth**2)
        bent = ((rot.transpose(-1, -2) @ u - w) ** 2).sum() / (2 * hinge**2)
        total = (huber(r).sum() + (delta**2).sum() / (2 * angle**2) + walk + bent + (betas**2).sum() / (2 * cfg.shape_sigma**2)
                 + prior_shift + prior_torso)
        if moved is not None:
            q = s[:, :PELVIS] - s[:, PELVIS:]  # (N, 5, 3) each sensor from the pelvis sensor
            kept = len(q) - len(smoothing) + 1
            q = sum(wj * q[j:j + kept] for j, wj in enumerate(smoothing))  # as the accelerometers smoothed it
            e = (q[2 * lag:] - 2 * q[lag:-lag] + q[:-2 * lag] - moved) / cfg.acc_sigma_m
            total = total + (moving * huber(e)).sum()
        total.backward()
        return total

    # Small tensors: 2 people x 30 s took 4.9 s on one thread, 11.0 on two, beside another job.
    # The setting is this thread's (people fitted side by side each set their own).
    with torch_threads(1):
        opt.step(cost)
        if shifted:
            delta.requires_grad_(False)
            betas.requires_grad_(False)
            shift.requires_grad_(True)
            lbfgs([shift], cfg.iterations).step(cost)
    out = glob.copy()
    with torch.no_grad():
        out[:, fit] = (batch_rodrigues(delta.reshape(-1, 3)).reshape(n, fk, 3, 3) @ g).numpy()
        if torso:
            out[:, torso] = (batch_rodrigues(delta_torso)[:, None] @ G[:, torso]).numpy()
        shifts = (Gs @ shift[..., None])[..., 0].numpy()
    return out, betas.detach().numpy(), shifts


def smoothing_weights(smooth: int) -> np.ndarray:
    """(2 smooth - 1,) the triangle that a second difference over +- smooth frames applies to
    positions: (p[n - k] - 2 p[n] + p[n + k]) / k^2 is the unit second difference of p smoothed
    by the box of k frames convolved with itself, over k^2 (k = smooth)."""
    j = np.arange(2 * smooth - 1)
    return np.minimum(j + 1, 2 * smooth - 1 - j) / smooth**2


def sensor_motion(acc: np.ndarray, t: np.ndarray, lag: int, smooth: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """What the IMUs say each bone sensor moved against the pelvis sensor: (N - 2 (lag + smooth
    - 1), 5, 3) the free accelerations acc (N, 6, 3) less the pelvis's (or (P, ..., 5, 3) of
    acc (P, N, 6, 3) at times t (P, N): people side by side), integrated twice over
    frames c - lag .. c + lag with triangle weights (lag - |i|) dt^2, for the frames c from
    lag + smooth - 1 on; and (same, 5) whether each window is usable: steps within 1.5 dt, the
    sensor's and the pelvis's readings finite and not repeated to the bit (a dead unit's,
    gipgraph/dead_sensors.py). Where the accelerations are the positions' second differences
    over +- smooth frames (`smooth` 1: the frame's own), that is the second difference
    q[c + lag] - 2 q[c] + q[c - lag] of the positions q smoothed by `smoothing_weights`."""
    t = np.asarray(t, dtype=np.float64)
    lead, edge = t.shape[:-1], smooth - 1  # (leading axes: people side by side)
    n = t.shape[-1] - 2 * (lag + edge)
    if n <= 0:
        return np.zeros(lead + (0, PELVIS, 3)), np.zeros(lead + (0, PELVIS), dtype=bool)
    frames = (slice(None),) * len(lead) + (slice(edge, edge + n),)  # the windows' centres, along the frames' axis

    def window(x):  # (..., n, ..., 2 lag + 1) the frames about each centre
        return np.lib.stride_tricks.sliding_window_view(x, 2 * lag + 1, axis=len(lead))[frames]

    dt = np.median(np.diff(t, axis=-1), axis=-1)  # (...)
    acc = np.asarray(acc, dtype=np.float64)
    rel = acc[..., :PELVIS, :] - acc[..., PELVIS:, :]
    live = np.isfinite(acc).all(axis=-1)  # (..., N, 6)
    live[..., 1:, :] &= (acc[..., 1:, :, :] != acc[..., :-1, :, :]).any(axis=-1)
    ok = live[..., :PELVIS] & live[..., PELVIS:]  # (..., N, 5)
    gaps = np.lib.stride_tricks.sliding_window_view(np.diff(t, axis=-1), 2 * (lag + edge), axis=-1).max(axis=-1)
    steady = gaps < 1.5 * dt[..., None]  # (..., n)
    w = (lag - np.abs(np.arange(-lag, lag + 1))) * dt[..., None] ** 2  # (..., 2 lag + 1)
    # (one person's a vector: the same products, to the bit, as before people went side by side)
    moved = window(np.nan_to_num(rel)) @ (w if not lead else w[..., None, None, :, None])
    return moved if not lead else moved[..., 0], steady[..., None] & window(ok).all(axis=-1)


def _skew(v: np.ndarray) -> np.ndarray:
    """(..., 3, 3) the cross-product matrices [v]x of vectors v (..., 3)."""
    out = np.zeros(v.shape + (3,))
    out[..., 0, 1], out[..., 0, 2], out[..., 1, 2] = -v[..., 2], v[..., 1], -v[..., 0]
    return out - np.swapaxes(out, -1, -2)


def _exp(v: np.ndarray) -> np.ndarray:
    """(..., 3, 3) Exp of rotation vectors v (..., 3) by Rodrigues' formula: scipy's Rotation
    costs ~0.4 ms a call, most of a small block's Gauss-Newton step."""
    theta = np.linalg.norm(v, axis=-1)[..., None, None]
    k = _skew(v)
    tiny = theta < 1e-8
    safe = np.where(tiny, 1.0, theta)
    a, b = np.where(tiny, 1.0, np.sin(safe) / safe), np.where(tiny, 0.5, (1.0 - np.cos(safe)) / safe**2)
    return np.eye(3) + a * k + b * (k @ k)


def _log(r: np.ndarray) -> np.ndarray:
    """(..., 3) Log of rotations r (..., 3, 3); `matrix_to_aa` where a turn is near 180 deg."""
    cos = np.clip((np.trace(r, axis1=-2, axis2=-1) - 1.0) / 2.0, -1.0, 1.0)
    if (cos < -0.999).any():
        return matrix_to_aa(r)
    theta = np.arccos(cos)
    sin_axis = np.stack([r[..., 2, 1] - r[..., 1, 2], r[..., 0, 2] - r[..., 2, 0], r[..., 1, 0] - r[..., 0, 1]], -1) / 2
    return sin_axis * np.where(theta < 1e-8, 1.0, theta / np.where(theta < 1e-8, 1.0, np.sin(theta)))[..., None]


def knot_weights(n: int, every: int) -> np.ndarray:
    """(n, K) the linear interpolation of n frames' values from knots every `every` frames and at
    the last frame (every 1: the identity, a knot a frame)."""
    knots = np.unique(np.r_[np.arange(0, n, max(every, 1)), n - 1])
    return np.stack([np.interp(np.arange(n), knots, one) for one in np.eye(len(knots))], axis=1)


def acc_coefficients(lag: int, smooth: int) -> np.ndarray:
    """(2 lag + 2 smooth - 1,) the accelerations' term as weights on consecutive positions: the
    second difference at `lag` of the positions smoothed by `smoothing_weights`, so that window
    j's residual is sum_i c[i] q[j + i] - m[j] (m `sensor_motion`'s window j)."""
    second = np.zeros(2 * lag + 1)
    second[[0, lag, 2 * lag]] = 1.0, -2.0, 1.0
    return np.convolve(second, smoothing_weights(smooth))


def fit_blocks(glob: np.ndarray, t: np.ndarray, ranges: list, shape: ShapeBasis, cfg: PoseFitConfig,
               betas: np.ndarray, walk_from: list, iterations: int = 3, acc: np.ndarray | None = None,
               torso_scale: np.ndarray | None = None, knot_every: int = 1,
               start: np.ndarray | None = None, free_shape: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """`fit_joints`' cost, for P people's blocks of N frames side by side, minimised by
    Gauss-Newton in numpy (the Huber terms by reweighting, `graph.schur.robust_loss`'s weights; a
    person's step halved while it raises their cost): (their global rotations (P, N, 24, 3, 3)
    with FIT_JOINTS fitted, and with cfg.torso_sigma_deg the TORSO turned; their shapes (P, B)).
    The shapes betas are held, or with free_shape fitted from them too (the sensors are linear in
    a shape, so its columns join the knots' in the normal equations, with its prior). glob (P, N,
    24, 3, 3) the rotations to start from, t (P, N) the frames' times, per person their
    same-person ranges (t, sensor a, sensor b, d), shape betas (P, B) and walk_from (`fit_joints`;
    None: the walk starts at the block). acc (P, N, 6, 3): the free accelerations, for the
    accelerations' term (with cfg.acc_sigma_m; its windows within the block), and torso_scale (P,
    N) the torso's gate (`fit_joints`). knot_every: the corrections' steps are free every this
    many frames and linear between (`knot_weights`: a long block's solve is then of its knots,
    not its frames). start (P, N, F (+ 1), 3): the corrections to start from (default walk_from's
    at every frame). For the live fit, where torch's L-BFGS spent ~50 ms a person and block on
    autograd's overhead (tests/test_pose_fit.py checks that both find the same minimum). A
    correction turns as E <- Exp(e) E: a sensor point s = s_0 + sum_k (E_k - I) l_k moves by
    e_k x (E_k l_k), and a hinge residual E^T u - w by E^T [u]x e."""
    from scipy.linalg import cho_solve
    from scipy.sparse import csr_matrix

    from gipgraph.graph.schur import KERNEL_CODES, robust_loss

    people, n = t.shape
    fit, torso = list(FIT_JOINTS), cfg.torso_sigma_deg > 0
    fk = len(fit)
    nt = fk + torso  # the turns: the fitted joints, and the torso's
    m = 3 * nt  # a frame's variables
    g = glob[:, :, fit]
    nb = len(shape.dc)
    betas = np.array(betas, dtype=np.float64)
    side = lambda r: r.transpose(0, 1, 3, 2, 4).reshape(people, n, 3, -1)  # noqa: E731  (P, N, K, 3, 3) -> (P, N, 3, 3K)

    def placed(b):
        """(the sensors at zero corrections (PN, 3, 6), each turn's lever (PN, T, 3, 6), the
        torso's the sum of its joints') at shapes b (P, B): sums over joints as matmuls (numpy's
        einsum runs these without BLAS)."""
        coeff = shape.c + (b @ shape.dc.reshape(nb, -1)).reshape(people, *shape.c.shape)
        coeff = coeff.transpose(0, 2, 3, 1)  # (P, 24, 3, 6)
        zero = (side(glob).reshape(people, 3 * n, -1) @ coeff.reshape(people, -1, 6)).reshape(-1, 3, 6)
        # each fitted joint's lever, a product per person and joint over all frames
        lever = np.swapaxes(g, 1, 2).reshape(people, fk, -1, 3) @ coeff[:, fit]  # (P, F, 3 N, 6)
        lever = np.swapaxes(lever.reshape(people, fk, n, 3, 6), 1, 2)
        if torso:
            turned = side(glob[:, :, list(TORSO)]).reshape(people, 3 * n, -1) @ coeff[:, list(TORSO)].reshape(people, -1, 6)
            lever = np.concatenate([lever, turned.reshape(people, n, 1, 3, 6)], 2)
        return zero, lever.reshape(people * n, nt, 3, 6)

    at_zero, lever = placed(betas)
    # the sensors' change per shape coefficient at the corrections E (PN, 3, B, 6): the
    # coefficients' directions (24 x 3, B x 6) under the global rotations as corrected
    per_beta = shape.dc.transpose(2, 3, 0, 1).reshape(-1, nb * 6)
    u = np.einsum("pnkab,kb->pnka", glob[:, :, list(HINGES)], HINGE_AXES)  # (P, N, F, 3)
    w = np.einsum("pnkab,kb->pnka", g, HINGE_AXES)
    # each range's frame among all P N, its person, its ends and distance
    frame = np.concatenate([p * n + nearest_index(t[p], np.asarray(r[0])) for p, r in enumerate(ranges)]).astype(np.int64)
    ra, rb, rd = (np.concatenate([np.asarray(r[c]) for r in ranges]) for c in (1, 2, 3))
    ra, rb = ra.astype(np.int64), rb.astype(np.int64)
    owner = frame // n
    gather = csr_matrix((np.ones(len(frame)), (frame, np.arange(len(frame)))), shape=(people * n, len(frame)))
    # each row's slot among its frame's rows: a frame's blocks are then one small product of its
    # rows, side by side (P N, slots, M) (outer products per row, summed, took 4-5x as long)
    counts = np.bincount(frame, minlength=people * n)
    order = np.argsort(frame, kind="stable")
    slot = np.empty(len(frame), dtype=np.int64)
    slot[order] = np.arange(len(frame)) - (np.cumsum(counts) - counts)[frame[order]]
    huber, huber_k = np.full(len(rd), KERNEL_CODES["huber"]), np.full(len(rd), cfg.huber_k)  # each row's M-estimator
    angle, smooth, hinge = (np.radians(x) for x in (cfg.angle_sigma_deg, cfg.smooth_sigma_deg, cfg.hinge_sigma_deg))
    # the priors' information per frame and variable (P, N, T, 1): the torso's gated by torso_scale
    info = np.full((people, n, nt, 1), 1.0 / angle**2)
    if torso:
        scale = np.ones((people, n)) if torso_scale is None else np.asarray(torso_scale, dtype=np.float64)
        info[:, :, fk, 0] = 1.0 / (np.radians(cfg.torso_sigma_deg) * scale) ** 2
    # the random walk: link_n |d_n - d_(n-1)|^2 / 2, d_(-1) walk_from's (link 0 without one); a
    # frame before without the torso's d_T starts the torso's walk at zero
    before = np.zeros((people, nt, 3))
    for p, wf in enumerate(walk_from):
        if wf is not None:
            before[p, :min(nt, len(wf[0]))] = np.asarray(wf[0], dtype=np.float64)[:nt]
    first = np.array([np.nan if wf is None else wf[1] for wf in walk_from])
    link = np.nan_to_num(1.0 / (np.maximum(np.diff(t, axis=1, prepend=first[:, None]), 1e-3) * smooth**2))  # (P, N)
    knots = knot_weights(n, knot_every)  # (N, K)
    k_n = knots.shape[1]
    # a frame's block goes to its two knots (linear interpolation): with these weights to each
    # knot with itself (N, K) and with the next (N, K - 1)
    own, next_ = knots**2, knots[:, :-1] * knots[:, 1:]
    walk = np.zeros((people, n, n))  # the walk's information between frames, then between knots
    walk[:, np.arange(n), np.arange(n)] = link + np.pad(link[:, 1:], ((0, 0), (0, 1)))
    walk[:, np.arange(1, n), np.arange(n - 1)] = walk[:, np.arange(n - 1), np.arange(1, n)] = -link[:, 1:]
    between = knots.T @ walk @ knots  # (P, K, K)
    walk = np.zeros((people, k_n, m, k_n, m))
    for a in range(m):  # the same for each variable
        walk[:, :, a, :, a] = between
    walk = walk.reshape(people, k_n * m, k_n * m)
    # The accelerations' term: per window j, bone sensor and axis, e = (sum_i c_i q[j + i] - moved_j)
    # / acc_sigma (q each bone sensor from the pelvis sensor), weighted 0 where a window is unusable
    timed = acc is not None and cfg.acc_sigma_m > 0 and n > 2 * (cfg.acc_lag + cfg.acc_smooth - 1)
    if timed:
        coef = acc_coefficients(cfg.acc_lag, cfg.acc_smooth)
        windows = n - len(coef) + 1
        conv = np.zeros((windows, n))  # (W, N) window j's weights on the frames' q, over acc_sigma
        for i, c in enumerate(coef):
            conv[np.arange(windows), np.arange(windows) + i] = c / cfg.acc_sigma_m
        moved, usable = sensor_motion(acc, t, cfg.acc_lag, cfg.acc_smooth)  # (P, W, 5, 3), (P, W, 5)
        moved = moved / cfg.acc_sigma_m
        usable = np.repeat(usable[..., None], 3, axis=-1).astype(np.float64)
        acc_kernel = np.full(moved.size, KERNEL_CODES["huber"]), np.full(moved.size, cfg.huber_k)
        # Which turns move each bone sensor against the pelvis sensor (a wrist: its shoulder and
        # the torso, with the stand-in's skinning), and so which of the knots' variables its
        # windows reach: the term's Jacobian is formed per sensor, on those alone.
        reach = np.abs(shape.c).sum(-1) + np.abs(shape.dc).sum((0, -1))  # (6, 24)
        moves = np.stack([reach[:, k] for k in fit] + [reach[:, list(TORSO)].sum(1)] * torso) > 0  # (T, 6)
        groups = []
        for s in range(PELVIS):
            turns = np.flatnonzero(moves[:, s] | moves[:, PELVIS])
            cols = (np.arange(k_n)[:, None, None] * m + 3 * turns[:, None] + np.arange(3)).ravel()
            # (and their entries in the normal matrix, flat)
            groups.append((turns, cols, (cols[:, None] * (k_n * m) + cols).ravel()))
        # window j's weights on frame n's knot k (W K, N): the term's rows on the knots in one product
        conv_knots = (conv[:, None, :] * knots.T[None]).reshape(-1, n)
    d = np.repeat(before[:, None], n, axis=1) if start is None else np.array(start, dtype=np.float64)[:, :, :nt]
    E = _exp(d)

    def residuals(E, d, b, at_zero, lever):
        """(cost per person (P,), each range's unit vector, whitened residual and weight, the
        walk's steps (P, N, T, 3), the hinges' residuals (P, N, F, 3), the accelerations'
        residuals (P, W, 5, 3) and weights, or None) at corrections E (their rotation vectors d)
        and shapes b (`placed(b)`: at_zero, lever)."""
        s = at_zero + (E.reshape(-1, nt, 3, 3) - np.eye(3)).transpose(0, 2, 1, 3).reshape(-1, 3, m) @ lever.reshape(-1, m, 6)
        diff = s[frame, :, ra] - s[frame, :, rb]  # (M, 3)
        dist = np.linalg.norm(diff, axis=-1)
        r = (dist - rd) / cfg.range_sigma
        rho, weight = robust_loss(r, huber, huber_k)
        step = np.diff(d, axis=1, prepend=before[:, None])
        bent = (E[:, :, :fk] * u[..., None]).sum(-2) - w  # E^T u - w
        total = np.bincount(owner, rho, people) + 0.5 * ((info * d**2).sum((1, 2, 3))
                                                         + (link[..., None, None] * step**2).sum((1, 2, 3))
                                                         + (bent**2).sum((1, 2, 3)) / hinge**2)
        if free_shape:
            total = total + 0.5 * (b**2).sum(1) / cfg.shape_sigma**2
        e = acc_weight = None
        if timed:
            q = s.reshape(people, n, 3, 6)
            q = np.swapaxes(q[..., :PELVIS] - q[..., PELVIS:], -1, -2).reshape(people, n, -1)  # (P, N, 15)
            e = (conv @ q).reshape(moved.shape) - moved
            acc_rho, acc_weight = robust_loss(e.ravel(), *acc_kernel)
            acc_weight = acc_weight.reshape(e.shape) * usable
            total = total + (acc_rho.reshape(e.shape) * usable).sum((1, 2, 3))
        return total, diff / np.maximum(dist, 1e-12)[:, None], r, weight, step, bent, e, acc_weight

    def corrected(E):
        """(P, N, 24, 3, 3) the global rotations with corrections E."""
        out = glob.copy()
        out[:, :, fit] = E[:, :, :fk] @ g
        if torso:
            out[:, :, list(TORSO)] = E[:, :, fk:] @ glob[:, :, list(TORSO)]
        return out

    def with_shape(big, grad, E, wj, acc_jacobians):
        """The normal equations (P, KM, KM), (P, KM) with the shapes' columns after the knots':
        their prior, and the ranges' and the accelerations' rows at the residuals of E (unit, r,
        weight, e, acc_weight as the loop last set them; the sensors' change per shape
        coefficient from `per_beta`). wj: the ranges' weighted rows on a frame's variables,
        acc_jacobians the term's on the knots'."""
        ds = (side(corrected(E)) @ per_beta).reshape(people * n, 3, nb, 6)  # (PN, 3, B, 6)
        jb = np.einsum("mab,ma->mb", ds[frame, :, :, ra] - ds[frame, :, :, rb], unit) / cfg.range_sigma  # (M, B)
        wjb = weight[:, None] * jb

        def per_frame(x):  # (P, N, ...) the rows' x (M, ...) summed per frame
            return np.asarray(gather @ x.reshape(len(x), int(np.prod(x.shape[1:])))).reshape(people, n, *x.shape[1:])

        bb = per_frame(wjb[:, :, None] * jb[:, None]).sum(1) + np.eye(nb) / cfg.shape_sigma**2  # (P, B, B)
        xb = np.einsum("nk,pnab->pkab", knots, per_frame(wj[:, :, None] * jb[:, None])).reshape(people, -1, nb)
        gb = per_frame(wjb * r[:, None]).sum(1) + betas / cfg.shape_sigma**2  # (P, B)
        if timed:
            q = ds.reshape(people, n, 3, nb, 6)
            for s in range(PELVIS):  # a bone sensor's q = s - s_pelvis, through the term's windows
                jab = (conv @ (q[..., s] - q[..., PELVIS]).reshape(people, n, -1)).reshape(people, -1, nb)  # (P, 3 W, B)
                wa = acc_weight[:, :, s].reshape(people, -1, 1)
                bb += np.swapaxes(jab, 1, 2) @ (wa * jab)
                gb += (np.swapaxes(jab, 1, 2) @ (wa * e[:, :, s].reshape(people, -1, 1)))[..., 0]
                if s in acc_jacobians:
                    xb[:, groups[s][1]] += np.swapaxes(acc_jacobians[s], 1, 2) @ (wa * jab)
        return np.block([[big, xb], [np.swapaxes(xb, 1, 2), bb]]), np.concatenate([grad, gb], 1)

    cost, unit, r, weight, step, bent, e, acc_weight = residuals(E, d, betas, at_zero, lever)
    for iteration in range(iterations):
        # ranges: de_i/de_k = ((E_k l_ka - E_k l_kb) x u_i) / range_sigma, at Huber's weight
        turned = E.reshape(-1, nt, 3, 3) @ lever  # (PN, T, 3, 6)
        jac = (np.cross(turned[frame, :, :, ra] - turned[frame, :, :, rb], unit[:, None]) / cfg.range_sigma).reshape(len(r), m)
        wj = weight[:, None] * jac
        rows = np.zeros((people * n, counts.max(initial=0), m))
        rows[frame, slot] = np.sqrt(weight)[:, None] * jac
        blocks = (np.swapaxes(rows, 1, 2) @ rows).reshape(people, n, nt, 3, nt, 3)
        grad = np.asarray(gather @ (wj * r[:, None])).reshape(people, n, nt, 3)
        # the hinges: de/de_k = E_k^T [u_k]x
        hj = np.swapaxes(E[:, :, :fk], -1, -2) @ _skew(u)  # (P, N, F, 3, 3)
        for k in range(nt):
            blocks[:, :, k, :, k, :] += np.eye(3) * info[:, :, k, :, None]
            if k < fk:
                blocks[:, :, k, :, k, :] += np.swapaxes(hj[:, :, k], -1, -2) @ hj[:, :, k] / hinge**2
        grad[:, :, :fk] += (hj * bent[..., None]).sum(-2) / hinge**2  # hj^T bent
        grad += info * d + link[..., None, None] * step
        grad[:, :-1] -= link[:, 1:, None, None] * step[:, 1:]
        # frames to knots: H = K^T H_frames K, g = K^T g_frames (K: `knots`)
        blocks = blocks.reshape(people, n, m, m)
        big = walk.copy()
        grid = big.reshape(people, k_n, m, k_n, m)
        at = np.arange(k_n)
        by_frame = blocks.transpose(1, 0, 2, 3).reshape(n, -1)  # (numpy's einsum runs without BLAS)
        grid[:, at, :, at, :] += (own.T @ by_frame).reshape(k_n, people, m, m)
        above = (next_.T @ by_frame).reshape(k_n - 1, people, m, m)
        grid[:, at[:-1], :, at[1:], :] += above
        grid[:, at[1:], :, at[:-1], :] += np.swapaxes(above, -1, -2)
        grad = np.einsum("nk,pna->pka", knots, grad.reshape(people, n, m)).reshape(people, -1)
        acc_jacobians = {}  # per bone sensor, its windows' rows on its turns' knots (P, 3 W, K 3 t)
        if timed:
            # a bone sensor's q = s - s_pelvis moves by e_k x (E_k l_k - E_k l_k,pelvis): dq/de_k = -[that]x
            lean = np.swapaxes(turned[..., :PELVIS] - turned[..., PELVIS:], -1, -2).reshape(people, n, nt, PELVIS, 3)
            flat = big.reshape(people, -1)
            for s, (turns, cols, entries) in enumerate(groups):
                if not len(turns):
                    continue
                dq = -_skew(lean[:, :, turns, s]).transpose(1, 0, 3, 2, 4)  # (N, P, 3, t, 3): dq_a / de_(t, b)
                jac_acc = (conv_knots @ dq.reshape(n, -1)).reshape(-1, k_n, people, 3, 3 * len(turns))  # (W, K, P, 3, 3 t)
                jac_acc = jac_acc.transpose(2, 0, 3, 1, 4).reshape(people, -1, len(cols))  # (P, 3 W, K 3 t)
                wa = acc_weight[:, :, s].reshape(people, -1, 1)
                flat[:, entries] += (np.swapaxes(jac_acc, 1, 2) @ (wa * jac_acc)).reshape(people, -1)
                grad[:, cols] += (np.swapaxes(jac_acc, 1, 2) @ (wa * e[:, :, s].reshape(people, -1, 1)))[..., 0]
                acc_jacobians[s] = jac_acc
        if free_shape:
            big, grad = with_shape(big, grad, E, wj, acc_jacobians)
        chol = np.linalg.cholesky(big)
        solved = np.stack([cho_solve((c, True), g) for c, g in zip(chol, grad)])
        delta = (knots @ -solved[:, :k_n * m].reshape(people, k_n, m)).reshape(people, n, nt, 3)
        step_b = -solved[:, k_n * m:] if free_shape else np.zeros_like(betas)  # (P, B)
        better = np.zeros(people, dtype=bool)
        for _ in range(4):  # a person's step halved while it raises their cost
            E_try, b_try = _exp(delta) @ E, betas + step_b
            d_try = _log(E_try)
            lower = residuals(E_try, d_try, b_try, *(placed(b_try) if free_shape else (at_zero, lever)))[0] <= cost
            take = lower & ~better
            E[take], d[take], betas[take] = E_try[take], d_try[take], b_try[take]
            better |= lower
            if better.all():
                break
            delta[better], step_b[better] = 0.0, 0.0
            delta /= 2
            step_b /= 2
        if not better.any() or iteration == iterations - 1:
            break
        was = cost
        if free_shape:
            at_zero, lever = placed(betas)
        cost, unit, r, weight, step, bent, e, acc_weight = residuals(E, d, betas, at_zero, lever)
        if (was - cost <= 1e-7 * cost).all():  # converged
            break
    return corrected(E), betas


def fitted_corrections(guess: np.ndarray, fitted: np.ndarray, torso: bool = False) -> np.ndarray:
    """(..., F, 3) the corrections d_k (module docstring, G_k = Exp(d_k) G_k^guess) that took
    global rotations guess (..., 24, 3, 3) to fitted ones; `torso`: (..., F + 1, 3), the torso's
    d_T last."""
    fit = list(FIT_JOINTS) + [TORSO[0]] * torso  # the torso's joints all turned by d_T
    return _log(fitted[..., fit, :, :] @ np.swapaxes(guess[..., fit, :, :], -1, -2))


def torso_shares(local: np.ndarray, ori: np.ndarray, t: np.ndarray, cfg: PoseFitConfig) -> np.ndarray | None:
    """(N,) the torso's prior sigma per frame as a share of cfg.torso_sigma_deg: the network's
    misreading (`misreading_deg` of its local rotations (N, 24, 3, 3) against the IMUs' ori (N,
    6, 3, 3)) averaged over about a second, over cfg.torso_gate_deg, between TORSO_GATE_FLOOR and
    1; None without a gate (all of it everywhere) or without a torso to fit."""
    return torso_gate(misreading_deg(local, ori), t, cfg)


def torso_gate(misread: np.ndarray, t: np.ndarray, cfg: PoseFitConfig) -> np.ndarray | None:
    """`torso_shares` of the misreading per frame misread (N,) (deg) at times t (N,)."""
    from scipy.ndimage import uniform_filter1d

    if cfg.torso_gate_deg <= 0 or cfg.torso_sigma_deg <= 0:
        return None
    mean = uniform_filter1d(misread, frames_spanning(t, 1.0), mode="nearest")  # over 1 s
    return np.clip(mean / cfg.torso_gate_deg, TORSO_GATE_FLOOR, 1.0)


def fit_pose(pose: np.ndarray, ori: np.ndarray, t: np.ndarray, ranges, shape: ShapeBasis,
             cfg: PoseFitConfig, acc: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One person's (pose (N, 24, 3) axis-angle, body shape betas, sensor shifts (N, 6, 3) off
    the model's points, see fit_joints) fitted to their IMU orientations ori (N, 6, 3, 3) and
    same-person ranges (t, sensor a, sensor b, d), frames at times t (N,)."""
    local = aa_to_matrix(np.asarray(pose, dtype=np.float64))
    betas, shifts = np.zeros(len(shape.dc)), np.zeros((len(t), len(SENSOR_ORIENTATION_JOINTS), 3))
    if cfg.mount_sigma_deg > 0:  # the IMUs as their bones would read them, without each mount
        ori = ori.copy()
        ori[:, :5] = ori[:, :5] @ np.swapaxes(estimate_mounts(local, ori, t, cfg.mount_sigma_deg), -1, -2)
    gate = torso_shares(local, ori, t, cfg) if cfg.fit else None  # (of the network's bones, before step 1)
    if cfg.imu_bones:
        local = with_imu_bones(local, ori)
    if cfg.fit:
        glob, betas = global_rotations(local, SMPL_PARENTS), None
        frame = nearest_index(t, np.asarray(ranges[0]))
        # In chunks of FIT_CHUNK frames, so that memory stays flat over a long recording (the
        # L-BFGS history holds cfg.lbfgs_history copies of the variables, and people are fitted
        # side by side); the shape comes from the first.
        # Each chunk's random walk starts from the last frame of the one before.
        walk_from = None
        for lo in range(0, len(t), FIT_CHUNK):
            hi = min(lo + FIT_CHUNK, len(t))
            rows = (frame >= lo) & (frame < hi)
            guess = glob[lo:hi].copy()
            glob[lo:hi], betas, shifts[lo:hi] = fit_joints(
                guess, t[lo:hi], tuple(np.asarray(x)[rows] for x in ranges), shape, cfg, betas, walk_from,
                acc=None if acc is None else acc[lo:hi], torso_scale=None if gate is None else gate[lo:hi])
            walk_from = (fitted_corrections(guess[-1], glob[hi - 1], cfg.torso_sigma_deg > 0), float(t[hi - 1]))
        local = to_local(glob)
    return matrix_to_aa(local), betas, shifts


# Gauss-Newton's iterations for a live shape fit (2 s of frames): converged in 3-5 on the tests'
# scenes, where L-BFGS at 150 was still short of the minimum.
LIVE_SHAPE_ITERATIONS = 8
# Live shape fits run per hop at most; the others due wait for the hops after, in the order they
# fell due. People who start together fall due together: 8 people's L-BFGS fits in one hop took
# ~0.8 s; by Gauss-Newton 8 take 0.64-0.88 s in all (the bench's 8-person scene, slow spells), so
# more a hop would now cost a step of a few tenths, not a second (not measured for latency).
SHAPE_FITS_PER_HOP = 1


class _Track:
    """One person's frames in the live fit: the last cfg.live_refit_frames of those out and those
    not out yet (all fitted again with each hop), their guesses, corrections and ranges."""

    def __init__(self, turns: int) -> None:
        self.t = np.zeros(0)
        self.guess = np.zeros((0, 24, 3, 3))  # the global rotations before the fit
        self.acc = np.zeros((0, len(SENSOR_ORIENTATION_JOINTS), 3))
        self.misread = np.zeros(0)  # the network's misreading per frame (deg, `misreading_deg`)
        self.d = np.zeros((0, turns, 3))  # the corrections so far (the next fit starts from them)
        self.rows = np.zeros((0, 4))  # same-person ranges (t, a, b, d) of these frames
        self.out = 0  # how many of the frames are out
        self.walk_from: tuple[np.ndarray, float] | None = None  # the frame before the first, as it went out

    def add(self, t: np.ndarray, guess: np.ndarray, acc: np.ndarray, misread: np.ndarray, rows: np.ndarray) -> None:
        """New frames, their corrections started at the newest frame's."""
        start = np.zeros(self.d.shape[1:])
        if len(self.d):
            start = self.d[-1]
        elif self.walk_from is not None:
            start[:len(self.walk_from[0])] = self.walk_from[0][:len(start)]
        self.t, self.guess = np.concatenate([self.t, t]), np.concatenate([self.guess, guess])
        self.acc, self.misread = np.concatenate([self.acc, acc]), np.concatenate([self.misread, misread])
        self.d = np.concatenate([self.d, np.repeat(start[None], len(t), axis=0)])
        self.rows = np.concatenate([self.rows, rows])

    def keep_from(self, lo: int) -> None:
        """Drop the frames before frame lo (all out); the walk starts from the last dropped."""
        if lo <= 0:
            return
        self.walk_from = (self.d[lo - 1].copy(), float(self.t[lo - 1]))
        self.rows = self.rows[self.rows[:, 0] > self.t[lo - 1] + 0.5 / WORKING_FPS]  # (those of the frames dropped)
        self.t, self.guess, self.acc, self.misread, self.d = (x[lo:] for x in (self.t, self.guess, self.acc,
                                                                               self.misread, self.d))
        self.out -= lo


class LivePoseFit:
    """Step 2 for a group as their frames come (`net.live.LivePriors`), as a fixed lag: with
    each hop, each person's frames not yet out and the cfg.live_refit_frames before them are
    fitted together (`fit_blocks`: Gauss-Newton on knots every cfg.live_knot_every frames, the
    people side by side, the accelerations' term and the torso as offline, at their body shape,
    held; on from the corrections found with the hop before), and the frames with
    cfg.live_lag_frames after them go out: the term's windows (+- acc_lag + acc_smooth - 1
    frames) are closed on both sides, as offline (docs/live.md has why a window that ends at the
    newest frame drifts). cfg.live_lag_frames 0: each hop fitted alone, on from the one before,
    without the torso and the term (the fit before its fixed lag, but for the shape). A person's
    shape is fitted with the pose (`fit_blocks` with the shape free: Gauss-Newton to its minimum
    on the same knots, with the term and the torso where the hops have them; ~0.08 s a person,
    once, where L-BFGS at the offline fit's 150 iterations took ~0.45 s short of it) to their
    first cfg.live_shape_s of frames, once those have come, and held
    from then on (SHAPE_FITS_PER_HOP of them a hop, the others due waiting their turn); offline
    it comes from the first minute. Until a person's shape their frames are held (none out),
    then fitted at it, on from the shape fit's pose (cfg.live_hold_start; false: they go out
    unfitted at the same lag, as fitted to the mean body their sensor offsets cost procedural
    scenes, docs/realistic_noise.md, "The first seconds held back"). The sensors' shifts
    (cfg.shift_fit_sigma_m) are not fitted live; the fitted offsets' sigmas are
    cfg.live_offset_sigma of the network's."""

    def __init__(self, people: int, shape: ShapeBasis, cfg: PoseFitConfig) -> None:
        lagged = cfg.live_lag_frames > 0  # without frames after, no torso and no term (its windows one-sided)
        self.shape = shape
        self.cfg = dataclasses.replace(cfg, shift_fit_sigma_m=0.0,
                                       **({} if lagged else {"torso_sigma_deg": 0.0, "acc_sigma_m": 0.0,
                                                             "live_refit_frames": 0, "live_knot_every": 1}))
        self.torso = self.cfg.torso_sigma_deg > 0
        self.betas = np.zeros((people, len(shape.dc)))
        self.tracks = [_Track(len(FIT_JOINTS) + self.torso) for _ in range(people)]
        self.shaped = [not cfg.fit_shape] * people  # whose frames are fitted: those with a shape (or none to fit)
        # their hops (t, rotations, rows, accelerations, misreading) until their shape fit
        self.seen: list[list[tuple]] = [[] for _ in range(people)]
        self.due: list[int] = []  # who waits for a shape fit, in the order they fell due

    def pending(self, p: int) -> int:
        """How many of person p's frames are in and not out."""
        return len(self.tracks[p].t) - self.tracks[p].out

    def fit(self, who: list[int], t: np.ndarray, glob: np.ndarray, ranges: list, acc: np.ndarray,
            misread: np.ndarray) -> list[tuple[int, np.ndarray | None]]:
        """Persons `who`'s next N frames in: glob (P, N, 24, 3, 3) at t (P, N), their same-person
        ranges (per person: t, sensor a, sensor b, d), free accelerations acc (P, N, 6, 3) and
        the network's misreading (P, N) (deg); out, per person of `who`: (how many of their
        oldest frames not yet out go out now, their global rotations with FIT_JOINTS fitted and
        the torso turned, or None where the person has no shape yet: as they came; with
        cfg.live_hold_start none of theirs go out until it, but at the end)."""
        for k, p in enumerate(who):
            self.tracks[p].add(t[k], glob[k], acc[k], misread[k], np.stack(ranges[k], axis=1).reshape(-1, 4))
            if not self.shaped[p] and p not in self.due:
                self.seen[p].append((t[k], glob[k], ranges[k], acc[k], misread[k]))
                if t[k, -1] - self.seen[p][0][0][0] >= self.cfg.live_shape_s:
                    self.due.append(p)
        for p in [p for p in self.due if p in who][:SHAPE_FITS_PER_HOP]:
            self.due.remove(p)
            (self.betas[p], fitted), self.shaped[p] = self._shape(self.seen[p]), True
            if self.cfg.live_hold_start:  # the frames held start from the shape fit's pose
                self._start_from(p, np.concatenate([s[0] for s in self.seen[p]]), fitted)
            self.seen[p] = []
        return self.release(who, self.cfg.live_lag_frames)

    def _start_from(self, p: int, t: np.ndarray, fitted: np.ndarray) -> None:
        """Person p's held frames at times t start their corrections from the global rotations
        fitted (len(t), 24, 3, 3); the frames after them from the last of those."""
        track = self.tracks[p]
        at = np.minimum(np.searchsorted(track.t, t), len(track.t) - 1)
        held = (track.t[at] == t) & (at >= track.out)
        if not held.any():
            return
        track.d[at[held]] = fitted_corrections(track.guess[at[held]], fitted[held], self.torso)
        track.d[at[held][-1] + 1:] = track.d[at[held][-1]]

    def release(self, who: list[int], lag: int = 0) -> list[tuple[int, np.ndarray | None]]:
        """Persons `who`'s frames not out that have `lag` frames after them, fitted, out (`fit`'s
        answer); lag 0: all of them (at the end of a recording, or when a person goes dark)."""
        cfg = self.cfg
        # (with cfg.live_hold_start a person's frames wait for their shape, but at the end)
        count = [max(self.pending(p) - lag, 0) if self.shaped[p] or not cfg.live_hold_start or lag == 0 else 0
                 for p in who]
        # Each person's span is their whole track (`keep_from` leaves cfg.live_refit_frames of
        # those out at most); the people to fit, by their span's length:
        spans: dict[int, list[int]] = {}
        for p, c in zip(who, count):
            if c and self.shaped[p]:
                spans.setdefault(len(self.tracks[p].t), []).append(p)
        fitted: dict[int, np.ndarray] = {}
        for group in spans.values():
            tracks = [self.tracks[p] for p in group]
            rows = [(r[:, 0], r[:, 1].astype(np.int64), r[:, 2].astype(np.int64), r[:, 3]) for r in (x.rows for x in tracks)]
            t, guess, acc, start = (np.stack([getattr(x, k) for x in tracks]) for k in ("t", "guess", "acc", "d"))
            gates = [torso_gate(x.misread, x.t, cfg) for x in tracks]
            with one_blas_thread():  # small blocks; OpenBLAS's threads slowed the network's steps between them 2x
                out, _ = fit_blocks(guess, t, rows, self.shape, cfg, self.betas[group], [x.walk_from for x in tracks],
                                    cfg.live_iterations, acc=acc, torso_scale=None if gates[0] is None else np.stack(gates),
                                    knot_every=cfg.live_knot_every, start=start)
            for p, track, new, d in zip(group, tracks, out, fitted_corrections(guess, out, self.torso)):
                track.d = d
                fitted[p] = new[track.out:]
        answer = []
        for p, c in zip(who, count):
            track = self.tracks[p]
            answer.append((c, fitted[p][:c] if p in fitted else None))
            track.out += c
            track.keep_from(track.out - cfg.live_refit_frames)
        return answer

    def _shape(self, seen: list[tuple]) -> tuple[np.ndarray, np.ndarray]:
        """(The shape, the global rotations (N, 24, 3, 3)) fitted with the pose to the hops seen
        (t, global rotations, rows, accelerations, misreading), their frames one after another
        as the term needs them."""
        t, glob, acc, misread = (np.concatenate([s[i] for s in seen]) for i in (0, 1, 3, 4))
        rows = tuple(np.concatenate(c) for c in zip(*(s[2] for s in seen)))
        gate = torso_gate(misread, t, self.cfg)
        with one_blas_thread():
            glob, shape = fit_blocks(glob[None], t[None], [rows], self.shape, self.cfg, np.zeros((1, len(self.shape.dc))),
                                     [None], LIVE_SHAPE_ITERATIONS, acc=acc[None],
                                     torso_scale=None if gate is None else gate[None],
                                     knot_every=self.cfg.live_knot_every, free_shape=True)
        return shape[0], glob[0]


def fitted_priors(priors, session, body, cfg: PoseFitConfig) -> list:
    """The priors with each person's pose fitted (`fit_pose`), the feet and floor height that
    follow from it, and (cfg.sensor_offsets "fitted", when step 2 runs) the sensor offsets of the
    fitted pose and shape, their sigmas cfg.fitted_offset_sigma of the prior's, and with them the
    root's inertial path from the IMUs of cfg.inertial_sensors (`body_inertial_trans`, its second
    differences' sigma cfg.inertial_sigma); the motion and its sigmas stay the prior's."""
    from gipgraph.rotations import quat_to_matrix

    if not cfg.enabled:
        return priors
    shape = shape_basis(body)

    def fitted(person_prior):
        prior, person, own = person_prior
        ori = quat_to_matrix(np.asarray(person.ori, dtype=np.float64))
        pose, betas, shifts = fit_pose(prior.pose, ori, prior.t, own, shape, cfg, acc=person.acc)
        extra = {}
        if cfg.fit and cfg.sensor_offsets == "fitted":  # the network's pose with its IMU bones alone places them worse
            glob = global_rotations(aa_to_matrix(pose), SMPL_PARENTS)
            extra["sensor_offsets"] = shape.sensors(glob, betas) + shifts
            extra["offset_sigma"] = prior.offset_sigma * cfg.fitted_offset_sigma
            if cfg.inertial_sensors != "pelvis":  # every IMU named places the root, from where the fit puts its sensor
                extra["imu_trans"] = body_inertial_trans(prior.t, person.acc, extra["sensor_offsets"], prior.imu_trans,
                                                         INERTIAL_SENSORS[cfg.inertial_sensors])
                extra["imu_sigma"] = np.full(len(prior.t), cfg.inertial_sigma)
        return with_pose(prior, pose, body, **extra)

    # People side by side, one a thread: a fit is thousands of small torch ops, which let go of
    # Python's lock while they run (4 people x 20 s, realistic: 11.05 s one after another, 6.98 s
    # on two threads, three runs each alternating; the same poses to the bit). Each fit runs
    # torch on one thread (fit_joints sets its own thread's); set here too, the setting that
    # threads new to torch start from is one throughout, and the caller's comes back after.
    with torch_threads(1):
        return thread_map(fitted, list(zip(priors, session.people, session.own_ranges())))


def imu_bone_sensors(pose: np.ndarray, ori: np.ndarray, shape: ShapeBasis, smooth: int = 1) -> np.ndarray:
    """(N, 6, 3) sensor points minus the translation (mean shape) of the pose (N, 24, 3) with its
    sensor bones turned to their IMU orientations ori (N, 6, 3, 3): where the IMUs alone put the
    sensors against each other, on the IMU clock (gipgraph/clocks.py lines the ranges up with it).
    smooth > 1: the pose's own rotations (the joints that carry no IMU) averaged over that many
    frames first (`rotations.moving_average`), so that the sensors' fast motion is the IMUs'
    alone: a network that reads the ranges with the IMUs leans the joints it guesses toward the
    ranges' timing, which hides a lag between the two clocks (`ClockConfig.pose_smooth_s`)."""
    local = aa_to_matrix(pose)
    if smooth > 1:
        moved = sensor_moving_joints(shape)
        local[:, moved] = moving_average(local[:, moved], smooth)
    return shape.sensors(global_rotations(with_imu_bones(local, ori), SMPL_PARENTS))


def sensor_moving_joints(shape: ShapeBasis) -> list[int]:
    """The joints whose own local rotations move the sensors once the IMU bones carry their
    IMUs' rotations (`with_imu_bones`): every joint the sensors' coefficients hold, and those
    above it up to the nearest IMU bone; the rest (an IMU bone's own, a foot's) do not count."""
    moved: set[int] = set()
    for k in np.flatnonzero(np.any(shape.c != 0, axis=(0, 2))):
        j = int(k)
        while j >= 0 and j not in IMU_BONES:
            moved.add(j)
            j = SMPL_PARENTS[j]
    return sorted(moved)


def with_pose(prior, pose: np.ndarray, body, joints: np.ndarray | None = None, **fields):
    """The prior with another pose (N, 24, 3), the feet and floor height it implies (from its
    joints (N, 24, 3), where the caller has them), and `fields`."""
    joints = body.joints_np(pose) if joints is None else joints
    return dataclasses.replace(prior, pose=pose, foot_offsets=joints[:, list(FOOT_JOINTS)],
                               floor_height=floor_height(joints), **fields)
