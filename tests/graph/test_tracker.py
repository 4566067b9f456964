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
    priors = make_priors(session, "oracle", 0, body, "s")
    cfg = load_solver_config()
    online = solve(session, priors, Method.ISAM2, cfg)
    alone = solve(session, priors, Method.NONE, cfg)
    st = online.stats
    smoothed = rel_rmse([p.trans for p in online.result.people], session)
    live = rel_rmse(st["online_trans"], session)
    assert smoothed < 0.12 and live < 0.15
    assert smoothed < rel_rmse([p.trans for p in alone.result.people], session)
    assert st["updates"] == len(priors[0].t) and st["update_ms_mean"] > 0 and st["update_ms_p95"] <= st["update_ms_max"]
    assert st["keyframes"] == int(np.floor((priors[0].t[-1] - priors[0].t[0]) * cfg.keyframe_hz)) + 1
    cov = online.result.people[1].trans_cov
    assert cov is not None and np.all(np.linalg.eigvalsh(cov) > 0)


def test_tracker_answers_nan_until_warm_then_every_frame(gipdb_session, body):
    session, _ = gipdb_session
    priors = make_priors(session, "oracle", 0, body, "s")
    ranges = resolve_ranges(session, session.ids, "s")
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
    priors = make_priors(session, "oracle", 0, body, "s")
    tracker = GroupTracker(session.ids, load_solver_config())
    tracker.update([[PriorFrame.of(p, 5)] for p in priors])
    with pytest.raises(ValueError, match="person 'p1': frame time"):
        tracker.update([[PriorFrame.of(p, 3)] for p in priors])


def test_tracker_waits_for_a_person_out_of_range(gipdb_session, body):
    session, _ = gipdb_session
    priors = make_priors(session, "oracle", 0, body, "s")
    ranges = resolve_ranges(session, session.ids, "s")
    late = ~(ranges.between & (ranges.t < priors[0].t[0] + 7.0))  # no between-person ranges for 7 s
    ranges = ranges.select(late)
    tracker = GroupTracker(session.ids, load_solver_config())
    r0, first = 0, None
    for i, t in enumerate(priors[0].t):
        r1 = int(np.searchsorted(ranges.t, t, side="right"))
        out = tracker.update([[PriorFrame.of(p, i)] for p in priors], ranges.select(slice(r0, r1)))
        r0 = r1
        if first is None and np.isfinite(out).all():
            first = t - priors[0].t[0]
    assert first is not None and 7.0 < first < 9.5
