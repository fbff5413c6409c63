"""Evaluation harness: Fréchet distance, FID windows, the motion VAE, the motion-matching
baseline and the ``t2f-eval table`` command (end to end on the committed fixtures)."""
import json

import numpy as np
import pytest
import torch

from conftest import FIXTURES, ROOT
from t2f.dogmotion import DogMotion, load_dog_bvh
from t2f.evaluation.fid import FidScorer, Gaussian, clips_windows, frechet_distance, motion_windows
from t2f.evaluation.motion_matching import MatcherConfig, MotionDatabase, MotionMatcher, mirror_motion
from t2f.evaluation.vae import DEFAULT_PATH, MOTION_CH, load_vae
from t2f.features import MIRROR_JOINTS
from t2f.human import load_human
from t2f.metrics import foot_sliding
from t2f.skeleton import DOG
from t2f.transfer.features import human_features

DOG_CLIPS = sorted((FIXTURES / "dog").glob("*.bvh"))


@pytest.fixture(scope="module")
def dog_clips():
    return [load_dog_bvh(p) for p in DOG_CLIPS]


@pytest.fixture(scope="module")
def vae():
    return load_vae()


def test_frechet_distance_closed_form_and_both_methods():
    rng = np.random.default_rng(0)
    a = Gaussian(np.zeros(3), np.diag([1.0, 4.0, 9.0]), 100)
    b = Gaussian(np.array([1.0, 0.0, 2.0]), np.diag([4.0, 1.0, 9.0]), 100)
    # diagonal covariances: |dmu|^2 + sum (sqrt(s_a) - sqrt(s_b))^2 = 5 + 1 + 1 + 0
    for m in ("eig", "scipy"):
        assert frechet_distance(a, b, m) == pytest.approx(7.0, abs=1e-9)
    x = rng.normal(size=(400, 8)) @ rng.normal(size=(8, 8))
    ga, gb = Gaussian.fit(x), Gaussian.fit(x[:200] * 1.3 + 0.2)
    assert frechet_distance(ga, ga, "eig") == pytest.approx(0.0, abs=1e-8)
    assert frechet_distance(ga, gb, "eig") == pytest.approx(frechet_distance(ga, gb, "scipy"), rel=1e-6)
    with pytest.raises(ValueError, match="one of auto, scipy, eig"):
        frechet_distance(ga, gb, "svd")


def test_vae_checkpoint_loads_and_encodes(vae, dog_clips):
    assert DEFAULT_PATH.stat().st_size < 5e6
    assert vae.info["val"]["joint_position_error_cm"] > 0 and vae.info["step"] >= 1000
    w = motion_windows(dog_clips[1])                                     # (N, 32, 243)
    assert w.shape[1:] == (32, MOTION_CH) and w.shape[0] == (300 - 32) // 8 + 1
    f = vae.features(w)
    assert f.shape == (w.shape[0], vae.model.cfg.latent) and np.isfinite(f).all()
    # the decoder reconstructs real windows about as well as the validation set says
    with torch.inference_mode():
        rec = vae.norm.denorm(vae.model.decode(torch.from_numpy(f).float()))
    pos = lambda t: t.unflatten(-1, (DOG.n_joints, 9))[..., :3]
    err_cm = 100 * float((pos(rec) - pos(w)).norm(dim=-1).mean())
    assert err_cm < 3 * vae.info["val"]["joint_position_error_cm"]


def test_fid_zero_on_itself_and_monotone_in_perturbation(vae, dog_clips):
    sc = FidScorer(vae, dog_clips, stride=4)
    assert sc.fid(dog_clips)[0] == pytest.approx(0.0, abs=1e-6)
    rng = np.random.default_rng(1)
    fids = []
    for sigma in (0.01, 0.03, 0.1):           # joint position jitter, metres
        noisy = [DogMotion(m.positions + sigma * rng.normal(size=m.positions.shape), m.rotations)
                 for m in dog_clips]
        fids.append(sc.fid(noisy)[0])
    assert 0 < fids[0] < fids[1] < fids[2]
    # a rigid move of the whole clip changes nothing: windows are canonicalised
    moved = []
    for m in dog_clips:
        r = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
        moved.append(DogMotion(m.positions @ r.T + [3.0, -2.0, 0.0], r @ m.rotations))
    assert sc.fid(moved)[0] == pytest.approx(0.0, abs=1e-3)


