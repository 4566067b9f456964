import gtsam
import numpy as np
import pytest

from gipgraph.graph.config import load_solver_config
from gipgraph.graph.ranges import resolve_ranges
from gipgraph.graph.tracker import GroupTracker
from gipgraph.priors import PriorFrame
from gipgraph.pipeline import Method, make_priors, solve
from tests.graph import rel_rmse


def test_isam2_tracks_as_well_as_it_should(gipdb_session, body):
    session, _ = gipdb_session
    priors = make_priors(session, "oracle", 0, body)
    cfg = load_solver_config()
    online = solve(session, priors, Method.ISAM2, cfg)
    alone = solve(session, priors, Method.NONE, cfg)
    st = online.stats
    smoothed = rel_rmse(online.trans, session)
    live = rel_rmse(online.online, session)
    assert smoothed < 0.12 and live < 0.15
    assert smoothed < rel_rmse(alone.trans, session)
    assert st["updates"] == len(priors[0].t) and st["update_ms_mean"] > 0 and st["update_ms_p95"] <= st["update_ms_max"]
    assert st["keyframes"] == int(np.floor((priors[0].t[-1] - priors[0].t[0]) * cfg.keyframe_hz)) + 1
    cov = online.trans_cov[1]
    assert cov is not None and np.all(np.linalg.eigvalsh(cov) > 0)


def test_tracker_answers_nan_until_warm_then_every_frame(gipdb_session, body):
    session, _ = gipdb_session
    priors = make_priors(session, "oracle", 0, body)
    ranges = resolve_ranges(session, session.ids)
    tracker = GroupTracker(session.ids, load_solver_config())
    seen, r0 = [], 0
    for i, t in enumerate(priors[0].t[:400]):
        r1 = int(np.searchsorted(ranges.t, t, side="right"))
        seen.append(tracker.update([[PriorFrame.of(p, i)] for p in priors], ranges.select(slice(r0, r1))))
        r0 = r1
    seen = np.array(seen)
    warm = np.flatnonzero(np.isfinite(seen[:, 0, 0]))[0]
    assert 4.9 <= priors[0].t[warm] - priors[0].t[0] <= 5.2  # warmup_s = 5
    assert np.isfinite(seen[warm:]).all()
    # between keyframes the answer moves with the prior
    step = np.linalg.norm(np.diff(seen[warm:, 1], axis=0), axis=1)
    assert np.median(step) < 0.05


def test_tracker_refuses_time_going_backwards(gipdb_session, body):
    session, _ = gipdb_session
    priors = make_priors(session, "oracle", 0, body)
    tracker = GroupTracker(session.ids, load_solver_config())
    tracker.update([[PriorFrame.of(p, 5)] for p in priors])
    with pytest.raises(ValueError, match="person 'p1': frame time"):
        tracker.update([[PriorFrame.of(p, 3)] for p in priors])


def test_tracker_waits_for_a_person_out_of_range(gipdb_session, body):
    session, _ = gipdb_session
    priors = make_priors(session, "oracle", 0, body)
    ranges = resolve_ranges(session, session.ids)
    late = ~(ranges.between & (ranges.t < priors[0].t[0] + 7.0))  # no between-person ranges for 7 s
    ranges = ranges.select(late)
    first = _first_answer(GroupTracker(session.ids, load_solver_config()), priors, ranges)
    assert first is not None and 7.0 < first < 9.5


def _first_answer(tracker: GroupTracker, priors, ranges) -> float | None:
    """Feed the tracker frame by frame, each range row with the frame of its time; the seconds
    after the start of its first answer for everybody (None: none)."""
    r0, first = 0, None
    for i, t in enumerate(priors[0].t):
        r1 = int(np.searchsorted(ranges.t, t, side="right"))
        out = tracker.update([[PriorFrame.of(p, i)] for p in priors], ranges.select(slice(r0, r1)))
        r0 = r1
        if first is None and np.isfinite(out).all():
            first = t - priors[0].t[0]
    return first


