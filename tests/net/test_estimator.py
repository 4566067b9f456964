import numpy as np
import pytest
import torch

from gipgraph.net.features import N_IN, dense_distances, inputs, rot_to_6d, targets
from gipgraph.net.model import NetConfig, PoseEstimator, gaussian_nll, loss_terms, six_d_to_matrix
from gipgraph.rotations import aa_to_matrix


def test_6d_round_trip(rng):
    r = aa_to_matrix(rng.normal(size=(20, 3)))
    back = six_d_to_matrix(torch.as_tensor(rot_to_6d(r))).numpy()
    np.testing.assert_allclose(back, r, atol=1e-6)


def test_features_are_invariant_to_a_yaw_of_the_world(rng):
    from gipgraph.rotations import rot_z

    ori = aa_to_matrix(rng.normal(size=(10, 6, 3)))
    acc = rng.normal(size=(10, 6, 3))
    dist, mask = np.abs(rng.normal(size=(10, 15))) + 0.3, np.ones((10, 15))
    yaw = rot_z(np.full(10, 1.1))
    a = inputs(ori, acc, dist, mask)
    b = inputs(np.einsum("nij,nsjk->nsik", yaw, ori), np.einsum("nij,nsj->nsi", yaw, acc), dist, mask)
    np.testing.assert_allclose(a, b, atol=1e-5)
    assert a.shape == (10, N_IN)


def test_dense_distances_interpolate_and_mask_gaps():
    t = np.linspace(0, 2, 21)
    rows_t = np.array([0.0, 0.5, 1.0, 2.0])
    d, m = dense_distances(t, rows_t, np.zeros(4, int), np.ones(4, int), np.array([1.0, 2.0, 3.0, 3.0]))
    assert d[5, 0] == pytest.approx(2.0) and m[5, 0] == 1  # t = 0.5
    assert m[15, 0] == 0  # t = 1.5: 0.5 s from any measurement of the pair
    assert m[:, 1:].sum() == 0  # other pairs never measured


def test_dense_distances_are_each_pairs_interpolation():
    """All pairs at once = np.interp over each pair's rows (rows at equal times, pairs with one
    row or none, frames before and after every row), and the 0.5 s gap mask."""
    from gipgraph.net.features import PAIRS

    rng = np.random.default_rng(4)
    for trial in range(40):
        r = int(rng.integers(0, 300))
        rows_t, ja, jb = np.sort(rng.uniform(0, 3, r)), rng.integers(0, 6, r), rng.integers(0, 6, r)
        if trial % 2:  # every other trial: each row twice, at the same time, another distance
            rows_t, ja, jb = np.repeat(rows_t, 2), np.repeat(ja, 2), np.repeat(jb, 2)
        d = rng.uniform(0.1, 1.5, len(rows_t))
        t = np.sort(np.concatenate([rng.uniform(-0.7, 3.7, 30), rows_t[::7]]))  # some frames at rows' times
        got, got_mask = dense_distances(t, rows_t, ja, jb, d)
        for k, (i, j) in enumerate(PAIRS):
            m = (np.minimum(ja, jb) == i) & (np.maximum(ja, jb) == j)
            if m.sum() < 2:
                assert not got_mask[:, k].any() and not got[:, k].any()
                continue
            gap = np.abs(t[:, None] - rows_t[m][None, :]).min(axis=1)
            np.testing.assert_array_equal(got_mask[:, k], gap < 0.5)
            np.testing.assert_allclose(got[:, k], np.interp(t, rows_t[m], d[m]) * (gap < 0.5), rtol=0, atol=1e-12)


def test_targets_of_a_standing_body(body):
    pose = np.zeros((30, 24, 3))
    st = body.forward_np(pose, np.zeros((30, 3)), mesh=False)
    y = targets(st.sensor_rots[:, 5], st.joints, st.sensors, aa_to_matrix(pose), 60.0)
    np.testing.assert_allclose(y["vel"], 0.0, atol=1e-9)
    assert y["contact"].all()
    np.testing.assert_allclose(y["off"].reshape(30, 6, 3)[0], st.sensors[0] - st.joints[0, 0], atol=1e-6)


@pytest.mark.parametrize("backbone", ["s4", "lstm"])
def test_estimator_shapes_and_a_training_step_lowers_the_loss(backbone):
    torch.manual_seed(0)
    model = PoseEstimator(NetConfig(backbone=backbone, hidden=32, hidden_contact=8, gcn_hidden=16, dropout=0.0))
    x = torch.randn(4, 50, N_IN)
    x[..., 81:] = 1.0  # all distances present
    y = {"off": torch.randn(4, 50, 18) * 0.3, "rot": torch.randn(4, 50, 138), "vel": torch.randn(4, 50, 3),
         "contact": (torch.rand(4, 50, 2) > 0.5).float()}
    out = model(x)
    assert out.off.shape == (4, 50, 18) and out.rot.shape == (4, 50, 138) and out.contact.shape == (4, 50, 2)
    opt = torch.optim.Adam(model.parameters(), 1e-2)
    with torch.no_grad():
        first = float(sum(loss_terms(model(x), y).values()).detach())
    for _ in range(40):
        loss = sum(loss_terms(model(x), y).values())
        opt.zero_grad()
        loss.backward()
        opt.step()
    assert float(loss.detach()) < 0.8 * first