def test_fid_windows_match_training_windows(fixture_cache):
    from t2f.data.mann import load_dataset
    from t2f.data.windows import WindowSampler
    ds = load_dataset(FIXTURES / "dog", progress=False)                 # D1_005 excerpt: validation
    name = ds.clip_names[ds.clip_indices("val")[0]]
    w = motion_windows(ds.motion(name), stride=8)
    s0 = ds.clip(name).start
    ref = WindowSampler(ds, "val", augment=False).windows(s0 + 8 * np.arange(w.shape[0]))
    assert torch.allclose(w, ref[..., :MOTION_CH], atol=1e-4)


def test_motion_matcher_follows_the_human(dog_clips):
    human = load_human(FIXTURES / "human" / "bandai_walk_excerpt.bvh")
    mm = MotionMatcher(MotionDatabase(dog_clips))
    out = mm.animate(human)
    hf = human_features(human.positions)
    assert out.n_frames == human.n_frames
    assert np.isfinite(out.positions).all() and np.isfinite(out.rotations).all()
    np.testing.assert_allclose(out.positions[:, DOG.root, :2], hf.root_xy, atol=1e-9)
    np.testing.assert_allclose(np.unwrap(out.heading()), hf.heading, atol=1e-3)
    # the pose is a dog's: standing root height, bone lengths of the MANN skeleton
    assert 0.3 < np.median(out.positions[:, DOG.root, 2]) < 0.6
    bones = np.linalg.norm(out.positions[:, 1:] - out.positions[:, DOG.parents[1:]], axis=-1)
    np.testing.assert_allclose(bones, np.broadcast_to(np.linalg.norm(DOG.offsets[1:], axis=-1), bones.shape),
                               atol=1e-6)
    assert mm.transitions >= 1 and np.isfinite(foot_sliding(out))
    # rotations stay orthonormal through the cross-fades
    rtr = out.rotations @ np.swapaxes(out.rotations, -1, -2)
    assert np.abs(rtr - np.eye(3)).max() < 1e-6


def test_database_finds_its_own_frames(dog_clips):
    db = MotionDatabase(dog_clips, MatcherConfig(mirror=False))
    for i in (5, 100, 250 + 40):
        best, cost = db.search(db.features[i])
        assert best == i and cost[i] == pytest.approx(0.0, abs=1e-9)
    m = dog_clips[0]
    back = mirror_motion(mirror_motion(m))
    np.testing.assert_allclose(back.positions, m.positions, atol=1e-9)
    assert np.abs(mirror_motion(m).positions[:, :, 1] + m.positions[:, MIRROR_JOINTS, 1]).max() < 1e-9


def test_table_end_to_end_on_fixtures(tmp_path, tiny_ckpts, capsys):
    from t2f.cli.eval import main
    out = tmp_path / "t.json"
    rc = main(["table", "--data", str(FIXTURES / "dog"), "--clips", str(FIXTURES / "human"),
               "--checkpoints", str(tiny_ckpts), "--seconds", "1", "--json", str(out),
               "--plot", str(tmp_path / "t.png"), "--markdown", str(tmp_path / "t.md"), "--threads", "1",
               "--steps", "4"])
    assert rc == 0
    res = json.loads(out.read_text())
    assert [r["name"] for r in res["rows"]] == ["gt_validation", "ours_reconstruct", "baseline_retarget",
                                                "ours_retarget"]
    for r in res["rows"]:
        assert np.isfinite(r["fid"]) and r["fid"] >= 0 and np.isfinite(r["foot_sliding_m_s"])
    assert res["complete"] and (tmp_path / "t.png").stat().st_size > 10_000
    # the raw network output's sliding beside the post-processed one (issue 17)
    ours = res["rows"][-1]
    assert np.isfinite(ours["raw_foot_sliding_m_s"]) and ours["raw_foot_sliding_m_s"] >= 0
    md = (tmp_path / "t.md").read_text()
    assert "Ours (retarget)" in md and "raw network output" in md and "Ours (retarget)" in capsys.readouterr().out
    # both retarget rows say what real dogs with their content would score
    for r in res["rows"][2:]:
        assert np.isfinite(r["content_floor"]["fid"]) and r["content_floor"]["fid"] >= 0
    assert "content floor" in md