@pytest.mark.parametrize("lag", ["0", "5"])
def test_a_saved_tracker_continues_as_if_never_stopped(tmp_path, gipdb_session, body, lag):
    """save at 7 s (after the warm-up), load, feed both the rest: every answer and the final
    trajectories agree to 1e-9 m, with every keyframe in the graph and with a 5 s lag (keyframes
    leaving it before and after the save); the file holds arrays and TOML only."""
    import h5py

    session, _ = gipdb_session
    priors = make_priors(session, "oracle", 0, body)
    ranges = resolve_ranges(session, session.ids)
    ranges = ranges.select(np.argsort(ranges.t, kind="stable"))
    clock = priors[0].t
    live = GroupTracker(session.ids, load_solver_config(overrides=[f"online_lag_s={lag}"]))

    def step(tracker, i):
        lo = 0 if i == 0 else int(np.searchsorted(ranges.t, clock[i - 1], side="right"))
        hi = int(np.searchsorted(ranges.t, clock[i], side="right"))
        return tracker.update([[PriorFrame.of(p, i)] for p in priors], ranges.select(slice(lo, hi)))

    stop = int(np.searchsorted(clock, 7.0))
    for i in range(stop):
        step(live, i)
    assert np.isfinite(live.current()).all()  # past the warm-up: iSAM2 is running
    live.save(tmp_path / "tracker.h5")
    with h5py.File(tmp_path / "tracker.h5") as f:
        assert f.attrs["format"] == "gipgraph.tracker" and "[offsets]" in f.attrs["config"]
    restored = GroupTracker.load(tmp_path / "tracker.h5")
    for i in range(stop, len(clock)):
        np.testing.assert_allclose(step(restored, i), step(live, i), atol=1e-9, rtol=0)
    for a, b in zip(restored.finish(), live.finish()):
        np.testing.assert_allclose(a, b, atol=1e-9, rtol=0)


def test_a_tracker_file_from_before_a_prior_field_existed_loads_as_its_priors_stated(tmp_path, gipdb_session, body):
    """A file without people/<p>/vel_bias_sigma and imu_sigma (written before the fields) loads
    with what the priors of that time stated: no persistent velocity error (zero), the solver's
    imu_sigma (NaN)."""
    import h5py

    session, _ = gipdb_session
    priors = make_priors(session, "oracle", 0, body)
    tracker = GroupTracker(session.ids, load_solver_config())
    for i in range(30):
        tracker.update([[PriorFrame.of(p, i)] for p in priors])
    tracker.save(tmp_path / "old.h5")
    with h5py.File(tmp_path / "old.h5", "a") as f:
        for p in range(len(priors)):
            del f[f"people/{p}/vel_bias_sigma"], f[f"people/{p}/imu_sigma"]
    frames = GroupTracker.load(tmp_path / "old.h5").journal().frames
    assert all(np.array_equal(f["vel_bias_sigma"], np.zeros(30)) and np.isnan(f["imu_sigma"]).all() for f in frames)
    np.testing.assert_array_equal(frames[0]["trans"], tracker.journal().frames[0]["trans"])


def test_loading_a_file_that_is_not_a_tracker_names_it(tmp_path):
    from gipgraph.io.errors import FileFormatError

    (tmp_path / "x.h5").write_bytes(b"nope")
    with pytest.raises(FileFormatError, match="x.h5"):
        GroupTracker.load(tmp_path / "x.h5")


def test_a_fixed_lag_keeps_the_graph_small_and_the_answer(gipdb_session, body):
    """online_lag_s 5: keyframes leave the graph, half a lag at a time, once older than 5 s,
    with their estimate and covariance; the smoothed result stays within 10 % of the
    full-history tracker's."""
    from gipgraph.graph import keys
    from gipgraph.graph.replay import track_session

    session, _ = gipdb_session
    priors = make_priors(session, "oracle", 0, body)
    ranges = resolve_ranges(session, session.ids)
    full = track_session(priors, ranges, np.zeros((0, 3)), load_solver_config(overrides=["online_lag_s=0"]))
    cfg = load_solver_config(overrides=["online_lag_s=5"])
    tracker = GroupTracker(session.ids, cfg)
    r0 = 0
    for i, t in enumerate(priors[0].t):
        r1 = int(np.searchsorted(ranges.t, t, side="right"))
        tracker.update([[PriorFrame.of(p, i)] for p in priors], ranges.select(slice(r0, r1)))
        r0 = r1
    trans = tracker.finish()
    in_graph = [k for k in tracker.isam.estimate().keys() if chr(gtsam.Symbol(k).chr()) == "r"]
    window = int(1.5 * 5 * cfg.keyframe_hz) + 2  # the lag and one chunk (half a lag) at most
    assert tracker.live_from > 0 and len(in_graph) <= len(priors) * window < len(priors) * tracker.kf_count
    assert keys.root(0, 0) not in in_graph
    lagged, whole = rel_rmse(trans, session), rel_rmse(full.trans, session)
    assert lagged < 1.1 * whole
    for cov in tracker.root_covariances():
        assert len(cov) == tracker.kf_count and np.all(np.linalg.eigvalsh(cov) > 0)


