import dataclasses

import numpy as np
import pytest

from gipgraph.geometry import point_segment_distance, segment_segment_distance
from gipgraph.io.session import read_session, write_session
from gipgraph.synth import load_noise, simulate_session
from gipgraph.synth.imu import second_difference_acc, synthesize_imu
from gipgraph.synth.noise import ImuNoise, UwbNoise
from gipgraph.synth.uwb import blocked, sensor_pairs, synthesize_ranges


def test_acceleration_of_rest_is_zero_and_constant_acceleration_is_exact():
    t = np.arange(100) / 60.0
    rest = np.ones((100, 6, 3))
    np.testing.assert_allclose(second_difference_acc(rest, 60.0), 0.0, atol=1e-9)
    a = np.array([0.3, -1.2, 2.0])
    moving = rest + 0.5 * a * t[:, None, None] ** 2
    np.testing.assert_allclose(second_difference_acc(moving, 60.0), np.broadcast_to(a, moving.shape), atol=1e-6)


def test_orientations_round_trip_through_the_file(tmp_path, scene, body):
    session, _ = simulate_session(scene, load_noise("clean"), 0, body=body)
    write_session(session, tmp_path / "s.h5")
    back = read_session(tmp_path / "s.h5")
    st = body.forward_np(scene[0].pose, scene[0].trans, scene[0].betas, mesh=False)
    from gipgraph.rotations import quat_to_matrix

    np.testing.assert_allclose(quat_to_matrix(back.people[0].ori), st.sensor_rots[: len(back.people[0].t)], atol=1e-6)


def test_imu_noise_changes_the_streams(rng, scene, body):
    st = body.forward_np(scene[0].pose, scene[0].trans, scene[0].betas, mesh=False)
    q0, a0 = synthesize_imu(st.sensor_rots, st.sensors, 60.0, ImuNoise(), rng)
    q1, a1 = synthesize_imu(st.sensor_rots, st.sensors, 60.0, ImuNoise(0.1, 0.05, 0.5, 1.0), rng)
    assert 0.05 < np.std(a1 - a0) < 0.2


def test_clean_ranges_reproduce_sensor_distances(scene, body):
    session, rows = simulate_session(scene, load_noise("clean"), 0, body=body)
    np.testing.assert_allclose(rows.d, rows.d_true, atol=1e-5)
    # and d_true is the geometry at the row's time (rows at frame instants compared directly)
    pts = np.concatenate([body.forward_np(m.pose, m.trans, m.betas, mesh=False).sensors for m in scene], axis=1)
    f = rows.t * 60.0
    on_frame = np.abs(f - np.rint(f)) < 1e-9
    i = np.rint(f[on_frame]).astype(int)
    geo = np.linalg.norm(pts[i, rows.a[on_frame]] - pts[i, rows.b[on_frame]], axis=1)
    np.testing.assert_allclose(rows.d[on_frame], geo, atol=1e-5)


def test_every_pair_is_scheduled_at_the_rate(scene, body):
    _, rows = simulate_session(scene, load_noise("clean"), 0, body=body)
    pairs = sensor_pairs(2)
    assert len(pairs) == 2 * 15 + 36
    counts = np.bincount(rows.a * 12 + rows.b, minlength=144)[pairs[:, 0] * 12 + pairs[:, 1]]
    duration = (scene[0].n_frames - 1) / 60.0
    assert np.all(np.abs(counts - 40 * duration) <= 2)


def test_gipdb_range_errors_match_the_paper(gipdb_session):
    session, rows = gipdb_session
    owner = session.columns().owner
    same = owner[rows.a] == owner[rows.b]
    err = rows.d.astype(float) - rows.d_true
    assert np.sqrt(np.mean(err[same] ** 2)) == pytest.approx(0.05, abs=0.01)
    assert np.sqrt(np.mean(err[~same] ** 2)) == pytest.approx(0.15, abs=0.03)
    assert err[rows.nlos].mean() > err[~rows.nlos].mean() + 0.03  # NLOS rows are biased long


