import subprocess
import sys


def test_plot_command_draws_a_result_with_and_without_its_truth(tmp_path, gipdb_session, body):
    from gipgraph.io.result import write_result
    from gipgraph.io.session import write_session
    from gipgraph.pipeline import solve_session

    session, _ = gipdb_session
    write_session(session, tmp_path / "s.h5")
    write_result(solve_session(tmp_path / "s.h5", prior="oracle", body=body), tmp_path / "r.h5")

    def run(*args):
        return subprocess.run([sys.executable, "-m", "gipgraph", "plot", *args], capture_output=True, text=True)

    for extra, name in (([], "alone.png"), (["--truth", str(tmp_path / "s.h5")], "truth.png")):
        done = run(str(tmp_path / "r.h5"), *extra, "-o", str(tmp_path / name))
        assert done.returncode == 0, done.stderr
        assert (tmp_path / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (tmp_path / "truth.png").stat().st_size > (tmp_path / "alone.png").stat().st_size  # a third panel
    bad = run(str(tmp_path / "nothing.h5"), "-o", str(tmp_path / "x.png"))
    assert bad.returncode == 2 and "nothing.h5" in bad.stderr and not (tmp_path / "x.png").exists()
