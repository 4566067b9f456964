import dataclasses
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from gipgraph.io.result import PersonResult, Result, write_result
from gipgraph.io.session import write_session


def _gipgraph(*args):
    return subprocess.run([sys.executable, "-m", "gipgraph", *args], capture_output=True, text=True)


def _truth_result(session, body, seconds: float) -> Result:
    """The session's truth as a result (its sensors where the ranges were measured), cut to `seconds`."""
    people = []
    for p in session.people:
        keep = p.t <= seconds
        tr = p.truth
        sensors = body.forward_np(tr.pose[keep], tr.trans[keep], tr.betas, mesh=False).sensors
        people.append(PersonResult(p.id, p.t[keep], tr.pose[keep], tr.trans[keep], sensors,
                                   tr.trans[keep] - tr.trans[0], sensors, np.tile(np.eye(3) * 1e-3, (keep.sum(), 1, 1))))
    return Result(people, "graph", "oracle")


def test_links_flag_exactly_the_ranges_far_from_the_solved_sensors(gipdb_session, body):
    from gipgraph.viz.scene import OUTLIER_SIGMAS, between_sigma, range_links

    session, rows = gipdb_session
    result = _truth_result(session, body, 1e9)
    bumped = dataclasses.replace(session, uwb=dataclasses.replace(session.uwb, d=session.uwb.d.copy()))
    between = np.flatnonzero(rows.a // 6 != rows.b // 6)  # the simulator's own columns: person-major
    bumped.uwb.d[between[::50]] += 2.0
    links = range_links(result, bumped)
    assert len(links.t) == len(between)
    off = np.abs(bumped.uwb.d[between] - rows.d_true[between])
    np.testing.assert_allclose(links.residual * between_sigma(result), off, atol=0.05)  # sensors at the nearest frame
    assert links.outlier[::50].all()
    expected = off > OUTLIER_SIGMAS * between_sigma(result)
    assert np.mean(links.outlier == expected) > 0.995  # up to the nearest-frame error near the threshold


@pytest.fixture(scope="module")
def short_files(tmp_path_factory, gipdb_session, body):
    folder = tmp_path_factory.mktemp("view")
    session, _ = gipdb_session
    write_session(session, folder / "s.h5")
    write_result(_truth_result(session, body, 2.0), folder / "r.h5")
    return folder


def test_view_writes_a_rerun_recording_that_rerun_reads(short_files):
    pytest.importorskip("rerun")
    rrd = short_files / "v.rrd"
    done = _gipgraph("view", str(short_files / "r.h5"), "--truth", str(short_files / "s.h5"), "-o", str(rrd))
    assert done.returncode == 0, done.stderr
    rerun = Path(sys.executable).with_name("rerun")
    verify = subprocess.run([str(rerun), "rrd", "verify", str(rrd)], capture_output=True, text=True)
    assert verify.returncode == 0, verify.stdout + verify.stderr
    printed = subprocess.run([str(rerun), "rrd", "print", str(rrd)], capture_output=True, text=True).stdout
    rows: dict[str, int] = {}
    for n, entity in re.findall(r"with (\d+) rows .* - (/world/\S+) -", printed):
        rows[entity] = rows.get(entity, 0) + int(n)
    frames = 61  # 2 s at 30 frames per second, both ends
    for pid in ("p1", "p2"):
        for part in ("skeleton", "sensors", "truth", "root_2sigma"):
            assert rows[f"/world/{pid}/{part}"] == frames, (pid, part, rows)
    assert rows["/world/uwb"] == frames


def test_view_writes_a_video(short_files):
    imageio_ffmpeg = pytest.importorskip("imageio_ffmpeg")
    mp4 = short_files / "v.mp4"
    done = _gipgraph("view", str(short_files / "r.h5"), "--truth", str(short_files / "s.h5"), "--video", str(mp4))
    assert done.returncode == 0, done.stderr
    assert mp4.read_bytes()[4:8] == b"ftyp"
    n_frames, seconds = imageio_ffmpeg.count_frames_and_secs(str(mp4))
    assert n_frames == 31 and seconds == pytest.approx(31 / 15, abs=0.1)  # 2 s at 15 pictures per second


def test_view_without_an_output_is_one_line(short_files):
    done = _gipgraph("view", str(short_files / "r.h5"))
    assert done.returncode == 2 and "nothing to write" in done.stderr
    assert len(done.stderr.strip().splitlines()) == 1
