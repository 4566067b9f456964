"""The built wheel works outside the checkout: configs and weights ship as package data, and
the wheel adds one top-level package."""

import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """The wheel built from this checkout, installed (without dependencies) into a folder of its own."""
    tmp = tmp_path_factory.mktemp("wheel")
    # built from a copy: setuptools leaves build/ in the tree it builds, and a stale build/ would ship old files
    src = tmp / "src"
    shutil.copytree(ROOT, src, ignore=shutil.ignore_patterns(".git", ".venv", "build", "*.egg-info", "__pycache__",
                                                             "demo_out", ".pytest_cache"))
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", "-w", str(tmp),
                    str(src)], check=True, capture_output=True)
    wheel = next(tmp.glob("gipgraph-*.whl"))
    target = tmp / "site"
    subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--target", str(target), str(wheel)],
                   check=True, capture_output=True)
    return wheel, target


def _run(target: Path, cwd: Path, *args: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(target), "GIPGRAPH_THREADS": "1"}
    return subprocess.run([sys.executable, *args], cwd=cwd, env=env, capture_output=True, text=True, timeout=600)


def test_wheel_holds_one_package_with_its_data(installed):
    wheel, _ = installed
    names = zipfile.ZipFile(wheel).namelist()
    assert {n.split("/")[0] for n in names} == {"gipgraph", f"{wheel.name.split('-')[0]}-{wheel.name.split('-')[1]}.dist-info"}
    for data in ("gipgraph/configs/noise/gipdb.toml", "gipgraph/net/weights/default.pt",
                 "gipgraph/factors/range.py"):
        assert data in names
    packages = {str(p.parent.relative_to(ROOT)).replace("/", ".") for p in (ROOT / "gipgraph").rglob("__init__.py")}
    assert all(f"{p.replace('.', '/')}/__init__.py" in names for p in packages)  # no subpackage left out


def test_installed_wheel_simulates_and_solves_outside_the_checkout(installed, tmp_path):
    _, target = installed
    where = _run(target, tmp_path, "-c", "import gipgraph, gipgraph.factors; print(gipgraph.__file__, gipgraph.factors.__file__)")
    assert where.returncode == 0 and str(ROOT) not in where.stdout and str(target) in where.stdout, where.stdout + where.stderr
    assert _run(target, tmp_path, "-m", "gipgraph", "--version").stdout.strip() == "gipgraph 0.1.0"
    sim = _run(target, tmp_path, "-m", "gipgraph", "simulate", "--duration", "6", "--noise", "gipdb", "-o", "s.h5")
    assert sim.returncode == 0, sim.stderr
    solve = _run(target, tmp_path, "-m", "gipgraph", "solve", "s.h5", "--no-cov", "-o", "r.h5")
    assert solve.returncode == 0, solve.stderr
    assert (tmp_path / "r.h5").is_file()


def test_configure_memory_keeps_numpy_working():
    """glibc's heap settings change where memory comes from, never what a computation gives."""
    import numpy as np

    from gipgraph.runtime import configure_memory

    import platform

    assert configure_memory() == (platform.libc_ver()[0] == "glibc")
    a = np.arange(3_000_000, dtype=np.float64)
    assert float((a + a).sum()) == 2 * float(a.sum())


def test_configured_torch_runs_an_lbfgs_fit_without_importing_dynamo():
    """`configure_torch` marks torch.optim's optimizer methods uncompiled, so the pose fit's
    L-BFGS no longer imports torch._dynamo (1.2 s a process here) and fits as before. In a fresh
    interpreter: this test process may have imported it already."""
    code = (
        "import sys, torch\n"
        "from gipgraph.runtime import configure_torch\n"
        "configure_torch(1)\n"
        "x = torch.zeros(3, requires_grad=True)\n"
        "opt = torch.optim.LBFGS([x], max_iter=20, line_search_fn='strong_wolfe')\n"
        "def cost():\n"
        "    opt.zero_grad()\n"
        "    loss = ((x - torch.tensor([1.0, 2.0, 3.0])) ** 2).sum()\n"
        "    loss.backward()\n"
        "    return loss\n"
        "opt.step(cost)\n"
        "print('torch._dynamo' in sys.modules, [round(v, 6) for v in x.tolist()])\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert out[0] == "False", out
    assert " ".join(out[1:]) == "[1.0, 2.0, 3.0]"
