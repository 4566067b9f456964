"""Sensor synthesis: IMU and UWB streams from motion, with configurable noise models."""

from gipgraph.synth.noise import NoiseModel, load_noise
from gipgraph.synth.simulate import simulate_session

__all__ = ["NoiseModel", "load_noise", "simulate_session"]
