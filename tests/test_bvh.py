"""BVH reader/writer: real files, round trips, malformed input, FK against bvhio."""
import numpy as np
import pytest
import torch

from conftest import FIXTURES
import t2f.bvh
from t2f.bvh import BvhError, open_bvh, read_bvh, write_bvh
from t2f.kinematics import fk_numpy, fk_torch
from t2f.rotations import euler_to_matrix, matrix_to_6d, matrix_to_euler, sixd_to_matrix

DOG_FIX = FIXTURES / "dog" / "D1_009_KAN01_001_excerpt.bvh"
BANDAI_FIX = FIXTURES / "human" / "bandai_walk_excerpt.bvh"
CMU_FIX = FIXTURES / "human" / "cmu_131_03_excerpt.bvh"


def test_reads_dog_fixture():
    b = read_bvh(DOG_FIX)
    assert b.n_frames == 300 and abs(b.fps - 60) < 1e-3
    assert len(b.joints) == 27 and sum(j.is_end for j in b.joints) == 6
    assert b.motion.shape == (300, 6 + 20 * 3)


def test_bandai_position_channels_on_every_joint():
    b = read_bvh(BANDAI_FIX)
    non_end = [j for j in b.joints if not j.is_end]
    assert all(len(j.channels) == 6 for j in non_end)
    rot, trans = b.local_transforms()
    hips = b.index("Hips")
    # position channels replace the OFFSET (Bandai writes the bone vector per frame)
    assert np.allclose(trans[:, hips], b.motion[:, b.channel_slices()[hips]][:, :3])


@pytest.mark.parametrize("path", [DOG_FIX, BANDAI_FIX, CMU_FIX])
def test_round_trip(tmp_path, path):
    b = read_bvh(path)
    r0, t0 = b.local_transforms()
    b.set_local_transforms(r0, t0)       # re-encode through matrices -> Euler in each order
    write_bvh(tmp_path / "x.bvh", b)
    c = read_bvh(tmp_path / "x.bvh")
    r1, t1 = c.local_transforms()
    assert c.names == b.names and c.frame_time == pytest.approx(b.frame_time, abs=1e-8)
    assert np.abs(r1 - r0).max() < 1e-4 and np.abs(t1 - t0).max() < 1e-4
    _, p0 = fk_numpy(r0, t0, b.parents)
    _, p1 = fk_numpy(r1, t1, c.parents)
    assert np.abs(p1 - p0).max() < 1e-4


@pytest.mark.parametrize("order", ["XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX"])
def test_euler_round_trip(order):
    a = np.random.default_rng(0).uniform(-170, 170, (200, 3))
    a[:, 1] = np.clip(a[:, 1], -85, 85)
    r = euler_to_matrix(a, order)
    assert np.abs(euler_to_matrix(matrix_to_euler(r, order), order) - r).max() < 1e-9


def test_sixd_round_trip_numpy_and_torch():
    r = euler_to_matrix(np.random.default_rng(1).uniform(-90, 90, (50, 3)), "ZXY")
    assert np.abs(sixd_to_matrix(matrix_to_6d(r)) - r).max() < 1e-9
    rt = torch.tensor(r)
    assert torch.allclose(sixd_to_matrix(matrix_to_6d(rt)), rt, atol=1e-9)


def test_fk_torch_matches_numpy_and_is_differentiable():
    b = read_bvh(DOG_FIX)
    rot, trans = b.local_transforms()
    _, p_np = fk_numpy(rot[:20], trans[:20], b.parents)
    r = torch.tensor(rot[:20], requires_grad=True)
    off = torch.tensor(b.offsets)
    _, p_t = fk_torch(r, off, b.parents, torch.tensor(trans[:20, 0]))
    assert np.abs(p_t.detach().numpy() - p_np).max() < 1e-9
    p_t.sum().backward()
    assert r.grad is not None and torch.isfinite(r.grad).all()


