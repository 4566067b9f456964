import numpy as np
import scipy.linalg

from gipgraph import lapack


def _spd(rng, count, n):
    m = rng.normal(size=(count, n, n))
    return m @ np.swapaxes(m, 1, 2) + n * np.eye(n)


def test_the_pointer_is_found_and_gives_scipys_bits():
    assert lapack._dposv() is not None  # scipy's Cython LAPACK as this project pins it
    rng = np.random.default_rng(0)
    a, b = _spd(rng, 4, 50), rng.normal(size=(4, 50, 7))
    a += np.triu(rng.normal(scale=1e-9, size=a.shape), 1)  # its lower triangle is what counts, as in scipy's
    x, definite = lapack.spd_solve(a, b)
    assert definite.all() and x.flags.c_contiguous
    for i in range(4):
        _, ref, info = scipy.linalg.lapack.dposv(a[i], b[i], lower=1)
        assert info == 0 and np.array_equal(x[i], ref)
    assert np.allclose(a @ x, b)


def test_inputs_are_left_alone_and_indefinite_blocks_are_named(monkeypatch):
    rng = np.random.default_rng(1)
    a, b = _spd(rng, 3, 12), rng.normal(size=(3, 12, 3))
    a[1] *= -1.0
    a0, b0 = a.copy(), b.copy()
    for pointer in (True, False):  # scipy's wrapper where there is no pointer
        if not pointer:
            monkeypatch.setattr(lapack, "_dposv", lambda: None)
        x, definite = lapack.spd_solve(a, b)
        assert np.array_equal(a, a0) and np.array_equal(b, b0)
        assert definite.tolist() == [True, False, True]
        assert np.allclose(a[[0, 2]] @ x[[0, 2]], b[[0, 2]])
