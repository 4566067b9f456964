import gtsam
import numpy as np
import pytest

from gipgraph.graph.config import OffsetSearchConfig, load_solver_config
from gipgraph.graph.offsets import initial_offsets, offset_track, search_offset
from gipgraph.graph.ranges import bin_medians, frame_positions, resolve_ranges
from gipgraph.errors import SessionError
from gipgraph.pipeline import Method, make_priors, solve
from gipgraph.priors import PriorNoise
from tests.graph import rel_rmse


def test_bin_medians():
    keys = np.array([[1, 0], [0, 1], [1, 0], [1, 0], [0, 1]])
    k, med, n = bin_medians(keys, np.array([3.0, 10.0, 1.0, 2.0, 20.0]))
    assert k.tolist() == [[0, 1], [1, 0]] and med.tolist() == [15.0, 2.0] and n.tolist() == [2, 3]
    values = np.array([3.0, 10.0, 1.0, 2.0, 20.0])
    _, q, _ = bin_medians(keys, values, 0.25)
    np.testing.assert_allclose(q, [np.quantile([10.0, 20.0], 0.25), np.quantile([3.0, 1.0, 2.0], 0.25)])


@pytest.mark.parametrize("span", [50, 100_000])  # group ids within 16 bits (radix sort), and beyond
@pytest.mark.parametrize("ordered", [False, True])  # values in any order, and never decreasing (times)
def test_bin_medians_are_numpys_quantiles(rng, span, ordered):
    keys = np.stack([rng.integers(0, span, 3000), rng.integers(0, 3, 3000)], axis=1)
    values = rng.normal(size=3000).round(2)  # ties inside groups
    values = np.sort(values) if ordered else values
    k, q, n = bin_medians(keys, values, 0.35)
    for row, qi, ni in zip(k, q, n):
        mine = values[(keys == row).all(axis=1)]
        assert ni == len(mine) and qi == pytest.approx(np.quantile(mine, 0.35), abs=1e-12)
    assert len(k) == len(np.unique(keys, axis=0))


def test_frame_positions_are_np_interp_of_the_frame_index(rng):
    t = np.cumsum(rng.uniform(0.01, 0.03, 500))
    times = np.concatenate([rng.uniform(t[0] - 1, t[-1] + 1, 2000), t[:20]])
    np.testing.assert_allclose(frame_positions(t, times), np.interp(times, t, np.arange(len(t))), atol=1e-12)
    assert frame_positions(t[:1], np.array([5.0])).tolist() == [0.0]


def test_keys_name_their_keyframe():
    from gipgraph.graph import keys

    assert keys.keyframe_of(keys.root(3, 1234)) == 1234 and keys.keyframe_of(keys.sensor(2, 77, 5)) == 77
    bias = keys.velocity_bias(1, 42)
    assert keys.keyframe_of(bias) == 42 and keys.describe(bias) == "velocity bias[person 1, keyframe 42]"
    assert keys.keyframe_of(keys.floor()) is None and keys.keyframe_of(keys.anchor(2)) is None


@pytest.mark.parametrize("sep", [0.5, 3.0, 15.0])
def test_offset_search_finds_the_true_offset(sep, rng):
    # a person walking a curve, the other standing still `sep` metres away: 36 sensor pairs
    t = np.linspace(0, 10, 41)
    own = np.stack([np.cos(t / 3), np.sin(t / 3), np.zeros_like(t)], 1)[:, None] + rng.normal(0, 0.2, (1, 6, 3))
    true = np.array([sep, 0.7 * sep, 0.05])
    other = rng.normal(0, 0.2, (1, 6, 3)) + 0 * own
    own_pts = np.repeat(own, 6, axis=1).reshape(-1, 3)
    other_pts = np.tile(other, (1, 6, 1)).reshape(len(t), 36, 3).reshape(-1, 3)
    d = np.linalg.norm(own_pts + true - other_pts, axis=1) + rng.normal(0, 0.05, len(own_pts))
    found = search_offset(own_pts, other_pts, d, OffsetSearchConfig())
    np.testing.assert_allclose(found, true, atol=0.1)


