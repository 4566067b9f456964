import json

import numpy as np
import pytest

from gipgraph.cli.main import main


@pytest.fixture(scope="module")
def session_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("cli") / "s.h5"
    assert main(["simulate", "--scene", "2", "--duration", "8", "--seed", "2", "-o", str(path)]) == 0
    return path


def test_simulate_solve_eval(tmp_path, session_file, capsys):
    res, js = tmp_path / "r.h5", tmp_path / "m.json"
    assert main(["solve", str(session_file), "--people", "2", "-o", str(res)]) == 0
    assert main(["eval", str(res), "--truth", str(session_file), "--json", str(js)]) == 0
    metrics = json.loads(js.read_text())
    assert set(metrics["mean"]["dist_err_cm"]) == {"4", "8", "12", "16", "20"}
    assert metrics["mean"]["dist_err_cm"]["12"] is None and metrics["mean"]["rel_rmse_cm"] is not None
    from gipgraph.io.result import read_result

    r = read_result(res)
    assert r.method == "graph" and {"total_s", "network_s", "graph_s"} <= set(r.timings)
    assert "keyframe_hz" in r.config and len(r.session_sha256) == 64


def test_solve_online_writes_update_times(tmp_path, session_file, capsys):
    from gipgraph.io.result import read_result

    res = tmp_path / "online.h5"
    assert main(["solve", str(session_file), "--method", "isam2", "--prior", "oracle", "-o", str(res)]) == 0
    assert "update ms mean" in capsys.readouterr().out
    r = read_result(res)
    assert r.method == "isam2" and {"update_ms_mean", "update_ms_p95", "update_ms_max"} <= set(r.timings)
    assert np.isfinite(r.people[1].trans).all()


def test_solve_live_runs_network_and_tracker_together(tmp_path, session_file, capsys):
    from gipgraph.io.result import read_result

    res = tmp_path / "live.h5"
    assert main(["solve", str(session_file), "--method", "isam2", "--live", "-o", str(res)]) == 0
    assert "network step ms p95" in capsys.readouterr().out
    r = read_result(res)
    assert r.method == "isam2" and r.timings["network_s"] > 0 and r.timings["updates"] > 0
    assert 0 < r.timings["network_step_ms_p95"] <= r.timings["network_step_ms_max"] < 1000 * r.timings["network_s"]
    assert len(r.people[0].t) == len(read_session_times(session_file))  # flush emits the last frames too
    with pytest.raises(SystemExit):
        main(["solve", str(session_file), "--live", "-o", str(res)])  # --live needs --method isam2


def test_solve_live_takes_another_imu_rate(tmp_path, session_file, capsys):
    """A 100 Hz recording: --live puts its frames on the network's 60 Hz clock as they come, and
    the result follows that clock."""
    from gipgraph.io.result import read_result
    from gipgraph.io.session import read_session, write_session
    from gipgraph.net.infer import _at_rate

    session = read_session(session_file)
    for person in session.people:
        stream = _at_rate(person, 100.0)
        person.t, person.ori, person.acc = stream.t, stream.ori.astype(np.float32), stream.acc.astype(np.float32)
    fast, res = tmp_path / "fast.h5", tmp_path / "r.h5"
    write_session(session, fast)
    assert main(["solve", str(fast), "--method", "isam2", "--live", "-o", str(res)]) == 0
    t = read_result(res).people[0].t
    np.testing.assert_allclose(np.diff(t), 1 / 60, atol=1e-9)
    assert abs(len(t) - 60 * (session.people[0].t[-1] - session.people[0].t[0])) < 2
    assert main(["eval", str(res), "--truth", str(fast)]) == 0


def read_session_times(path):
    from gipgraph.io.session import read_session

    return read_session(path).people[0].t


