import numpy as np
import pytest

from gipgraph.motion import generate_scene
from gipgraph.motion.augment import extend_to, mirror, place, time_warp


@pytest.fixture(scope="module")
def walker(body):
    return generate_scene(1, 4.0, seed=11, body=body)[0]


def _joints(body, m):
    return body.forward_np(m.pose, m.trans, m.betas, mesh=False).joints


def test_place_is_rigid_and_moves_the_start(walker, body):
    pelvis = body.rest_joints(walker.betas)[0]
    moved = place(walker, 2.0, -1.0, 90.0, pelvis)
    a, b = _joints(body, walker), _joints(body, moved)
    np.testing.assert_allclose(b[0, 0, :2], [2.0, -1.0], atol=1e-6)
    np.testing.assert_allclose(b[:, :, 2], a[:, :, 2], atol=1e-6)  # turned about the vertical
    da = np.linalg.norm(a[:, :, None] - a[:, None], axis=-1)
    np.testing.assert_allclose(np.linalg.norm(b[:, :, None] - b[:, None], axis=-1), da, atol=1e-6)
    # the path turned by 90 degrees: x displacement becomes y displacement
    step_a, step_b = a[-1, 0] - a[0, 0], b[-1, 0] - b[0, 0]
    np.testing.assert_allclose(step_b[:2], [-step_a[1], step_a[0]], atol=1e-6)


def test_mirror_reflects_the_body_and_swaps_sides(walker, body):
    pelvis = body.rest_joints(walker.betas)[0]
    m = mirror(walker, pelvis)
    a, b = _joints(body, walker), _joints(body, m)
    from gipgraph.motion.augment import MIRROR_JOINTS

    x0 = a[0, 0, 0]
    reflected = a[:, MIRROR_JOINTS] * np.array([-1.0, 1.0, 1.0]) + np.array([2 * x0, 0.0, 0.0])
    # exact up to the rest skeleton's own left/right asymmetry (the stand-in's neck and head sit
    # ~2.5 cm off the mid-plane, as its source joints do), summed along a chain
    rest = body.rest_joints(walker.betas)
    asym = np.abs(rest[MIRROR_JOINTS] * np.array([-1.0, 1.0, 1.0]) - rest).max()
    assert np.abs(b - reflected).max() < 2 * asym
    np.testing.assert_allclose(b[:, [1, 2, 4, 5, 7, 8]], reflected[:, [1, 2, 4, 5, 7, 8]], atol=0.02)
    twice = mirror(m, pelvis)
    np.testing.assert_allclose(twice.pose, walker.pose, atol=1e-9)
    np.testing.assert_allclose(twice.trans, walker.trans, atol=1e-9)


def test_time_warp_and_extend(walker):
    fast = time_warp(walker, 1.6)
    assert fast.fps == walker.fps and abs(fast.n_frames - walker.n_frames / 1.6) <= 2
    np.testing.assert_allclose(fast.trans[-1], walker.trans[-1], atol=0.05)
    long = extend_to(fast, 3 * fast.n_frames)
    assert long.n_frames == 3 * fast.n_frames
    assert np.abs(np.diff(long.trans, axis=0)).max() <= np.abs(np.diff(fast.trans, axis=0)).max() + 1e-12
    with pytest.raises(ValueError):
        time_warp(walker, 0.0)
