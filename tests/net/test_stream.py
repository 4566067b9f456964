import numpy as np
import pytest
import torch


@pytest.mark.parametrize("mirror", [False, True])
def test_streaming_gives_the_windowed_pass(mirror):
    """Frame by frame in two restarting lanes = `predict` in windows of the training length
    (and its mirror average), over 3.25 windows of a small random network, two people."""
    from gipgraph.net.infer import estimate
    from gipgraph.net.model import NetConfig, PoseEstimator
    from gipgraph.net.output import NetOutput
    from gipgraph.net.stream import StreamingEstimator

    torch.manual_seed(0)
    model = PoseEstimator(NetConfig(hidden=16, hidden_contact=8, state=8, gcn_hidden=8)).eval()
    rng = np.random.default_rng(0)
    window = 40
    x = rng.normal(size=(2, 130, 96)).astype(np.float32)
    x[..., 81:96] = rng.random((2, 130, 15)) > 0.3  # distance masks
    stream = StreamingEstimator(model, 2, window, mirror)
    cuts = [0, 1, 2, 9, 20, 33, 37, 60, 61, 100, 130]  # blocks of every size, across restarts
    got = [stream.step(x[:, a:b]) for a, b in zip(cuts[:-1], cuts[1:])]
    got = NetOutput.combine(lambda *vs: np.concatenate(vs, axis=1), *got)
    want = estimate(model, x, window, mirror)
    NetOutput.combine(lambda a, b: np.testing.assert_allclose(a, b, atol=1e-4, rtol=1e-3), got, want)
    whole = estimate(model, x, None, mirror)  # one pass differs after the first window: the lanes restart
    assert np.abs(got.vel[:, window:] - whole.vel[:, window:]).max() > 1e-3


def test_a_reset_stream_starts_from_zero_in_both_lanes_and_the_others_keep_theirs():
    """`reset(k)`: stream k's state (and its mirror image's) is zero in both lanes; every other
    stream's state is what it was."""
    from gipgraph.net.model import NetConfig, PoseEstimator
    from gipgraph.net.stream import StreamingEstimator

    torch.manual_seed(0)
    model = PoseEstimator(NetConfig(hidden=16, hidden_contact=8, state=8, gcn_hidden=8)).eval()
    x = np.random.default_rng(1).normal(size=(3, 25, 96)).astype(np.float32)
    stream = StreamingEstimator(model, 3, 40, mirror=True)
    stream.step(x)  # 25 frames: both lanes carry a state (lane 1 restarted at frame 20)
    before = {name: [s.clone() for s in layers] for name, layers in stream.states.items()}
    stream.reset(1)
    mine = [1, 4, 7, 10]  # stream 1, its mirror image, in lane 0 and lane 1 (6 rows a lane)
    others = [r for r in range(12) if r not in mine]
    for name, layers in stream.states.items():
        for old, new in zip(before[name], layers):
            assert old[..., mine].abs().sum() > 0 and not new[..., mine].any()
            torch.testing.assert_close(new[..., others], old[..., others])