def test_simulate_from_amass_files(tmp_path, scene):
    from gipgraph.motion import save_amass

    a, b = tmp_path / "a.npz", tmp_path / "b.npz"
    save_amass(scene[0], a)
    save_amass(scene[1], b)
    out = tmp_path / "s.h5"
    assert main(["simulate", "--motion", str(a), "--motion", str(b), "--noise", "gipdb", "-o", str(out)]) == 0
    from gipgraph.io.session import read_session

    s = read_session(out)
    assert s.ids == ["p1", "p2"]
    np.testing.assert_allclose(s.people[1].truth.trans, scene[1].trans, atol=1e-5)


@pytest.mark.parametrize("args,needle", [
    (["solve", "missing.h5", "-o", "r.h5"], "missing.h5: /: cannot open"),
    (["simulate", "--noise", "loud", "-o", "x.h5"], "unknown preset"),
    (["train", "-o", "t.pt", "--noises", "clean,loud"], "--noises loud: unknown preset"),
    (["train", "-o", "t.pt", "--noises", ","], "--noises: name at least one"),
    (["eval", "nothing.h5", "--truth", "nothing.h5"], "nothing.h5: /: cannot open"),
])
def test_known_errors_are_one_line_and_exit_2(tmp_path, monkeypatch, capsys, args, needle):
    monkeypatch.chdir(tmp_path)
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert needle in err and "\n" not in err


def test_too_many_people(tmp_path, session_file, capsys):
    assert main(["solve", str(session_file), "--people", "3", "-o", str(tmp_path / "r.h5")]) == 2
    assert f"{session_file}: /people: 3 people asked for; the session has 2" in capsys.readouterr().err


def test_failed_solve_keeps_an_existing_result(tmp_path, session_file):
    res = tmp_path / "r.h5"
    res.write_bytes(b"precious")
    assert main(["solve", str(session_file), "--people", "5", "-o", str(res)]) == 2
    assert res.read_bytes() == b"precious"


@pytest.mark.parametrize("which", ["outliers", "network"])
def test_studies_run_end_to_end(which, capsys):
    assert main(["study", which, "--seeds", "4", "--duration", "8"]) == 0
    out = capsys.readouterr().out
    assert "graph" in out and "lbfgs" in out


def test_simulate_places_each_motion(tmp_path, body, capsys):
    from gipgraph.io.session import read_session
    from gipgraph.motion import generate_scene, save_amass

    files = []
    for k, m in enumerate(generate_scene(2, 3.0, seed=4, body=body)):
        files.append(str(tmp_path / f"m{k}.npz"))
        save_amass(m, files[-1])
    out = tmp_path / "placed.h5"
    args = ["simulate", "--motion", files[0], "--motion", files[1], "-o", str(out)]
    assert main(args + ["--place", "0,0,0", "--place", "2.5,-1,90"]) == 0
    s = read_session(out)
    pelvis = [body.forward_np(p.truth.pose[:1], p.truth.trans[:1], p.truth.betas, mesh=False).joints[0, 0]
              for p in s.people]
    np.testing.assert_allclose(pelvis[0][:2], [0.0, 0.0], atol=1e-4)
    np.testing.assert_allclose(pelvis[1][:2], [2.5, -1.0], atol=1e-4)
    capsys.readouterr()
    assert main(args + ["--place", "0,0,0"]) == 2
    assert "--place: given 1 times for 2 --motion files" in capsys.readouterr().err
    assert main(args + ["--place", "0,0,0", "--place", "1,x,3"]) == 2
    assert "'1,x,3' is not X,Y,YAW_DEG" in capsys.readouterr().err


def test_simulate_a_full_repertoire_scene(tmp_path, capsys):
    out = tmp_path / "full.h5"
    assert main(["simulate", "--scene", "2", "--duration", "3", "--seed", "30001", "--repertoire", "full", "-o", str(out)]) == 0
    assert out.is_file() and "full.h5" in capsys.readouterr().out


