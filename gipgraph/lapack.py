"""LAPACK's Cholesky solve (dposv) called without holding Python's lock.

scipy's `scipy.linalg.lapack.dposv` (f2py) keeps the lock for the whole factorisation, so
threads that solve blocks side by side (`runtime.thread_map`, the Schur LM's keyframe chunks)
run one at a time. The same routine is also exported for Cython as a function pointer
(`scipy.linalg.cython_lapack`); called through ctypes, which lets go of the lock for a foreign
call, two threads solve two blocks at once. Same routine, same inputs: the same bits as
scipy's wrapper. Where that pointer cannot be had (its signature changed, another scipy), the
wrapper is used.

Measured (one OpenBLAS thread, 40 blocks of 288 x 288 with 49 right-hand sides, a 16-person
keyframe's): 29.7 ms with scipy's wrapper on one thread and 37.5 ms on two; 29.2 ms through
the pointer on one thread and 17.4 ms on two.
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
        api = ctypes.pythonapi
        api.PyCapsule_GetName.restype, api.PyCapsule_GetName.argtypes = ctypes.c_char_p, [ctypes.py_object]
        api.PyCapsule_GetPointer.restype = ctypes.c_void_p
        api.PyCapsule_GetPointer.argtypes = [ctypes.py_object, ctypes.c_char_p]
        name = api.PyCapsule_GetName(capsule)
        if name is None or not _SIGNATURE.fullmatch(name.decode()):
            return None
        pointer = api.PyCapsule_GetPointer(capsule, name)
    except (ImportError, AttributeError, KeyError, ValueError):
        return None
    ip = ctypes.POINTER(ctypes.c_int)
    return ctypes.CFUNCTYPE(None, ctypes.c_char_p, ip, ip, ctypes.c_void_p, ip, ctypes.c_void_p, ip, ip)(pointer)


def spd_solve(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, bool]:
    """(a^-1 b, whether a is positive definite) for one symmetric a (n, n) and b (n, r), float64,
    by Cholesky (its lower triangle); (garbage, False) where a is not positive definite."""
    dposv = _dposv()
    if dposv is None:
        import scipy.linalg

        _, x, info = scipy.linalg.lapack.dposv(a, b, lower=1)
        return x, info == 0
    af = np.array(a, dtype=np.float64, order="F")  # dposv overwrites both with its factor and answer
    bf = np.array(b, dtype=np.float64, order="F")
    n, r, info = ctypes.c_int(af.shape[0]), ctypes.c_int(bf.shape[1]), ctypes.c_int(0)
    dposv(b"L", ctypes.byref(n), ctypes.byref(r), af.ctypes.data, ctypes.byref(n), bf.ctypes.data,
          ctypes.byref(n), ctypes.byref(info))
    return bf, info.value == 0
