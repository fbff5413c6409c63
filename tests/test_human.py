"""Canonical human skeleton from every convention: units, axes, floor, resampling."""
import numpy as np
import pytest

from conftest import FIXTURES, shared_path
from t2f.convention import resample_linear, resample_rotations
from t2f.human import load_human
from t2f.rotations import euler_to_matrix, matrix_to_quat
from t2f.skeleton import H
from t2f.transfer.features import facing_yaw


def _check_body(h, lo=1.5, hi=2.0):
    assert lo <= h.stature_m() <= hi, h.stature_m()
    assert abs(h.min_toe_height_m()) <= 0.05 + 1e-6, h.min_toe_height_m()
    p = h.positions
    assert (p[:, H["head"], 2] > p[:, H["pelvis"], 2]).mean() > 0.95      # Z is up
    # nose in front of the head, where the hips/shoulders say the body faces
    yaw = facing_yaw(p)
    nose = p[:, H["nose"], :2] - p[:, H["head"], :2]
    cos = (np.cos(yaw) * nose[:, 0] + np.sin(yaw) * nose[:, 1]) / np.linalg.norm(nose, axis=1)
    assert np.median(cos) > 0.8


def test_bandai_fixture():
    h = load_human(FIXTURES / "human" / "bandai_walk_excerpt.bvh")
    assert h.convention == "bandai" and h.fps == 60
    assert h.n_frames == 299            # 150 frames at 30 fps -> 60 fps
    _check_body(h)
    # the actor walks: ~1 m/s+ forward
    d = np.linalg.norm(h.positions[-1, 0, :2] - h.positions[0, 0, :2]) / (h.n_frames / 60)
    assert 0.8 < d < 2.0


def test_cmu_fixture_120fps():
    h = load_human(FIXTURES / "human" / "cmu_131_03_excerpt.bvh")
    assert h.convention == "cmu_max"
    assert h.n_frames in (179, 180)     # 360 frames at 120 fps -> 60 fps (T-pose frame dropped)
    _check_body(h)


def test_every_shared_clip():
    root = shared_path("data", "human")
    files = sorted(root.glob("*/*.bvh")) + [root / "sit_chair" / "samp_chair_mo_full.npz"]
    assert len(files) >= 13
    for f in files:
        h = load_human(f)
        _check_body(h)


def test_resampling_rates():
    x = np.linspace(0, 1, 31)[:, None]                  # 1 s at 30 fps
    for fps in (24, 30, 50, 120):
        n = int(fps) + 1
        y = resample_linear(np.linspace(0, 1, n)[:, None], fps)
        assert y.shape[0] == 61 and np.allclose(y[:, 0], np.linspace(0, 1, 61))
    r = euler_to_matrix(np.stack([np.linspace(0, 90, 31), np.zeros(31), np.zeros(31)], -1), "ZXY")
    r60 = resample_rotations(r, 30)
    ang = np.degrees(2 * np.arccos(np.clip(matrix_to_quat(r60)[:, 0], -1, 1)))
    assert r60.shape[0] == 61 and np.allclose(ang, np.linspace(0, 90, 61), atol=1e-6)  # slerp


# ------------------------------------------------------------------ any humanoid, by roles
import importlib.util  # noqa: E402
import json  # noqa: E402
import os  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402

from t2f.bvh import write_bvh  # noqa: E402
from t2f.rigs import FAMILY, REQUIRED, ROLES, resolve_roles  # noqa: E402

_spec = importlib.util.spec_from_file_location("build_rigs", FIXTURES / "human" / "build_rigs.py")
build_rigs = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(build_rigs)
BANDAI = FIXTURES / "human" / "bandai_walk_excerpt.bvh"

