import dataclasses
from itertools import combinations

import numpy as np
import pytest

from gipgraph.constants import SIP_JOINTS, SMPL_PARENTS
from gipgraph.graph.config import PoseFitConfig
from gipgraph.inertial import INERTIAL_SENSORS, body_inertial_trans
from gipgraph.pose_fit import (FIT_JOINTS, HINGE_AXES, HINGES, TORSO, fit_blocks, fit_joints, fit_pose, fitted_priors,
                               sensor_motion, shape_basis, smoothing_weights, to_local, with_imu_bones)
from gipgraph.rotations import aa_to_matrix, geodesic_deg, global_rotations, matrix_to_aa
from gipgraph.synth.imu import second_difference_acc


def _truth(scene, body, person=0, frames=240):
    """(pose, betas, IMU bone orientations (N, 6, 3, 3), sensor points (N, 6, 3)) of one scene person."""
    m = scene[person]
    pose = m.pose[:frames].astype(np.float64)
    st = body.forward_np(pose, None, m.betas, mesh=False)
    return pose, np.asarray(m.betas, dtype=np.float64), st.sensor_rots, st.sensors - st.joints[:, :1]


def _exact_ranges(sensors, t):
    """Every same-person pair at every frame, without noise: (t, a, b, d)."""
    pairs = list(combinations(range(6), 2))
    a = np.tile([p[0] for p in pairs], len(t))
    b = np.tile([p[1] for p in pairs], len(t))
    f = np.repeat(np.arange(len(t)), len(pairs))
    return t[f], a, b, np.linalg.norm(sensors[f, a] - sensors[f, b], axis=-1)


_NO_RANGES = (np.zeros(0), np.zeros(0, int), np.zeros(0, int), np.zeros(0))  # (t, a, b, d) of no rows


def _sip(pose, truth):
    g = global_rotations(aa_to_matrix(pose), SMPL_PARENTS)
    gt = global_rotations(aa_to_matrix(truth), SMPL_PARENTS)
    return float(geodesic_deg(g[:, list(SIP_JOINTS)], gt[:, list(SIP_JOINTS)]).mean())


def _turned(pose, rng, deg):
    """The pose with each hip and shoulder turned by `deg` about one random axis (world frame),
    the bones below keeping their global rotation."""
    glob = global_rotations(aa_to_matrix(pose), SMPL_PARENTS)
    for j in FIT_JOINTS:
        axis = rng.normal(size=3)
        glob[:, j] = aa_to_matrix(np.radians(deg) * axis / np.linalg.norm(axis)) @ glob[:, j]
    return matrix_to_aa(to_local(glob))


def test_skinning_coefficients_give_the_body_models_sensors(body, rng):
    shape = shape_basis(body)
    pose, betas = rng.normal(0, 0.5, (4, 24, 3)), rng.normal(0, 1, 10)
    glob = global_rotations(aa_to_matrix(pose), SMPL_PARENTS)
    st = body.forward_np(pose, None, betas, mesh=False)
    got = shape.sensors(glob, betas)
    assert np.allclose(got, st.sensors, atol=1e-6)


def test_imu_bones_take_the_measured_rotation_and_nothing_else_moves(body, rng):
    pose = rng.normal(0, 0.4, (3, 24, 3))
    ori = aa_to_matrix(rng.normal(0, 1.0, (3, 6, 3)))
    local = aa_to_matrix(pose)
    out = with_imu_bones(local, ori)
    glob = global_rotations(out, SMPL_PARENTS)
    assert np.allclose(glob[:, [18, 19, 4, 5, 15]], ori[:, :5], atol=1e-9)
    kept = [j for j in range(24) if j not in (18, 19, 4, 5, 15)]
    assert np.allclose(out[:, kept], local[:, kept])  # hands and feet keep their local rotation


def test_the_clock_pose_averages_only_the_joints_that_move_the_sensors(body, rng):
    """imu_bone_sensors with smooth > 1 averages the joints of `sensor_moving_joints` alone (11
    of 24 here: the torso, collars, shoulders, hips and the root): the same sensors to the bit as
    every joint averaged, and different from none averaged."""
    from gipgraph.pose_fit import imu_bone_sensors, sensor_moving_joints
    from gipgraph.rotations import moving_average

    shape = shape_basis(body)
    pose = rng.normal(0, 0.3, (200, 24, 3))
    ori = aa_to_matrix(rng.normal(0, 0.5, (200, 6, 3)))
    every = shape.sensors(global_rotations(with_imu_bones(moving_average(aa_to_matrix(pose), 30), ori), SMPL_PARENTS))
    moved = sensor_moving_joints(shape)
    assert 0 in moved and not set(moved) & {4, 5, 15, 18, 19, 7, 8, 10, 11, 22, 23}
    assert np.array_equal(imu_bone_sensors(pose, ori, shape, 30), every)
    assert not np.allclose(imu_bone_sensors(pose, ori, shape), every)