def test_anchors_stay_in_a_fixed_lag_graph(gipdb_session, body):
    """Two fixed anchors (never marginalised) and a 5 s lag: people placed in the anchors' frame
    as well as with every keyframe kept (absolute rmse, not only relative)."""
    from gipgraph.evaluation import evaluate_result
    from gipgraph.pipeline import solve_session
    from tests.io.test_columns import _with_anchors

    session = _with_anchors(gipdb_session[0], body)
    rmse = {}
    for lag in ("0", "5"):
        result = solve_session(session, prior="oracle", method="isam2", body=body,
                               config=load_solver_config(overrides=[f"online_lag_s={lag}"]))
        rmse[lag] = evaluate_result(result, session, body, with_pose=False)["mean"]["rmse_cm"]
    assert rmse["5"] < 1.1 * rmse["0"] and rmse["5"] < 15.0


def test_keyframes_go_on_without_a_dark_person_who_is_searched_for_on_return(gipdb_session, body, monkeypatch):
    """Person 2 sends nothing 6-9 s and their prior integrates 5 m of nonsense across the gap:
    keyframes go on without them (the other is not left to dead reckoning), then wait
    online_replace_s after their return, and the offset search puts them back where the ranges
    say, once, at their first keyframe after the gap."""
    import copy
    import dataclasses

    from gipgraph.synth.faults import apply_faults, parse_fault

    session = apply_faults(copy.deepcopy(gipdb_session[0]), [parse_fault("dark:1:6:9")])
    priors = make_priors(session, "oracle", 0, body)
    priors[1] = dataclasses.replace(priors[1], trans=priors[1].trans + np.outer(priors[1].t > 9.0, [5.0, 0.0, 0.0]))
    ranges = resolve_ranges(session, session.ids).by_time()
    calls, real = [], GroupTracker._replace

    def spy(self, p, k, pr, since, back):
        calls.append((p, since, self.roots[p, k].copy()))
        out = real(self, p, k, pr, since, back)
        calls[-1] += (out,)
        return out

    monkeypatch.setattr(GroupTracker, "_replace", spy)
    tracker = GroupTracker(session.ids, load_solver_config())
    newest_kf, fed, r0 = {}, [0, 0], 0
    online = np.full((len(priors[1].t), 3), np.nan)
    for t in priors[0].t:
        frames = []
        for p, pr in enumerate(priors):
            hi = int(np.searchsorted(pr.t, t, side="right"))
            frames.append([PriorFrame.of(pr, j) for j in range(fed[p], hi)])
            fed[p] = hi
        r1 = int(np.searchsorted(ranges.t, t, side="right"))
        out = tracker.update(frames, ranges.select(slice(r0, r1)))
        r0 = r1
        if fed[1]:
            online[fed[1] - 1] = out[1] - out[0]
        newest_kf[round(float(t), 2)] = tracker._time(tracker.kf_count - 1)
    assert newest_kf[8.5] >= 8.0  # not stalled at 6 s, the dark person's last frame
    assert newest_kf[9.9] < 9.2 and newest_kf[10.3] >= 10.0  # waited ~1 s after the return at 9 s
    assert len(calls) == 1
    p, since, guess, found = calls[0]
    assert p == 1 and 9.0 < since < 9.05 and np.linalg.norm(found - guess) > 3.0  # the 5 m did not stick
    truth = [q.truth.trans[np.searchsorted(q.truth.t, pr.t)] for q, pr in zip(session.people, priors)]
    late = priors[1].t > 10.5
    j = np.searchsorted(priors[0].t, priors[1].t[late])
    err = np.linalg.norm(online[late] - (truth[1][late] - truth[0][j]), axis=1)
    assert np.nanmax(err) < 0.15


def test_the_tracker_honours_a_between_person_stride(gipdb_session, body):
    """between_stride 2: each between-person pair gets a factor at every other keyframe; its rows
    wait for that keyframe (none dropped but the last few) and are moved to it, so the
    answer stays close to the full one."""
    from gipgraph.graph.replay import PriorFeed, replay

    session, _ = gipdb_session
    priors = make_priors(session, "oracle", 0, body)
    ranges = resolve_ranges(session, session.ids)
    runs = {}
    for stride in (1, 2):
        cfg = load_solver_config(overrides=[f"between_stride={stride}", "online_lag_s=0"])
        tracker = GroupTracker(session.ids, cfg, covariances=False)
        replay(priors[0].t, PriorFeed(priors), ranges, tracker)
        factors = tracker.isam.engine.getFactorsUnsafe()
        count = sum(isinstance(factors.at(i), gtsam.RangeFactor3) for i in range(factors.size()) if factors.exists(i))
        runs[stride] = (tracker.rows_used, count, tracker.finish())
    (rows1, n1, full), (rows2, n2, half) = runs[1], runs[2]
    assert rows2 > 0.98 * rows1 and n2 < 0.8 * n1  # the rows are all used, in fewer factors
    assert rel_rmse(half, session) < 1.5 * rel_rmse(full, session) + 0.01