def test_a_body_in_between_blocks_the_path():
    # person standing at the origin (capsule ends from joints): a path through it is blocked
    joints = np.zeros((24, 3))
    joints[:, 2] = np.linspace(0.0, 1.5, 24)  # crude: every joint on the vertical axis
    from gipgraph.geometry import BODY_CAPSULES

    ends = np.array([[a, b] for a, b, _ in BODY_CAPSULES])
    radii = np.array([r for *_, r in BODY_CAPSULES])
    caps = joints[ends][None, None]  # (1 event, 1 person, C, 2, 3)
    through = blocked(np.array([[-2.0, 0.0, 1.0]]), np.array([[2.0, 0.0, 1.0]]), caps, radii)
    beside = blocked(np.array([[-2.0, 1.0, 1.0]]), np.array([[2.0, 1.0, 1.0]]), caps, radii)
    assert through[0] and not beside[0]


@pytest.mark.parametrize("origin", [0.0, 500.0])
def test_the_capsules_quick_test_keeps_the_exact_answer(rng, origin):
    """`blocked` skips capsules whose midpoint is beyond their reach of the path (in float32):
    on random paths through random bodies, near the origin or 500 m out, it answers as the
    exact test of every capsule near the path."""
    from gipgraph.geometry import point_segment_distance, segment_segment_distance
    from gipgraph.synth.uwb import TRIM_M, _NEAR_M

    n, people, c = 4000, 3, 9
    pelvis = rng.uniform(-1.5, 1.5, (n, people, 1, 1, 3))
    caps = pelvis + rng.normal(0.0, 0.5, (n, people, c, 2, 3))
    caps[:, :, 0, 0] = pelvis[:, :, 0, 0]  # the first capsule starts at the pelvis, as the body's do
    radii = rng.uniform(0.05, 0.3, c)
    pa, pb = rng.uniform(-3.0, 3.0, (n, 3)), rng.uniform(-3.0, 3.0, (n, 3))
    caps, pa, pb = caps + origin, pa + origin, pb + origin
    length = np.linalg.norm(pb - pa, axis=1, keepdims=True)
    trim = np.minimum(TRIM_M, 0.45 * length) / length
    s0, s1 = pa + trim * (pb - pa), pb - trim * (pb - pa)
    exact = np.zeros(n, dtype=bool)
    for q in range(people):
        near = point_segment_distance(caps[:, q, 0, 0], s0, s1) < _NEAR_M
        d = segment_segment_distance(s0[:, None], s1[:, None], caps[:, q, :, 0], caps[:, q, :, 1])
        exact |= near & (d < radii).any(axis=1)
    assert 0.1 < exact.mean() < 0.9
    np.testing.assert_array_equal(blocked(pa, pb, caps, radii), exact)


def test_nlos_is_more_frequent_when_people_are_close(body, rng):
    """Two standing people with random headings: the share of the 36 between-person paths that
    pass through a body falls with their distance (the partner fills more of the view up close).
    In procedural scenes the share at < 1 m is lower than further apart, because close people
    there mostly face each other (talk, approach); this pins the sensing model, all else equal."""
    from gipgraph.geometry import BODY_CAPSULES

    ends = np.array([[a, b] for a, b, _ in BODY_CAPSULES])
    radii = np.array([r for *_, r in BODY_CAPSULES])
    n = 300

    def standing(yaw, at):
        pose = np.zeros((n, 24, 3))
        pose[:, 0, 2] = yaw  # root rotation about the vertical (z up)
        st = body.forward_np(pose, at, None, mesh=False)
        return st.sensors, st.joints

    def nlos_share(d):
        ang = rng.uniform(-np.pi, np.pi, n)
        sa, ja = standing(rng.uniform(-np.pi, np.pi, n), np.zeros((n, 3)))
        sb, jb = standing(rng.uniform(-np.pi, np.pi, n), d * np.stack([np.cos(ang), np.sin(ang), 0 * ang], axis=1))
        np.testing.assert_allclose(sa[:, 4, 2], sa[0, 4, 2])  # yaw keeps the head's height: upright bodies
        caps = np.stack([ja[:, ends], jb[:, ends]], axis=1)
        return np.mean([blocked(sa[:, i], sb[:, j], caps, radii).mean() for i in range(6) for j in range(6)])

    close, far = nlos_share(0.6), nlos_share(5.0)
    assert close > far + 0.15


