"""Each radio's range bias, estimated from what the batch solution leaves of its ranges.

A UWB radio's antenna delay is calibrated per unit, and what calibration leaves (+-2-3 cm for
a DW1000 radio, the Time Domain P330 manual sec. 6.4.3) lengthens or shortens every range that
radio takes part in alike: d = |s_a - s_b| + b_a + b_b + noise. The ranges' kernels cannot
take that out (it never averages away), and it bends the poses and the separation between
people that the ranges place.

After a solve, the biases b (one per person's sensor radio, then one per anchor) minimise

    sum_rows w(e) e^2 / sigma_row^2 + |b|^2 / sigma_m^2,   e = r - b_a - b_b,

over every reduced range row, r = d - |s_a - s_b| its residual at the solution against the row
as it came in, reweighted by Geman-McClure weights of scale `scale_m` (a row through a body is
centimetres long). The rows less b_a + b_b are solved again from that solution, `rounds` times:
each solve's sensor points take up part of what is left (about three quarters on the test
scene), so each round finds more of the bias (there, biases of 3 cm std: 55 % of them after
three rounds, 75 % after six, correlation 0.97 with the truth).

What it cannot tell apart from a bias is any other error that stays with one radio: the
blockage that a sensor meets more often than the others (the pelvis sensor, behind the back)
comes out as a few millimetres of bias, and taking that off costs a little where the radios
have no bias at all. Development scenes, 2 people x 20 s, seeds 30001-30024, the shipped
network, graph rel_rmse cm without / with: realistic (radio biases of 2.5 cm per range)
12.64 -> 11.67 (paired -0.96 +- 0.37 standard error, 16 of 24 better), gipdb (no radio bias)
6.96 -> 7.14 (+0.18 +- 0.06, 8 of 24 better). Six rounds (with the convex stage in each
re-solve, which did not change the three rounds' figures beyond 0.04 cm): -1.16 and +0.24.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from gipgraph.constants import N_SENSORS
from gipgraph.graph.config import RangeBiasConfig
from gipgraph.graph.problem import concat_rows, row_noise
from gipgraph.graph.ranges import ANCHOR
from gipgraph.graph.schur import far_ends


def radios(pa: np.ndarray, ja: np.ndarray, pb: np.ndarray, jb: np.ndarray, people: int) -> tuple[np.ndarray, np.ndarray]:
    """The radio index of both ends of each row: person * 6 + sensor, anchors after the people."""
    a = pa.astype(np.int64) * N_SENSORS + ja
    b = np.where(pb == ANCHOR, people * N_SENSORS + jb.astype(np.int64), pb.astype(np.int64) * N_SENSORS + jb)
    return a, b


def estimate(residual: np.ndarray, a: np.ndarray, b: np.ndarray, sigma: np.ndarray, count: int,
             cfg: RangeBiasConfig, iterations: int = 10) -> np.ndarray:
    """(count,) radio biases from rows' residuals (m) against the rows as measured, their ends'
    radios a, b and their sigmas, by the reweighted least squares in the module docstring."""
    bias = np.zeros(count)
    c2 = cfg.scale_m**2
    # the normal matrix by bincounts: a row's (a, b) entry, mirrored, and its two diagonal ones
    # (np.add.at on all four took 0.7 s of a 10 s solve of 8 people x 120 s)
    pair = a * count + b
    for _ in range(iterations):
        e = residual - bias[a] - bias[b]
        w = (c2 / (c2 + e * e)) ** 2 / sigma**2
        h = np.bincount(pair, w, count * count).reshape(count, count)
        h += h.T
        h[np.diag_indices(count)] += np.bincount(a, w, count) + np.bincount(b, w, count) + 1.0 / cfg.sigma_m**2
        g = np.bincount(a, w * residual, count) + np.bincount(b, w * residual, count)
        bias = np.linalg.solve(h, g)
    return bias


def solution_bias(measured, problem, result, cfg: RangeBiasConfig) -> np.ndarray:
    """The radio biases (6 P + A,) that `problem`'s solution `result` leaves in the rows of
    `measured` (the rows of the problem as first built, as they came in: `Problem.built_rows`)."""
    rows = concat_rows(measured.own, measured.between)
    sigma = row_noise(rows, problem.cfg)[0]
    sensors = problem.sensors_at(result)
    ia, ib, far = problem.row_ends(rows)
    people = len(problem.keyframes.frames)
    a, b = radios(rows.pa, rows.ja, rows.pb, rows.jb, people)
    residual = rows.d - np.linalg.norm(sensors[ia] - far_ends(sensors, ib, far), axis=1)
    return estimate(residual, a, b, sigma, people * N_SENSORS + len(problem.anchors), cfg)


def rows_less_bias(rows, bias: np.ndarray, people: int):
    """Reduced range rows, each less its two radios' biases."""
    a, b = radios(rows.pa, rows.ja, rows.pb, rows.jb, people)
    return dataclasses.replace(rows, d=rows.d - bias[a] - bias[b])


def less_bias(measured, bias: np.ndarray):
    """`measured` (`Problem.built_rows`) with each row less its two radios' biases (rows for
    `build_problem`'s rows_of)."""
    people = len(measured.keyframes.frames)
    return dataclasses.replace(measured, own=rows_less_bias(measured.own, bias, people),
                               between=rows_less_bias(measured.between, bias, people))
