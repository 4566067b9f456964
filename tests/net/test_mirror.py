import numpy as np

from gipgraph.net.mirror import mirror_inputs, mirror_outputs


def test_mirroring_features_and_targets_matches_mirroring_the_motion(body, monkeypatch):
    import gipgraph.net.data as data
    from gipgraph.motion import generate_scene
    from gipgraph.motion.augment import mirror

    monkeypatch.setattr(data, "NOISES", ("clean",))
    m = generate_scene(1, 6.0, 3, body=body, repertoire="full")[0]
    a = data.sequences_from_motions([m], 1, body)[0]
    b = data.sequences_from_motions([mirror(m, body.rest_joints(m.betas)[0])], 1, body)[0]
    xa = mirror_inputs(a.x)
    np.testing.assert_allclose(xa[:, :48], b.x[:, :48], atol=1e-6)  # orientations and gravity: exact
    # accelerations, distances, offsets: up to the stand-in's asymmetric sensor vertices (mm to cm)
    assert np.abs(xa[:, 48:81] - b.x[:, 48:81]).mean() < 0.01
    ya = mirror_outputs({k: v.astype(float) for k, v in a.y.items()})
    for key in ("rot", "contact"):
        np.testing.assert_allclose(ya[key], b.y[key], atol=1e-6)
    np.testing.assert_allclose(ya["vel"], b.y["vel"], atol=1e-6)
    assert np.abs(ya["off"] - b.y["off"]).max() < 0.03
    np.testing.assert_array_equal(mirror_inputs(xa), a.x)  # an involution
