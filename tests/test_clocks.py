"""The IMU clock offset estimate (gipgraph/clocks.py) and the pipeline that applies it."""

import dataclasses

import numpy as np
import pytest

from gipgraph.clocks import ClockFit, LiveClock, estimate_offset, synchronised
from gipgraph.graph.config import ClockConfig


def _swinging(t: np.ndarray, rng) -> np.ndarray:
    """(N, 6, 3) sensors of a body whose wrists and knees swing at a few incommensurate rates."""
    rest = rng.normal(0.0, 0.3, size=(6, 3))
    phase = rng.uniform(0, 2 * np.pi, size=(6, 3))
    rate = rng.uniform(0.5, 2.0, size=(6, 3))
    swing = np.array([0.3, 0.3, 0.2, 0.2, 0.02, 0.0])[:, None]
    return rest + swing * np.sin(2 * np.pi * rate * t[:, None, None] + phase)


def _rows(t_uwb: np.ndarray, sensors_at, rng, sigma=0.03) -> tuple:
    """Every pair of one person's sensors ranged at the times t_uwb, Gaussian noise sigma, as
    `Session.own_ranges` gives them: (t, sensor a, sensor b, d)."""
    pairs = np.array([(i, j) for i in range(6) for j in range(i + 1, 6)])
    t = np.repeat(t_uwb, len(pairs))
    a, b = np.tile(pairs[:, 0], len(t_uwb)), np.tile(pairs[:, 1], len(t_uwb))
    pts = sensors_at(t)
    d = np.linalg.norm(pts[np.arange(len(t)), a] - pts[np.arange(len(t)), b], axis=1) + rng.normal(0, sigma, len(t))
    return t, a, b, d


@pytest.mark.parametrize("offset", [-0.12, 0.0, 0.05])
def test_offset_found(rng, offset):
    """The IMU stamps world time w as w + offset: the estimate finds the offset to 2 ms, and
    calls a synchronised stream synchronised."""
    world = np.arange(0, 20, 1 / 60)
    sensors = _swinging(world, np.random.default_rng(0))
    rows = _rows(np.arange(0.5, 19.5, 1 / 40), lambda t: _swinging(t, np.random.default_rng(0)), rng)
    fit = estimate_offset(world + offset, sensors, rows, ClockConfig(window_s=0))
    if offset == 0.0:
        assert abs(fit.offset_s) < 0.002
    else:
        assert fit.windows == 1 and abs(fit.offset_s - offset) < 0.002, fit


def test_drift_found(rng):
    """A clock that runs 2000 ppm fast (0.24 s over 120 s) from an offset of 30 ms: the line
    through the windows' lags has both."""
    world = np.arange(0, 120, 1 / 60)
    sensors = _swinging(world, np.random.default_rng(0))
    rows = _rows(np.arange(0.5, 119.5, 1 / 40), lambda t: _swinging(t, np.random.default_rng(0)), rng)
    fit = estimate_offset(world + 0.03 + 2e-3 * world, sensors, rows, ClockConfig(window_s=20.0))
    assert fit.windows >= 5
    assert abs(fit.offset_s - 0.03) < 0.004 and abs(fit.drift - 2e-3) < 1e-4, fit


def test_still_person_left_alone(rng):
    """A person who does not move predicts the same distances at every lag: nothing is applied."""
    world = np.arange(0, 20, 1 / 60)
    still = np.broadcast_to(rng.normal(0.0, 0.3, size=(6, 3)), (len(world), 6, 3))
    rows = _rows(np.arange(0.5, 19.5, 1 / 40), lambda t: np.broadcast_to(still[0], (len(t), 6, 3)), rng)
    assert estimate_offset(world + 0.1, still, rows, ClockConfig()) == ClockFit()