def test_version_help_and_module_entry(capsys):
    import subprocess
    import sys

    import gipgraph

    with pytest.raises(SystemExit) as done:
        main(["--version"])
    assert done.value.code == 0 and capsys.readouterr().out.strip() == f"gipgraph {gipgraph.__version__}"
    with pytest.raises(SystemExit):
        main(["solve", "--help"])
    text = capsys.readouterr().out
    assert "(default: graph)" in text and "session file (.h5), or a folder" in text and "-q, --quiet" in text
    with pytest.raises(SystemExit):
        main(["simulate", "--help"])
    text = " ".join(capsys.readouterr().out.split())  # argparse wraps the help
    assert "noise preset (clean | gipdb | gipdb_outliers | realistic)" in text  # every shipped preset
    run = subprocess.run([sys.executable, "-m", "gipgraph", "--version"], capture_output=True, text=True)
    assert run.returncode == 0 and run.stdout.strip() == f"gipgraph {gipgraph.__version__}"


def test_set_overrides_are_validated_and_reach_the_result(tmp_path, session_file, capsys):
    from gipgraph.io.result import read_result

    res = tmp_path / "r.h5"
    args = ["solve", str(session_file), "--prior", "oracle", "--no-cov", "-o", str(res)]
    assert main(args + ["--set", "between.sigma=0.2", "--set", "keyframe_hz=4"]) == 0
    config = read_result(res).config
    assert "keyframe_hz = 4.0" in config and "sigma = 0.2" in config
    for bad, needle in (("between.sigmaa=1", "--set between.sigmaa: unknown key"),
                        ("keyframe_hz=fast", "--set keyframe_hz: expected a number"), ("nokey", "expected section.key=value")):
        assert main(args + ["--set", bad]) == 2
        err = capsys.readouterr().err.strip()
        assert needle in err and "\n" not in err
    sim = tmp_path / "s.h5"
    assert main(["simulate", "--duration", "3", "--set", "uwb.rate_hz=10", "-o", str(sim)]) == 0
    assert main(["simulate", "--duration", "3", "--set", "uwb.rate=10", "-o", str(sim)]) == 2
    assert "--set uwb.rate: unknown key" in capsys.readouterr().err


def test_internal_errors_exit_1_in_one_line(tmp_path, session_file, monkeypatch, capsys):
    import gipgraph.pipeline

    def broken(*args, **kwargs):
        raise RuntimeError("something inside\nbroke")

    monkeypatch.setattr(gipgraph.pipeline, "solve_session", broken)
    assert main(["solve", str(session_file), "-o", str(tmp_path / "r.h5")]) == 1
    err = capsys.readouterr().err.strip()
    assert err == "gipgraph solve: internal error: RuntimeError: something inside broke (-v shows the traceback)"


def test_study_and_bench_write_json(tmp_path, capsys):
    study, bench = tmp_path / "study.json", tmp_path / "bench.json"
    assert main(["study", "overconfident", "-q", "--seeds", "4", "--duration", "6", "--json", str(study)]) == 0
    tables = json.loads(study.read_text())
    assert tables[0]["headers"][-1] == "graph rel_rmse cm" and set(tables[0]["rows"][0][-1]) == {"mean", "std"}
    assert main(["bench", "-q", "--lengths", "5", "--people", "2", "--methods", "graph", "--repeat", "1",
                 "--json", str(bench)]) == 0
    table = json.loads(bench.read_text())[0]
    rows = table["rows"]
    assert rows[0][:2] == [2, 5.0] and rows[0][3] > 0
    assert table["headers"][-1] == "graph rel_rmse cm" and 0 < rows[0][-1] < 20  # oracle prior: a few cm
    # --set reaches the cells' solves (each in a child process of its own) and the title says so
    assert main(["bench", "-q", "--lengths", "5", "--people", "2", "--methods", "graph", "--repeat", "1",
                 "--set", "max_iterations=1", "--json", str(bench)]) == 0
    stopped = json.loads(bench.read_text())[0]
    assert stopped["title"].endswith("; --set max_iterations=1") and stopped["rows"][0][-1] != rows[0][-1]
    assert main(["bench", "-q", "--live", "--set", "no_such_key=1"]) == 2
    assert "no_such_key" in capsys.readouterr().err


