import numpy as np
import pytest

from gipgraph.graph.config import PoseFitConfig, load_solver_config
from gipgraph.graph.ranges import resolve_ranges
from gipgraph.graph.tracker import GroupTracker
from gipgraph.net.infer import network_priors
from gipgraph.net.live import CHECK_RATE_AFTER, LivePriors, Regrid

# how far a live prior may be behind the newest frame: a hop of 10 frames and the pose fit's lag
LAGGED = (10 + PoseFitConfig().live_lag_frames + 1) / 60


def test_live_network_and_tracker_end_to_end(gipdb_session, body):
    session, _ = gipdb_session
    offline = network_priors(session, body)
    live = LivePriors(session.ids, body, hop=10, pose_fit=None)  # step 1 alone, as network_priors
    tracker = GroupTracker(session.ids, load_solver_config())
    ranges = resolve_ranges(session, session.ids)
    own = [np.stack(rows, axis=1) for rows in session.own_ranges()]
    clock = session.people[0].t
    got, r0, answers = [[] for _ in session.people], 0, []
    for i, t in enumerate(clock):
        for k, person in enumerate(session.people):
            new_rows = (own[k][:, 0] > (clock[i - 1] if i else -np.inf)) & (own[k][:, 0] <= t)
            live.push(k, t, person.ori[i], person.acc[i], own[k][new_rows])
        frames = live.ready()
        if frames[0]:
            r1 = int(np.searchsorted(ranges.t, frames[0][-1].t, side="right"))
            answers.append(tracker.update(frames, ranges.select(slice(r0, r1))))
            r0 = r1
        for k in range(len(got)):
            got[k] += frames[k]
    n = len(clock) - len(clock) % 10
    assert [len(g) for g in got] == [n, n]
    for k, frames in enumerate(got):
        offsets = np.array([f.sensor_offsets for f in frames])
        assert np.abs(offsets - offline[k].sensor_offsets[:n]).mean() < 0.01  # same network, causal inputs
        assert [f.t for f in frames] == list(session.people[k].t[:n])
        # the pelvis IMU's root, integrated frame by frame with a running lever fit: the same
        # second differences as the offline one's (which fits the lever to the whole recording)
        imu = np.array([f.imu_trans for f in frames])[::12]
        settled = np.array([f.t for f in frames])[::12] - frames[0].t >= 2.0  # LiveInertial.settle_s
        assert np.isnan(imu[~settled]).all() and np.isfinite(imu[settled]).all()
        diff = np.diff(imu[settled] - offline[k].imu_trans[:n:12][settled], n=2, axis=0)
        assert np.abs(diff).max() < 0.01  # metres, against 0.14 m of second difference in the scene
    assert np.isfinite(answers[-1]).all()
    est = tracker.finish()
    truth = [p.truth.trans for p in session.people]
    rel = (est[1] - est[0]) - (truth[1][:len(est[1])] - truth[0][:len(est[0])])
    assert np.sqrt(np.mean(np.sum(rel**2, axis=1))) < 0.2


def test_live_refuses_a_bad_hop_time_going_back_and_bad_orientations(body):
    with pytest.raises(ValueError, match="hop must be"):
        LivePriors(["a"], body, hop=0)
    live = LivePriors(["a"], body)
    q = np.tile([1.0, 0, 0, 0], (6, 1))
    live.push(0, 1.0, q, np.zeros((6, 3)))
    with pytest.raises(ValueError, match="person 'a': IMU time"):
        live.push(0, 0.5, q, np.zeros((6, 3)))
    with pytest.raises(ValueError, match=r"person 'a': ori at t=2.0 must be \(6, 4\) unit quaternions, got shape \(5, 4\)"):
        live.push(0, 2.0, q[:5], np.zeros((6, 3)))
    with pytest.raises(ValueError, match="norms off 1"):
        live.push(0, 2.0, 2.0 * q, np.zeros((6, 3)))
    assert len(live.people[0].t) == 1  # nothing of a refused frame was kept
    # these frames repeat one reading with no ranges, as a dead unit's do: dead_s=0 keeps them all
    fast = LivePriors(["b"], body, dead_s=0.0)
    with pytest.raises(ValueError, match=r"person 'b': IMU at 100.0 Hz"):
        for i in range(CHECK_RATE_AFTER + 10):
            fast.push(0, i / 100.0, q, np.zeros((6, 3)))
    steady = LivePriors(["c"], body, dead_s=0.0)
    stamps = np.arange(CHECK_RATE_AFTER + 10) / 60.0 + np.random.default_rng(0).normal(0.0, 0.002, CHECK_RATE_AFTER + 10)
    for t in stamps:  # 60 Hz passes, its stamps jittered by 2 ms as real hosts stamp them
        steady.push(0, t, q, np.zeros((6, 3)))