def _live_lags(offset: float, sensors_at, rng, seconds: float = 40.0) -> tuple[LiveClock, np.ndarray]:
    """A LiveClock fed, 10 frames at a time as LivePriors does, the frames of an IMU that stamps
    world time w as w + offset, with the sensors sensors_at(w) and every pair's ranges up to then.
    Returns the clock and the UWB stamps it gave."""
    world = np.arange(0, seconds, 1 / 60)
    rows = np.stack(_rows(np.arange(0.5, seconds - 0.5, 1 / 40), sensors_at, rng), axis=1)
    clock = LiveClock(ClockConfig())
    stamps = np.array([clock.stamp(w + offset, 1 / 60) for w in world[:10]])
    for lo in range(10, len(world), 10):
        clock.add(stamps[-10:], sensors=sensors_at(world[lo - 10:lo]))
        clock.refit(rows[rows[:, 0] <= stamps[-1]])
        stamps = np.append(stamps, [clock.stamp(w + offset, 1 / 60) for w in world[lo:lo + 10]])
    return clock, stamps


@pytest.mark.parametrize("offset", [-0.07, 0.0, 0.04])
def test_live_clock_lines_up_as_frames_come(rng, offset):
    """Live: the lag is found once 10 s of frames have come and slewed in, the stamps kept in
    order; a synchronised IMU keeps its stamps to the bit."""
    def sensors_at(t):
        return _swinging(t, np.random.default_rng(0))

    clock, stamps = _live_lags(offset, sensors_at, rng)
    world = np.arange(0, 40, 1 / 60)
    assert np.all(np.diff(stamps) > 0.5 / 60)
    if offset == 0.0:
        assert clock.target == 0.0 and np.array_equal(stamps, world)
    else:
        assert clock.refits >= 1 and abs(clock.lag - offset) < 0.003, (clock.lag, clock.refits)
        late = world > 15.0
        assert np.abs(stamps[late] - world[late]).max() < 0.003


def test_live_clock_leaves_a_still_person_alone(rng):
    still = rng.normal(0.0, 0.3, size=(6, 3))
    clock, _ = _live_lags(0.1, lambda t: np.broadcast_to(still, (len(t), 6, 3)), rng)
    assert clock.target == 0.0 and clock.refits == 0


def test_synchronised_moves_people_and_truth_only(gipdb_session):
    session, _ = gipdb_session
    fits = {session.people[0].id: ClockFit(0.1, 0.0, 1)}
    out = synchronised(session, fits)
    assert np.allclose(out.people[0].t, session.people[0].t - 0.1)
    assert np.allclose(out.people[0].truth.t, session.people[0].truth.t - 0.1)
    assert out.people[1] is session.people[1] and out.uwb is session.uwb
    assert session.people[0].t[0] == 0.0  # the original is left as it was


def test_solve_corrects_an_offset_clock(body, scene):
    """Person 2's IMU clock 80 ms ahead of the UWB clock: the solve finds it, its result keeps
    the person's own clock, and the trajectory is better than the uncorrected one."""
    from gipgraph.evaluation import evaluate_result
    from gipgraph.graph.config import load_solver_config
    from gipgraph.pipeline import solve_session
    from gipgraph.synth import load_noise, simulate_session

    session, _ = simulate_session(scene, load_noise("gipdb"), 1, body=body)
    late = session.people[1]
    late.t = late.t + 0.08
    late.truth = dataclasses.replace(late.truth, t=late.t.copy())
    cfg = load_solver_config()
    fixed = solve_session(session, prior="oracle", config=cfg, covariance=False, body=body)
    plain = solve_session(session, prior="oracle", config=dataclasses.replace(cfg, clock=ClockConfig(estimate=False)),
                          covariance=False, body=body)
    assert fixed.timings["clock_people"] == 1 and 70 < fixed.timings["clock_offset_ms_max"] < 90
    assert np.array_equal(fixed.people[1].t, late.t)
    rel = [evaluate_result(r, session, body)["mean"]["rel_rmse_cm"] for r in (fixed, plain)]
    assert rel[0] < 0.8 * rel[1], rel


def test_the_network_prior_finds_a_late_clock_through_its_averaged_pose(body):
    """Person 2's IMU clock 80 ms late, 12 s of gipdb motion, the network prior: its guessed
    joints lean toward the ranges' timing, so the clock's pose averages them (`clock.pose_smooth_s`,
    1 s) and most of the lag is found (70 ms; with the pose as it is, `pose_smooth_s=0`, none)."""
    from gipgraph.graph.config import load_solver_config
    from gipgraph.motion import generate_scene
    from gipgraph.pipeline import synchronised_priors
    from gipgraph.synth import load_noise, simulate_session

    session, _ = simulate_session(generate_scene(2, 12.0, seed=8, body=body), load_noise("gipdb"), 8, body=body)
    session.people[1].t = session.people[1].t + 0.08
    _, _, fits = synchronised_priors(session, "network", 0, body, None, load_solver_config())
    assert fits["p1"] == ClockFit() and 0.06 < fits["p2"].offset_s < 0.09, fits


