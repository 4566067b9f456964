import pytest

from gipgraph.config import ConfigError, from_dict, load_toml, to_toml
from gipgraph.graph.config import SolverConfig, load_solver_config
from gipgraph.synth.noise import NoiseModel, load_noise, load_noise_spec


def test_unknown_key_is_named():
    with pytest.raises(ConfigError, match=r"config\.uwb\.bogus: unknown key"):
        from_dict(NoiseModel, {"uwb": {"bogus": 1}})


def test_wrong_type_is_named():
    with pytest.raises(ConfigError, match=r"config\.keyframe_hz: expected a number"):
        from_dict(SolverConfig, {"keyframe_hz": "fast"})


def test_invalid_value_is_rejected():
    with pytest.raises(ConfigError, match="kernel"):
        from_dict(SolverConfig, {"between": {"kernel": "magic"}})
    with pytest.raises(ConfigError, match="vel_bias_tau_s"):
        from_dict(SolverConfig, {"vel_bias_tau_s": -1.0})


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


def test_a_preset_spec_carries_its_overrides_after_a_colon():
    spec = load_noise_spec("realistic:imu.mount_rot_deg=0;uwb.radio_bias_m=0.01")
    assert spec == load_noise("realistic", ["imu.mount_rot_deg=0", "uwb.radio_bias_m=0.01"])
    assert spec.imu.mount_rot_deg == 0 and spec.uwb.radio_bias_m == 0.01
    assert load_noise_spec("gipdb") == load_noise("gipdb")
    with pytest.raises(ConfigError, match="unknown key"):
        load_noise_spec("gipdb:imu.bogus=1")


def test_one_source_of_solver_defaults_and_partial_tables_keep_the_rest(tmp_path):
    """No file: SolverConfig's defaults. A table that sets one key keeps the others as the
    field's default declares them (the between-person kernel stays Geman-McClure), from a file
    and from --set alike; `gipgraph config` prints what a solve would use and it reads back."""
    import tomllib

    from gipgraph.cli.commands import solver_settings
    from gipgraph.config import from_dict
    from gipgraph.graph.config import SolverConfig, load_solver_config

    assert load_solver_config() == SolverConfig()
    by_set = load_solver_config(None, ["between.sigma=0.2"])
    assert by_set.between.sigma == 0.2 and by_set.between.kernel == SolverConfig().between.kernel != "huber"
    (tmp_path / "mine.toml").write_text("[between]\nsigma = 0.2\n")
    assert load_solver_config(tmp_path / "mine.toml") == by_set
    text = solver_settings(None, ["between.sigma=0.2"])
    assert from_dict(SolverConfig, tomllib.loads(text)) == by_set