def test_offset_refinement_never_raises_the_cost():
    # Reweighted Gauss-Newton alone climbs on some of these small, inconsistent problems (from a
    # cost of 2.6 to 144 on one of them); each kept step must lower the robust cost.
    from gipgraph.graph.offsets import _refine, _score

    for seed in range(1000):
        rng = np.random.default_rng(seed)
        own, other = rng.normal(0, 0.3, (12, 3)), rng.normal(0, 0.3, (12, 3))
        d, start = rng.uniform(0.2, 2.0, 12), rng.normal(0, 1.0, (1, 3))
        before = _score(start, own, other, d, 0.3)[0]
        assert _score(_refine(start, own, other, d, 0.3, iters=8), own, other, d, 0.3)[0] <= before, seed


def test_offset_track_follows_a_drifting_prior(gipdb_session, body):
    import copy

    session, _ = gipdb_session
    priors = copy.deepcopy(make_priors(session, "oracle", 0, body))
    drift = np.outer(priors[1].t - priors[1].t[0], [0.1, -0.05, 0.0])  # 1.3 m off after 12 s
    priors[1].trans = priors[1].trans + drift
    ranges = resolve_ranges(session, session.ids)
    cfg = load_solver_config().offsets
    start = initial_offsets(priors, ranges, np.zeros((0, 3)), cfg)
    centres, track = offset_track(priors, ranges, np.zeros((0, 3)), cfg, start)
    truth = [p.truth.trans for p in session.people]

    def error(offset, w):  # person 1 against person 0 at window centre w, horizontal
        k = min(np.searchsorted(priors[1].t, centres[w]), len(priors[1].t) - 1)
        placed = priors[1].trans[k] + offset - priors[0].trans[k]
        return np.linalg.norm((placed - (truth[1][k] - truth[0][k]))[:2])

    assert np.allclose(track[:, 0], 0.0)  # person 0 holds the gauge
    assert error(start[1], -1) > 0.6  # the start offset alone is far off at the end
    assert error(track[-1, 1], -1) < 0.3


def test_between_stride_keeps_every_row_in_fewer_factors(gipdb_session, body):
    import dataclasses

    from gipgraph.graph.problem import build_problem

    session, _ = gipdb_session
    priors = make_priors(session, "oracle", 0, body)
    ranges = resolve_ranges(session, session.ids)
    start = [p.truth.trans for p in session.people]
    cfg = load_solver_config()
    every = build_problem(priors, ranges, start, np.zeros((0, 3)), cfg)
    strided = build_problem(priors, ranges, start, np.zeros((0, 3)), dataclasses.replace(cfg, between_stride=2))
    rows1, rows2 = every.between, strided.between
    assert rows1.count.sum() == rows2.count.sum()  # no row dropped
    assert 0.45 < len(rows2) / len(rows1) < 0.55
    # each sensor pair is active on every other keyframe only (the last keyframe takes the rows
    # past it), and every keyframe keeps some pairs
    pair = rows2.ja * 6 + rows2.jb
    inner = rows2.k < len(every.keyframes.t) - 1
    for j in np.unique(pair):
        assert len(np.unique(rows2.k[(pair == j) & inner] % 2)) == 1
    assert len(np.unique(rows2.k)) == len(every.keyframes.t)


def test_motion_priors_taken_from_another_start_cost_what_new_ones_cost(gipdb_session, body):
    """The radio-bias rounds take the motion priors of the problem before them (`motion_of`):
    linear in the roots, they give the error that priors built at the new start give, at any
    values, and the same graph otherwise; the first problem's `built_rows` serve for its rows."""
    from gipgraph.graph.problem import build_problem

    session, _ = gipdb_session
    priors = make_priors(session, "network", 0, body)
    ranges, cfg, none = resolve_ranges(session, session.ids), load_solver_config(), np.zeros((0, 3))
    first = build_problem(priors, ranges, [p.trans for p in priors], none, cfg)
    moved = [p.trans + np.array([0.5 * k, -0.2, 0.1]) for k, p in enumerate(priors)]
    taken = build_problem(priors, ranges, moved, none, cfg, rows_of=first, motion_of=first)
    fresh = build_problem(priors, ranges, moved, none, cfg, rows_of=first)
    assert taken.motion is first.motion and fresh.motion is not first.motion
    assert taken.rest.size() == fresh.rest.size()
    values = taken.initial
    for key in values.keys():  # somewhere neither start is
        values.update(key, values.atPoint3(key) + np.random.default_rng(key % 1000).normal(0.0, 0.3, 3))
    assert abs(taken.rest.error(values) - fresh.rest.error(values)) <= 1e-9 * fresh.rest.error(values)
    assert fresh.rest.error(values) > 10.0
    # The rows alone (`built_rows`, what the rounds hold instead of the first problem) make the same problem
    slim = build_problem(priors, ranges, moved, none, cfg, rows_of=first.built_rows(), motion_of=first)
    for name in ("sensor_points", "offsets", "offset_sigma"):
        np.testing.assert_array_equal(getattr(slim, name), getattr(taken, name))
    np.testing.assert_array_equal(slim.final.rows.d, taken.final.rows.d)
    assert slim.n_rows == taken.n_rows and slim.rest.error(values) == taken.rest.error(values)