def test_regular_stamps_take_the_jitter_out(rng):
    """A 60 Hz clock with an offset, a drift, 2 ms of stamp jitter and 3 s of lost frames: the
    stamps come back within 0.5 ms of the frames' times, the gap kept. Steady stamps come back as
    they are, and a stream that is not sampled at a steady rate keeps its own."""
    from gipgraph.clocks import regular_stamps

    true = 0.03 + (1 + 20e-6) * np.arange(1800) / 60
    true = np.delete(true, np.arange(600, 780))  # 3 s lost
    stamps = true + np.clip(rng.normal(0.0, 0.002, len(true)), -0.006, 0.006)
    fixed = regular_stamps(stamps)
    assert np.abs(fixed - true).max() < 5e-4 < np.abs(stamps - true).max()
    assert fixed[600] - fixed[599] == pytest.approx(3 + 1 / 60, abs=1e-3)
    steady = np.arange(100) / 60
    assert regular_stamps(steady) is steady
    wander = np.cumsum(rng.uniform(0.005, 0.03, 500))
    assert regular_stamps(wander) is wander


def test_solve_takes_stamp_jitter_out(body, scene):
    """Stamps with 2 ms jitter (gipdb otherwise, oracle prior): steadied before the priors they
    give a better trajectory than as they came, and the result keeps the stamps as they came."""
    from gipgraph.evaluation import evaluate_result
    from gipgraph.graph.config import load_solver_config
    from gipgraph.pipeline import solve_session
    from gipgraph.synth import load_noise, simulate_session

    session, _ = simulate_session(scene, load_noise("gipdb", ["imu.timestamp_jitter_s=0.002"]), 1, body=body)
    cfg = load_solver_config()
    steady = solve_session(session, prior="oracle", config=cfg, covariance=False, body=body)
    plain = solve_session(session, prior="oracle", covariance=False, body=body,
                          config=dataclasses.replace(cfg, clock=dataclasses.replace(cfg.clock, regular_stamps=False)))
    assert all(np.array_equal(r.t, p.t) for r, p in zip(steady.people, session.people))
    rel = [evaluate_result(r, session, body)["mean"]["rel_rmse_cm"] for r in (steady, plain)]
    assert rel[0] < 0.8 * rel[1], rel


def test_the_clock_pose_average_keeps_a_steady_turn_and_takes_out_a_fast_one():
    """`rotations.moving_average` (the clock pose's, `clock.pose_smooth_s`): a joint turning at a
    steady rate comes back as it is away from the ends (a centred chordal mean of a symmetric
    window); a 5 Hz wobble of 10 deg on it mostly goes; frames_spanning counts 1 s of 60 Hz
    stamps as 60 frames, and no time as 1."""
    from gipgraph.geometry import frames_spanning
    from gipgraph.rotations import aa_to_matrix, geodesic_deg, moving_average

    t = np.arange(240) / 60.0
    axis = np.array([0.0, 0.6, 0.8])
    steady = aa_to_matrix((0.8 * t)[:, None] * axis)[:, None]  # (N, 1, 3, 3)
    wobble = aa_to_matrix((0.8 * t + np.radians(10) * np.sin(2 * np.pi * 5 * t))[:, None] * axis)[:, None]
    k = frames_spanning(t, 1.0)
    assert k == 60 and frames_spanning(t, 0.0) == 1 and frames_spanning(t[:1], 1.0) == 1
    inner = slice(k, -k)
    assert geodesic_deg(moving_average(steady, k), steady)[inner].max() < 1e-4  # arccos near 1
    assert geodesic_deg(moving_average(wobble, k), steady)[inner].max() < 1.0
    assert np.allclose(moving_average(steady, 1), steady)
