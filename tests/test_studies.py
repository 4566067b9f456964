import numpy as np
import pytest

from gipgraph.motion.clips import VALIDATION_CLIPS, split_clips


@pytest.fixture(scope="module")
def clip_dir(tmp_path_factory, body):
    from gipgraph.motion import generate_scene, save_amass

    folder = tmp_path_factory.mktemp("clips")
    for name, m in zip((VALIDATION_CLIPS[0], VALIDATION_CLIPS[1], "walk"), generate_scene(3, 4.0, seed=8, body=body)):
        save_amass(m, folder / f"{name}.npz")
    return folder


def test_validation_clips_are_split_off(clip_dir):
    train, val = split_clips(clip_dir)
    assert [f.stem for f in train] == ["walk"] and sorted(f.stem for f in val) == sorted(VALIDATION_CLIPS[:2])
    with pytest.raises(FileNotFoundError):
        split_clips(clip_dir / "nothing")


def test_real_motion_study_reports_every_clip_and_pair(clip_dir):
    from gipgraph.graph.config import load_solver_config
    from gipgraph.studies import real_motion_study

    clips, scenes = real_motion_study(str(clip_dir), [20001], pair_s=6.0)
    assert [r[0] for r in clips][-1] == "walk" and [r[1] for r in clips] == ["validation", "validation", "train"]
    for row in clips:
        sip, angle = row[2][0], row[3][0]
        assert 0 < angle < 90 and 0 < sip < 120
        assert 0 <= row[6][0] <= 1 and 0 <= row[7][0] <= 1  # calibration fractions
    (name, net, oracle, online, live), = scenes  # two validation clips: one pair, no group scene
    assert "+" in name and online == (None, None)
    assert oracle[0] < 30 and np.isfinite(net[0]) and np.isfinite(live[0])
    # the solver settings reach the priors too (`study network --motion --set pose.KEY=...`)
    unfitted, scenes = real_motion_study(str(clip_dir), [20001], pair_s=6.0,
                                         cfg=load_solver_config(None, ["pose.enabled=false"]))
    assert all(a[3][0] != b[3][0] for a, b in zip(clips, unfitted)) and scenes[0][1][0] != net[0]


def test_overconfident_study_compares_both_sigmas_with_and_without_the_check():
    from gipgraph.studies import overconfident_study

    rows = overconfident_study([20001], duration=8.0)
    assert [(r[0], r[1]) for r in rows] == [("original (1x)", "on"), ("original (1x)", "off"),
                                            ("honest (3x)", "on"), ("honest (3x)", "off")]
    assert all(0 < r[2][0] < 100 and r[2][1] == 0.0 for r in rows)  # one seed: no spread


def test_a_noise_sweep_solves_every_condition_every_way():
    from gipgraph.studies import noise_sweep, sweep_table

    runs = noise_sweep({"gipdb": [], "sigma 0.3": ["uwb.between.sigma=0.3"]},
                       {"oracle": ("oracle", "graph", None), "lbfgs": ("oracle", "lbfgs", None)}, [30001], duration=8.0)
    assert set(runs) == {(c, s) for c in ("gipdb", "sigma 0.3") for s in ("oracle", "lbfgs")}
    assert all(len(v) == 1 and v[0]["rel_rmse_cm"] > 0 for v in runs.values())
    text = sweep_table(runs, "rel_rmse_cm")
    assert "sigma 0.3" in text and "lbfgs" in text.splitlines()[0]