def test_network_priors_at_another_imu_rate(gipdb_session, body):
    """A 100 Hz recording gets the priors of the same motion at 60 Hz (the network's rate)."""
    import copy

    from gipgraph.net.infer import _at_rate

    session, _ = gipdb_session
    fast = copy.deepcopy(session)
    for person in fast.people:
        stream = _at_rate(person, 100.0)
        person.t, person.ori, person.acc = stream.t, stream.ori.astype(np.float32), stream.acc.astype(np.float32)
    slow_priors, fast_priors = network_priors(session, body), network_priors(fast, body)
    for s, f in zip(slow_priors, fast_priors):
        assert len(f.t) > 1.6 * len(s.t)
        off = np.stack([np.interp(f.t, s.t, col) for col in s.sensor_offsets.reshape(len(s.t), -1).T], axis=1)
        # measured: 0.3 mm and 3 cm over ~5 m; without the resampling 3-5 mm and 0.3-0.5 m
        assert np.abs(off - f.sensor_offsets.reshape(len(f.t), -1)).mean() < 0.002
        moved = lambda p: p.trans[-1] - p.trans[0]
        assert np.linalg.norm(moved(s) - moved(f)) < 0.1


def test_resampling_makes_up_no_frames_across_a_gap(gipdb_session):
    """A 100 Hz stream with 2 s missing: the 60 Hz clock it is resampled to has no stamp in the
    gap, starts again at the first frame after it, and runs at 60 Hz on both sides."""
    import dataclasses

    from gipgraph.net.infer import _at_rate

    fast = _at_rate(gipdb_session[0].people[0], 100.0)
    keep = (fast.t < fast.t[0] + 4.0) | (fast.t >= fast.t[0] + 6.0)
    holed = dataclasses.replace(fast, t=fast.t[keep], ori=fast.ori[keep], acc=fast.acc[keep])
    grid = _at_rate(holed, 60.0).t
    after = holed.t[np.flatnonzero(np.diff(holed.t) > 1.0)[0] + 1]
    assert not ((grid > fast.t[0] + 4.0) & (grid < after)).any() and after in grid
    steps = np.diff(grid)
    np.testing.assert_allclose(steps[steps < 1.0], 1 / 60, atol=1e-9)


