"""Frame sources: video files (real FFmpeg decoding), the OAK camera's device search, intrinsics."""
from __future__ import annotations

import json
import os
import time
from pathlib import Path

import cv2
import numpy as np
import pytest

from capture.sources import SessionSource, SourceError, SourceNotOpenError, VideoFileSource, open_source
from capture.types import Intrinsics, IntrinsicsError

FIXTURES = Path(__file__).parent / "fixtures"
SHARED = Path(__file__).parents[1].parent / "shared"
VIDEOS = SHARED / "data" / "video"


def needs_video(name: str) -> Path:
    p = VIDEOS / name
    if not p.is_file():
        pytest.skip(f"shared video {p} not available")
    return p


@pytest.fixture()
def small_video(tmp_path: Path) -> Path:
    """A 12-frame 10 fps MP4 written by OpenCV from the committed tennis crop (moving right)."""
    img = cv2.imread(str(FIXTURES / "capture" / "tennis_standing.jpg"))
    h, w = img.shape[:2]
    h, w = h - h % 2, w - w % 2
    path = tmp_path / "clip.mp4"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), 10.0, (w, h))
    assert writer.isOpened()
    for i in range(12):
        writer.write(np.roll(img[:h, :w], 3 * i, axis=1))
    writer.release()
    return path


def test_video_source_reads_frames_fps_and_timestamps(small_video: Path) -> None:
    with VideoFileSource(small_video) as src:
        assert src.fps == pytest.approx(10.0)
        assert src.intrinsics is None
        frames = list(src)
    assert len(frames) == 12
    assert [f.index for f in frames] == list(range(12))
    t = np.array([f.t_s for f in frames])
    np.testing.assert_allclose(np.diff(t), 0.1, atol=1e-3)
    assert t[0] == pytest.approx(0.0)
    assert frames[0].image.dtype == np.uint8 and frames[0].image.ndim == 3
    assert frames[0].image_size == (frames[0].image.shape[1], frames[0].image.shape[0])
    assert not src.is_open


def test_video_source_cuts_a_stretch_and_attaches_intrinsics(small_video: Path) -> None:
    k = Intrinsics.from_fov(100, 100, 60.0)          # scaled to the video's size on open
    with VideoFileSource(small_video, start_s=0.3, end_s=0.75, intrinsics=k) as src:
        frames = list(src)
        w, h = src.size
    assert [f.index for f in frames] == [3, 4, 5, 6, 7]
    assert frames[0].intrinsics is not None and (frames[0].intrinsics.width, frames[0].intrinsics.height) == (w, h)
    with pytest.raises(SourceError, match="after start_s"):
        VideoFileSource(small_video, start_s=2.0, end_s=1.0)


def test_video_source_errors(tmp_path: Path) -> None:
    with pytest.raises(SourceError, match="not found"):
        VideoFileSource(tmp_path / "missing.mp4").open()
    with pytest.raises(SourceError, match="not a file"):
        VideoFileSource(tmp_path).open()
    garbage = tmp_path / "garbage.mp4"
    garbage.write_bytes(os.urandom(4096))
    with pytest.raises(SourceError, match="corrupt"):
        VideoFileSource(garbage).open()
    empty = tmp_path / "empty.mp4"
    empty.write_bytes(b"")
    with pytest.raises(SourceError, match="corrupt"):
        VideoFileSource(empty).open()


def test_truncated_video_is_a_clear_error(tmp_path: Path, small_video: Path) -> None:
    cut = tmp_path / "cut.mp4"
    cut.write_bytes(small_video.read_bytes()[:2000])   # the index (moov atom) is gone
    with pytest.raises(SourceError, match="corrupt"):
        VideoFileSource(cut).open()


def test_unreadable_video_is_a_clear_error(tmp_path: Path, small_video: Path) -> None:
    if os.geteuid() == 0:
        pytest.skip("root reads files regardless of permissions")
    small_video.chmod(0)
    with pytest.raises(SourceError, match="not readable"):
        VideoFileSource(small_video).open()


def test_read_before_open_raises(small_video: Path) -> None:
    src = VideoFileSource(small_video)
    with pytest.raises(SourceNotOpenError):
        src.read()
    with pytest.raises(SourceNotOpenError):
        _ = src.fps
    src.open()
    assert src.read() is not None
    src.close()
    with pytest.raises(SourceNotOpenError):
        src.read()


def test_shared_video_timestamps() -> None:
    path = needs_video("fall_sit.mp4")
    with VideoFileSource(path, end_s=2.0) as src:
        assert src.fps == pytest.approx(5.0)
        assert src.size == (320, 240)
        frames = list(src)
    assert len(frames) == 10
    np.testing.assert_allclose([f.t_s for f in frames], np.arange(10) / 5.0, atol=1e-6)