def test_a_keyframes_work_is_spread_over_calls(gipdb_session, body, monkeypatch):
    """Fed frame by frame, no update does more than one step of a keyframe (its rows, its
    factors, iSAM2, its estimate); fed in blocks of 30 frames (2.5 keyframes), a call catches
    up. Both end with the same trajectories."""
    from gipgraph.graph.replay import PriorFeed, replay

    session, _ = gipdb_session
    priors = make_priors(session, "oracle", 0, body)
    ranges = resolve_ranges(session, session.ids)
    work: list[str] = []
    for name in ("_build", "_make", "_apply", "_read"):
        real = getattr(GroupTracker, name)
        monkeypatch.setattr(GroupTracker, name, lambda self, *a, _real=real, _name=name: (work.append(_name), _real(self, *a))[1])
    real_update = GroupTracker.update
    per_call: list[list[str]] = []

    def update(self, *a):
        work.clear()
        out = real_update(self, *a)
        per_call.append(list(work))
        return out

    monkeypatch.setattr(GroupTracker, "update", update)
    runs = {}
    for block in (1, 30):
        per_call.clear()
        tracker = GroupTracker(session.ids, load_solver_config())
        replay(priors[0].t[::block], PriorFeed(priors), ranges, tracker)
        calls, waiting = list(per_call), tracker._pending is not None
        runs[block] = tracker.finish()
        built = sum(c.count("_build") for c in calls)
        assert built > 20 and built == sum(c.count("_apply") for c in calls) + waiting
        if block == 1:
            assert all(len(c) <= 1 for c in calls)  # one step of a keyframe per call
        else:
            assert max(c.count("_build") for c in calls) >= 2  # caught up within the call
    for a, b in zip(runs[1], runs[30]):
        np.testing.assert_allclose(a, b, atol=1e-9)


def test_finish_adds_the_keyframe_still_waiting_for_its_ranges(gipdb_session, body):
    """Frames that stop 0.05 s after a keyframe (its ranges would run 0.1 s past it): `finish`
    builds and solves that keyframe too, and every frame gets an estimate."""
    from gipgraph.graph.replay import PriorFeed, replay

    session, _ = gipdb_session
    priors = make_priors(session, "oracle", 0, body)
    ranges = resolve_ranges(session, session.ids)
    cfg = load_solver_config()
    t0 = max(p.t[0] for p in priors)
    stop = t0 + 8.0 + 0.05  # keyframe 40 at 8.0 s is not due until 8.1 s
    cut = [p.cut(0, int(np.searchsorted(p.t, stop, side="right"))) for p in priors]
    tracker = GroupTracker(session.ids, cfg)
    replay(cut[0].t, PriorFeed(cut), ranges.select(ranges.t <= stop), tracker)
    waiting = tracker.kf_count
    est = tracker.finish()
    assert tracker.kf_count == waiting + 1 == int(round(8.0 * cfg.keyframe_hz)) + 1
    assert all(len(e) == len(c.t) and np.isfinite(e).all() for e, c in zip(est, cut))


def test_a_tracker_without_a_journal_answers_the_same_and_refuses_to_save(tmp_path, gipdb_session, body):
    """journal=False (what `solve --method isam2` replays with: the recording is on disk) keeps no
    copy of the rows, answers as a journalled tracker does, and `save` says why it cannot."""
    from gipgraph.graph.replay import PriorFeed, replay

    session, _ = gipdb_session
    priors = make_priors(session, "oracle", 0, body)
    ranges = resolve_ranges(session, session.ids)
    runs = {}
    for journal in (True, False):
        tracker = GroupTracker(session.ids, load_solver_config(), journal=journal)
        replay(priors[0].t, PriorFeed(priors), ranges, tracker)
        runs[journal] = (tracker, tracker.finish())
    bare = runs[False][0]
    assert len(bare._ranges_given) == 0 and len(runs[True][0]._ranges_given) > 0
    for a, b in zip(runs[True][1], runs[False][1]):
        np.testing.assert_array_equal(a, b)
    with pytest.raises(RuntimeError, match="keeps no journal"):
        bare.save(tmp_path / "t.h5")
    assert not (tmp_path / "t.h5").exists()


