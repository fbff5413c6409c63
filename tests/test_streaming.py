"""Constant memory over a long input (issue 15): the post-processing as a stream gives the
whole-clip result, the retarget and the live stream let go of what they no longer need, and
the dog BVH is written as it comes and opens at any moment."""
from __future__ import annotations

import numpy as np
import pytest

from conftest import FIXTURES
from t2f.data.mann import load_dataset
from t2f.dogmotion import DogBvhWriter, DogMotion, load_dog_bvh, save_dog_bvh
from t2f.ground import flights
from t2f.metrics import SlidingMeter, foot_sliding
from t2f.skeleton import DOG
from t2f.transfer.post import PostStream, postprocess


@pytest.fixture(scope="module")
def rough(fixture_cache):
    """A real MANN trot (with its contacts), made to skate and jitter, with a hover of 1 s
    and a short hop: every post-processing stage has work to do, across piece boundaries."""
    ds = load_dataset(FIXTURES / "dog", progress=False)
    m = ds.motion("D1_009_KAN01_001_excerpt")
    rng = np.random.default_rng(0)
    pos = m.positions.copy()
    pos[..., 0] += 0.003 * np.arange(m.n_frames)[:, None]
    pos += rng.normal(0, 0.002, pos.shape)
    lift = np.zeros(m.n_frames)
    lift[100:160] = 0.2                                            # hovering: longer than a throw
    lift[250:262] = 0.08 * np.sin(np.linspace(0, np.pi, 12))      # a hop
    pos[..., 2] += lift[:, None]
    out = DogMotion(pos, m.rotations.copy(), 60.0, m.contacts.copy())
    assert len(flights(out.positions, 60.0)) >= 2
    return out


def _streamed(m: DogMotion, sizes, smooth=True, footlock=True) -> DogMotion:
    ps, outs, i, k = PostStream(smooth, footlock), [], 0, 0
    while i < m.n_frames:
        c = sizes[k % len(sizes)]
        o = ps.push(m.slice(i, min(i + c, m.n_frames)))
        outs.append(o)
        i, k = i + c, k + 1
    outs.append(ps.flush())
    outs = [o for o in outs if o is not None]
    assert ps.n_out == m.n_frames
    return DogMotion(np.concatenate([o.positions for o in outs]), np.concatenate([o.rotations for o in outs]),
                     m.fps, np.concatenate([o.contacts for o in outs]))


@pytest.mark.parametrize("smooth,footlock", [(True, True), (True, False), (False, True)])
def test_post_stream_equals_the_whole_clip(rough, smooth, footlock):
    whole = postprocess(rough, smooth, footlock)
    assert np.abs(whole.positions - rough.positions).max() > 0.01          # it did something
    for sizes in ([1], [12], [30], [7, 61, 3, 200], [10_000]):
        got = _streamed(rough, sizes, smooth, footlock)
        assert np.allclose(got.positions, whole.positions, atol=1e-9, rtol=0), sizes
        assert np.allclose(got.rotations, whole.rotations, atol=1e-9, rtol=0), sizes


def test_post_stream_of_a_clip_too_short_to_smooth(rough):
    short = rough.slice(0, 2)
    got = _streamed(short, [1])
    assert np.array_equal(got.positions, postprocess(short, True, True).positions)


def test_sliding_meter_equals_foot_sliding(rough):
    meter = SlidingMeter(60.0)
    for i in range(0, rough.n_frames, 17):
        meter.push(rough.positions[i:i + 17, list(DOG.paws)])
    assert meter.value == pytest.approx(foot_sliding(rough), rel=1e-12)


def test_dog_bvh_written_as_it_comes(rough, tmp_path):
    """Each block on disk at once, a BVH that opens after every block; the rows are
    save_dog_bvh's (only the 'Frames:' line is padded)."""
    whole = tmp_path / "whole.bvh"
    save_dog_bvh(whole, rough)
    path = tmp_path / "streamed.bvh"
    with DogBvhWriter(path) as w:
        for i in range(0, rough.n_frames, 100):
            w.write(rough.slice(i, i + 100))
            assert load_dog_bvh(path).n_frames == min(i + 100, rough.n_frames)
    a, b = whole.read_text().splitlines(), path.read_text().splitlines()
    assert len(a) == len(b)
    diff = [(x, y) for x, y in zip(a, b) if x != y]
    assert diff == [(f"Frames: {rough.n_frames}", f"Frames: {rough.n_frames}".ljust(24))]


def test_streaming_retarget_equals_the_kept_one_and_lets_go():
    """t2f-retarget streams (keep=False): the same dog, metrics and modes as the whole-clip
    path, while the rollout holds only its last pieces and the human history is trimmed."""
    from t2f.generator import Generator
    from t2f.human import load_human
    from t2f.transfer.retarget import retarget
    gen = Generator.from_dir(None, steps=4)
    human = load_human(FIXTURES / "human" / "cmu_131_03_hop_excerpt.bvh")     # hops: flights
    kept = retarget(gen, human, seed=0)
    parts = []
    streamed = retarget(gen, human, seed=0, keep=False, on_post=parts.append)
    assert streamed.dog is None and len(parts) > 1
    pos = np.concatenate([p.positions for p in parts])
    assert pos.shape == kept.dog.positions.shape
    assert np.allclose(pos, kept.dog.positions, atol=1e-9, rtol=0)
    for k, v in kept.metrics.items():
        if k not in ("wall_s", "realtime_factor", "window_ms_p50"):
            assert streamed.metrics[k] == (pytest.approx(v, rel=1e-9, abs=1e-12) if isinstance(v, float) else v), k
    st = streamed.stream
    assert len(st.ro.pos) <= 3                       # the rollout's pieces: the context, no history
    with pytest.raises(RuntimeError):
        st.motion()