#: (family, unit, up axis, namespace / prefix): each family in a unit and up axis it is met in
RIG_CASES = [
    ("mixamo", "cm", "y", "mixamorig:"), ("mixamo", "m", "z", ""), ("mixamo", "cm", "y", "mixamorig1_"),
    ("unreal", "cm", "z", ""), ("rokoko", "m", "y", ""), ("xsens_mvn", "cm", "y", ""),
    ("xsens_mvn_bvh", "cm", "y", ""), ("rigify", "m", "z", ""), ("rigify", "m", "z", "DEF-"),
    ("cmu_cgspeed", "cmu", "y", ""), ("cmu_max", "cmu", "y", ""), ("iclone_cc", "cm", "y", ""),
    ("smpl", "m", "y", ""), ("smpl", "mm", "z", ""),
]


@pytest.fixture(scope="module")
def bandai():
    return load_human(BANDAI)


@pytest.mark.parametrize("family,unit,up,prefix", RIG_CASES)
def test_every_rig_reads_as_the_same_person(tmp_path, bandai, family, unit, up, prefix, capfd):
    """The Bandai walk on another rig's names, hierarchy, unit and up axis reads as the same
    joints: the family is recognised, the unit and up axis measured, no warning."""
    path = tmp_path / f"{family}.bvh"
    write_bvh(path, build_rigs.bvh_on_rig(family, unit, up, prefix))
    h = load_human(path)
    assert h.convention == family
    assert np.abs(h.positions - bandai.positions).max() < 1e-5
    assert "warning" not in capfd.readouterr().err


@pytest.mark.parametrize("family", sorted(build_rigs.RIG_NAMES))
def test_roles_resolve_to_the_same_bones(family):
    names = list(build_rigs.rename_map(family).values())
    m = resolve_roles(names)
    assert m.family.name == family and not m.missing
    bandai_names = list(build_rigs.rename_map(family))
    want = resolve_roles(["joint_Root"] + bandai_names).index       # the original's bones
    assert {r: names[i] for r, i in m.index.items()} == {r: build_rigs.rename_map(family)[bandai_names[i - 1]]
                                                         for r, i in want.items()}


def test_same_word_other_bone_per_family():
    """'foot' is the ankle in Mixamo, the ball of the foot in SMPL."""
    mix = resolve_roles(list(build_rigs.rename_map("mixamo").values()))
    smpl = resolve_roles(list(build_rigs.rename_map("smpl").values()))
    assert mix.name("l_ankle", list(build_rigs.rename_map("mixamo").values())) == "LeftFoot"
    assert smpl.name("l_toe", list(build_rigs.rename_map("smpl").values())) == "left_foot"
    assert len(ROLES) == 18 and set(REQUIRED) <= set(ROLES) and len(FAMILY) >= 12


def test_unknown_rig_names_the_missing_roles_and_what_it_saw():
    names = ["root", "Hips", "Spine", "Head", "LeftArm", "RightArm", "foo", "bar"]
    with pytest.raises(ValueError) as e:
        resolve_roles(names)
    msg = str(e.value)
    assert "\n" not in msg and "unknown human skeleton" in msg
    assert "lacks l_elbow, r_elbow, l_wrist, r_wrist, l_hip" in msg
    assert "(joints: root, Hips, Spine, Head, LeftArm, RightArm, foo, bar)" in msg
    assert "mixamo" in msg and "smpl" in msg


def test_humanml3d_joint_array(bandai):
    """The committed (T, 22, 3) SMPL-order, Y-up, 20 fps array reads as the Bandai walk."""
    arr = np.load(FIXTURES / "human" / "humanml3d_walk_excerpt.npy")
    assert arr.shape == (100, 22, 3)
    h = load_human(FIXTURES / "human" / "humanml3d_walk_excerpt.npy")
    assert h.convention == "smpl" and h.n_frames == 298          # 100 frames at 20 fps -> 60
    _check_body(h)
    n = h.n_frames
    assert np.abs(h.positions[:, H["pelvis"]] - bandai.positions[:n, H["pelvis"]]).max() < 0.01


