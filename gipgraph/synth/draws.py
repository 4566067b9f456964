"""Where the simulator's noise components get their random numbers.

`shared` (the default, and how every session so far was drawn): one generator for everything, in
the order the components are drawn, so a key set to zero shifts the draws of every component
after it. `per_component`: each component (`imu.magnetic`, `uwb.between.nlos_bias`, ...) draws
from a generator of its own, seeded by the scene's seed and the component's name, so that an
ablation that sets one key to zero leaves every other component's draws as they were. Per-row
draws (a range's noise) stay put only where the rows do: a change to the rate, the budget or the
dropout changes the rows, and with them every per-row draw.
"""

from __future__ import annotations

import zlib

import numpy as np

MODES = ("shared", "per_component")


def check_mode(mode: str) -> None:
    """ValueError unless `mode` is one of MODES."""
    if mode not in MODES:
        raise ValueError(f"draws must be one of {', '.join(MODES)}, not {mode!r}")


class Draws:
    """`draws(name)`: the generator of the noise component `name`."""

    def __init__(self, seed: int | np.random.Generator, mode: str = "shared"):
        check_mode(mode)
        if mode == "per_component" and isinstance(seed, np.random.Generator):
            raise ValueError("per_component draws need the scene's seed, not a generator")
        self._seed = seed
        self._shared = (seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)) \
            if mode == "shared" else None
        self._streams: dict[str, np.random.Generator] = {}

    @classmethod
    def of(cls, rng: "Draws | np.random.Generator") -> "Draws":
        """`rng` itself, or a shared Draws around a generator."""
        return rng if isinstance(rng, Draws) else cls(rng)

    def __call__(self, name: str) -> np.random.Generator:
        if self._shared is not None:
            return self._shared
        if name not in self._streams:
            self._streams[name] = np.random.default_rng([int(self._seed), zlib.crc32(name.encode())])
        return self._streams[name]