def test_a_true_pose_stays_where_it_is(scene, body):
    pose, betas, ori, sensors = _truth(scene, body)
    t = np.arange(len(pose)) / 60.0
    fitted, _, _ = fit_pose(pose, ori, t, _exact_ranges(sensors, t), shape_basis(body), PoseFitConfig())
    assert _sip(fitted, pose) < 1.5


def test_turned_hips_and_shoulders_come_back_and_the_shape_is_found(scene, body, rng):
    pose, betas, ori, sensors = _truth(scene, body)
    t = np.arange(len(pose)) / 60.0
    guess = _turned(pose, rng, 25.0)
    before = _sip(guess, pose)
    fitted, est, _ = fit_pose(guess, ori, t, _exact_ranges(sensors, t), shape_basis(body), PoseFitConfig())
    assert before > 15.0
    assert _sip(fitted, pose) < before / 4
    assert np.sign(est[0]) == np.sign(betas[0]) and abs(est[0] - betas[0]) < 0.5 * abs(betas[0]) + 0.3


def test_sensors_that_sit_off_their_model_points_are_found(scene, body, rng):
    """Straps a centimetre or two off the model's sensor points (a constant shift in each IMU's
    frame): with `shift_fit_sigma_m` the fit's sensor points (the pose's plus the shifts) land
    nearer the true ones, against each other, than the pose's alone. (Each shift by itself is
    not what the ranges fix: the pose and shape take up part of it.)"""
    pose, _, ori, sensors = _truth(scene, body)
    t = np.arange(len(pose)) / 60.0
    shift = rng.normal(0.0, 0.015, (6, 3))
    moved = sensors + np.einsum("nsab,sb->nsa", ori, shift)
    shape = shape_basis(body)

    def placed(cfg):
        fitted, betas, shifts = fit_pose(pose, ori, t, _exact_ranges(moved, t), shape, cfg)
        glob = global_rotations(aa_to_matrix(fitted), SMPL_PARENTS)
        points = shape.sensors(glob, betas) + shifts
        return points - points[:, 5:]  # against the pelvis sensor (the root's place is the graph's to find)

    truth = moved - moved[:, 5:]
    # without accelerations here, so without the torso (fitted to the ranges alone it takes up the shifts)
    plain, found = (placed(PoseFitConfig(shift_fit_sigma_m=s, torso_sigma_deg=0.0)) for s in (0.0, 0.02))
    err = lambda p: np.linalg.norm(p - truth, axis=-1)[:, :5].mean()  # noqa: E731
    assert err(found) < 0.8 * err(plain)  # 2.0 -> 1.4 cm here


def test_gauss_newton_blocks_find_the_minimum_of_lbfgs(scene, body, rng):
    """`fit_blocks` (the live fit: Gauss-Newton, people side by side, each block walking on from
    the frame before it) and `fit_joints` (L-BFGS, one person) minimise the same cost: from hips
    and shoulders turned 20 deg, at each person's true shape, with noisy ranges, their fits agree
    to under a degree (Gauss-Newton takes the walk's gradient in the rotation vector), and undo
    most of the turn. (The live fit turns no torso: neither does the L-BFGS fit here.)"""
    n, shape, cfg = 11, shape_basis(body), PoseFitConfig(torso_sigma_deg=0.0)
    globs, ts, rows, betas, walks, truths = [], [], [], [], [], []
    for person in range(2):
        pose, true_betas, ori, sensors = _truth(scene, body, person, frames=n)
        t = np.arange(n) / 60.0
        t_, a, b, d = _exact_ranges(sensors, t)
        globs.append(global_rotations(with_imu_bones(aa_to_matrix(_turned(pose, rng, 20.0)), ori), SMPL_PARENTS))
        ts.append(t)
        rows.append((t_, a, b, d + rng.normal(0.0, 0.02, len(d))))
        betas.append(true_betas)
        walks.append((rng.normal(0.0, 0.05, (len(FIT_JOINTS), 3)), -1 / 60.0))
        truths.append(global_rotations(aa_to_matrix(pose), SMPL_PARENTS))
    fit = list(FIT_JOINTS)
    for walk_from in (walks, [None, None]):  # on from a frame before each block, and from nothing
        together, _ = fit_blocks(np.stack(globs), np.stack(ts), rows, shape, cfg, np.stack(betas), walk_from, iterations=10)
        for k in range(2):
            alone, _, _ = fit_joints(globs[k], ts[k], rows[k], shape, cfg, betas[k], walk_from[k], iterations=200)
            assert geodesic_deg(together[k][:, fit], alone[:, fit]).max() < 1.0  # 0.13-0.52 here
            if walk_from[k] is None:  # (a frame before holds the block near its own correction)
                before = geodesic_deg(globs[k][:, fit], truths[k][:, fit]).mean()
                assert geodesic_deg(together[k][:, fit], truths[k][:, fit]).mean() < before / 3