def test_range_factor_record_matches_the_graph(gipdb_session, body):
    """RangeFactors holds every robust range factor of the graph in order, and its vectorised
    outlier count is the count over the factors' own residuals."""
    from gipgraph.graph.problem import build_problem

    session, _ = gipdb_session
    priors = make_priors(session, "oracle", 0, body)
    start = [p.trans + (p0.truth.trans[0] - p.trans[0]) for p, p0 in zip(priors, session.people)]
    start[1] = start[1] + np.array([0.4, -0.3, 0.0])  # off the truth, so that some ranges disagree
    problem = build_problem(priors, resolve_ranges(session, session.ids), start, np.zeros((0, 3)),
                            load_solver_config())
    table = problem.range_factors
    graph, values = problem.graph, problem.initial
    ranges = [graph.at(i) for i in range(graph.size()) if isinstance(graph.at(i), gtsam.RangeFactor3)]
    assert len(ranges) == len(table) > 0
    residual = np.array([abs(float(f.unwhitenedError(values)[0])) for f in ranges])
    assert [tuple(f.keys()) for f in ranges] == list(zip(table.key_a.tolist(), table.key_b.tolist()))
    expected = int(np.count_nonzero(residual / table.sigma > table.k))
    assert 0 < expected < len(table) and table.outliers(values) == expected


def test_graph_beats_the_prior_and_lbfgs(gipdb_session, body):
    session, _ = gipdb_session
    priors = make_priors(session, "oracle", 0, body)
    cfg = load_solver_config()
    graph = solve(session, priors, Method.GRAPH, cfg)
    drift = solve(session, priors, Method.NONE, cfg)
    lbfgs = solve(session, priors, Method.LBFGS, cfg)
    rel = {name: rel_rmse(r.trans, session)
           for name, r in (("graph", graph), ("none", drift), ("lbfgs", lbfgs))}
    assert rel["graph"] < 0.12
    assert rel["graph"] < rel["lbfgs"] and rel["graph"] < rel["none"]
    cov = graph.trans_cov[1]
    assert cov is not None and np.all(np.linalg.eigvalsh(cov) > 0)


def test_a_person_without_ranges_is_named(gipdb_session):
    import copy

    session = copy.deepcopy(gipdb_session[0])
    owner = session.columns().owner
    keep = owner[session.uwb.a] == owner[session.uwb.b]
    for f in ("t", "a", "b", "d"):
        setattr(session.uwb, f, getattr(session.uwb, f)[keep])
    with pytest.raises(SessionError, match="/uwb: person 'p1' has no ranges to another person"):
        resolve_ranges(session, session.ids)


