"""Every notebook's code cells run, in order, in one namespace (no Jupyter needed)."""

import json
from pathlib import Path

import pytest

# Slowest first (imu_drift is about half of their time): on `make test`'s workers the long ones
# start early rather than finish the run alone.
_SLOWEST = ("imu_drift", "uwb_noise", "clocks")
NOTEBOOKS = sorted((Path(__file__).resolve().parents[1] / "notebooks").glob("*.ipynb"),
                   key=lambda p: (_SLOWEST.index(p.stem) if p.stem in _SLOWEST else len(_SLOWEST), p.name))


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.name for p in NOTEBOOKS])
def test_notebook_runs(path, monkeypatch):
    import matplotlib

    matplotlib.use("Agg")
    monkeypatch.chdir(path.parent)
    cells = [c for c in json.loads(path.read_text())["cells"] if c["cell_type"] == "code"]
    assert cells, f"{path.name} has no code"
    namespace: dict = {}
    for i, cell in enumerate(cells):
        exec(compile("".join(cell["source"]), f"{path.name}[cell {i}]", "exec"), namespace)


def test_there_is_a_notebook():
    assert NOTEBOOKS