def test_gauss_newton_on_knots_with_the_torso_and_accelerations_finds_the_minimum_of_lbfgs(scene, body, rng):
    """The live fit's span (`fit_blocks` with the accelerations' term, the torso turned and the
    corrections on knots every 5 frames) against `fit_joints` (L-BFGS, per frame) on the same
    cost: from hips and shoulders turned 20 deg, with noisy ranges and the sensors'
    accelerations, both undo the turn to about a degree and agree to a fraction of one."""
    n, shape, cfg = 71, shape_basis(body), PoseFitConfig(torso_gate_deg=0.0)
    pose, betas, ori, sensors = _truth(scene, body, 0, frames=n)
    t = np.arange(n) / 60.0
    t_, a, b, d = _exact_ranges(sensors, t)
    rows = (t_, a, b, d + rng.normal(0.0, 0.02, len(d)))
    acc = second_difference_acc(sensors, 60.0, n=cfg.acc_smooth)  # (against the pelvis sensor the root cancels)
    guess = global_rotations(with_imu_bones(aa_to_matrix(_turned(pose, rng, 20.0)), ori), SMPL_PARENTS)
    truth = global_rotations(aa_to_matrix(pose), SMPL_PARENTS)
    fit = list(FIT_JOINTS)
    alone = fit_joints(guess, t, rows, shape, cfg, betas, iterations=300, acc=acc)[0]
    for knot_every in (1, 5):
        span = fit_blocks(guess[None], t[None], [rows], shape, cfg, betas[None], [None], iterations=3, acc=acc[None],
                          knot_every=knot_every)[0][0]
        assert geodesic_deg(span[:, fit], alone[:, fit]).mean() < 0.3  # 0.05 / 0.12 here
        assert geodesic_deg(span[:, list(TORSO)], alone[:, list(TORSO)]).mean() < 0.3  # 0.04 / 0.16
        assert geodesic_deg(span[:, fit], truth[:, fit]).mean() < 1.5  # from 20; L-BFGS's 0.88


def test_gauss_newton_with_the_shape_free_finds_the_shape_of_lbfgs(scene, body, rng):
    """The live shape fit (`fit_blocks` with free_shape: the shape's columns beside the knots')
    and `fit_joints` (L-BFGS on every frame, shape free) on the same second of frames, with the
    torso and the accelerations' term: from the mean shape and hips and shoulders turned 20 deg,
    they agree on the shape (its sensors to under a millimetre; the weakest of its directions
    are left to their priors by both, to a tenth or two apart) and on the pose to a fraction of
    a degree."""
    n, shape, cfg = 60, shape_basis(body), PoseFitConfig(torso_gate_deg=0.0)
    pose, _, ori, sensors = _truth(scene, body, 0, frames=n)
    t = np.arange(n) / 60.0
    t_, a, b, d = _exact_ranges(sensors, t)
    rows = (t_, a, b, d + rng.normal(0.0, 0.02, len(d)))
    acc = second_difference_acc(sensors, 60.0, n=cfg.acc_smooth)
    guess = global_rotations(with_imu_bones(aa_to_matrix(_turned(pose, rng, 20.0)), ori), SMPL_PARENTS)
    alone, betas, _ = fit_joints(guess, t, rows, shape, cfg, iterations=300, acc=acc)
    held = fit_blocks(guess[None], t[None], [rows], shape, cfg, np.zeros((1, len(shape.dc))), [None], 8, acc=acc[None],
                      knot_every=5)[1]
    assert not held.any()  # (without free_shape the shape stays as given)
    span, found = fit_blocks(guess[None], t[None], [rows], shape, cfg, np.zeros((1, len(shape.dc))), [None], 8,
                             acc=acc[None], knot_every=5, free_shape=True)
    points = lambda glob, b: shape.sensors(glob, b) - shape.sensors(glob, b)[:, 5:]  # noqa: E731  (against the pelvis sensor)
    apart = lambda b: np.linalg.norm(points(alone, b) - points(alone, betas), axis=-1).mean()  # noqa: E731
    assert np.abs(found[0] - betas)[:5].max() < 0.05  # the first shape directions: 0.01 here
    assert apart(found[0]) < 0.05 * apart(np.zeros_like(betas))  # the sensors 0.5 mm apart, at the mean shape 40
    assert geodesic_deg(span[0][:, list(FIT_JOINTS)], alone[:, list(FIT_JOINTS)]).mean() < 0.3  # 0.10


