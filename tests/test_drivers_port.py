"""The rig path end to end on real ports: `t2f-rig play` as a subprocess over loop:// for every
protocol with a 10 s clip, a full loop:// buffer as a port error (also in the safe stop), and a
port that vanishes mid-stream giving exit 3 and a one-line summary."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

import drivers.bus as busmod
from drivers.buses import make_bus
from drivers.fake import FakeServo
from drivers.play import SimClock
from drivers.rig import load_rig
from t2f.dogmotion import DogMotion, load_dog_bvh, save_dog_bvh

ROOT = Path(__file__).resolve().parents[1]
RIG_US = ROOT / "drivers" / "example_rig.toml"
RIG_TICK = ROOT / "drivers" / "example_rig_dynamixel.toml"
WALK = ROOT / "tests" / "fixtures" / "dog" / "D1_009_KAN01_001_excerpt.bvh"   # 300 frames
STAND = ROOT / "tests" / "fixtures" / "rig" / "mann_stand_120.bvh"            # 120 frames, 2 s
ENV = {**os.environ, "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MUJOCO_GL": "egl"}


def t2f_rig(*args, timeout=120) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "drivers.cli", *map(str, args)], cwd=ROOT,
                          capture_output=True, text=True, env=ENV, timeout=timeout)


@pytest.fixture(scope="module")
def clip10s(tmp_path_factory) -> Path:
    """A 10 s walking clip (the 5 s MANN excerpt twice)."""
    m = load_dog_bvh(WALK)
    long = DogMotion(np.concatenate([m.positions, m.positions]), np.concatenate([m.rotations, m.rotations]))
    p = tmp_path_factory.mktemp("clip") / "walk10s.bvh"
    save_dog_bvh(p, long)
    assert load_dog_bvh(p).n_frames == 600
    return p


@pytest.mark.parametrize("protocol,rig,size", [("maestro", RIG_US, 27), ("ssc32", RIG_US, 90),
                                               ("dynamixel", RIG_TICK, 74)])
def test_play_10s_clip_over_loop_for_every_protocol(tmp_path, clip10s, protocol, rig, size):
    # 600 updates: 16..44 KB through loop://'s 4 KB buffer (it raised queue.Full at 149 updates)
    out = tmp_path / "r.json"
    r = t2f_rig("play", clip10s, "--rig", rig, "--port", "loop://", "--protocol", protocol,
                "--fast", "--rate", "1000", "--json", out)
    assert r.returncode == 0, r.stderr
    assert "Traceback" not in r.stderr
    res = json.loads(out.read_text())
    assert res["updates"] == 600 and res["dropped"] == 0 and res["port_errors"] == 0
    assert res["bytes_per_update"] <= size and res["safe_stop_failed"] == 0
    assert res["bytes_total"] > 600 * (size - 2) > 4096


def test_play_in_real_time_over_loop_maestro(tmp_path):
    # the reported command, real time (2 s): no queue.Full, exit 0
    r = t2f_rig("play", STAND, "--rig", RIG_US, "--port", "loop://", "--protocol", "maestro")
    assert r.returncode == 0 and "Traceback" not in r.stderr, r.stderr
    assert "100 updates" in r.stderr and "0 dropped, 0 port errors" in r.stderr


def test_full_loop_buffer_is_a_port_error_also_in_the_safe_stop(monkeypatch):
    # nothing discards the echo: loop://'s 4096-byte queue fills (queue.Full) -> a port error,
    # counted, the frame dropped, reconnected after reconnect_s; the safe stop never raises
    monkeypatch.setattr(busmod, "INPUT_BACKLOG_BYTES", 10 ** 9)
    rig = load_rig(RIG_US)                                   # 50 Hz, reconnect_s 1.0
    clock = SimClock()
    bus = make_bus(rig, "loop://", clock=clock.now, timeout_s=0.001)
    with bus:
        for k in range(200):
            clock.t = k * 0.02
            bus.send_pose(np.zeros(12))
        st = bus.stats
        assert st.port_errors >= 1 and "Full" in st.last_error
        assert st.dropped > 0 and st.reconnects >= 1
        assert st.updates + st.dropped == 200
        # fill the reconnected port to the brim: the safe stop meets a full buffer too
        while True:
            try:
                bus._serial.queue.put_nowait(b"\0")
            except Exception:
                break
    assert st.safe_stop_failed >= 1 and bus.state == "safe" and not bus.connected


def test_echo_backlog_is_discarded_so_loop_keeps_flowing():
    clock = SimClock()
    bus = make_bus(load_rig(RIG_US), "loop://", clock=clock.now)
    with bus:
        for k in range(1000):                                # 27 KB
            clock.t = k * 0.02
            assert bus.send_pose(np.zeros(12))
        assert bus._serial.in_waiting <= busmod.INPUT_BACKLOG_BYTES + 27
    assert bus.stats.port_errors == 0 and bus.stats.updates == 1000


def test_vanished_port_exits_3_with_a_summary(tmp_path):
    rig = load_rig(RIG_US)
    out = tmp_path / "gone.json"
    fake = FakeServo("maestro", list(rig.ids)).start()
    timer = threading.Timer(0.6, fake.unplug)                # cable pulled ~0.3 s into the 2 s clip
    proc = subprocess.Popen([sys.executable, "-m", "drivers.cli", "play", str(STAND), "--rig",
                             str(RIG_US), "--port", fake.path, "--json", str(out)], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=ENV)
    # start the timer once the fake has seen the connect frames (the process has imported)
    t_end = time.monotonic() + 60
    while len(fake.received) < 48 and time.monotonic() < t_end:
        time.sleep(0.01)
    timer.start()
    try:
        _, err = proc.communicate(timeout=60)
    finally:
        timer.cancel()
        fake.stop()
    assert proc.returncode == 3, err
    assert "Traceback" not in err
    res = json.loads(out.read_text())
    assert res["dropped"] > 50 and res["port_errors"] >= 1
    last = err.strip().splitlines()[-1]
    assert last.startswith("t2f-rig: error: ") and f"{res['dropped']} of 100 frames dropped" in last
    assert "port errors" in last


def test_help_says_what_the_exit_codes_mean():
    r = t2f_rig("--help")
    assert r.returncode == 0 and "3 the port failed" in " ".join(r.stdout.split())
