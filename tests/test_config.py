import pytest

from gipgraph.config import ConfigError, from_dict, load_toml, to_toml
from gipgraph.graph.config import SolverConfig, load_solver_config
from gipgraph.synth.noise import NoiseModel, load_noise


def test_unknown_key_is_named():
    with pytest.raises(ConfigError, match=r"config\.uwb\.bogus: unknown key"):
        from_dict(NoiseModel, {"uwb": {"bogus": 1}})


def test_wrong_type_is_named():
    with pytest.raises(ConfigError, match=r"config\.keyframe_hz: expected a number"):
        from_dict(SolverConfig, {"keyframe_hz": "fast"})


def test_invalid_value_is_rejected():
    with pytest.raises(ConfigError, match="kernel"):
        from_dict(SolverConfig, {"between": {"kernel": "magic"}})


def test_resolved_config_round_trips(tmp_path):
    cfg = load_solver_config()
    path = tmp_path / "c.toml"
    path.write_text(to_toml(cfg))
    assert load_toml(SolverConfig, path) == cfg
    noise = load_noise("gipdb")
    path.write_text(to_toml(noise))
    assert load_toml(NoiseModel, path) == noise


def test_unknown_preset():
    with pytest.raises(ConfigError, match="unknown preset"):
        load_noise("loud")