def test_the_live_fit_lets_frames_out_its_lag_after_them_and_the_rest_at_the_end(scene, body):
    """`LivePoseFit` as a fixed lag: after each hop, the frames with cfg.live_lag_frames after them
    are out (fitted), it holds no more than cfg.live_refit_frames of those out, and `release`
    lets the rest out."""
    from gipgraph.pose_fit import LivePoseFit

    hop, cfg = 10, PoseFitConfig(fit_shape=False)  # (the mean shape: fitted from the first hop)
    fitter = LivePoseFit(1, shape_basis(body), cfg)
    pose, _, ori, sensors = _truth(scene, body, 0, frames=120)
    glob = global_rotations(with_imu_bones(aa_to_matrix(_turned(pose, np.random.default_rng(1), 10.0)), ori),
                            SMPL_PARENTS)
    acc, out = second_difference_acc(sensors, 60.0, n=cfg.acc_smooth), 0
    for lo in range(0, 120, hop):
        t = np.arange(lo, lo + hop)[None] / 60.0
        ((count, fitted),) = fitter.fit([0], t, glob[None, lo:lo + hop], [_exact_ranges(sensors[lo:lo + hop], t[0])],
                                        acc[None, lo:lo + hop], np.zeros((1, hop)))
        assert count == max(lo + hop - cfg.live_lag_frames, 0) - out and (count == 0 or fitted.shape == (count, 24, 3, 3))
        out += count
        assert len(fitter.tracks[0].t) - fitter.tracks[0].out == lo + hop - out
        assert fitter.tracks[0].out <= cfg.live_refit_frames
    ((count, fitted),) = fitter.release([0])
    assert count == cfg.live_lag_frames and fitter.pending(0) == 0
    assert geodesic_deg(fitted[:, list(FIT_JOINTS)], glob[-count:, list(FIT_JOINTS)]).mean() > 1.0  # (fitted)


def test_held_first_frames_wait_for_the_shape_and_go_out_fitted_with_it(scene, body):
    """With cfg.live_hold_start, a person's frames before their shape fit stay in (none out, at
    any lag), and go out fitted, nearer the true pose than guessed, once it is done; from there
    on the lag as before."""
    from gipgraph.pose_fit import LivePoseFit

    hop, cfg = 10, PoseFitConfig(live_hold_start=True)
    fitter = LivePoseFit(1, shape_basis(body), cfg)
    n = int(cfg.live_shape_s * 60) + 4 * hop
    pose, _, ori, sensors = _truth(scene, body, 0, frames=n)
    glob = global_rotations(with_imu_bones(aa_to_matrix(_turned(pose, np.random.default_rng(1), 15.0)), ori),
                            SMPL_PARENTS)
    truth = global_rotations(aa_to_matrix(pose), SMPL_PARENTS)
    acc, out, fits = second_difference_acc(sensors, 60.0, n=cfg.acc_smooth), 0, []
    for lo in range(0, n, hop):
        t = np.arange(lo, lo + hop)[None] / 60.0
        ((count, fitted),) = fitter.fit([0], t, glob[None, lo:lo + hop], [_exact_ranges(sensors[lo:lo + hop], t[0])],
                                        acc[None, lo:lo + hop], np.zeros((1, hop)))
        assert count == (lo + hop - cfg.live_lag_frames - out if fitter.shaped[0] else 0)
        if count:
            fits.append(fitted)
        out += count
    first = fits[0]  # the held frames, out with the hop of the shape fit
    assert len(first) >= cfg.live_shape_s * 60 - cfg.live_lag_frames
    fit = list(FIT_JOINTS)
    assert geodesic_deg(first[:, fit], truth[:len(first), fit]).mean() < 0.1 * geodesic_deg(
        glob[:len(first), fit], truth[:len(first), fit]).mean()  # 0.46 deg from 15 here