def test_ranges_that_come_late_are_waited_for(gipdb_session, body):
    """Every range row handed over 0.5 s after the frames of its time (a UWB link of its own):
    the keyframes wait for them, so the smoothed trajectories are those of ranges on time; without
    the wait (online_range_wait_s 0) later keyframes take the rows and the trajectories differ
    (with this oracle prior by a little; with the network's, 5.09 -> 24.29 cm, docs/live.md)."""
    import dataclasses

    from gipgraph.graph.replay import PriorFeed, replay

    session, _ = gipdb_session
    priors = make_priors(session, "oracle", 0, body)
    ranges = resolve_ranges(session, session.ids)
    cfg = load_solver_config()
    runs = {}
    for name, lag, wait in (("on time", 0.0, 1.0), ("late", 0.5, 1.0), ("late, no wait", 0.5, 0.0)):
        tracker = GroupTracker(session.ids, dataclasses.replace(cfg, online_range_wait_s=wait))
        replay(priors[0].t, PriorFeed(priors, lag), ranges, tracker)
        runs[name] = tracker.finish()
    for a, b in zip(runs["on time"], runs["late"]):
        np.testing.assert_allclose(a, b, atol=1e-6)
    assert max(np.abs(a - b).max() for a, b in zip(runs["on time"], runs["late, no wait"])) > 0.005


def test_the_tracker_keeps_the_velocity_bias_state_its_warm_up_had(gipdb_session, body):
    """vel_bias_tau_s on: a person whose prior states a persistent velocity error beyond
    vel_bias_white in the warm-up has the state at every keyframe; one who states it only later
    (it flips after the warm-up) gets none, rather than a chain with no start."""
    import dataclasses

    from gipgraph.graph import keys
    from gipgraph.graph.replay import PriorFeed, replay

    session, _ = gipdb_session
    priors = make_priors(session, "oracle", 0, body)
    t = priors[0].t - priors[0].t[0]
    ranges = resolve_ranges(session, session.ids)
    cfg = load_solver_config(overrides=["vel_bias_tau_s=1"])
    for late, want in ((0.0, [False, True]), (cfg.warmup_s + 2.0, [False, False])):
        stated = [priors[0], dataclasses.replace(priors[1], vel_bias_sigma=np.where(t >= late, 0.3, 0.0))]
        tracker = GroupTracker(session.ids, cfg, covariances=False)
        replay(priors[0].t, PriorFeed(stated), ranges, tracker)
        trans = tracker.finish()
        assert tracker.biased == want and np.isfinite(np.concatenate(trans)).all()
        newest = tracker.isam.estimate()
        assert newest.exists(keys.velocity_bias(1, tracker.kf_count - 1)) == want[1]
        assert not newest.exists(keys.velocity_bias(0, tracker.kf_count - 1))


def test_a_warm_up_that_the_ranges_reject_is_solved_again_later(gipdb_session, body):
    """Every between-person range of the first 3.5 s 1-3 m long: the warm-up at 5 s leaves most of
    them beyond the kernel (`warmup_outlier_share`), and so does the one 2.5 s later; the third,
    at 10 s, is kept. No row is lost to the retries; `warmup_max_s` keeps the second, and with
    the check off the first is kept."""
    session, _ = gipdb_session
    priors = make_priors(session, "oracle", 0, body)
    ranges = resolve_ranges(session, session.ids)
    bad = ranges.between & (ranges.t < priors[0].t[0] + 3.5)
    ranges.d[bad] += np.random.default_rng(0).uniform(1.0, 3.0, bad.sum())
    got = {}
    for sets in ((), ("warmup_max_s=7.5",), ("warmup_outlier_share=0",)):
        tracker = GroupTracker(session.ids, load_solver_config(None, sets))
        first = _first_answer(tracker, priors, ranges)
        tracker.finish()
        got[sets] = (first, tracker.warmup_retries, tracker.rows_used)
    (first, retries, used), (first_max, retries_max, used_max), (first_off, retries_off, used_off) = \
        got.values()
    assert retries == 2 and 9.9 < first < 10.2
    assert retries_max == 1 and 7.4 < first_max < 7.7
    assert retries_off == 0 and 4.9 < first_off < 5.2
    assert used == used_max == used_off > 0.95 * len(ranges)
