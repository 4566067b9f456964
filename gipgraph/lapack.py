"""LAPACK's Cholesky solve (dposv) called without holding Python's lock.

scipy's `scipy.linalg.lapack.dposv` (f2py) keeps the lock for the whole factorisation, so
threads that solve blocks side by side (`runtime.thread_map`, the Schur LM's keyframe chunks)
run one at a time. The same routine is also exported for Cython as a function pointer
(`scipy.linalg.cython_lapack`); called through ctypes, which lets go of the lock for a foreign
call, two threads solve two blocks at once. Same routine, same inputs: the same bits as
scipy's wrapper. Where that pointer cannot be had (its signature changed, another scipy), the
wrapper is used.

Measured (`OPENBLAS_NUM_THREADS=1 python scripts/lapack_threads.py`: the fastest of 7, ms with
every block on one thread / each half on its own thread), scipy's wrapper against this: an
8-person keyframe's 144 x 144 blocks (25 right-hand sides, 100 blocks) 14.1 / 15.2 against
15.0 / 8.7; a 16-person keyframe's 288 x 288 (49, 40 blocks) 27.9 / 30.4 against 28.7 / 16.0;
4 people's 72 x 72 (13, 300 blocks) 9.4 / 14.3 against 10.9 / 9.8. A block costs the same on
one thread (the copies are the wrapper's too); two threads now gain where they lost.
"""

from __future__ import annotations

import ctypes
import functools
import re

import numpy as np

# the C signature scipy.linalg.cython_lapack declares for dposv, its typedef d a double (Cython
# mangles it as __pyx_t_5scipy_6linalg_13cython_lapack_d)
_D = r"__pyx_t_\w*cython_lapack_d \*"
_SIGNATURE = re.compile(rf"void \(char \*, int \*, int \*, {_D}, int \*, {_D}, int \*, int \*\)")


@functools.cache
def _dposv():
    """ctypes' dposv(uplo, n, nrhs, a, lda, b, ldb, info) from scipy's Cython LAPACK, or None."""
    try:
        from scipy.linalg import cython_lapack

        capsule = cython_lapack.__pyx_capi__["dposv"]
        # prototypes of our own, so that ctypes.pythonapi's shared entries keep their settings
        get_name = ctypes.PYFUNCTYPE(ctypes.c_char_p, ctypes.py_object)(("PyCapsule_GetName", ctypes.pythonapi))
        get_pointer = ctypes.PYFUNCTYPE(ctypes.c_void_p, ctypes.py_object, ctypes.c_char_p)(
            ("PyCapsule_GetPointer", ctypes.pythonapi))
        name = get_name(capsule)
        if name is None or not _SIGNATURE.fullmatch(name.decode()):
            return None
        pointer = get_pointer(capsule, name)
    except (ImportError, AttributeError, KeyError, ValueError):
        return None
    ip = ctypes.POINTER(ctypes.c_int)
    return ctypes.CFUNCTYPE(None, ctypes.c_char_p, ip, ip, ctypes.c_void_p, ip, ctypes.c_void_p, ip, ip)(pointer)


def wrapper_spd_solve(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """`spd_solve` through scipy's f2py wrapper (which holds Python's lock): where the pointer
    cannot be had, and the baseline of scripts/lapack_threads.py."""
    import scipy.linalg

    out, definite = np.empty(b.shape), np.zeros(len(a), dtype=bool)
    for i in range(len(a)):
        _, out[i], info = scipy.linalg.lapack.dposv(a[i], b[i], lower=1)
        definite[i] = info == 0
    return out, definite


def spd_solve(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(a^-1 b, whether each a is positive definite) for a batch of symmetric a (C, n, n) and b (C,
    n, r), float64, by Cholesky block by block (each a's lower triangle); a block that is not
    positive definite gets garbage and False."""
    count, n = a.shape[0], a.shape[1]
    r = b.shape[2]
    dposv = _dposv()
    if dposv is None:
        return wrapper_spd_solve(a, b)
    # dposv overwrites its a with the factor and its b with the answer, both column-major (one
    # scratch block, reused; b goes in transposed). A block's lower triangle is read as scipy's
    # wrapper reads it: a "symmetric" block built by sums in another order need not be so to the
    # last bit, and the upper triangle would change the answer's last digits.
    factor = np.empty((n, n), order="F")
    answer = np.ascontiguousarray(np.swapaxes(b, 1, 2), dtype=np.float64)  # (C, r, n)
    size, rhs, info = ctypes.c_int(n), ctypes.c_int(r), ctypes.c_int(0)
    pn, pr, pi = ctypes.byref(size), ctypes.byref(rhs), ctypes.byref(info)
    f0, b0, b_step = factor.ctypes.data, answer.ctypes.data, answer.strides[0]
    definite = np.zeros(count, dtype=bool)
    for i in range(count):
        np.copyto(factor, a[i])
        dposv(b"L", pn, pr, f0, pn, b0 + i * b_step, pn, pi)
        definite[i] = info.value == 0
    return np.ascontiguousarray(np.swapaxes(answer, 1, 2)), definite
