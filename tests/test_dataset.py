"""The dog dataset: despiking, contacts, cache, split, windows, normaliser."""
import numpy as np
import pytest
import torch

from conftest import FIXTURES, shared_path
from t2f.bvh import read_bvh
from t2f.data import clean
from t2f.data.mann import load_dataset, validation_clips
from t2f.data.windows import WindowSampler
from t2f.features import FULL_CH, WINDOW, Normalizer, mirror, to_window, unpack, window_frame
from t2f.rotations import matrix_to_quat, quat_to_matrix
from t2f.skeleton import DOG


def test_despike_removes_an_injected_spike():
    b = read_bvh(FIXTURES / "dog" / "D1_009_KAN01_001_excerpt.bvh")
    rot, trans = b.local_transforms()
    clean_pairs = {tuple(x) for x in clean.find_spikes(rot, trans[:, 0] / 100)}
    spiked = rot.copy()
    j = b.index("LeftLeg")
    twist = quat_to_matrix(np.array([np.cos(0.15), 0, 0, np.sin(0.15)]))   # 17 deg
    spiked[120, j] = spiked[120, j] @ twist
    found = {tuple(x) for x in clean.find_spikes(spiked, trans[:, 0] / 100)} - clean_pairs
    assert (120, j) in found
    fixed, _ = clean.despike(spiked, trans[:, 0], np.array([[120, j]]))
    assert np.abs(fixed[120, j] - rot[120, j]).max() < 0.05


def test_contacts_on_a_trot():
    ds = load_dataset(FIXTURES / "dog", progress=False, use_cache=False)
    c = ds.contacts[ds.clip("D1_009_KAN01_001_excerpt")]
    # a trot: every paw alternates stance and swing, stance 35-75 % of the time
    assert c.shape[1] == 4
    assert np.all((c.mean(0) > 0.35) & (c.mean(0) < 0.8))
    assert np.all(np.abs(np.diff(c, axis=0)).sum(0) >= 6)


def test_cache_rebuilds_when_inputs_change(tmp_path, fixture_cache):
    for f in (FIXTURES / "dog").glob("*.bvh"):
        (tmp_path / f.name).write_bytes(f.read_bytes())
    a = load_dataset(tmp_path, progress=False)
    b = load_dataset(tmp_path, progress=False)
    assert a.cache_path == b.cache_path and a.cache_path.is_file()
    assert np.array_equal(a.positions, b.positions)
    lines = (tmp_path / "D1_009_KAN01_001_excerpt.bvh").read_text().splitlines()
    (tmp_path / "D1_009_KAN01_001_excerpt.bvh").write_text("\n".join(lines[:-10]).replace(
        "Frames: 300", "Frames: 290") + "\n")
    c = load_dataset(tmp_path, progress=False)
    assert c.cache_path != a.cache_path and c.n_frames == a.n_frames - 10


def test_split_and_windows(fixture_cache):
    ds = load_dataset(FIXTURES / "dog", progress=False)
    assert [ds.clip_names[i] for i in ds.clip_indices("val")] == ["D1_005_KAN01_001_excerpt"]
    s = WindowSampler(ds, "train", seed=0)
    x = s.batch(16)
    assert x.shape == (16, WINDOW, FULL_CH) and torch.isfinite(x).all()
    pos, rot = unpack(x, DOG.n_joints)
    # window frame: frame 0 root above the origin, heading along +x
    assert torch.allclose(pos[:, 0, 0, :2], torch.zeros(16, 2), atol=1e-5)
    fwd = -rot[:, 0, 0, :, 0]
    assert torch.allclose(fwd[:, 1], torch.zeros(16), atol=1e-5) and (fwd[:, 0] > 0).all()
    # bone lengths survive the transform
    bl = (pos[..., 1:, :] - pos[..., DOG.parents[1:], :]).norm(dim=-1)
    assert torch.allclose(bl, torch.tensor(DOG.bone_lengths()[1:], dtype=torch.float32).expand_as(bl), atol=2e-3)
    norm = Normalizer.fit(s.fixed(64))
    assert torch.allclose(norm.denorm(norm.norm(x)), x, atol=1e-5)


def test_mirror_is_an_involution(fixture_cache):
    ds = load_dataset(FIXTURES / "dog", progress=False)
    s = WindowSampler(ds, "train", seed=1, augment=False)
    x = s.fixed(8)
    pos, rot = unpack(x, DOG.n_joints)
    con = x[..., -4:]
    p2, r2, c2 = mirror(*mirror(pos, rot, con))
    assert torch.allclose(p2, pos, atol=1e-6) and torch.allclose(r2, rot, atol=1e-6) and torch.equal(c2, con)


def test_full_dataset_statistics():
    shared_path("data", "mann")
    ds = load_dataset(progress=False)
    assert len(ds.clip_names) == 46 and ds.n_frames == 96221
    h = ds.positions[:, 0, 2]
    assert 0.44 < np.median(h) < 0.48 and h.min() < 0.07 and 1.1 < h.max() < 1.3
    assert ds.spikes_removed.sum() > 100 and (ds.spikes_removed > 0).sum() > 23   # most clips
    val = ds.clip_indices("val")
    frac = ds.clip_len[val].sum() / ds.n_frames
    assert 0.08 < frac < 0.12 and len(val) == len(validation_clips())


def test_excluded_stretches_are_never_sampled(fixture_cache):
    ds = load_dataset(FIXTURES / "dog", progress=False)
    name = next(n for i, n in enumerate(ds.clip_names) if i in ds.clip_indices("train"))
    c = ds.clip_names.index(name)
    s0, n = int(ds.clip_start[c]), int(ds.clip_len[c])
    full = WindowSampler(ds, "train", exclude=[])
    cut = WindowSampler(ds, "train", exclude=[(name.removesuffix("_excerpt"), 1.0, 2.0)])
    # windows of that clip overlapping 1-2 s (frames 60-119) are gone, nothing else
    bad = (cut.starts >= s0) & (cut.starts < s0 + n) & (cut.starts - s0 + WINDOW > 60) & (cut.starts - s0 < 120)
    assert not bad.any()
    assert len(full) - len(cut) == cut.excluded_windows == 60 + WINDOW - 1
    # the shipped list: only the raised-platform stretches of one clip
    from t2f.data.mann import excluded_ranges
    rng = excluded_ranges()
    assert {r[0] for r in rng} == {"D1_ex03_KAN02_006"} and all(a < b for _, a, b in rng)