def test_segment_distance_matches_brute_force(rng):
    p1, q1, p2, q2 = (rng.normal(size=(50, 3)) for _ in range(4))
    s = np.linspace(0, 1, 201)
    a = p1[:, None] + s[None, :, None] * (q1 - p1)[:, None]
    b = p2[:, None] + s[None, :, None] * (q2 - p2)[:, None]
    brute = np.linalg.norm(a[:, :, None] - b[:, None], axis=-1).min(axis=(1, 2))
    np.testing.assert_allclose(segment_segment_distance(p1, q1, p2, q2), brute, atol=2e-3)
    np.testing.assert_allclose(point_segment_distance(p2, p1, q1),
                               np.linalg.norm(a - p2[:, None], axis=-1).min(axis=1), atol=2e-3)


def test_max_range_and_dropouts(scene, body, rng):
    pts = np.concatenate([body.forward_np(m.pose, m.trans, m.betas, mesh=False).sensors for m in scene], axis=1)
    joints = np.stack([body.forward_np(m.pose, m.trans, m.betas, mesh=False).joints for m in scene], axis=1)
    full = synthesize_ranges(pts, joints, 60.0, UwbNoise(), rng)
    short = synthesize_ranges(pts, joints, 60.0, UwbNoise(max_range_m=1.0), rng)
    assert short.d_true.max() <= 1.0 < full.d_true.max()


def test_outlier_rows_are_lengthened_within_bounds(scene, body):
    _, plain = simulate_session(scene, load_noise("gipdb"), 3, body=body)
    session, dirty = simulate_session(scene, load_noise("gipdb_outliers"), 3, body=body)
    owner = session.columns().owner
    between = owner[dirty.a] != owner[dirty.b]
    assert dirty.outlier[between].mean() == pytest.approx(0.2, abs=0.01)
    assert not dirty.outlier[~between].any() and not plain.outlier.any()
    # same seed, same rows: only the outliers differ, by 0.3-2 m
    np.testing.assert_array_equal(plain.t, dirty.t)
    extra = dirty.d.astype(float) - plain.d.astype(float)
    assert np.all(np.abs(extra[~dirty.outlier]) < 1e-6)
    assert extra[dirty.outlier].min() >= 0.3 - 1e-5 and extra[dirty.outlier].max() <= 2.0 + 1e-5


def test_persistent_gaussians_are_a_stationary_ar1(rng):
    from gipgraph.synth.uwb import persistent_gaussians

    z = persistent_gaussians(400, 400, 0.025, 0.5, rng)  # 40 Hz slots, 0.5 s time constant
    rho = np.exp(-0.025 / 0.5)
    assert abs(z.mean()) < 0.05 and abs(z[:, 0].std() - 1) < 0.1 and abs(z[:, -1].std() - 1) < 0.1
    lag1 = np.mean(z[:, 1:] * z[:, :-1])
    assert lag1 == pytest.approx(rho, abs=0.02)
    assert np.mean(z[:, 20:] * z[:, :-20]) == pytest.approx(rho**20, abs=0.03)