def test_gaussian_nll_is_minimised_at_the_true_variance():
    torch.manual_seed(0)
    err = torch.randn(100_000) * 0.3
    best = min(np.linspace(-4, 0, 81), key=lambda lv: float(gaussian_nll(torch.zeros(1), torch.tensor(lv), err)))
    assert best == pytest.approx(np.log(0.09), abs=0.06)


def test_windowed_inference_gives_each_frame_the_context_of_its_window():
    from gipgraph.net.infer import predict

    torch.manual_seed(1)
    model = PoseEstimator(NetConfig(hidden=16, hidden_contact=8, gcn_hidden=8, dropout=0.0)).eval()
    x = np.random.default_rng(2).normal(size=(2, 53, N_IN)).astype(np.float32)
    x[..., 81:] = 1.0
    whole, windowed = predict(model, x), predict(model, x, window=20)
    # Window 0 covers frames 0-19 from the start: the same as one pass (causal model).
    np.testing.assert_allclose(windowed.vel[:, :20], whole.vel[:, :20], atol=1e-5)
    # Frames 40-49 come from the window reading frames 30-49, warmed up on 30-39 only.
    alone = predict(model, x[:, 30:50])
    np.testing.assert_allclose(windowed.vel[:, 40:50], alone.vel[:, 10:20], atol=1e-5)
    # The last window (frames 40-52, padded) writes the final frames.
    np.testing.assert_allclose(windowed.off[:, 50:], predict(model, x[:, 40:]).off[:, 10:], atol=1e-5)
    assert not np.allclose(windowed.vel[:, 40:], whole.vel[:, 40:], atol=1e-4)


def test_the_network_states_a_persistent_velocity_error_where_its_bones_disagree_with_the_imus(body):
    """to_prior: vel_bias_sigma is NETWORK_VEL_BIAS times the mean angle (rad) between the
    network's sensor bones and their IMUs: zero where they agree, growing as they part."""
    from gipgraph.net.infer import NETWORK_VEL_BIAS, to_prior
    from gipgraph.net.output import NetOutput

    n = 20
    rest = np.tile(rot_to_6d(np.eye(3)[None].repeat(23, 0)).reshape(1, -1), (n, 1))  # every local rotation I
    out = NetOutput(off=np.zeros((n, 18)), off_logvar=np.zeros((n, 18)), rot=rest, vel=np.zeros((n, 3)),
                    vel_logvar=np.zeros((n, 3)), contact=np.ones((n, 2)))
    t = np.arange(n) / 60.0
    ori = np.broadcast_to(np.eye(3), (n, 6, 3, 3)).copy()  # the rest pose: every bone as its IMU
    np.testing.assert_allclose(to_prior("p", t, ori, out, body).vel_bias_sigma, 0.0, atol=1e-6)
    ori[:, 2] = aa_to_matrix(np.array([np.radians(50.0), 0.0, 0.0]))  # the left shin's IMU 50 deg off
    expected = NETWORK_VEL_BIAS * np.radians(50.0) / 5  # one of the five sensor bones
    np.testing.assert_allclose(to_prior("p", t, ori, out, body).vel_bias_sigma, expected, rtol=1e-6)


def test_the_networks_contacts_are_dropped_where_it_misreads_the_motion(body):
    """to_prior keeps the network's foot contacts only where its sensor bones and their IMUs
    disagree by less than NETWORK_CONTACT_GATE_DEG on average."""
    from gipgraph.net.infer import NETWORK_CONTACT_GATE_DEG, to_prior
    from gipgraph.net.output import NetOutput

    n = 20
    rest = np.tile(rot_to_6d(np.eye(3)[None].repeat(23, 0)).reshape(1, -1), (n, 1))
    contact = np.where(np.arange(n)[:, None] % 2 == 0, 1.0, -1.0).repeat(2, axis=1)  # every other frame
    out = NetOutput(off=np.zeros((n, 18)), off_logvar=np.zeros((n, 18)), rot=rest, vel=np.zeros((n, 3)),
                    vel_logvar=np.zeros((n, 3)), contact=contact)
    t = np.arange(n) / 60.0
    ori = np.broadcast_to(np.eye(3), (n, 6, 3, 3)).copy()
    np.testing.assert_array_equal(to_prior("p", t, ori, out, body).contacts, contact > 0)
    # one bone of five turned off its IMU: the mean just under the gate, then just over it
    off = 5 * NETWORK_CONTACT_GATE_DEG * np.array([0.9] * 10 + [1.1] * 10)
    ori[:, 2] = aa_to_matrix(np.radians(off)[:, None] * np.array([1.0, 0.0, 0.0]))
    contacts = to_prior("p", t, ori, out, body).contacts
    np.testing.assert_array_equal(contacts[:10], contact[:10] > 0)
    assert not contacts[10:].any()
