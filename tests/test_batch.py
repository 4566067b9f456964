"""Batch solving of a folder: worker processes and Ray give the same results; failures are
reported and the rest finishes; existing outputs are skipped unless forced; eval aggregates."""

import json

import numpy as np
import pytest

from gipgraph.batch import FAILED, SKIPPED, SOLVED, SolveOptions, evaluate_folder, solve_folder
from gipgraph.cli.main import main
from gipgraph.io.result import read_result

OPTS = SolveOptions(prior="oracle", covariance=False)


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    """Three short two-person sessions and one file that is not a session."""
    d = tmp_path_factory.mktemp("sessions")
    for seed in (1, 2, 3):
        assert main(["simulate", "-q", "--duration", "6", "--seed", str(seed), "-o", str(d / f"s{seed}.h5")]) == 0
    (d / "broken.h5").write_bytes(b"not an HDF5 file")
    return d


def _trans(path):
    return [p.trans for p in read_result(path).people]


def test_workers_finish_the_batch_and_report_the_failure(folder, tmp_path):
    out = tmp_path / "out"
    items = solve_folder(folder, out, OPTS, jobs=2)
    assert [i.name for i in items] == ["broken.h5", "s1.h5", "s2.h5", "s3.h5"]
    assert [i.status for i in items] == [FAILED, SOLVED, SOLVED, SOLVED]
    assert "broken.h5: /: cannot open as HDF5" in items[0].error and "\n" not in items[0].error
    assert not (out / "broken.h5").exists() and all((out / f"s{k}.h5").is_file() for k in (1, 2, 3))
    two_workers = {k: _trans(out / f"s{k}.h5") for k in (1, 2, 3)}
    again = solve_folder(folder, out, OPTS, jobs=2)
    assert [i.status for i in again] == [FAILED, SKIPPED, SKIPPED, SKIPPED]
    forced = solve_folder(folder, out, OPTS, jobs=1, force=True)
    assert [i.status for i in forced][1:] == [SOLVED] * 3
    for k in (1, 2, 3):  # one worker or two: the same numbers
        for a, b in zip(two_workers[k], _trans(out / f"s{k}.h5")):
            np.testing.assert_array_equal(a, b)


def test_ray_gives_the_results_of_worker_processes(folder, tmp_path):
    ray = pytest.importorskip("ray")
    jobs, on_ray = tmp_path / "jobs", tmp_path / "ray"
    solve_folder(folder, jobs, OPTS, jobs=2)
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        items = solve_folder(folder, on_ray, OPTS, ray="local")
    finally:
        ray.shutdown()
    assert [i.status for i in items] == [FAILED, SOLVED, SOLVED, SOLVED]
    assert items[0].error.startswith("broken.h5: /: cannot open as HDF5")  # names the file, not Ray's copy
    for k in (1, 2, 3):
        for a, b in zip(_trans(jobs / f"s{k}.h5"), _trans(on_ray / f"s{k}.h5")):
            np.testing.assert_allclose(a, b, rtol=0, atol=1e-9)


def test_cli_batch_exit_code_summary_and_aggregated_eval(folder, tmp_path, capsys):
    out, js = tmp_path / "out", tmp_path / "m.json"
    assert main(["solve", str(folder), "--prior", "oracle", "--no-cov", "--jobs", "2", "-o", str(out)]) == 2
    text = capsys.readouterr().out
    assert "3 solved, 0 skipped, 1 failed" in text and "cannot open as HDF5" in text
    assert main(["eval", str(out), "--truth", str(folder), "--json", str(js)]) == 0
    assert "mean +- std" in capsys.readouterr().out
    metrics = json.loads(js.read_text())
    assert sorted(metrics["sessions"]) == ["s1.h5", "s2.h5", "s3.h5"]
    rel = [m["mean"]["rel_rmse_cm"] for m in metrics["sessions"].values()]
    assert metrics["mean"]["rel_rmse_cm"] == pytest.approx(np.mean(rel))
    assert metrics["std"]["rel_rmse_cm"] == pytest.approx(np.std(rel))
    assert evaluate_folder(out, folder)["mean"]["rel_rmse_cm"] == pytest.approx(np.mean(rel))


def test_folder_usage_errors(folder, tmp_path, capsys):
    with pytest.raises(SystemExit):
        main(["solve", str(folder / "s1.h5"), "--jobs", "2", "-o", str(tmp_path / "r.h5")])
    (tmp_path / "a_file").write_text("x")
    assert main(["solve", str(folder), "-o", str(tmp_path / "a_file")]) == 2
    assert "a_file: -o: exists and is not a folder" in capsys.readouterr().err
    (tmp_path / "empty").mkdir()
    assert main(["solve", str(tmp_path / "empty"), "-o", str(tmp_path / "out")]) == 2
    assert "empty: no *.h5 session files" in capsys.readouterr().err
