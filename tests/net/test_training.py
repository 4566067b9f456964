import numpy as np
import pytest
import torch

from gipgraph.net.model import NetConfig
from gipgraph.net.train import TrainConfig, export_weights, train

TINY = NetConfig(hidden=16, hidden_contact=8, gcn_hidden=8, state=8)


def _cfg(steps):
    return TrainConfig(steps=steps, batch=2, window=40, train_scenes=1, val_scenes=1, scene_s=4.0, checkpoint_every=2)


def _weights(path):
    return torch.load(path, weights_only=True)["model"]


def test_training_is_deterministic_and_resumable(tmp_path):
    a, b = tmp_path / "a.pt", tmp_path / "b.pt"
    hist = train(str(a), _cfg(4), TINY)
    train(str(b), _cfg(2), TINY)
    train(str(b), _cfg(4), TINY, resume=True)
    assert hist["step"] == [2, 4] and len(hist["val"]) == 2
    wa, wb = _weights(a), _weights(b)
    for k in wa:
        torch.testing.assert_close(wa[k], wb[k], rtol=0, atol=0)


def test_training_noise_presets_are_drawn_and_recorded(tmp_path, body, caplog):
    """`TrainConfig.noises`: the presets the scenes' sensors are simulated under, one drawn per
    scene, kept in the checkpoint's train_config and data line. Each checkpoint logs a line."""
    import logging

    from dataclasses import replace

    from gipgraph.motion import generate_scene
    from gipgraph.net.checkpoint import load_checkpoint
    from gipgraph.net.data import sequences_from_motions

    motions = generate_scene(1, 3.0, 5, body=body)
    clean, loud = (sequences_from_motions(motions, 7, body, noises=(n,))[0].x for n in ("clean", "realistic"))
    assert clean.shape == loud.shape and not np.allclose(clean, loud)
    again = sequences_from_motions(motions, 7, body, noises=("clean", "clean"))[0].x
    np.testing.assert_array_equal(clean, again)
    out = tmp_path / "n.pt"
    with caplog.at_level(logging.INFO, logger="gipgraph.net.train"):
        train(str(out), replace(_cfg(2), noises=("clean", "realistic")), TINY)
    assert any("step 2 of 2" in r.getMessage() for r in caplog.records)
    ck = load_checkpoint(out)
    assert tuple(ck["train_config"]["noises"]) == ("clean", "realistic") and "noise clean/realistic" in ck["data"]


def test_network_prior_from_a_checkpoint(tmp_path, gipdb_session, body):
    from gipgraph.net.infer import network_priors
    from gipgraph.pipeline import Method, solve
    from gipgraph.graph.config import load_solver_config

    ck, rel = tmp_path / "c.pt", tmp_path / "w.pt"
    train(str(ck), _cfg(2), TINY)
    export_weights(str(ck), str(rel))
    assert "opt" not in torch.load(rel, weights_only=True)
    session, _ = gipdb_session
    priors = network_priors(session, body, str(rel))
    n = len(session.people[0].t)
    p = priors[0]
    assert p.pose.shape == (n, 24, 3) and p.sensor_offsets.shape == (n, 6, 3) and p.contacts.shape == (n, 2)
    np.testing.assert_allclose(p.trans[0], 0.0)
    assert np.all(p.offset_sigma > 0) and np.all(p.disp_sigma[1:] > 0)
    # the root orientation is the pelvis IMU's, whatever the network says
    from gipgraph.rotations import aa_to_matrix, quat_to_matrix

    np.testing.assert_allclose(aa_to_matrix(p.pose[:, 0]), quat_to_matrix(session.people[0].ori[:, 5]), atol=1e-5)
    assert np.isfinite(solve(session, priors, Method.GRAPH, load_solver_config(), covariance=False).trans[1]).all()


def test_missing_weights_are_named(tmp_path, gipdb_session, body):
    from gipgraph.net.infer import network_priors

    with pytest.raises(FileNotFoundError, match="nothing.pt: network weights not found"):
        network_priors(gipdb_session[0], body, str(tmp_path / "nothing.pt"))


class _Payload:
    """Pickles to a call of print with a marker: what a malicious checkpoint would run."""

    def __reduce__(self):
        return (print, ("PAYLOAD RAN",))


def test_a_checkpoint_that_carries_code_is_refused(tmp_path, capsys):
    from gipgraph.net.checkpoint import WeightsError
    from gipgraph.net.infer import read_estimator

    bad = tmp_path / "evil.pt"
    torch.save({"format": "gipgraph.weights", "version": 2, "meta": "{}", "x": _Payload()}, bad)
    with pytest.raises(WeightsError, match="evil.pt: not a gipgraph weights file"):
        read_estimator(str(bad))
    assert "PAYLOAD RAN" not in capsys.readouterr().out
    other = tmp_path / "other.pt"
    torch.save({"model": {}}, other)
    with pytest.raises(WeightsError, match="no format"):
        read_estimator(str(other))


def test_ssm_state_matrices_get_no_weight_decay():
    """The S4 recipe: log_dt and A in their own AdamW group, no weight decay; every parameter once."""
    import torch

    from gipgraph.net.model import NetConfig, PoseEstimator
    from gipgraph.net.train import parameter_groups

    model = PoseEstimator(NetConfig(hidden=16, hidden_contact=8, state=8, gcn_hidden=8))
    rest, ssm = parameter_groups(model, 3e-3)
    names = {id(p): n for n, p in model.named_parameters()}
    assert sorted({names[id(p)].rsplit(".", 1)[-1] for p in ssm["params"]}) == ["A_imag", "log_A_real", "log_dt"]
    assert ssm["weight_decay"] == 0.0 and ssm["lr"] == 1e-3
    assert len(rest["params"]) + len(ssm["params"]) == len(list(model.parameters()))
    opt = torch.optim.AdamW([rest, ssm], lr=3e-3, weight_decay=1e-4)
    assert [g["weight_decay"] for g in opt.param_groups] == [1e-4, 0.0]
