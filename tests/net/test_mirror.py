import numpy as np

from gipgraph.net.mirror import mirror_inputs, mirror_outputs
from gipgraph.net.output import NetOutput


def test_mirroring_features_and_targets_matches_mirroring_the_motion(body):
    import gipgraph.net.data as data
    from gipgraph.motion import generate_scene
    from gipgraph.motion.augment import mirror

    m = generate_scene(1, 6.0, 3, body=body, repertoire="full")[0]
    a = data.sequences_from_motions([m], 1, body, noises=("clean",))[0]
    b = data.sequences_from_motions([mirror(m, body.rest_joints(m.betas)[0])], 1, body, noises=("clean",))[0]
    xa = mirror_inputs(a.x)
    np.testing.assert_allclose(xa[:, :48], b.x[:, :48], atol=1e-6)  # orientations and gravity: exact
    # accelerations, distances, offsets: up to the stand-in's asymmetric sensor vertices (mm to cm)
    assert np.abs(xa[:, 48:81] - b.x[:, 48:81]).mean() < 0.01
    y = {k: v.astype(float) for k, v in a.y.items()}
    ya = mirror_outputs(NetOutput(off=y["off"], off_logvar=np.zeros_like(y["off"]), rot=y["rot"], vel=y["vel"],
                                  vel_logvar=np.zeros_like(y["vel"]), contact=y["contact"]))
    np.testing.assert_allclose(ya.rot, b.y["rot"], atol=1e-6)
    np.testing.assert_allclose(ya.contact, b.y["contact"], atol=1e-6)
    np.testing.assert_allclose(ya.vel, b.y["vel"], atol=1e-6)
    assert np.abs(ya.off - b.y["off"]).max() < 0.03
    np.testing.assert_array_equal(mirror_inputs(xa), a.x)  # an involution


def test_mirroring_outputs_twice_gives_them_back():
    rng = np.random.default_rng(0)
    out = NetOutput(off=rng.normal(size=(2, 5, 18)), off_logvar=rng.normal(size=(2, 5, 18)), rot=rng.normal(size=(2, 5, 138)),
                    vel=rng.normal(size=(2, 5, 3)), vel_logvar=rng.normal(size=(2, 5, 3)), contact=rng.normal(size=(2, 5, 2)),
                    off_j=rng.normal(size=(2, 5, 18)))
    back = mirror_outputs(mirror_outputs(out))
    assert back.off_g is None
    NetOutput.combine(lambda a, b: np.testing.assert_array_equal(a, b), out, back)