def test_live_shape_fits_that_fall_due_together_take_turns(scene, body, monkeypatch):
    """People who start together fall due for their shape fit in the same hop; LivePoseFit runs
    SHAPE_FITS_PER_HOP of them a hop, the others in the hops after, in the order they fell due,
    each to the same first seconds, and fits a person's frames only from their own shape on."""
    import gipgraph.pose_fit as pf

    monkeypatch.setattr(pf.LivePoseFit, "_shape",  # (a shape that tells the hops seen; the pose as it came)
                        lambda self, seen: (np.full(len(self.shape.dc), len(seen)), np.concatenate([s[1] for s in seen])))
    people, hop, cfg = 3, 10, PoseFitConfig()
    fitter = pf.LivePoseFit(people, shape_basis(body), cfg)
    pose, _, ori, sensors = _truth(scene, body, 0, frames=hop)
    glob = np.stack([global_rotations(with_imu_bones(aa_to_matrix(pose), ori), SMPL_PARENTS)] * people)
    still, shaped_at = np.zeros((people, hop, 6, 3)), {}
    for step in range(int(cfg.live_shape_s * 60 / hop) + people + 1):
        t = np.broadcast_to(np.arange(step * hop, (step + 1) * hop) / 60.0, (people, hop))
        rows = [_exact_ranges(sensors, t[0])] * people
        answer = fitter.fit(list(range(people)), t, glob, rows, still, np.zeros((people, hop)))
        for p, (count, fitted) in enumerate(answer):
            if fitter.shaped[p] and p not in shaped_at:
                shaped_at[p] = step
            assert (fitted is not None) == (fitter.shaped[p] and count > 0)  # fitted from their shape on
            assert fitted is None or len(fitted) == count
        assert len([p for p in range(people) if shaped_at.get(p) == step]) <= pf.SHAPE_FITS_PER_HOP
    first = shaped_at[0]
    assert sorted(shaped_at) == [0, 1, 2] and [shaped_at[p] - first for p in range(people)] == [0, 1, 2]
    assert fitter.betas[2][0] == fitter.betas[0][0] >= cfg.live_shape_s * 60 / hop  # all to the first seconds


def test_without_ranges_the_hinges_still_straighten_a_knee(scene, body, rng):
    """A hip guessed wrong under a measured shin bends the knee off its axis; the hinge term
    turns the hip back towards a knee that only bends (no ranges at all)."""
    pose, _, ori, _ = _truth(scene, body)
    t = np.arange(len(pose)) / 60.0
    guess = _turned(pose, rng, 25.0)
    glob = global_rotations(with_imu_bones(aa_to_matrix(guess), ori), SMPL_PARENTS)
    fitted, _, _ = fit_joints(glob, t, _NO_RANGES, shape_basis(body), PoseFitConfig(fit_shape=False))

    def off_axis(g):  # degrees the knees' and elbows' hinge axes are turned by their local rotation
        local = np.swapaxes(g[:, list(FIT_JOINTS)], -1, -2) @ g[:, list(HINGES)]
        moved = np.einsum("nkab,kb->nka", local, HINGE_AXES)
        return np.degrees(np.arccos(np.clip(np.einsum("nka,ka->nk", moved, HINGE_AXES), -1, 1))).mean()

    assert off_axis(fitted) < 0.5 * off_axis(glob)


def test_fitted_priors_keep_the_motion_and_take_the_fitted_sensors(gipdb_session, body):
    from gipgraph.pipeline import make_priors

    session = gipdb_session[0]
    raw = make_priors(session, "mean", 0, body, pose=PoseFitConfig(enabled=False))
    fit = fitted_priors(raw, session, body, PoseFitConfig(iterations=10))
    for a, b in zip(raw, fit):
        assert np.array_equal(a.trans, b.trans) and np.array_equal(a.disp_sigma, b.disp_sigma)
        np.testing.assert_allclose(b.offset_sigma, a.offset_sigma * PoseFitConfig().fitted_offset_sigma)
        assert not np.allclose(a.pose, b.pose) and not np.allclose(a.sensor_offsets, b.sensor_offsets)
    without_acc = fitted_priors(raw, session, body, PoseFitConfig(iterations=10, acc_sigma_m=0.0))
    assert all(np.isfinite(b.sensor_offsets).all() and not np.allclose(b.sensor_offsets, c.sensor_offsets)
               for b, c in zip(fit, without_acc))  # the session's accelerations reach the fit
    kept = fitted_priors(raw, session, body, PoseFitConfig(iterations=10, sensor_offsets="network"))
    assert all(np.array_equal(a.sensor_offsets, b.sensor_offsets) and np.array_equal(a.offset_sigma, b.offset_sigma)
               for a, b in zip(raw, kept))
    # every IMU places the root from where the fit puts its sensor; the network's offsets or
    # "pelvis": the pelvis IMU's root as it came
    for a, b, person in zip(raw, fit, session.people):
        want = body_inertial_trans(a.t, person.acc, b.sensor_offsets, a.imu_trans, INERTIAL_SENSORS["all"])
        assert np.isfinite(b.imu_trans).all() and np.array_equal(b.imu_trans, want)
        assert np.isnan(a.imu_sigma).all() and np.array_equal(b.imu_sigma, np.full(len(a.t), PoseFitConfig().inertial_sigma))
    pelvis = fitted_priors(raw, session, body, PoseFitConfig(iterations=10, inertial_sensors="pelvis"))
    assert all(np.array_equal(a.imu_trans, b.imu_trans) and np.array_equal(a.imu_trans, c.imu_trans)
               and np.isnan(b.imu_sigma).all() and np.isnan(c.imu_sigma).all() for a, b, c in zip(raw, pelvis, kept))


