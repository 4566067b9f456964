import numpy as np
import pytest

from gipgraph.runtime import configure_torch

configure_torch()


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
