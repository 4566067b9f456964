"""Sensor synthesis: IMU and UWB streams from motion, with configurable noise models."""

from gipgraph.synth.noise import NoiseModel, load_noise, load_noise_spec
from gipgraph.synth.simulate import simulate_session

__all__ = ["NoiseModel", "load_noise", "load_noise_spec", "simulate_session"]