def test_a_persistent_nlos_excess_keeps_its_mean_and_lasts(scene, body):
    """uwb.between.nlos_tau_s: each pair's NLOS excess stays an exponential of the same mean, but
    consecutive blocked rows of one pair now share it (independent before)."""
    base = load_noise("gipdb")
    held = dataclasses.replace(base, uwb=dataclasses.replace(
        base.uwb, between=dataclasses.replace(base.uwb.between, nlos_tau_s=1.0)))

    def excess_and_lag1(noise):
        session, rows = simulate_session(scene, noise, 3, body=body)
        owner = session.columns().owner
        m = (owner[rows.a] != owner[rows.b]) & rows.nlos & ~rows.outlier
        err = rows.d[m].astype(float) - rows.d_true[m]
        pair = rows.a[m].astype(np.int64) * 10_000 + rows.b[m]
        order = np.lexsort((rows.t[m], pair))
        e, p = err[order], pair[order]
        same = p[1:] == p[:-1]
        x, y = e[1:][same] - e.mean(), e[:-1][same] - e.mean()
        return e.mean(), float(np.mean(x * y) / np.mean(x * x))

    mean0, corr0 = excess_and_lag1(base)
    mean1, corr1 = excess_and_lag1(held)
    assert mean1 == pytest.approx(mean0, rel=0.25) and mean0 == pytest.approx(0.13, abs=0.04)
    assert corr0 < 0.2 and corr1 > 0.6


def test_a_tilted_sensor_at_rest_leaks_gravity_and_an_episode_turns_the_heading(rng):
    from gipgraph.rotations import quat_to_matrix

    t, s = 1200, 6  # 20 s at rest
    rots, pts = np.broadcast_to(np.eye(3), (t, s, 3, 3)).copy(), np.zeros((t, s, 3))
    q, acc = synthesize_imu(rots, pts, 60.0, ImuNoise(tilt_error_deg=2.0), rng)
    tilt = np.arccos(np.clip(quat_to_matrix(q)[0, :, 2, 2], -1, 1))  # (S,) each sensor's tilt, rad
    assert np.allclose(acc, acc[:1]) and np.linalg.norm(acc[0], axis=1).max() > 0.05  # constant, m/s^2 of it
    np.testing.assert_allclose(np.linalg.norm(acc[0], axis=1), 2 * 9.81 * np.sin(tilt / 2), atol=1e-6)  # |R g - g|
    q, acc = synthesize_imu(rots, pts, 60.0, ImuNoise(mag_episodes_per_min=6.0, mag_episode_deg=10.0,
                                                          mag_episode_s=4.0), rng)
    yaw = np.degrees(np.arctan2(quat_to_matrix(q)[..., 1, 0], quat_to_matrix(q)[..., 0, 0]))  # (T, S)
    assert np.abs(yaw).max() > 3.0 and (np.abs(yaw) < 1e-9).mean() > 0.2  # episodes, and calm between them
    np.testing.assert_allclose(acc, 0.0, atol=1e-9)  # a heading error turns no gravity into acceleration
    assert np.abs(np.diff(yaw, axis=0)).max() < 1.5  # eased in over 1 s (60 frames), never a jump of degrees


def test_device_clocks_shift_each_persons_frames_and_nothing_else(scene, body):
    base = load_noise("gipdb")
    skewed = _with_imu(base, clock_offset_s=0.05, clock_drift_ppm=100.0)
    s0, r0 = simulate_session(scene, base, 3, body=body)
    s1, r1 = simulate_session(scene, skewed, 3, body=body)
    np.testing.assert_array_equal(r0.d, r1.d)  # the UWB clock and its ranges are the reference
    for a, b in zip(s0.people, s1.people):
        np.testing.assert_array_equal(a.ori, b.ori)
        np.testing.assert_array_equal(b.truth.t, b.t)  # the truth is on the person's clock (FORMATS.md)
        np.testing.assert_array_equal(a.truth.pose, b.truth.pose)
        shift = b.t - a.t  # offset + drift t
        slope = np.polyfit(a.t, shift, 1)[0]
        assert np.ptp(shift - slope * a.t) < 1e-9 and abs(slope) < 1e-3 and np.all(np.diff(b.t) > 0)
    assert abs(s1.people[0].t[0] - s1.people[1].t[0]) > 1e-4  # each person has their own offset