def test_a_person_who_goes_dark_is_placed_again_by_the_ranges(gipdb_session, body):
    """No prior, contact or IMU factor bridges a gap in a person's stream (blind_steps): across
    it the displacement is free (gap_speed), and a prior that integrated nonsense there (here
    1 m of it) does not move the person once they are back; the ranges place them again."""
    import dataclasses

    from gipgraph.graph.problem import blind_steps, make_keyframes, motion_terms
    from gipgraph.evaluation import evaluate_result
    from gipgraph.pipeline import make_result

    import copy

    from gipgraph.synth.faults import apply_faults, parse_fault

    session = apply_faults(copy.deepcopy(gipdb_session[0]), [parse_fault("dark:1:3:9")])
    priors = make_priors(session, "oracle", 0, body)
    after = priors[1].t > 9.0
    priors[1] = dataclasses.replace(priors[1], trans=priors[1].trans + np.outer(after, [1.0, 0.0, 0.0]))
    cfg = load_solver_config()
    kf = make_keyframes(priors, cfg.keyframe_hz)
    blind = blind_steps(priors[1], kf.frames[1], cfg.gap_s)
    inside = (kf.t[1:] > 3.0 + 1e-9) & (kf.t[:-1] < 9.0 - 1e-9)  # steps that touch the gap
    assert (blind == inside).all() and not blind_steps(priors[0], kf.frames[0], cfg.gap_s).any()
    disp, sigma = motion_terms(priors[1], kf.frames[1], cfg)
    assert np.all(disp[blind] == 0.0) and np.allclose(sigma[blind], cfg.gap_speed / cfg.keyframe_hz)
    result = make_result(priors, solve(session, priors, Method.GRAPH, cfg, covariance=False), Method.GRAPH, cfg)
    rel = evaluate_result(result, session, body, with_pose=False)["mean"]["rel_rmse_cm"]
    assert rel < 10.0  # measured 8.0 (the 1 m did not stick)


def test_a_prior_stands_still_across_the_gaps_in_its_stream(gipdb_session, body):
    """What a prior integrated across a gap (here the oracle's velocity times 6 s) is taken out,
    and its offset-prior sigma inside the gap is at least gap_offset_sigma: the offset search
    then starts the person after the gap where they were before it."""
    import copy

    from gipgraph.graph.problem import make_keyframes, offset_terms
    from gipgraph.priors import still_across_gaps
    from gipgraph.synth.faults import apply_faults, parse_fault

    session = apply_faults(copy.deepcopy(gipdb_session[0]), [parse_fault("dark:1:3:9")])
    priors = make_priors(session, "oracle", 0, body)
    cfg = load_solver_config()
    held = [still_across_gaps(p, cfg.gap_s) for p in priors]
    assert held[0] is priors[0]  # no gap
    t, before, after = priors[1].t, held[1].trans, priors[1].trans
    edge = int(np.flatnonzero(np.diff(t) > cfg.gap_s)[0])
    assert np.allclose(before[edge + 1], before[edge], atol=1e-12) and np.array_equal(before[:edge + 1], after[:edge + 1])
    assert np.linalg.norm(after[edge + 1] - after[edge]) > 0.1  # the oracle's walk across the gap
    assert np.allclose(np.diff(before[edge + 1:], axis=0), np.diff(after[edge + 1:], axis=0))
    kf = make_keyframes(priors, cfg.keyframe_hz)
    needed = np.array([(1, k, 0) for k in range(len(kf.t))])
    sigma, _ = offset_terms(priors, kf, needed, cfg)
    inside = (kf.t > 3.0 + 0.5 * cfg.gap_s) & (kf.t < 9.0 - 0.5 * cfg.gap_s)
    assert np.all(sigma[inside] == cfg.gap_offset_sigma) and np.all(sigma[~inside] < cfg.gap_offset_sigma)


def test_oracle_prior_drifts_like_an_inertial_estimator(gipdb_session, body):
    session, _ = gipdb_session
    priors = make_priors(session, "oracle", 0, body)
    p, truth = priors[0], session.people[0].truth
    travelled = np.sum(np.linalg.norm(np.diff(truth.trans[:, :2], axis=0), axis=1))
    end_err = np.linalg.norm((p.trans[-1] - p.trans[0]) - (truth.trans[-1] - truth.trans[0]))
    assert 0.002 * travelled < end_err < 0.15 * travelled + 0.1
    assert 0.0 < PriorNoise().contact_flip < 0.1


def test_graph_shrugs_off_gross_outliers(scene, body):
    from gipgraph.synth import load_noise, simulate_session

    cfg = load_solver_config()
    rel = {}
    for noise in ("gipdb", "gipdb_outliers"):
        session, _ = simulate_session(scene, load_noise(noise), 1, body=body)
        priors = make_priors(session, "oracle", 0, body)
        rel[noise] = rel_rmse(solve(session, priors, Method.GRAPH, cfg).trans, session)
    assert rel["gipdb_outliers"] < 1.5 * rel["gipdb"] + 0.01