def test_regrid_puts_frames_on_the_network_clock():
    """A 100 Hz stream turning at a steady rate about z, its acceleration linear in time: the
    grid frames (60 Hz) are the motion at their stamps; a repeated reading stays the same to the
    bit; across a gap nothing is made up and the grid starts again after it."""
    from gipgraph.rotations import matrix_to_quat, rot_z

    def frame(t):
        q = matrix_to_quat(rot_z(np.full(6, 2.0 * t + 0.3 * np.arange(6))))  # six sensors, 2 rad/s
        return q, np.tile([[t, 2.0 * t, -1.0]], (6, 1))

    regrid, got = Regrid(gap_s=0.25), []
    for t in 1.0 + np.arange(101) / 100.0:
        got += regrid.push(t, *frame(t))
    stamps = np.array([g[0] for g in got])
    np.testing.assert_allclose(stamps, 1.0 + np.arange(61) / 60.0)
    for t, q, acc in got:
        want_q, want_acc = frame(t)
        np.testing.assert_allclose(np.abs(np.sum(q * want_q, axis=1)), 1.0, atol=1e-12)
        np.testing.assert_allclose(acc, want_acc, atol=1e-12)
    q, acc = frame(3.0)
    held = [g for i in range(1, 11) for g in regrid.push(3.0 + i / 100.0, q, acc)]  # a reading repeated, after a gap
    np.testing.assert_allclose([g[0] for g in held], 3.01 + np.arange(6) / 60.0)  # the grid starts after the gap
    assert all(np.array_equal(q1, q) and np.array_equal(a1, acc) for _, q1, a1 in held)


def test_live_priors_resample_another_imu_rate(gipdb_session, body):
    """A 100 Hz recording pushed with resample=True gives the priors of the same recording
    resampled to 60 Hz beforehand (offline, `_at_rate`) and pushed as it is."""
    from gipgraph.net.infer import _at_rate

    session, _ = gipdb_session
    person = session.people[0]
    fast = _at_rate(person, 100.0)
    slow = _at_rate(fast, 60.0)
    own = np.stack(session.own_ranges()[0], axis=1)
    got = []
    for stream, resample in ((fast, True), (slow, False)):
        # step 1 alone: the live fit takes the rows in by the hop, which the two streams push at other frames
        live, frames, r0 = LivePriors([person.id], body, resample=resample, pose_fit=None), [], 0
        for t, ori, acc in zip(stream.t, stream.ori, stream.acc):
            r1 = int(np.searchsorted(own[:, 0], t, side="right"))
            live.push(0, t, ori, acc, own[r0:r1])
            r0 = r1
            frames += live.ready()[0]
        got.append(frames + live.flush()[0])
    (a, b), n = got, min(len(g) for g in got)
    assert abs(len(a) - len(b)) <= 1 and n > 0.95 * len(slow.t)
    np.testing.assert_allclose([f.t for f in a[:n]], [f.t for f in b[:n]], atol=1e-9)
    np.testing.assert_allclose([f.sensor_offsets for f in a[:n]], [f.sensor_offsets for f in b[:n]], atol=1e-4)


def test_live_priors_go_on_without_a_dark_person(gipdb_session, body):
    """Person 2 sends nothing 4-7 s: person 1's priors keep coming (not held back, none lost);
    person 2's resume on return, from a fresh network state, their trans holding across the gap."""
    session, _ = gipdb_session
    live = LivePriors(session.ids, body, hop=10)
    clock = session.people[0].t
    got = [[], []]
    lag = []  # person 1's newest emitted frame behind the clock, while person 2 is dark
    for i, t in enumerate(clock):
        for k, person in enumerate(session.people):
            if k == 0 or not 4.0 <= t - clock[0] < 7.0:
                live.push(k, t, person.ori[i], person.acc[i])
        for k, frames in enumerate(live.ready()):
            got[k] += frames
        if 5.0 <= t - clock[0] < 7.0:
            lag.append(t - got[0][-1].t)
    for k, frames in enumerate(live.flush()):
        got[k] += frames
    assert max(lag) < LAGGED  # the dark person held nobody back
    assert [f.t for f in got[0]] == list(clock[:len(got[0])]) and len(got[0]) >= len(clock) - 10
    t2 = np.array([f.t for f in got[1]]) - clock[0]
    assert not ((t2 >= 4.0) & (t2 < 7.0)).any() and (t2 > 7.0).sum() >= len(clock) - 7 * 60 - 10
    before, after = np.flatnonzero(t2 < 4.0)[-1], np.flatnonzero(t2 >= 7.0)[0]
    np.testing.assert_allclose(got[1][after].trans, got[1][before].trans)  # no motion made up across the gap
    assert np.isfinite([f.sensor_offsets for f in got[1]]).all()