def test_table_bad_input_is_a_one_line_error(tmp_path, capsys):
    from t2f.cli.eval import main
    with pytest.raises(SystemExit) as e:
        main(["table", "--clips", str(tmp_path / "nope")])
    assert e.value.code == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("t2f-eval: error:") and "nope" in err and "\n" not in err
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a checkpoint")
    with pytest.raises(SystemExit) as e:
        main(["table", "--clips", str(FIXTURES / "human"), "--vae", str(bad)])
    assert e.value.code == 2 and "not a motion VAE checkpoint" in capsys.readouterr().err
    with pytest.raises(SystemExit) as e:
        main(["table", "--help"])
    assert e.value.code == 0 and "--max-clips" in capsys.readouterr().out


def test_elevated_runs_are_excluded_from_matching():
    from t2f.evaluation.motion_matching import ELEVATED_FRAMES, elevated
    z = np.zeros(300)
    z[10:40] = 0.5                         # a 0.5 s jump: still matchable
    z[100:100 + ELEVATED_FRAMES + 5] = 0.7  # standing on a box
    e = elevated(z)
    assert not e[10:40].any() and e[100:100 + ELEVATED_FRAMES + 5].all() and e.sum() == ELEVATED_FRAMES + 5


def test_results_page_sets_the_check_set_beside_the_tuning_set(tmp_path):
    """t2f-eval results writes the page from the committed JSON files: the whole-dog section
    has both human sets and the videos side by side."""
    from t2f.cli.eval import main
    out = tmp_path / "RESULTS.md"
    assert main(["results", "--dir", str(ROOT / "docs" / "results"), "-o", str(out)]) == 0
    page = out.read_text()
    assert "## The whole dog on seen and unseen input" in page
    assert "| FID ours / baseline |" in page and "human_check (untuned)" in page
    assert "videos + demo (`t2f-live`)" in page and "| walk_side_turnaround_indoor |" in page


def test_content_floor_depends_on_what_the_dog_does_not_on_how_real_it_is(vae):
    """The floor draws real windows to a set's mix of root speed and height: a set made
    unnatural (played backwards) keeps its floor while its FID rises; a set of
    walks has a higher floor than a set at rest (the reference is mostly dogs at rest)."""
    from conftest import shared_path
    from t2f.data.mann import load_dataset
    from t2f.evaluation.fid import ContentFloor
    ds = load_dataset(shared_path("data", "mann"), progress=False)
    val = [ds.motion(ds.clip_names[i]) for i in ds.clip_indices("val")]
    pool = [ds.motion(ds.clip_names[i]) for i in ds.clip_indices("train")][::3]
    sc = FidScorer(vae, val)
    floor = ContentFloor(sc, pool)
    some = pool[::3]
    fl = floor.of(some)
    assert fl["own_bin_fraction"] == 1.0 and len(fl["draws"]) == 5 and fl["windows"] == sc.features(some).shape[0]
    # real clips score about their floor
    real = sc.fid(some)[0]
    assert abs(real - fl["fid"]) < 0.5 * fl["fid"]
    # played backwards: the same speeds and heights, a dog no dog could be (it walks backwards)
    rev = [DogMotion(m.positions[::-1].copy(), m.rotations[::-1].copy()) for m in some]
    assert floor.of(rev)["fid"] == pytest.approx(fl["fid"], rel=0.1)
    assert sc.fid(rev)[0] > real + 2.0
    # content: windows moving faster than 0.6 m/s against windows slower than 0.15 m/s
    k, f = floor.bins, floor.features
    assert np.sum(k // 100 >= 3) > 100 and np.sum(k // 100 == 0) > 100
    walk = frechet_distance(Gaussian.fit(f[k // 100 >= 3]), sc.ref)
    rest = frechet_distance(Gaussian.fit(f[k // 100 == 0]), sc.ref)
    assert walk > rest