def test_a_solution_holds_scalar_stats_only():
    from gipgraph.graph.solve import Solution

    Solution([np.zeros((2, 3))], [None], None, {"graph_s": 1.0, "factors": np.int64(3)})
    with pytest.raises(TypeError, match="'online_trans' is a list"):
        Solution([np.zeros((2, 3))], [None], None, {"online_trans": [np.zeros(3)]})


def test_every_method_but_none_has_a_fusion_function():
    from gipgraph.pipeline import fuser

    assert all(callable(fuser(m)) for m in Method if m != Method.NONE)


def test_a_persistent_velocity_error_adds_up_over_a_keyframe_step(gipdb_session, body):
    """motion_terms: per-frame displacement sigmas add in quadrature over a step, the persistent
    velocity error (vel_bias_sigma, m/s) linearly (times each frame's dt), the two in quadrature."""
    import dataclasses

    from gipgraph.graph.problem import make_keyframes, motion_terms

    prior = make_priors(gipdb_session[0], "oracle", 0, body)[0]
    cfg = dataclasses.replace(load_solver_config(), drift_fraction=0.0)
    frames = make_keyframes([prior], cfg.keyframe_hz).frames[0]
    n, m = len(prior.t), np.diff(frames)  # m: frames per step
    step_s = np.diff(prior.t[frames])
    plain = dataclasses.replace(prior, disp_sigma=np.full(n, 0.004), vel_bias_sigma=np.zeros(n))
    _, sigma = motion_terms(plain, frames, cfg)
    np.testing.assert_allclose(sigma, 0.004 * np.sqrt(m) + 1e-3)
    biased = dataclasses.replace(plain, vel_bias_sigma=np.full(n, 0.5))
    _, sigma = motion_terms(biased, frames, cfg)
    np.testing.assert_allclose(sigma, np.hypot(0.004 * np.sqrt(m), 0.5 * step_s) + 1e-3)


def test_the_velocity_bias_state_finds_a_persistent_velocity_error(gipdb_session, body):
    """Person 2's prior walks 0.3 m/s too fast along x over 3-9 s (a misread motion) and states a
    persistent velocity error of 0.3 m/s: with `vel_bias_tau_s` the graph's velocity-bias state
    of that person holds -0.3 m/s along x there (it carries r[k] - r[k-1] - dt v[k-1] = the
    prior's step) and about nothing after it; the other person, stating none, has no state."""
    import dataclasses

    from gipgraph.graph import keys
    from gipgraph.graph import solve as graph_solve
    from gipgraph.graph.ranges import resolve_ranges

    session, _ = gipdb_session
    priors = make_priors(session, "oracle", 0, body)
    t = priors[1].t
    wrong = 0.3 * np.clip(t - 3.0, 0.0, 6.0)  # m
    priors[1] = dataclasses.replace(priors[1], trans=priors[1].trans + np.outer(wrong, [1.0, 0.0, 0.0]),
                                    vel_bias_sigma=np.full(len(t), 0.3))
    cfg = load_solver_config(overrides=["vel_bias_tau_s=1", "prior_check.rounds=0", "range_bias.rounds=0"])
    ranges, anchors = resolve_ranges(session, session.ids), np.zeros((0, 3))
    start, _ = graph_solve.start_positions(priors, ranges, anchors, cfg)
    solved = graph_solve.local_solve(priors, ranges, start, anchors, cfg)
    values = graph_solve.full_values(solved.result)
    kt = solved.problem.keyframes.t - t[0]
    v = np.array([values.atPoint3(keys.velocity_bias(1, k)) for k in range(len(kt))])
    inside, after = (kt > 4.0) & (kt < 8.5), kt > 10.0
    assert np.median(v[inside, 0]) == pytest.approx(-0.3, abs=0.05)
    assert np.abs(np.median(v[inside, 1:], axis=0)).max() < 0.05 and np.abs(np.median(v[after], axis=0)).max() < 0.05
    assert not values.exists(keys.velocity_bias(0, 0))