def test_a_channel_budget_shares_its_ranges_among_all_pairs(scene, body):
    from gipgraph.synth.uwb import pair_rate

    base = load_noise("clean")
    tight = _with_uwb(base, budget_hz=300.0)
    pairs = len(sensor_pairs(2))  # 15 + 15 + 36 = 66 pairs
    assert pair_rate(tight.uwb, pairs) == pytest.approx(300.0 / 66) and pair_rate(base.uwb, pairs) == 40.0
    session, rows = simulate_session(scene, tight, 3, body=body)
    duration = session.people[0].t[-1] - session.people[0].t[0]
    assert len(rows.t) / duration == pytest.approx(300.0, rel=0.05)  # the whole channel, everybody together


def _with_uwb(noise, **keys):
    """The noise model with these keys of its UWB table replaced."""
    return dataclasses.replace(noise, uwb=dataclasses.replace(noise.uwb, **keys))


def _with_imu(noise, **keys):
    """The noise model with these keys of its IMU table replaced."""
    return dataclasses.replace(noise, imu=dataclasses.replace(noise.imu, **keys))


def test_radio_biases_bursts_and_late_stamps(scene, body):
    """Each radio's bias adds to every range it takes part in; a burst loses every row in it;
    a reported time errs around its event's (whose true distance it keeps)."""
    base = load_noise("clean")
    _, rows = simulate_session(scene, _with_uwb(base, radio_bias_m=0.05), 2, body=body)
    err = rows.d - rows.d_true
    pair = rows.a * 100 + rows.b
    means = np.array([err[pair == q].mean() for q in np.unique(pair)])
    assert 0.03 < means.std() < 0.08 and np.all([np.ptp(err[pair == q]) < 0.02 for q in np.unique(pair)])

    _, full = simulate_session(scene, base, 2, body=body)
    _, lossy = simulate_session(scene, _with_uwb(base, burst_per_min=20.0, burst_s=0.5), 2, body=body)
    gaps = np.diff(np.unique(np.round(lossy.t, 6)))
    assert 0.5 * len(full.t) < len(lossy.t) < 0.97 * len(full.t) and gaps.max() > 0.3 > np.diff(full.t).max()

    _, late = simulate_session(scene, _with_uwb(base, report_jitter_s=0.01), 2, body=body)
    assert np.all(np.diff(late.t) >= 0) and not np.array_equal(late.t, full.t)
    np.testing.assert_allclose(np.sort(late.d_true), np.sort(full.d_true))


def test_mounts_and_stamp_jitter_from_the_noise_model(scene, body):
    """imu.mount_*: the sensors sit off their bones (each IMU turned by a constant rotation);
    imu.timestamp_jitter_s: the stamps err but stay increasing, the truth keeps its frame's."""
    base = load_noise("clean")
    s0, _ = simulate_session(scene, base, 4, body=body)
    mounted = _with_imu(base, mount_rot_deg=10.0, mount_offset_m=0.02)
    s1, _ = simulate_session(scene, mounted, 4, body=body)
    dot = np.abs(np.sum(s0.people[0].ori.astype(float) * s1.people[0].ori.astype(float), axis=-1)).clip(max=1.0)
    turn = np.degrees(2 * np.arccos(dot)).mean(axis=0)  # per sensor: a constant turn of ~10 deg
    assert np.all(turn > 1.0) and np.all(turn < 40.0) and np.allclose(s0.people[0].t, s1.people[0].t)
    np.testing.assert_array_equal(s0.people[0].truth.pose, s1.people[0].truth.pose)
    jittery = _with_imu(base, timestamp_jitter_s=0.003)
    s2, _ = simulate_session(scene, jittery, 4, body=body)
    for a, b in zip(s0.people, s2.people):
        step = np.diff(a.t).min()
        assert np.all(np.diff(b.t) > 0) and 0 < np.abs(b.t - a.t).max() <= 0.4 * step + 1e-12
        np.testing.assert_array_equal(b.truth.t, b.t)