def test_people_fitted_side_by_side_give_what_one_thread_gives(gipdb_session, body, monkeypatch):
    """`fitted_priors` fits people on `runtime.thread_map`'s threads: the same priors to the bit,
    and the caller's torch thread setting is what it was before (each fit sets one thread for
    itself, in its own thread)."""
    import torch

    from gipgraph.pipeline import make_priors
    from gipgraph.runtime import torch_threads

    session = gipdb_session[0]
    raw = make_priors(session, "mean", 0, body, pose=PoseFitConfig(enabled=False))
    fits = {}
    with torch_threads(2):  # not one already (a test worker's share may be one)
        for threads in ("1", "2"):
            monkeypatch.setenv("GIPGRAPH_THREADS", threads)
            fits[threads] = fitted_priors(raw, session, body, PoseFitConfig(iterations=10))
            assert torch.get_num_threads() == 2
    for a, b in zip(fits["1"], fits["2"]):
        assert np.array_equal(a.pose, b.pose) and np.array_equal(a.sensor_offsets, b.sensor_offsets)


def test_pose_fit_settings_are_checked():
    with pytest.raises(ValueError, match="sensor_offsets"):
        PoseFitConfig(sensor_offsets="both")
    with pytest.raises(ValueError, match="acc_lag"):
        PoseFitConfig(acc_lag=0)
    with pytest.raises(ValueError, match="lbfgs_history"):
        PoseFitConfig(lbfgs_history=0)
    for key in ("angle_sigma_deg", "hinge_sigma_deg", "shape_sigma", "live_offset_sigma"):
        with pytest.raises(ValueError, match="must be > 0"):
            dataclasses.replace(PoseFitConfig(), **{key: 0.0})
    with pytest.raises(ValueError, match="torso_sigma_deg"):
        PoseFitConfig(torso_sigma_deg=-1.0)
    with pytest.raises(ValueError, match="torso_gate_deg"):
        PoseFitConfig(torso_gate_deg=-1.0)


def test_a_long_recording_is_fitted_in_chunks_with_one_shape(scene, body, rng, monkeypatch):
    import gipgraph.pose_fit as pose_fit

    pose, betas, ori, sensors = _truth(scene, body)
    t = np.arange(len(pose)) / 60.0
    guess = _turned(pose, rng, 25.0)
    whole, shape_whole, _ = fit_pose(guess, ori, t, _exact_ranges(sensors, t), shape_basis(body), PoseFitConfig())
    monkeypatch.setattr(pose_fit, "FIT_CHUNK", 100)  # 240 frames: three chunks
    chunked, shape_chunked, _ = fit_pose(guess, ori, t, _exact_ranges(sensors, t), shape_basis(body), PoseFitConfig())
    assert _sip(chunked, pose) < _sip(guess, pose) / 3
    assert abs(_sip(chunked, pose) - _sip(whole, pose)) < 2.0
    assert np.sign(shape_chunked[0]) == np.sign(shape_whole[0])


def test_a_sensors_mount_is_found_from_a_guess_that_errs_around_the_truth(rng):
    """estimate_mounts: IMUs that sit 10 deg off their bones, under a guess that errs around the
    true pose by 3 deg per frame (independent per second of data): over 60 s the mount comes
    back within a degree; with a prior of 0.1 deg it moves less than a fifth of the way."""
    from scipy.spatial.transform import Rotation

    from gipgraph.pose_fit import IMU_BONES, estimate_mounts

    n = 600  # 60 s at 10 Hz: one frame per MOUNT_TAU_S tenth
    t = np.arange(n) / 10.0
    truth = aa_to_matrix(rng.normal(0.0, 0.4, size=(n, 24, 3)))
    mount = Rotation.from_rotvec(rng.normal(size=(5, 3)) * np.radians(10.0) / np.sqrt(3)).as_matrix()
    ori = np.broadcast_to(np.eye(3), (n, 6, 3, 3)).copy()
    ori[:, :5] = global_rotations(truth, SMPL_PARENTS)[:, list(IMU_BONES)] @ mount
    guess = truth @ aa_to_matrix(rng.normal(0.0, np.radians(3.0) / np.sqrt(3) / np.sqrt(5), size=(n, 24, 3)))
    found = estimate_mounts(guess, ori, t, sigma_deg=10.0)
    assert geodesic_deg(found, mount).max() < 1.0
    held = estimate_mounts(guess, ori, t, sigma_deg=0.1)
    assert np.all(geodesic_deg(held, np.eye(3)) < 0.2 * geodesic_deg(mount, np.eye(3)))


