"""TOML presets shipped with gipgraph (installed as the package `gipgraph.configs`):
the sensor noise presets `noise/*.toml` (gipgraph.synth.noise; the solver's defaults live in
gipgraph.graph.config, `gipgraph config` prints them). Read them with
`gipgraph.configs.preset(name)`, which works the same from a checkout and from an installed wheel."""

from __future__ import annotations

from importlib import resources
from importlib.resources.abc import Traversable


def preset(*parts: str) -> Traversable:
    """The shipped file configs/<parts...> (e.g. preset("noise", "gipdb.toml"))."""
    return resources.files(__name__).joinpath(*parts)


def names(folder: str) -> list[str]:
    """The names of the shipped presets configs/<folder>/*.toml, without the ending, sorted."""
    return sorted(p.name[:-5] for p in preset(folder).iterdir() if p.name.endswith(".toml"))