def test_live_priors_go_dark_while_a_pelvis_is_dead(gipdb_session, body):
    """Person 2's pelvis dies 4-7 s (gipgraph/dead_sensors.py): found 0.5 s in, person 2 is dark
    from there (the frozen frames not yet emitted are dropped) and nobody waits for them; on
    its return their priors resume."""
    import copy

    from gipgraph.synth.faults import apply_faults, parse_fault

    session = apply_faults(copy.deepcopy(gipdb_session[0]), [parse_fault("dead:p2:pelvis:4:7")])
    live = LivePriors(session.ids, body, hop=10)
    own = [np.stack(rows, axis=1) for rows in session.own_ranges()]
    clock, got, lag = session.people[0].t, [[], []], []
    for i, t in enumerate(clock):
        for k, person in enumerate(session.people):
            new_rows = (own[k][:, 0] > (clock[i - 1] if i else -np.inf)) & (own[k][:, 0] <= t)
            live.push(k, t, person.ori[i], person.acc[i], own[k][new_rows])
        for k, frames in enumerate(live.ready()):
            got[k] += frames
        if 4.6 <= t < 7.0:
            lag.append(t - got[0][-1].t)
    ((pid, sensor, died, found),) = live.dead_found
    assert (pid, sensor) == ("p2", "pelvis") and 3.98 < died <= 4.0 and 4.5 <= found < 4.52
    assert max(lag) < LAGGED  # the dead pelvis held nobody back
    t2 = np.array([f.t for f in got[1]])
    assert not ((t2 > found - 1 / 60) & (t2 < 7.0)).any()
    # (no flush: the last hop and the fit's lag are still held)
    assert (t2 > 7.0).sum() >= np.sum(clock > 7.0) - round(LAGGED * 60) and np.isfinite([f.sensor_offsets for f in got[1]]).all()


def test_clock_rate_averages_jitter_and_skips_gaps():
    """A 60 Hz clock stamped with 2 ms jitter reads 60 Hz over 2 s (the median single step read
    63.5 Hz over 20), and a dropped frame does not slow it."""
    from gipgraph.geometry import clock_rate

    t = np.arange(121) / 60.0 + np.random.default_rng(1).normal(0.0, 0.002, 121)
    assert clock_rate(t, 0.0) == pytest.approx(60.0, rel=0.005)
    assert clock_rate(np.delete(np.arange(121) / 60.0, 50), 0.0) == pytest.approx(60.0, rel=1e-9)
    assert clock_rate(np.arange(50) / 104.0, 0.0) == pytest.approx(104.0)


def test_priors_of_people_stacked_in_one_call_are_each_ones_own(body):
    """LivePriors makes everybody's frames of a hop into one prior (to_prior with `starts`) and
    cuts it: each person's part equals to_prior of that person alone, trans from 0 included."""
    from gipgraph.net.infer import to_prior
    from gipgraph.net.output import NetOutput
    from gipgraph.rotations import aa_to_matrix

    rng = np.random.default_rng(3)

    def person(n):
        t = 4.0 + np.arange(n) / 60.0
        ori = aa_to_matrix(rng.normal(0, 0.5, (n * 6, 3))).reshape(n, 6, 3, 3)
        eye6 = np.tile([1.0, 0, 0, 0, 1, 0], 23)
        out = NetOutput(off=rng.normal(0, 0.3, (n, 18)), off_logvar=rng.normal(-5, 1, (n, 18)),
                        rot=eye6 + rng.normal(0, 0.1, (n, 138)), vel=rng.normal(0, 1, (n, 3)),
                        vel_logvar=rng.normal(-3, 1, (n, 3)), contact=rng.normal(0, 1, (n, 2)))
        return t, ori, out

    people = [person(n) for n in (11, 10, 11)]
    alone = [to_prior("p", t, ori, out, body) for t, ori, out in people]
    starts = np.array([0, 11, 21])
    stacked = to_prior("p", np.concatenate([p[0] for p in people]), np.concatenate([p[1] for p in people]),
                       NetOutput.combine(lambda *v: np.concatenate(v), *[p[2] for p in people]), body, starts=starts)
    for a, lo, hi in zip(alone, starts, [11, 21, 32]):
        cut = stacked.cut(lo, hi)
        for name, v in a.frame_arrays().items():
            np.testing.assert_allclose(getattr(cut, name), v, atol=1e-12, err_msg=name)