def _accelerations(sensors, dt):
    """(N, 6, 3) the sensors' accelerations as their second differences (the ends extrapolated)."""
    a = (sensors[2:] - 2 * sensors[1:-1] + sensors[:-2]) / dt**2
    return np.concatenate([2 * a[:1] - a[1:2], a, 2 * a[-1:] - a[-2:-1]])


def test_sensor_motion_is_the_second_difference_and_skips_gaps(scene, body):
    _, _, _, sensors = _truth(scene, body)
    t = np.arange(len(sensors)) / 60.0
    moved, usable = sensor_motion(_accelerations(sensors, 1 / 60.0), t, 6)
    q = sensors[:, :5] - sensors[:, 5:]
    np.testing.assert_allclose(moved[1:-1], (q[12:] - 2 * q[6:-6] + q[:-12])[1:-1], atol=1e-9)
    assert usable.all()
    t[100:] += 0.5  # a gap after frame 99: the windows across it are left out
    _, usable = sensor_motion(_accelerations(sensors, 1 / 60.0), t, 6)
    assert not usable[88:100].any() and usable[:88].all() and usable[100:].all()
    acc = _accelerations(sensors, 1 / 60.0)
    acc[150:160, 0] = acc[150, 0]  # the left wrist's unit dead: its reading repeated
    _, usable = sensor_motion(acc, np.arange(len(sensors)) / 60.0, 6)
    assert not usable[139:160, 0].any() and usable[:139, 0].all() and usable[160:, 0].all() and usable[:, 1:].all()


def test_sensor_motion_of_smoothed_accelerations_is_that_of_smoothed_positions(scene, body):
    """Accelerations made as the simulator makes them (second differences over +- 4 frames) are
    the second differences of the positions smoothed by `smoothing_weights`, exactly."""
    _, _, _, sensors = _truth(scene, body)
    t = np.arange(len(sensors)) / 60.0
    moved, usable = sensor_motion(second_difference_acc(sensors, 60.0, n=4), t, 6, smooth=4)
    w = smoothing_weights(4)
    np.testing.assert_allclose(w, np.array([1, 2, 3, 4, 3, 2, 1]) / 16)
    q = sensors[:, :5] - sensors[:, 5:]
    qs = sum(wj * q[j:len(q) - len(w) + 1 + j] for j, wj in enumerate(w))  # frames 3 .. N - 4
    assert len(moved) == len(qs) - 12 and usable.all()
    np.testing.assert_allclose(moved[1:-1], (qs[12:] - 2 * qs[6:-6] + qs[:-12])[1:-1], atol=1e-9)
    raw = q[3:len(q) - 3]  # the same frames unsmoothed: what the fit took them for before
    assert np.abs(moved - (raw[12:] - 2 * raw[6:-6] + raw[:-12])).max() > 1e-3


def test_the_accelerations_term_skips_frames_too_few_for_a_window(scene, body):
    """A chunk shorter than one window (a recording's last few frames) is fitted without the
    term, not refused."""
    pose, betas, ori, sensors = _truth(scene, body)
    glob = global_rotations(with_imu_bones(aa_to_matrix(pose), ori), SMPL_PARENTS)
    acc = second_difference_acc(sensors, 60.0, n=4)
    for n in (3, 5, 20, 40):  # windows need 2 (acc_lag + acc_smooth - 1) + 1 = 31 frames
        fitted, _, _ = fit_joints(glob[:n], np.arange(n) / 60.0, _NO_RANGES, shape_basis(body),
                                  PoseFitConfig(acc_sigma_m=0.005, iterations=5), betas=betas, acc=acc[:n])
        assert fitted.shape == (n, 24, 3, 3) and np.isfinite(fitted).all()


