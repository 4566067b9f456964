"""Sensor noise models (IMU and UWB), loaded from TOML presets in configs/noise/."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from gipgraph.config import ConfigError, load_toml
from gipgraph.configs import names, preset

PRESET_DIR = preset("noise")  # configs/noise/, shipped as package data


@dataclass(frozen=True)
class ImuNoise:
    acc_white: float = 0.0  # m/s^2, per axis, per sample
    acc_bias: float = 0.0  # m/s^2, std of a constant per-sensor bias
    ori_jitter_deg: float = 0.0  # std of a per-sample random rotation angle
    heading_drift_deg_per_min: float = 0.0  # std of the yaw random walk after one minute
    # Magnetic disturbances (steel, electronics: indoors the dominant heading error of an IMU
    # that fuses a magnetometer): episodes per sensor and minute (Poisson), each a heading offset
    # with this std in degrees, lasting an exponential time of this mean, eased in and out over 1 s.
    mag_episodes_per_min: float = 0.0
    mag_episode_deg: float = 0.0
    mag_episode_s: float = 5.0
    # A constant tilt error per sensor (std of its angle about a random horizontal axis): the
    # orientation is off by it and gravity leaks into the free acceleration (|R g - g|, ~9.81 tilt m/s^2).
    tilt_error_deg: float = 0.0
    acc_bias_walk: float = 0.0  # m/s^2, std of the accelerometer bias's random walk after one minute
    # Each person's IMU device stamps its frames on its own clock: t_device = t + offset + drift t,
    # offset ~ N(0, clock_offset_s) and drift ~ N(0, clock_drift_ppm) per person, against the UWB
    # clock the ranges keep (the person's truth is stamped on their device clock, as FORMATS.md has it).
    clock_offset_s: float = 0.0
    clock_drift_ppm: float = 0.0
    # s, std of each reported frame time around the frame's true time on the device clock (the
    # stamps stay increasing: clipped at 0.4 of a frame)
    timestamp_jitter_s: float = 0.0
    # How each sensor sits on its bone (synth.mount.SensorMount, drawn per person): rotation
    # angles of std mount_rot_deg about random axes, shifts of std mount_offset_m per axis. The
    # IMU reads the mounted sensor's frame and the radio ranges from the mounted point.
    mount_rot_deg: float = 0.0
    mount_offset_m: float = 0.0

    def __post_init__(self) -> None:
        for name in ("acc_white", "acc_bias", "ori_jitter_deg", "heading_drift_deg_per_min", "mag_episodes_per_min",
                     "mag_episode_deg", "tilt_error_deg", "acc_bias_walk", "clock_offset_s", "clock_drift_ppm",
                     "timestamp_jitter_s", "mount_rot_deg", "mount_offset_m"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0")


@dataclass(frozen=True)
class RangeNoise:
    """Noise of one pair type (same-person or between-person)."""

    sigma: float = 0.0  # m, Gaussian noise in line of sight
    nlos_bias_mean: float = 0.0  # m, mean of the exponential positive bias when the path is blocked
    nlos_sigma: float = 0.0  # m, extra Gaussian noise when blocked
    dropout: float = 0.0  # probability that a scheduled ranging event is missing
    outlier_rate: float = 0.0  # fraction of rows lengthened by a gross NLOS error (multipath)
    outlier_min_m: float = 0.3  # that error is uniform in [outlier_min_m, outlier_max_m]
    outlier_max_m: float = 2.0
    # s, how long one pair's NLOS excess persists: 0 draws it anew for every row (independent
    # exponentials); > 0 keeps it an exponential of the same mean whose underlying Gaussian is an
    # AR(1) over the pair's slots with this time constant, so a path blocked by the same body
    # stays about as long for about that long (as real blockage does)
    nlos_tau_s: float = 0.0

    def __post_init__(self) -> None:
        if self.nlos_tau_s < 0:
            raise ValueError("nlos_tau_s must be >= 0")
        if min(self.sigma, self.nlos_bias_mean, self.nlos_sigma) < 0 or not 0 <= self.dropout < 1:
            raise ValueError("sigmas and biases must be >= 0 and dropout in [0, 1)")
        if not 0 <= self.outlier_rate <= 1 or not 0 <= self.outlier_min_m <= self.outlier_max_m:
            raise ValueError("outlier_rate must be in [0, 1] and 0 <= outlier_min_m <= outlier_max_m")


@dataclass(frozen=True)
class UwbNoise:
    rate_hz: float = 40.0  # ranging events per second and pair
    # The channel's budget of ranging events per second for everybody (0: none): with the round
    # robin each pair ranges at min(rate_hz, budget_hz / pairs), so a larger group gets fewer
    # ranges per pair (8 people: 1128 pairs).
    budget_hz: float = 0.0
    # How the budget is shared: "round_robin" (every pair alike) or "nearest" (each second, in
    # proportion to 1 / distance of the pair at its start, none over rate_hz: near pairs range
    # often, far ones seldom)
    scheduler: str = "round_robin"
    timing_jitter_s: float = 0.0  # std of each event's time around its slot
    max_range_m: float = 30.0  # rows beyond this distance are not reported
    body_radius_scale: float = 1.0  # capsule radii used to decide NLOS, relative to the body's
    # m: each radio's constant range bias (its antenna delay calibrated a little off), so that a
    # pair's ranges are off by the sum of its two radios' biases, of this std
    radio_bias_m: float = 0.0
    # Channel-wide losses (interference, a host that stalls): bursts per minute (Poisson), each
    # losing every row for an exponential time of mean burst_s
    burst_per_min: float = 0.0
    burst_s: float = 0.5
    report_jitter_s: float = 0.0  # s, std of each row's reported time around its event's true time
    same: RangeNoise = field(default_factory=RangeNoise)
    between: RangeNoise = field(default_factory=RangeNoise)

    def __post_init__(self) -> None:
        if self.rate_hz <= 0 or self.max_range_m <= 0 or self.budget_hz < 0:
            raise ValueError("rate_hz and max_range_m must be > 0, budget_hz >= 0")
        if self.scheduler not in ("round_robin", "nearest"):
            raise ValueError("scheduler must be 'round_robin' or 'nearest'")
        if min(self.radio_bias_m, self.burst_per_min, self.report_jitter_s, self.timing_jitter_s) < 0 or self.burst_s <= 0:
            raise ValueError("radio_bias_m, burst_per_min, report_jitter_s and timing_jitter_s must be >= 0, burst_s > 0")


@dataclass(frozen=True)
class NoiseModel:
    name: str = "clean"
    # How the scene's seed feeds the noise components (synth/draws.py): "shared" (one generator
    # in turn, as every session so far was drawn) or "per_component" (a generator each, so that
    # an ablation that sets one key to zero leaves the other components' draws as they were)
    draws: str = "shared"
    imu: ImuNoise = field(default_factory=ImuNoise)
    uwb: UwbNoise = field(default_factory=UwbNoise)

    def __post_init__(self) -> None:
        from gipgraph.synth.draws import check_mode

        check_mode(self.draws)


def load_noise(spec: str, overrides=(), flag: str = "--noise") -> NoiseModel:
    """A preset name (configs/noise/: `clean`, `gipdb`, `realistic`, ...) or a path to a TOML
    file, with `--set key=value` overrides. An unknown preset is a ConfigError naming `flag`, the
    option it came from."""
    path = Path(spec)
    if not spec.endswith(".toml"):
        path = PRESET_DIR / f"{spec}.toml"
        if not path.is_file():
            raise ConfigError(f"{flag} {spec}: unknown preset (known: {', '.join(names('noise'))}, or a .toml file)")
    return load_toml(NoiseModel, path, overrides)


def load_noise_spec(spec: str) -> NoiseModel:
    """`load_noise` of a preset with its overrides after a colon, `;`-separated:
    `realistic:imu.mount_rot_deg=0;uwb.radio_bias_m=0` (the study scripts' way of naming one)."""
    name, _, sets = spec.partition(":")
    return load_noise(name, [s for s in sets.split(";") if s])
