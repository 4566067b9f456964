import numpy as np
import scipy.linalg

from gipgraph import lapack


def _spd(rng, n):
    m = rng.normal(size=(n, n))
    return m @ m.T + n * np.eye(n)


def test_the_pointer_is_found_and_gives_scipys_bits():
    assert lapack._dposv() is not None  # scipy's Cython LAPACK as this project pins it
    rng = np.random.default_rng(0)
    a, b = _spd(rng, 50), rng.normal(size=(50, 7))
    x, definite = lapack.spd_solve(a, b)
    _, ref, info = scipy.linalg.lapack.dposv(a, b, lower=1)
    assert definite and info == 0
    assert np.array_equal(x, ref)
    assert np.allclose(a @ x, b)


def test_inputs_are_left_alone_and_indefinite_is_reported(monkeypatch):
    rng = np.random.default_rng(1)
    a, b = _spd(rng, 12), rng.normal(size=(12, 3))
    a0, b0 = a.copy(), b.copy()
    lapack.spd_solve(a, b)
    assert np.array_equal(a, a0) and np.array_equal(b, b0)
    _, definite = lapack.spd_solve(-a, b)
    assert not definite
    monkeypatch.setattr(lapack, "_dposv", lambda: None)  # scipy's wrapper where there is no pointer
    x, definite = lapack.spd_solve(a, b)
    assert definite and np.allclose(a @ x, b)
    assert not lapack.spd_solve(-a, b)[1]