def test_the_accelerations_turn_hips_and_shoulders_back_without_ranges(scene, body, rng):
    """No ranges at all: the prior holds a wrong guess where it is, and the IMUs' accelerations
    (each sensor's against the pelvis sensor's) alone bring the fitted joints back."""
    pose, betas, ori, sensors = _truth(scene, body)
    t = np.arange(len(pose)) / 60.0
    guess = _turned(pose, rng, 25.0)
    glob = global_rotations(with_imu_bones(aa_to_matrix(guess), ori), SMPL_PARENTS)
    shape, acc = shape_basis(body), _accelerations(sensors, 1 / 60.0)
    sip = {}
    for sigma in (0.0, 0.005):
        cfg = PoseFitConfig(fit_shape=False, acc_sigma_m=sigma, acc_smooth=1, iterations=150)
        fitted, _, _ = fit_joints(glob, t, _NO_RANGES, shape, cfg, betas=betas, acc=acc)
        sip[sigma] = _sip(matrix_to_aa(to_local(fitted)), pose)
    assert sip[0.0] > 8.0 and sip[0.005] < sip[0.0] / 3, sip


def test_the_torsos_share_grows_with_the_misreading_between_its_floor_and_all_of_it():
    """torso_shares: the misreading (one shin's IMU turned off its bone, so the mean over the
    five sensor bones is a fifth of the turn) over torso_gate_deg, clipped to
    [TORSO_GATE_FLOOR, 1]; no gate, no shares."""
    from gipgraph.pose_fit import TORSO_GATE_FLOOR, torso_shares

    n = 120
    local = np.broadcast_to(np.eye(3), (n, 24, 3, 3)).copy()  # the rest pose
    t = np.arange(n) / 60.0
    cfg = PoseFitConfig(torso_gate_deg=6.0)
    for turn, share in ((0.0, TORSO_GATE_FLOOR), (3.0, TORSO_GATE_FLOOR), (15.0, 0.5), (27.0, 0.9), (45.0, 1.0)):
        ori = np.broadcast_to(np.eye(3), (n, 6, 3, 3)).copy()
        ori[:, 2] = aa_to_matrix(np.array([np.radians(turn), 0.0, 0.0]))
        np.testing.assert_allclose(torso_shares(local, ori, t, cfg), share, rtol=1e-6)
    assert torso_shares(local, ori, t, dataclasses.replace(cfg, torso_gate_deg=0.0)) is None


def _torso_error(pose, truth):
    """Mean geodesic error (deg) of the torso joints' global rotations."""
    g, gt = (global_rotations(aa_to_matrix(p), SMPL_PARENTS)[:, list(TORSO)] for p in (pose, truth))
    return float(geodesic_deg(g, gt).mean())


def test_a_turned_torso_comes_back_and_a_true_one_stays(scene, body, rng, monkeypatch):
    """The spine, neck and collars turned together by 15 deg (one turn, world frame): with
    `torso_sigma_deg` the fit (exact ranges and accelerations) turns them about half way back
    (7.7 deg left here: a turn about the pelvis keeps every distance to the pelvis sensor, so
    the ranges to the knees and the accelerations see it, against a prior of 10 deg), in one
    chunk or three (the torso's walk goes on from chunk to chunk); without it they stay turned.
    The true pose's torso stays where it is."""
    import gipgraph.pose_fit as pose_fit

    pose, betas, ori, sensors = _truth(scene, body)
    t = np.arange(len(pose)) / 60.0
    axis = rng.normal(size=3)
    glob = global_rotations(aa_to_matrix(pose), SMPL_PARENTS)
    glob[:, list(TORSO)] = aa_to_matrix(np.radians(15.0) * axis / np.linalg.norm(axis)) @ glob[:, list(TORSO)]
    guess = matrix_to_aa(to_local(glob))
    shape, ranges, acc = shape_basis(body), _exact_ranges(sensors, t), _accelerations(sensors, 1 / 60.0)

    def fitted(start, deg, gate=0.0):
        cfg = PoseFitConfig(torso_sigma_deg=deg, acc_smooth=1, torso_gate_deg=gate)
        return _torso_error(fit_pose(start, ori, t, ranges, shape, cfg, acc=acc)[0], pose)

    before, off, on = _torso_error(guess, pose), fitted(guess, 0.0), fitted(guess, 10.0)
    assert before > 14.0 and off > 12.0 and on < 0.6 * before, (before, off, on)
    # the guess's sensor bones are the IMUs' (only the torso was turned, its children held): it
    # misreads nothing, so `torso_gate_deg` takes the guess's torso as right, and it stays turned
    assert fitted(guess, 10.0, gate=6.0) > 0.9 * before
    assert fitted(pose, 10.0) < 1.5
    monkeypatch.setattr(pose_fit, "FIT_CHUNK", 100)  # 240 frames: three chunks (9.5 deg left)
    assert fitted(guess, 10.0) < 0.7 * before
