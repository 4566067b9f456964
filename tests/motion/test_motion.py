import numpy as np
import pytest

from gipgraph.motion import Motion, MotionFileError, generate_scene, load_amass, save_amass
from gipgraph.motion.procedural import REPERTOIRES, Behaviour, PersonStyle, _simulate_paths


def test_amass_roundtrip_and_resample(tmp_path, rng):
    t = np.arange(240) / 120.0
    pose = np.zeros((240, 24, 3))
    pose[:, 1, 0] = 0.5 * np.sin(t)  # a smooth rotation about x
    m = Motion(pose, np.stack([t, 0 * t, 0 * t], 1), np.arange(10.0), 120.0)
    path = tmp_path / "a.npz"
    save_amass(m, path)
    out = load_amass(path)
    assert out.fps == 60.0 and out.n_frames == 120
    np.testing.assert_allclose(out.pose[:, 1, 0], 0.5 * np.sin(out.times), atol=1e-6)
    np.testing.assert_allclose(out.trans[:, 0], out.times, atol=1e-9)
    np.testing.assert_allclose(out.betas, np.arange(10.0))


def test_smplh_layout_keeps_body_joints(tmp_path):
    poses = np.zeros((10, 156))
    poses[:, 3 * 21] = 0.3  # right wrist x
    poses[:, 66:] = 1.0  # hand joints, dropped
    np.savez(tmp_path / "h.npz", poses=poses, trans=np.zeros((10, 3)), mocap_framerate=60.0)
    m = load_amass(tmp_path / "h.npz")
    assert m.pose[0, 21, 0] == pytest.approx(0.3) and np.all(m.pose[:, 22:] == 0)


@pytest.mark.parametrize("fields,match", [
    ({"trans": np.zeros((5, 3)), "mocap_framerate": 60.0}, "poses"),
    ({"poses": np.zeros((5, 50)), "trans": np.zeros((5, 3)), "mocap_framerate": 60.0}, "poses has shape"),
    ({"poses": np.zeros((5, 72)), "trans": np.zeros((4, 3)), "mocap_framerate": 60.0}, "trans has shape"),
    ({"poses": np.full((5, 72), np.nan), "trans": np.zeros((5, 3)), "mocap_framerate": 60.0}, "NaN"),
])
def test_bad_amass_files_name_the_field(tmp_path, fields, match):
    path = tmp_path / "bad.npz"
    np.savez(path, **fields)
    with pytest.raises(MotionFileError, match=match):
        load_amass(path)


def test_scene_is_deterministic_per_seed_and_varies(body):
    a = generate_scene(2, 4.0, seed=3, body=body)
    b = generate_scene(2, 4.0, seed=3, body=body)
    c = generate_scene(2, 4.0, seed=4, body=body)
    np.testing.assert_array_equal(a[0].pose, b[0].pose)
    assert not np.allclose(a[0].trans, c[0].trans)


def test_people_stand_on_the_floor_and_move_plausibly(body, scene):
    for m in scene:
        st = body.forward_np(m.pose, m.trans, m.betas, mesh=False)
        foot = st.joints[:, [7, 8, 10, 11], 2].min(axis=1)
        np.testing.assert_allclose(foot, 0.05, atol=1e-6)
        speed = np.linalg.norm(np.diff(m.trans[:, :2], axis=0), axis=1) * m.fps
        assert speed.max() < 4.5
        assert 1.2 < st.joints[:, 15, 2].mean() - foot.mean() < 1.8  # head joint 1.2-1.8 m above the feet


@pytest.mark.parametrize("repertoire", ["locomotion", "full"])
def test_agents_use_every_behaviour_of_their_repertoire(repertoire):
    rng = np.random.default_rng(1)
    seen = set()
    for _ in range(6):
        styles = [PersonStyle.draw(rng) for _ in range(3)]
        _, _, _, beh, _ = _simulate_paths(3, 60 * 30, 60.0, 10.0, styles, rng, REPERTOIRES[repertoire])
        seen |= set(np.unique(beh).tolist())
    assert seen == {int(b) for b in Behaviour if REPERTOIRES[repertoire][b] > 0}


def test_full_repertoire_stays_on_the_floor_and_reaches_it(body):
    from gipgraph.motion.procedural import Behaviour

    lowest, heads = [], []
    for seed in (1, 2, 3):
        for m in generate_scene(2, 40.0, seed=seed, body=body, repertoire="full"):
            j = body.forward_np(m.pose, m.trans, m.betas, mesh=False).joints
            assert np.isfinite(j).all()
            lowest.append(j[:, :, 2].min(axis=1))
            heads.append(j[:, 15, 2])
    low, head = np.concatenate(lowest), np.concatenate(heads)
    assert low.min() > 0.049  # nothing below the floor (foot joints sit 5 cm above the sole)
    assert np.mean(low < 0.051) > 0.8  # on the floor except in flight
    assert head.min() < 0.5 and head.max() > 1.5  # lying down and standing both happen
    with pytest.raises(ValueError, match="repertoire"):
        generate_scene(1, 1.0, seed=0, body=body, repertoire="ballet")
    assert Behaviour.FLOOR in set(Behaviour)