def test_realistic_preset_loads_and_simulates(scene, body):
    noise = load_noise("realistic")
    assert noise.name == "realistic" and noise.uwb.budget_hz > 0 and noise.imu.clock_offset_s > 0
    session, rows = simulate_session(scene, noise, 6, body=body)
    assert len(rows.t) > 1000 and np.all(np.diff(session.uwb.t) >= 0)


def test_nearest_first_shares_the_budget_by_distance(scene, body):
    """uwb.scheduler = nearest: the same budget as the round robin, near pairs more often than
    far ones, none over rate_hz; the water-filled shares sum to the budget."""
    from gipgraph.synth.uwb import _water_fill

    shares = _water_fill(np.array([4.0, 2.0, 1.0, 0.5, 0.25]), 2.5)
    assert shares.sum() == pytest.approx(2.5) and shares.max() <= 1.0 and np.all(np.diff(shares) <= 0)
    base = load_noise("clean")
    session, rows = simulate_session(scene, _with_uwb(base, budget_hz=600.0, scheduler="nearest"), 7, body=body)
    _, fair = simulate_session(scene, _with_uwb(base, budget_hz=600.0), 7, body=body)
    span = rows.t.max() - rows.t.min()
    assert len(rows.t) == pytest.approx(len(fair.t), rel=0.05) and len(rows.t) / span == pytest.approx(600.0, rel=0.05)
    pair = rows.a * 100 + rows.b
    keys, counts = np.unique(pair, return_counts=True)
    mean_d = np.array([rows.d_true[pair == q].mean() for q in keys])
    near, far = counts[mean_d < np.quantile(mean_d, 0.25)], counts[mean_d > np.quantile(mean_d, 0.75)]
    assert near.mean() > 2 * far.mean() and counts.max() <= 40.0 * span + 2


def test_per_component_draws_leave_the_other_components_as_they_were(scene, body):
    """draws = per_component: a key set to zero changes its own component and nothing else;
    shared draws (the default) shift every component drawn after it."""
    from gipgraph.synth import load_noise_spec

    def pair(draws: str, keys: str):
        noise = f"realistic:draws={draws}"
        return (simulate_session(scene, load_noise_spec(noise), 6, body=body),
                simulate_session(scene, load_noise_spec(f"{noise};{keys}"), 6, body=body))

    # the magnetic episodes are an IMU component: the ranges stay to the bit, the IMUs move
    (s0, r0), (s1, r1) = pair("per_component", "imu.mag_episodes_per_min=0")
    np.testing.assert_array_equal(r0.d, r1.d)
    np.testing.assert_array_equal(r0.t, r1.t)
    assert not np.array_equal(s0.people[0].ori, s1.people[0].ori)
    for a, b in zip(s0.people, s1.people):
        np.testing.assert_array_equal(a.t, b.t)  # the clocks' draws are their own
    (_, r0), (_, r1) = pair("shared", "imu.mag_episodes_per_min=0")
    assert not np.array_equal(r0.d, r1.d)

    # the radios' biases: the IMUs stay, and each pair's ranges move by the sum of its two biases
    (s0, r0), (s1, r1) = pair("per_component", "uwb.radio_bias_m=0")
    for a, b in zip(s0.people, s1.people):
        np.testing.assert_array_equal(a.acc, b.acc)
    np.testing.assert_array_equal(r0.t, r1.t)
    shift = r0.d.astype(np.float64) - r1.d
    unclamped = (r0.d > 0.02) & (r1.d > 0.02)
    pair_id = r0.a * 1000 + r0.b
    for p in np.unique(pair_id)[:20]:
        rows = (pair_id == p) & unclamped
        assert np.ptp(shift[rows]) < 1e-5  # float32 distances
    assert np.std(shift) > 0.005
