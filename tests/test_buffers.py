import numpy as np

from gipgraph.buffers import Growing


def test_growing_columns_keep_every_row_across_doublings():
    buf = Growing({"t": np.float64, "ok": bool}, start=4)
    for i in range(11):
        buf.append(t=float(i), ok=i % 2 == 0, xyz=np.full(3, i))
    buf.extend(t=np.arange(11, 20.0), ok=np.ones(9, bool), xyz=np.tile(np.arange(11, 20.0)[:, None], (1, 3)))
    assert len(buf) == 20 and buf.view("t").tolist() == list(range(20))
    assert buf.view("ok").dtype == bool and buf.view("ok")[:11].tolist() == [i % 2 == 0 for i in range(11)]
    np.testing.assert_array_equal(buf.view("xyz"), np.repeat(np.arange(20.0)[:, None], 3, axis=1))
    assert buf.last("t") == 19.0 and np.shares_memory(buf.view("t"), buf.data["t"])  # a view, not a copy


def test_a_bounded_buffer_always_keeps_its_newest_rows():
    buf = Growing({"x": np.int64}, start=4, keep_last=5)
    pushed = []
    for i in range(40):
        rows = np.arange(i * 3, i * 3 + (i % 3) + 1)
        buf.extend(x=rows)
        pushed += rows.tolist()
        view = buf.view("x").tolist()
        assert view == pushed[-len(view):] and len(view) >= min(5, len(pushed))  # a contiguous tail, never shorter than 5
    assert len(buf.data["x"]) <= 2 * (5 + 3)  # no unbounded growth