@pytest.mark.parametrize("path", [DOG_FIX, CMU_FIX, BANDAI_FIX])
def test_fk_matches_independent_reader(path):
    bvhio = pytest.importorskip("bvhio")
    h = bvhio.readAsHierarchy(str(path))
    b = read_bvh(path)
    rot, trans = b.local_transforms()
    _, p = fk_numpy(rot, trans, b.parents)
    worst = 0.0
    for fr in (0, b.n_frames // 2, b.n_frames - 1):
        h.loadPose(fr)
        for item in h.layout():
            joint = item[0]
            if joint.Name in b.names:
                worst = max(worst, np.abs(np.array(joint.PositionWorld) - p[fr, b.index(joint.Name)]).max())
    assert worst < 1e-3          # file units (cm): 10 micrometres


def _corrupt(tmp_path, text):
    p = tmp_path / "bad.bvh"
    p.write_text(text)
    return p


def test_truncated_motion(tmp_path):
    lines = DOG_FIX.read_text().splitlines()
    p = _corrupt(tmp_path, "\n".join(lines[:-50]) + "\n")
    with pytest.raises(BvhError, match=r"bad\.bvh:\d+: truncated MOTION block"):
        read_bvh(p)


def test_wrong_value_count(tmp_path):
    lines = DOG_FIX.read_text().splitlines()
    i = lines.index("MOTION") + 5
    lines[i] = " ".join(lines[i].split()[:-3])
    with pytest.raises(BvhError, match=rf"bad\.bvh:{i + 1}: frame 2 has 63 values, the hierarchy needs 66"):
        read_bvh(_corrupt(tmp_path, "\n".join(lines)))


def test_unknown_channel(tmp_path):
    text = DOG_FIX.read_text().replace("CHANNELS 3 Zrotation Xrotation Yrotation", "CHANNELS 3 Zrotation Xrotation Wrotation", 1)
    with pytest.raises(BvhError, match=r"unknown channel 'Wrotation'"):
        read_bvh(_corrupt(tmp_path, text))


def test_not_a_bvh(tmp_path):
    with pytest.raises(BvhError, match="HIERARCHY"):
        read_bvh(_corrupt(tmp_path, "hello world\n"))
    with pytest.raises(FileNotFoundError):
        read_bvh(tmp_path / "missing.bvh")


# ------------------------------------------------------------------ rows read in blocks
@pytest.mark.parametrize("block", [1, 7, 299])
def test_rows_read_in_blocks_are_the_rows(monkeypatch, block):
    ref = read_bvh(CMU_FIX)
    monkeypatch.setattr(t2f.bvh, "READ_BLOCK_FRAMES", block)
    assert np.array_equal(read_bvh(CMU_FIX).motion, ref.motion)
    with open_bvh(CMU_FIX) as s:
        assert (s.n_frames, s.names, s.frame_time) == (ref.n_frames, ref.names, ref.frame_time)
        parts = [b.motion for b in s.blocks(block)]
        with pytest.raises(ValueError, match="can be read once"):
            next(s.blocks(block))
    assert max(len(p) for p in parts) == block and np.array_equal(np.concatenate(parts), ref.motion)


def _motion_edit(tmp_path, frames=None, rows=()):
    """The dog fixture with its 'Frames:' and some rows (frame -> text) replaced."""
    lines = DOG_FIX.read_text().splitlines()
    m = lines.index("MOTION")
    if frames is not None:
        lines[m + 1] = f"Frames: {frames}"
    for i, text in dict(rows).items():
        lines[m + 3 + i] = text
    return _corrupt(tmp_path, "\n".join(lines) + "\n"), m + 4          # path, line of frame 0


@pytest.mark.parametrize("block", [7, 1000])
def test_errors_found_in_a_later_block_are_those_of_a_whole_read(tmp_path, monkeypatch, capfd, block):
    """Whatever the block a bad row falls in: its line; a truncated file is reported as
    truncated even past a bad row; every row is checked before a NaN is; extra rows warn."""
    monkeypatch.setattr(t2f.bvh, "READ_BLOCK_FRAMES", block)
    path, row0 = _motion_edit(tmp_path, rows={250: "1 2 3"})
    with pytest.raises(BvhError, match=rf"bad\.bvh:{row0 + 250}: frame 250 has 3 values, the hierarchy needs 66"):
        read_bvh(path)
    path, row0 = _motion_edit(tmp_path, frames=301, rows={20: "x"})
    with pytest.raises(BvhError, match=rf"bad\.bvh:{row0 + 299}: truncated MOTION block: header says 301 frames, "
                                       r"found 300"):
        read_bvh(path)
    path, row0 = _motion_edit(tmp_path, rows={10: " ".join(["nan"] * 66), 200: "x " * 66})
    with pytest.raises(BvhError, match=rf"bad\.bvh:{row0 + 200}: frame 200: 'x' is not a number"):
        read_bvh(path)
    path, row0 = _motion_edit(tmp_path, rows={10: " ".join(["nan"] * 66)})
    with pytest.raises(BvhError, match=rf"bad\.bvh:{row0}: MOTION holds NaN or infinite values"):
        read_bvh(path)
    path, _ = _motion_edit(tmp_path, frames=100)
    assert read_bvh(path).n_frames == 100
    assert "'Frames: 100' but the file holds 300 frames; reading the first 100" in capfd.readouterr().err


def test_frame_count_the_file_cannot_hold_is_truncation(tmp_path):
    """'Frames:' far beyond what the file can hold: reported (with the rows found) before any
    array of that size is made."""
    path, row0 = _motion_edit(tmp_path, frames=10**13)
    with pytest.raises(BvhError, match=rf"bad\.bvh:{row0 + 299}: truncated MOTION block: header says "
                                       rf"10000000000000 frames, found 300"):
        read_bvh(path)