def test_live_priors_line_up_a_late_imu_clock(body):
    """Person 2's IMU stamps 80 ms late against the UWB clock, 30 s of gipdb motion: the live
    clock moves toward the lag from the first 10 s on, and the frames emitted carry UWB stamps,
    in order; person 1's clock is left alone. The network reads the ranges too and leans the
    joints it guesses toward their timing, which the clock's pose, those joints averaged over
    `clock.pose_smooth_s`, leaves out (this scene: 74 of 80 ms after 30 s, against 6 with the
    pose as it is; seed 9's, 80 against 73; tests/test_clocks.py has the estimate itself on
    known sensors)."""
    from gipgraph.motion import generate_scene
    from gipgraph.net.live import RecordingFeed
    from gipgraph.synth import load_noise, simulate_session

    session, _ = simulate_session(generate_scene(2, 30.0, seed=8, body=body), load_noise("gipdb"), 8, body=body)
    on_imu = session.people[1].t + 0.08
    session.people[1].t = on_imu
    live = LivePriors(session.ids, body)
    feed = RecordingFeed(session, live)
    for t in session.people[0].t:
        feed.until(float(t), False)
    feed.until(np.inf, True)
    first, late = live.people[0].clock, live.people[1].clock
    assert first.target == 0.0 and [f.t for f in feed.emitted[0]] == list(session.people[0].t)
    assert late.refits >= 1 and 0.065 < late.lag < 0.09, (late.lag, late.refits)
    t = np.array([f.t for f in feed.emitted[1]])
    assert np.all(np.diff(t) > 0) and np.all(t <= on_imu) and abs((on_imu - t)[-1] - late.lag) < 1e-9


def test_live_priors_wait_for_same_person_ranges_that_come_late(gipdb_session, body):
    """Every same-person range pushed 0.25 s after the frames of its time: the frames wait for
    their ranges, so the priors are those of ranges on time; without the wait the distances the
    network reads for the newest frames are stale and the priors differ."""
    from gipgraph.net.live import RecordingFeed

    session, _ = gipdb_session
    got = {}
    for lag, wait in ((0.0, 1.0), (0.25, 1.0), (0.25, 0.0)):
        feed = RecordingFeed(session, LivePriors(session.ids, body, range_wait_s=wait), range_lag_s=lag)
        clock = session.people[0].t
        for i, t in enumerate(clock):
            feed.until(t, i == len(clock) - 1)
        got[lag, wait] = feed.priors()
    for on_time, late, stale in zip(got[0.0, 1.0], got[0.25, 1.0], got[0.25, 0.0]):
        np.testing.assert_array_equal(on_time.t, late.t)
        np.testing.assert_allclose(on_time.sensor_offsets, late.sensor_offsets, atol=1e-9)
        assert np.abs(on_time.sensor_offsets - stale.sensor_offsets).max() > 0.01


