"""The Schur LM's keyframe block solves on one thread and on two: scipy's dposv wrapper against
`gipgraph.lapack.spd_solve` (the behind-the-numbers run of gipgraph/lapack.py's docstring).

    OPENBLAS_NUM_THREADS=1 python scripts/lapack_threads.py

Per block size (the keyframe blocks of 16, 8, 4 and 2 people), the fastest of 7 runs in ms: all
blocks on one thread, then each half on its own thread.
"""

import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from gipgraph.lapack import spd_solve, wrapper_spd_solve
from gipgraph.runtime import configure_memory


def wrapper(a, b):
    return wrapper_spd_solve(a, b)[0]


def pointer(a, b):
    return spd_solve(a, b)[0]


def main() -> None:
    configure_memory()
    rng = np.random.default_rng(0)
    pool = ThreadPoolExecutor(2)
    for n, r, count in ((288, 49, 40), (144, 25, 100), (72, 13, 300), (36, 7, 300)):
        m = rng.normal(size=(count, n, n))
        a, b = m @ np.swapaxes(m, 1, 2) + n * np.eye(n), rng.normal(size=(count, n, r))
        halves = [(a[:count // 2].copy(), b[:count // 2].copy()), (a[count // 2:].copy(), b[count // 2:].copy())]
        best = {}
        for _ in range(7):
            for f in (wrapper, pointer):
                t = time.perf_counter()
                f(a, b)
                one = time.perf_counter() - t
                t = time.perf_counter()
                list(pool.map(lambda h, f=f: f(*halves[h]), range(2)))
                two = time.perf_counter() - t
                old = best.get(f.__name__, (np.inf, np.inf))
                best[f.__name__] = (min(old[0], one), min(old[1], two))
        print(f"{n} x {n}, {r} right-hand sides, {count} blocks: " + "; ".join(
            f"{k} {v[0] * 1e3:.1f} / {v[1] * 1e3:.1f} ms" for k, v in best.items()), flush=True)


if __name__ == "__main__":
    main()
