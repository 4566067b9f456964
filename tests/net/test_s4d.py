import torch

from gipgraph.net.s4d import S4D, S4Net


def test_convolution_and_recurrence_agree():
    torch.manual_seed(0)
    layer = S4D(h=8, n=16)
    u = torch.randn(3, 8, 50)
    y_conv = layer(u)
    state = layer.initial_state(3)
    y_rec = []
    for t in range(50):
        y, state = layer.step(u[:, :, t], state)
        y_rec.append(y)
    torch.testing.assert_close(torch.stack(y_rec, dim=-1), y_conv, atol=1e-5, rtol=1e-4)


def test_network_streaming_matches_whole_sequence():
    torch.manual_seed(1)
    net = S4Net(5, 4, h=16, layers=2, n=8, dropout=0.0).eval()
    x = torch.randn(2, 40, 5)
    with torch.no_grad():
        whole = net(x)
        states = net.initial_state(2)
        steps = []
        for t in range(40):
            y, states = net.step(x[:, t], states)
            steps.append(y)
    torch.testing.assert_close(torch.stack(steps, dim=1), whole, atol=1e-5, rtol=1e-4)


def test_layer_is_causal():
    torch.manual_seed(2)
    layer = S4D(h=4, n=8)
    u = torch.randn(1, 4, 30)
    v = u.clone()
    v[..., 20:] += 1.0
    torch.testing.assert_close(layer(u)[..., :20], layer(v)[..., :20])


def test_blocks_after_a_state_continue_the_convolution():
    torch.manual_seed(3)
    layer = S4D(h=6, n=8)
    u = torch.randn(2, 6, 45)
    whole = layer(u)
    state, parts, a = layer.initial_state(2), [], 0
    for b in (1, 7, 8, 20, 45):
        y, state = layer.step_block(u[..., a:b], state)
        parts.append(y)
        a = b
    torch.testing.assert_close(torch.cat(parts, dim=-1), whole, atol=1e-5, rtol=1e-4)
