"""Paced like a camera (a camera, or a file with --realtime): the figures a live run reports, and
sinks that give way to the dog instead of holding it up."""
import numpy as np
import pytest

from conftest import FIXTURES
from sim.live.contract import LiveMeta, LiveResult, PreviewFrame
from sim.live.pipeline import Stats

DOG_BVH = FIXTURES / "dog" / "D1_009_KAN01_001_excerpt.bvh"


def _paced_run(latency_s: float, fall_behind: float = 1.0, jitter_s: float = 0.0) -> Stats:
    """10 s of 30 fps input read on time; the dog comes in 0.2-s chunks ``latency_s`` (+- up to
    ``jitter_s``) after the frame of its last instant, plus ``fall_behind - 1`` wall seconds for
    every source second."""
    rng = np.random.default_rng(0)
    st = Stats()
    st.t_first_wall, st.t_first_s = 100.0, 2.5            # a source clock that does not start at 0
    st.frames, st.t_last_s = 300, 2.5 + 299 / 30
    for k in range(1, 51):
        t_end = 2.5 + 0.2 * k - 1 / 60
        wall = 100.0 + (t_end - 2.5) * fall_behind + latency_s + jitter_s * rng.uniform(-1, 1)
        st.output(wall, t_end)
    st.t_last_wall = wall                                  # the run ends with the last chunk
    return st


def test_realtime_factor_is_the_dog_s_output_rate():
    """A run that keeps up reads 1 whatever its latency (media / wall read 0.97 for 0.3 s of it
    on 10 s, and could never read 1), also when each chunk's latency varies; one whose dog
    falls behind (its latency grows) reads below 1."""
    st = _paced_run(0.3)
    assert st.media_s / (st.t_last_wall - st.t_first_wall) < 0.98
    assert st.realtime_factor == pytest.approx(1.0, abs=1e-9)
    assert st.summary()["realtime_factor"] == pytest.approx(1.0, abs=1e-9)
    assert _paced_run(0.3, jitter_s=0.2).realtime_factor == pytest.approx(1.0, abs=0.02)
    assert _paced_run(0.3, fall_behind=1.25).realtime_factor == pytest.approx(0.8, abs=1e-9)
    assert _paced_run(0.3, fall_behind=1.25, jitter_s=0.2).realtime_factor == pytest.approx(0.8, abs=0.02)
    few = Stats()                       # two chunks: no line to fit
    few.t_first_wall, few.t_first_s, few.frames, few.t_last_s = 10.0, 0.0, 31, 1.0
    few.output(11.0, 0.5)
    few.output(12.0, 1.0)
    few.t_last_wall = 12.0
    assert few.realtime_factor == pytest.approx(few.media_s / 2.0)


def _frames(n: int):
    from t2f.dogmotion import load_dog_bvh
    motion = load_dog_bvh(DOG_BVH)
    image = np.random.default_rng(0).integers(0, 255, (360, 406, 3), dtype=np.uint8)
    return [PreviewFrame(k / 30, image, motion.positions[k % motion.n_frames], "walk") for k in range(n)], motion


@pytest.mark.parametrize("paced", [False, True])
def test_paced_preview_holds_the_dog_image_not_the_pipeline(tmp_path, paced):
    """90 frames handed over at once, far faster than the dog renders: as fast as it goes, all
    are written with a dog every 3rd frame (back-pressure); paced, the sink takes them without
    waiting, holds the dog image while it is behind and writes the camera frames it has room
    for (every frame is written or counted as dropped)."""
    import cv2

    from sim.live.sinks import VideoSink
    from sim.render import RenderUnavailableError
    assert LiveMeta("0", 30.0, is_camera=True).paced          # a camera is always paced
    frames, motion = _frames(90)
    sink = VideoSink(tmp_path / "p.mp4")
    try:
        sink.open(LiveMeta("clip.mp4", 30.0, is_camera=False, paced=paced))
    except RenderUnavailableError as e:
        pytest.skip(f"no offscreen OpenGL here: {e}")
    for f in frames:
        sink.preview(f)
    if paced:
        assert sink.q.qsize() > VideoSink.BEHIND         # handed over without waiting for the renderer
    rep = sink.close(LiveResult(motion.n_frames, (), {}))
    n = int(cv2.VideoCapture(str(tmp_path / "p.mp4")).get(cv2.CAP_PROP_FRAME_COUNT))
    assert n == rep["preview_frames"]
    assert rep["preview_frames"] + rep["preview_frames_dropped"] == 90
    if paced:
        assert rep["preview_dog_held"] > 0 and rep["preview_dog_renders"] < 30
        # held at most MAX_HOLD_S of source time: 3 s of frames get at least 6 renders
        assert rep["preview_dog_renders"] >= int(3.0 / VideoSink.MAX_HOLD_S) * rep["preview_frames"] / 90
    else:
        assert rep["preview_frames_dropped"] == 0 and rep["preview_dog_held"] == 0
        assert rep["preview_dog_renders"] == 30


def test_paced_rerun_drops_images_rather_than_wait(tmp_path):
    from sim.live.rerun_sink import RerunSink
    frames, motion = _frames(60)
    sink = RerunSink(tmp_path / "s.rrd")
    sink.open(LiveMeta("clip.mp4", 30.0, is_camera=False, paced=True))
    for f in frames:
        sink.preview(f)
    rep = sink.close(LiveResult(motion.n_frames, (), {}))
    assert rep["rerun_camera_frames_dropped"] > 0
    assert rep["rerun_camera_frames"] + rep["rerun_camera_frames_dropped"] == 60