def test_open_source_picks_the_backend(tmp_path: Path, small_video: Path) -> None:
    assert isinstance(open_source(str(small_video)), VideoFileSource)
    assert isinstance(open_source(str(tmp_path / "run.jsonl")), SessionSource)
    with pytest.raises(SourceError, match="not found"):
        open_source(str(tmp_path / "run.jsonl")).open()


def test_oak_without_device_fails_fast_and_clearly() -> None:
    pytest.importorskip("depthai")
    from capture.sources.oak import OakSource, find_devices

    if find_devices():
        pytest.skip("an OAK device is attached; this test covers the unplugged case")
    t = time.monotonic()
    with pytest.raises(SourceError, match="no OAK device found"):
        open_source("oak").open()
    assert time.monotonic() - t < 5.0      # the SDK's own connect would wait ~11 s
    with pytest.raises(SourceError, match="no OAK device found with id 1844301"):
        OakSource(device_id="1844301").open()


def test_oak_real_device_streams_rgb_and_aligned_depth() -> None:
    pytest.importorskip("depthai")
    from capture.sources.oak import OakSource, find_devices

    if not find_devices():
        pytest.skip("no OAK device attached")
    with OakSource(size=(640, 480)) as src:
        k = src.intrinsics
        frame = src.read()
    assert k is not None and k.origin == "calibration"
    assert frame.image.shape == (480, 640, 3)
    assert frame.depth_m is not None and frame.depth_m.shape == (480, 640)


def test_intrinsics_from_fov_file_and_errors(tmp_path: Path) -> None:
    k = Intrinsics.from_fov(640, 480, 60.0)
    assert k.fx == pytest.approx(320.0 / np.tan(np.radians(30.0)))
    assert (k.cx, k.cy) == (320.0, 240.0)
    portrait = Intrinsics.from_fov(1080, 1920, 60.0)     # the long side spans the field of view
    assert portrait.fx == pytest.approx(960.0 / np.tan(np.radians(30.0)))
    half = k.scaled(320, 240)
    assert half.fx == pytest.approx(k.fx / 2) and half.cx == pytest.approx(160.0)
    f = tmp_path / "k.json"
    f.write_text(json.dumps({"K": [[500, 0, 320], [0, 501, 240], [0, 0, 1]], "width": 640, "height": 480}))
    loaded = Intrinsics.load(f)
    assert (loaded.fx, loaded.fy, loaded.origin) == (500.0, 501.0, "file")
    with pytest.raises(IntrinsicsError, match="not found"):
        Intrinsics.load(tmp_path / "none.json")
    f.write_text("{nope")
    with pytest.raises(IntrinsicsError, match="cannot read"):
        Intrinsics.load(f)
    f.write_text(json.dumps({"fx": 1.0}))
    with pytest.raises(IntrinsicsError, match="need fx"):
        Intrinsics.load(f)


# ---- cameras people have: webcam, network stream (a real MJPEG server on 127.0.0.1) -------------

TENNIS_2S = FIXTURES / "capture" / "tennis_2s.mp4"


@pytest.fixture(scope="module")
def tennis_jpegs():
    from mjpeg_server import jpeg_frames
    return jpeg_frames(TENNIS_2S)


def test_stream_source_reads_every_frame_of_an_mjpeg_server(tennis_jpegs) -> None:
    from mjpeg_server import MjpegServer

    from capture.sources import StreamSource
    frames, fps = tennis_jpegs
    assert len(frames) == 60 and fps == pytest.approx(29.83, abs=0.01)
    with MjpegServer(frames, fps) as server:
        src = open_source(server.url)
        assert isinstance(src, StreamSource)
        with src:
            got = list(src)
            assert src.size == (406, 360)
            counts = src.counts()
    assert server.sent == 60 and len(got) == 60                 # read as they come: nothing dropped
    assert counts == {"camera_frames": 60, "camera_frames_used": 60, "camera_frames_dropped": 0}
    t = np.array([f.t_s for f in got])
    assert t[0] == 0.0 and np.all(np.diff(t) > 0)
    assert t[-1] == pytest.approx(59 / fps, abs=0.25)           # grab times follow the server's pace
    assert got[0].image.shape == (360, 406, 3) and [f.index for f in got] == list(range(60))


def test_stream_source_keeps_the_newest_frames_when_the_reader_is_slow(tennis_jpegs) -> None:
    from mjpeg_server import MjpegServer
    frames, fps = tennis_jpegs
    with MjpegServer(frames[:30], fps) as server, open_source(server.url) as src:
        time.sleep(1.3)                     # a busy pose estimator: the stream goes on meanwhile
        got = list(src)
        counts = src.counts()
    assert counts["camera_frames"] == 30 and counts["camera_frames_dropped"] > 0
    assert len(got) == 30 - counts["camera_frames_dropped"]
    assert got[0].index > 0                 # the stale ones went, their numbers show the gap


