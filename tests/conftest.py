import os

import numpy as np
import pytest
from threadpoolctl import threadpool_limits

from gipgraph.runtime import configure_torch, workers

# `make test` runs the tests in pytest-xdist workers side by side (Makefile): each takes its
# share of the cores for torch, BLAS and `runtime.thread_map` (GIPGRAPH_THREADS, which the
# commands that tests run in subprocesses inherit).
_side_by_side = int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1"))
_share = max(1, workers() // _side_by_side)
configure_torch(_share)
if _side_by_side > 1:
    threadpool_limits(_share)
    os.environ["GIPGRAPH_THREADS"] = str(_share)


@pytest.fixture(scope="session")
def body():
    from gipgraph.body import load_body_model

    return load_body_model()


@pytest.fixture(scope="session")
def scene(body):
    """Two people, 12 s of procedural motion."""
    from gipgraph.motion import generate_scene

    return generate_scene(2, 12.0, seed=5, body=body)


@pytest.fixture(scope="session")
def gipdb_session(scene, body):
    from gipgraph.synth import load_noise, simulate_session

    return simulate_session(scene, load_noise("gipdb"), 1, body=body)


@pytest.fixture
def rng():
    return np.random.default_rng(0)