def test_npz_joint_positions_any_names_any_up(tmp_path, bandai):
    """An npz of joint positions: SMPL order unnamed, Mixamo names in cm Z up, and a Y-up
    SAMP-layout file without its 'up' key all read as the same body."""
    arr = np.load(FIXTURES / "human" / "humanml3d_walk_excerpt.npy")
    np.savez(tmp_path / "smpl.npz", joints=arr, fps=np.array(20.0))
    a = load_human(tmp_path / "smpl.npz")
    b = load_human(FIXTURES / "human" / "humanml3d_walk_excerpt.npy")
    assert np.array_equal(a.positions, b.positions)
    names = list(build_rigs.rename_map("mixamo").values())
    bandai_names = list(build_rigs.rename_map("mixamo"))
    from t2f.bvh import read_bvh
    from t2f.kinematics import fk_numpy
    src = read_bvh(BANDAI)
    g = fk_numpy(*src.local_transforms(), src.parents)[1]                    # (F, J, 3) cm, Y up
    pos = np.stack([g[:, src.index(n)] for n in bandai_names], axis=1)
    from t2f.convention import yup_to_zup_points
    np.savez(tmp_path / "mixamo.npz", positions=yup_to_zup_points(pos), names=np.array(names), fps=np.array(30.0))
    m = load_human(tmp_path / "mixamo.npz")
    assert m.convention == "mixamo"
    for j in ("pelvis", "head", "l_wrist", "r_knee", "l_ankle"):
        assert np.abs(m.positions[:, H[j]] - bandai.positions[:, H[j]]).max() < 0.06, j   # floor shift aside


def test_mixamo_stand_to_sit_reads_as_sitting(tmp_path):
    """The SAMP chair sit as a Mixamo BVH (mixamorig: names, cm, Y up): the modes sit."""
    from t2f.transfer.features import human_features
    from t2f.transfer.modes import auto_modes
    npz = shared_path("data", "human", "sit_chair", "samp_chair_mo_full.npz")
    write_bvh(tmp_path / "sit.bvh", build_rigs.samp_as_mixamo(npz, 9, 21))
    h = load_human(tmp_path / "sit.bvh")
    assert h.convention == "mixamo"
    modes = auto_modes(human_features(h.positions))
    assert 4 < sum(m.startswith("sit") for m in modes) / 60 < 9          # seated from ~15 s to 21 s


