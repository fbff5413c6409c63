"""A small MJPEG-over-HTTP server for tests and measurements: the frames of a video file,
sent as ``multipart/x-mixed-replace`` at the file's own frame rate, like a phone camera app or
an IP camera (``GET /video``).

Why not a fake source: the point is to run the kit's real network source (OpenCV's FFmpeg
backend) against a real socket.  It counts what it sent, so a test can compare that with what
the pipeline used, and ``stall_after`` stops sending mid-stream with the connection kept open
(a camera that hangs).

    python tests/mjpeg_server.py ../shared/data/video/gvhmr_tennis.mp4 --port 8090
"""
from __future__ import annotations

import argparse
import http.server
import threading
import time
from pathlib import Path

import cv2

BOUNDARY = "t2fframe"


def jpeg_frames(video: str | Path, quality: int = 85, max_frames: int | None = None) -> tuple[list[bytes], float]:
    """Every frame of ``video`` as JPEG bytes, and its frame rate."""
    cap = cv2.VideoCapture(str(video))
    fps = cap.get(cv2.CAP_PROP_FPS) or 30.0
    out = []
    while max_frames is None or len(out) < max_frames:
        ok, img = cap.read()
        if not ok:
            break
        out.append(cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, quality])[1].tobytes())
    cap.release()
    if not out:
        raise ValueError(f"{video}: no decodable frames")
    return out, float(fps)


class MjpegServer:
    """Serve ``frames`` (JPEG bytes) at ``fps`` on 127.0.0.1:``port`` (0: a free port) in a
    thread.  ``sent``: frames written to the longest-served client.  ``stall_after``: after that
    many frames send nothing more but hold the connection ``stall_s`` seconds."""

    def __init__(self, frames: list[bytes], fps: float, port: int = 0, stall_after: int | None = None,
                 stall_s: float = 30.0):
        self.frames, self.fps, self.stall_after, self.stall_s = frames, fps, stall_after, stall_s
        self.sent = 0
        self.clients = 0
        server = self

        class Handler(http.server.BaseHTTPRequestHandler):
            def log_message(self, *args) -> None:     # quiet
                pass

            def do_GET(self) -> None:
                if self.path != "/video":
                    self.send_error(404, "only /video here")
                    return
                server.clients += 1
                self.send_response(200)
                self.send_header("Content-Type", f"multipart/x-mixed-replace; boundary={BOUNDARY}")
                self.send_header("Cache-Control", "no-cache")
                self.end_headers()
                n, t0 = 0, time.perf_counter()
                try:
                    for k, jpg in enumerate(server.frames):
                        if server.stall_after is not None and k >= server.stall_after:
                            time.sleep(server.stall_s)
                            return
                        delay = t0 + k / server.fps - time.perf_counter()
                        if delay > 0:
                            time.sleep(delay)
                        self.wfile.write(f"--{BOUNDARY}\r\nContent-Type: image/jpeg\r\n"
                                         f"Content-Length: {len(jpg)}\r\n\r\n".encode() + jpg + b"\r\n")
                        self.wfile.flush()
                        n += 1
                        server.sent = max(server.sent, n)
                except (BrokenPipeError, ConnectionResetError):
                    pass

        self.httpd = http.server.ThreadingHTTPServer(("127.0.0.1", port), Handler)
        self.httpd.daemon_threads = True
        self.port = self.httpd.server_address[1]
        self.url = f"http://127.0.0.1:{self.port}/video"
        self._thread = threading.Thread(target=self.httpd.serve_forever, name="mjpeg", daemon=True)

    def __enter__(self) -> MjpegServer:
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self.httpd.shutdown()
        self.httpd.server_close()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("video")
    ap.add_argument("--port", type=int, default=8090)
    ap.add_argument("--quality", type=int, default=85)
    a = ap.parse_args()
    frames, fps = jpeg_frames(a.video, a.quality)
    with MjpegServer(frames, fps, a.port) as s:
        print(f"serving {len(frames)} frames at {fps:.2f} fps on {s.url}", flush=True)
        last = -1
        try:
            while True:
                time.sleep(1.0)
                if s.sent != last:
                    print(f"sent {s.sent} frames", flush=True)
                    last = s.sent
        except KeyboardInterrupt:
            pass


if __name__ == "__main__":
    main()