def test_stream_that_hangs_is_a_stall_error(tennis_jpegs) -> None:
    from mjpeg_server import MjpegServer

    from capture.sources import SourceStalledError, StreamSource
    frames, fps = tennis_jpegs
    with MjpegServer(frames, fps, stall_after=10, stall_s=5.0) as server:
        src = StreamSource(server.url, stall_s=1.0).open()
        got = []
        t = time.monotonic()
        with pytest.raises(SourceStalledError, match=r"sent no frame for 1\.0 s after 10 frames"):
            while (f := src.read()) is not None:
                got.append(f)
        assert time.monotonic() - t < 4.0
        src.close()
    assert len(got) == 10


def test_unreachable_stream_and_absent_webcam_are_one_line_errors() -> None:
    import socket

    from capture.sources import WebcamSource
    with socket.socket() as s:                      # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    t = time.monotonic()
    with pytest.raises(SourceError, match=r"cannot open stream http://127\.0\.0\.1:\d+/video: unreachable"):
        open_source(f"http://127.0.0.1:{port}/video").open()
    with pytest.raises(SourceError, match=r"user:\*\*\*@"):          # no password in messages
        open_source(f"rtsp://user:secret@127.0.0.1:{port}/cam").open()
    assert time.monotonic() - t < 8.0
    free = next(i for i in range(60, 100) if not Path(f"/dev/video{i}").exists())
    for spec in (str(free), f"/dev/video{free}"):
        src = open_source(spec)
        assert isinstance(src, WebcamSource)
        t = time.monotonic()
        with pytest.raises(SourceError, match=rf"no camera at index {free}: /dev/video{free} does not exist "
                                              r"\(cameras here: "):
            src.open()
        assert time.monotonic() - t < 1.0


def test_camera_options_are_validated() -> None:
    from capture.sources import WebcamSource
    from capture.sources.camera import parse_size, redact
    assert parse_size("640x480") == (640, 480) and parse_size(" 1280X720 ") == (1280, 720)
    for bad in ("640", "0x480", "axb", "640x480x3"):
        with pytest.raises(ValueError, match="WIDTHxHEIGHT"):
            parse_size(bad)
    with pytest.raises(ValueError, match="camera fps"):
        WebcamSource(0, fps=0)
    with pytest.raises(SourceError, match="index"):
        WebcamSource("/dev/videoX")
    assert redact("rtsp://admin:pw@10.0.0.2:554/s") == "rtsp://admin:***@10.0.0.2:554/s"
    assert redact("http://10.0.0.2/video") == "http://10.0.0.2/video"


def test_webcam_streams_frames_when_one_is_attached() -> None:
    from capture.sources import WebcamSource
    from capture.sources.camera import list_webcams
    if not list_webcams():
        pytest.skip("no webcam attached")
    try:
        with WebcamSource(0, size=(640, 480)) as src:
            frame = src.read()
    except SourceError as e:
        pytest.skip(f"/dev/video0 is not a usable camera: {e}")
    assert frame.image.ndim == 3 and src.fps > 0


def test_truncated_mp4_warns_with_its_frame_counts(tmp_path: Path, capsys) -> None:
    """Index up front (faststart), frames cut off: it opens, decodes fewer frames than its
    header says, and says so in one line."""
    av = pytest.importorskip("av")
    path = tmp_path / "full.mp4"
    with av.open(str(path), "w", options={"movflags": "faststart"}) as c:
        s = c.add_stream("libx264", rate=30)
        s.width, s.height, s.pix_fmt = 64, 48, "yuv420p"
        s.options = {"g": "5"}
        for i in range(30):
            img = np.random.default_rng(i).integers(0, 255, (48, 64, 3), dtype=np.uint8)
            for p in s.encode(av.VideoFrame.from_ndarray(img, format="bgr24")):
                c.mux(p)
        for p in s.encode():
            c.mux(p)
    data = path.read_bytes()
    cut = tmp_path / "cut.mp4"
    cut.write_bytes(data[:len(data) // 2])
    with VideoFileSource(path) as src:
        assert len(list(src)) == 30 and not src.truncated
    assert "warning" not in capsys.readouterr().err
    with VideoFileSource(cut) as src:
        n = len(list(src))
        assert src.truncated and src.frame_count == 30
    err = capsys.readouterr().err.strip().splitlines()
    assert 0 < n < 30 and len(err) == 1
    assert err[0] == (f"warning: {cut}: decoded {n} of the 30 frames its header announces "
                      f"(truncated or damaged file?); using those {n}")