# ------------------------------------------------------------------ end to end: the same dog
ENV = {**os.environ, "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}
#: two rigs of one motion: the dog's root path may differ this much (m, mean / max over frames)
PATH_TOLERANCE_M = (0.05, 0.15)


def _retarget_cli(src, out):
    from t2f.dogmotion import load_dog_bvh
    r = subprocess.run([sys.executable, "-m", "t2f.cli.retarget", str(src), "-o", str(out), "--json",
                        str(out.with_suffix(".json")), "--threads", "1"],
                       capture_output=True, text=True, env=ENV, timeout=600)
    assert r.returncode == 0 and "Traceback" not in r.stderr, r.stderr
    return load_dog_bvh(out), json.loads(out.with_suffix(".json").read_text())


@pytest.fixture(scope="module")
def bandai_dog(tmp_path_factory):
    return _retarget_cli(BANDAI, tmp_path_factory.mktemp("dog") / "bandai.bvh")


@pytest.mark.parametrize("fixture", ["mixamo_walk_excerpt.bvh", "humanml3d_walk_excerpt.npy"])
def test_another_rig_drives_the_same_dog(tmp_path, bandai_dog, fixture):
    from t2f.skeleton import DOG
    ref, ref_m = bandai_dog
    dog, m = _retarget_cli(FIXTURES / "human" / fixture, tmp_path / "dog.bvh")
    n = min(ref.n_frames, dog.n_frames)
    assert abs(ref.n_frames - dog.n_frames) <= 2
    d = np.linalg.norm(dog.positions[:n, DOG.root, :2] - ref.positions[:n, DOG.root, :2], axis=-1)
    assert d.mean() <= PATH_TOLERANCE_M[0] and d.max() <= PATH_TOLERANCE_M[1], (d.mean(), d.max())
    assert abs(m["dog_travel_m"] - ref_m["dog_travel_m"]) <= 0.1
    assert [r["mode"] for r in m["modes"]] == [r["mode"] for r in ref_m["modes"]]


# ------------------------------------------------------------------ long clips, in blocks
from t2f import convention  # noqa: E402
from t2f.bvh import read_bvh  # noqa: E402
from t2f.convention import in_place_start, resample_linear_in_place  # noqa: E402
from t2f.human import human_from_bvh, load_bvh  # noqa: E402

#: a block bigger than any fixture: the clip in one piece
WHOLE = 10**9


def _at_60fps(tmp_path, name):
    """The fixture's rows played at exactly 60 fps: the path that does not resample."""
    b = read_bvh(FIXTURES / "human" / name)
    b.frame_time = 1 / 60
    write_bvh(tmp_path / name, b)
    return tmp_path / name


@pytest.mark.parametrize("name,at_60", [("bandai_walk_excerpt.bvh", False), ("cmu_131_03_excerpt.bvh", False),
                                        ("mixamo_walk_excerpt.bvh", False), ("cmu_131_03_excerpt.bvh", True)])
def test_blocks_do_not_change_the_result(tmp_path, monkeypatch, name, at_60):
    """Read, FK and resampled in blocks of any size, a clip gives the positions it gives in one
    piece, to the bit: 30 fps up to 60, 120 fps down to 60 and 60 fps as is, both with their
    T-pose frame dropped, toes at the end of a Mixamo End Site chain."""
    path = _at_60fps(tmp_path, name) if at_60 else FIXTURES / "human" / name
    short = read_bvh(path)
    short.motion = short.motion[:40]                 # frames 0 and 1 in blocks of their own
    monkeypatch.setattr(convention, "RESAMPLE_BLOCK_FRAMES", WHOLE)
    whole = human_from_bvh(read_bvh(path), str(path), block_frames=WHOLE)
    whole_short = human_from_bvh(short, block_frames=WHOLE)
    assert whole.n_frames > 100
    monkeypatch.setattr(convention, "RESAMPLE_BLOCK_FRAMES", 7)
    assert np.array_equal(human_from_bvh(short, block_frames=1).positions, whole_short.positions)
    for block in (29, 64):
        for h in (human_from_bvh(read_bvh(path), str(path), block_frames=block), load_bvh(path, block)):
            assert np.array_equal(h.positions, whole.positions), block
            assert (h.convention, h.floor_shift_m) == (whole.convention, whole.floor_shift_m)
    assert np.array_equal(load_human(path).positions, whole.positions)


@pytest.mark.parametrize("fps", [24, 25, 29.97, 30, 50, 59.94, 60, 100, 120, 240])
def test_resampling_in_place_gives_what_resampling_gives(monkeypatch, fps):
    """The clip at the end of a buffer, resampled into its front, in blocks: the values of
    resample_linear; the clip without its first frame too (a dropped T-pose frame)."""
    x = np.random.default_rng(3).normal(size=(97, 4, 3))
    monkeypatch.setattr(convention, "RESAMPLE_BLOCK_FRAMES", 5)
    start = in_place_start(len(x), fps)
    for drop in (0, 1):
        buf = np.full((start + len(x), 4, 3), np.nan)
        buf[start:] = x
        n = resample_linear_in_place(buf, start + drop, fps)
        assert np.array_equal(buf[:n], resample_linear(x[drop:], fps)), drop
    if start > 0:
        with pytest.raises(ValueError, match="resampling in place needs the clip at frame"):
            resample_linear_in_place(np.zeros((len(x) + start - 1, 4, 3)), start - 1, fps)
    blocked = resample_linear(x, fps)
    monkeypatch.setattr(convention, "RESAMPLE_BLOCK_FRAMES", WHOLE)
    assert np.array_equal(blocked, resample_linear(x, fps))