def test_a_study_solves_with_the_settings_it_is_given(tmp_path, capsys):
    out = tmp_path / "study.json"
    assert main(["study", "overconfident", "-q", "--seeds", "4", "--duration", "10", "--set", "prior_check.rounds=0",
                 "--json", str(out)]) == 0
    table = json.loads(out.read_text())[0]
    rel = {(r[0], r[1]): r[2]["mean"] for r in table["rows"]}
    # the check switched off by --set: its "on" rows solve exactly as its "off" rows (with the
    # defaults this scene's overconfident prior gives 66.7 cm checked, 87.6 unchecked)
    assert rel[("original (1x)", "on")] == rel[("original (1x)", "off")]
    assert table["notes"][-1] == "solver settings: --set prior_check.rounds=0"
    assert main(["study", "overconfident", "-q", "--seeds", "4", "--set", "prior_check.nope=1"]) == 2
    assert "--set prior_check.nope: unknown key" in capsys.readouterr().err


def test_every_public_name_is_documented():
    import inspect

    import gipgraph

    missing = []
    for name in gipgraph.__all__:
        obj = getattr(gipgraph, name)
        if name.startswith("__"):
            continue
        doc = obj.__doc__ or ""
        if not doc or (inspect.isclass(obj) and doc.startswith(f"{name}(")):  # a dataclass's generated line
            missing.append(name)
        if inspect.isclass(obj):
            missing += [f"{name}.{m}" for m, f in vars(obj).items() if not m.startswith("_")
                        and inspect.isfunction(getattr(f, "__func__", f)) and not getattr(f, "__func__", f).__doc__]
    assert not missing
    result = gipgraph.solve_session  # the notebook API is importable from the top
    assert callable(result) and callable(gipgraph.evaluate)


def test_simulate_faults(tmp_path):
    """--fault dark cuts a person's IMU frames and ranges; a bad spec is one line and exit 2."""
    import subprocess
    import sys

    from gipgraph.io.session import read_session

    run = lambda *a: subprocess.run([sys.executable, "-m", "gipgraph", "simulate", "--scene", "2", "--duration", "6",  # noqa: E731
                                     "-q", *a], capture_output=True, text=True)
    done = run("--fault", "dark:p2:2:4", "--fault", "uwb:5:5.5", "-o", str(tmp_path / "s.h5"))
    assert done.returncode == 0, done.stderr
    s = read_session(tmp_path / "s.h5")
    t = s.people[1].t
    assert not ((t >= 2) & (t <= 4)).any() and len(s.people[0].t) == 360
    cols = [i for i, n in enumerate(s.uwb.sensors) if n.startswith("p2/")]
    touch = np.isin(s.uwb.a, cols) | np.isin(s.uwb.b, cols)
    assert not (touch & (s.uwb.t >= 2) & (s.uwb.t <= 4)).any() and touch.any()
    assert not ((s.uwb.t >= 5) & (s.uwb.t <= 5.5)).any()
    dead = run("--fault", "dead:p1:lwrist:1:3", "-o", str(tmp_path / "d.h5"))
    assert dead.returncode == 0, dead.stderr
    d = read_session(tmp_path / "d.h5")
    lw = d.uwb.sensors.index("p1/lwrist")
    during = (d.people[0].t >= 1) & (d.people[0].t <= 3)
    assert (d.people[0].ori[during, 0] == d.people[0].ori[during, 0][0]).all() and (d.people[0].acc[during, 0] == 0).all()
    assert np.isfinite(d.people[0].acc[during, 1:]).all() and (d.people[0].acc[during, 1:] != 0).any()  # the others live
    silent = ((d.uwb.a == lw) | (d.uwb.b == lw)) & (d.uwb.t >= 1) & (d.uwb.t <= 3)
    assert not silent.any() and ((d.uwb.a == lw) | (d.uwb.b == lw)).any()
    for bad in ("dark:9:1:2", "dark:p1:3:1", "sideways:1", "dead:p1:nose:1:2", "dead:p1:7:1:2"):
        out = run("--fault", bad, "-o", str(tmp_path / "x.h5"))
        assert out.returncode == 2 and "--fault" in out.stderr and len(out.stderr.strip().splitlines()) == 1, out.stderr