def test_live_distances_interpolate_sparse_ranges_as_offline(scene, body):
    """A shared channel (150 ranges/s for 2 people: each pair about 2 a second): a frame more
    than RANGES_ON_TIME_S after its pair's newest row waits for the next, and the live network
    reads the distance the offline features interpolate between the two (up to the normalising
    median, one scalar a hop), not the newest row held; the mask is the offline one."""
    from gipgraph.net.features import DIST, DIST_MASK, dense_distances, pair_index
    from gipgraph.net.live import RANGES_ON_TIME_S, RecordingFeed
    from gipgraph.synth import load_noise, simulate_session

    session, _ = simulate_session(scene, load_noise("gipdb", ["uwb.budget_hz=150"]), 1, body=body)
    own = [np.stack(rows, axis=1) for rows in session.own_ranges()]
    assert 1.5 < len(own[0]) / 15 / session.people[0].t[-1] < 3  # rows a second per pair
    seen = []

    class Recorded(LivePriors):
        def _features(self, p, lo, hi):
            x, ori = super()._features(p, lo, hi)
            seen.append((self.people.index(p), np.asarray(p.t[lo:hi]), x))
            return x, ori

    feed = RecordingFeed(session, Recorded(session.ids, body, clock=None, pose_fit=None))
    for t in session.people[0].t[:-1]:
        feed.until(t, False)
    assert len(seen) > 50
    checked = 0
    seen = [(k, t, x) for k, t, x in seen if t[0] > 1.0]  # once every pair has ranged twice
    for k, t, x in seen:
        dist, mask = dense_distances(t, *own[k].T)
        pair = pair_index(own[k][:, 1], own[k][:, 2])
        stamps = [own[k][pair == j, 0] for j in range(15)]
        around = [np.searchsorted(tj, t, side="right") for tj in stamps]
        prev = np.stack([tj[i - 1] for tj, i in zip(stamps, around)], axis=1)
        after = np.stack([tj[np.minimum(i, len(tj) - 1)] for tj, i in zip(stamps, around)], axis=1)
        heard = after - prev < 1.0  # the pair not silent for the wait (range_wait_s) around the frame
        np.testing.assert_array_equal(x[:, DIST_MASK][heard], mask[heard])
        on = heard & (mask > 0)
        scale = np.median(dist[on] / x[:, DIST][on])
        late = on & (t[:, None] - prev > RANGES_ON_TIME_S) & (after > t[:, None])  # waited for the next
        np.testing.assert_allclose(x[:, DIST][late] * scale, dist[late], rtol=1e-6)  # float32 features
        checked += late.sum()
    assert checked > 0.5 * sum(len(t) for _, t, _ in seen) * 15


def test_live_pose_fit_places_the_sensors_as_the_offline_fit_does(gipdb_session, body):
    """Step 2 of the pose fit live (`LivePriors(pose_fit=...)`: a fixed lag, from the person's
    shape at 2 s on) places the sensors against the pelvis sensor better than step 1 alone, and
    within 1.7 times the offline fit's error (the same cost, the shape from all the frames,
    every frame fitted)."""
    from gipgraph.geometry import nearest_index
    from gipgraph.graph.config import PoseFitConfig
    from gipgraph.net.live import RecordingFeed
    from gipgraph.pipeline import make_priors

    session, _ = gipdb_session
    clock = session.people[0].t

    def live(pose_fit):
        feed = RecordingFeed(session, LivePriors(session.ids, body, pose_fit=pose_fit))
        for i, t in enumerate(clock):
            feed.until(t, i == len(clock) - 1)
        return feed.priors()

    def error(prior, truth):  # cm, mean over the frames and the five other sensors
        on_pelvis = lambda s: s[:, :5] - s[:, 5:]  # noqa: E731
        true = body.forward_np(truth.pose, None, truth.betas, mesh=False).sensors[nearest_index(truth.t, prior.t)]
        return 100 * np.linalg.norm(on_pelvis(prior.sensor_offsets) - on_pelvis(true), axis=-1).mean()

    got = [live(None), live(PoseFitConfig()), make_priors(session, "network", 0, body, pose=PoseFitConfig())]
    step1, fitted, offline = (np.mean([error(priors[k], p.truth) for k, p in enumerate(session.people)]) for priors in got)
    # 4.69, 3.19 and 2.31 cm here (3.57 with the live shape fitted at 60 iterations)
    assert fitted < 0.85 * step1 and fitted < 1.7 * offline
