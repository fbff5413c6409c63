"""The generator's runtimes (t2f.runtime): ONNX Runtime agrees with the torch reference, its graphs
are cached outside the package, and the output does not depend on the thread count."""
import hashlib
import os
import subprocess
import sys

import numpy as np
import pytest
import torch

from conftest import FIXTURES, ROOT
from t2f.features import WINDOW
from t2f.generator import CHECKPOINT_DIR, Generator, WindowRequest
from t2f.rollout import default_pose
from t2f.runtime import exp_mish, make_runner, onnx_available, resolve_runtime
from t2f.unet import TemporalUNet, UNetConfig

needs_onnx = pytest.mark.skipif(not onnx_available(), reason="onnxruntime / onnx not installed")
needs_ckpt = pytest.mark.skipif(not (CHECKPOINT_DIR / "fullbody.pt").is_file(), reason="no committed checkpoints")


def _request(pose=None) -> WindowRequest:
    pose = pose or default_pose("stand")
    return WindowRequest(pose.positions, pose.rotations, pose.contacts,
                         target_xy=pose.positions[-1, 0, :2] + np.array([0.6, 0.1]), target_heading=0.3,
                         head_rot=np.repeat(pose.rotations[-1:, 4], WINDOW, axis=0))


@pytest.fixture
def cache(fixture_cache):
    """Exported graphs in the suite's temporary cache (conftest), never the user's."""
    return fixture_cache


@needs_onnx
@needs_ckpt
def test_onnx_networks_agree_with_torch(cache):
    gen = Generator()
    g = torch.Generator().manual_seed(0)
    for net, cond_ch in ((gen.trajectory_net, gen.trajectory_stage.cond_ch), (gen.fullbody_net, gen.fullbody_stage.cond_ch)):
        ref, fast = make_runner("torch", net), make_runner("onnx", net)
        cond = torch.randn(1, WINDOW, cond_ch, generator=g)
        mask = (torch.rand(1, WINDOW, cond_ch, generator=g) > 0.5).float()
        with torch.inference_mode():
            d_ref, d_fast = ref.denoiser(ref.prepare(cond, mask)), fast.denoiser(fast.prepare(cond, mask))
            for t in (999, 500, 40, 0):
                x = torch.randn(1, WINDOW, net.cfg.x_ch, generator=g)
                tt = torch.full((1,), t, dtype=torch.long)
                assert float((d_ref(x, tt) - d_fast(x, tt)).abs().max()) < 1e-4
    # exported once, into the cache, not next to the checkpoints
    assert len(list((cache / "onnx").glob("unet_*.onnx"))) == 2
    assert not list(CHECKPOINT_DIR.glob("*.onnx"))


def test_the_exported_graph_s_pieces_are_the_network_s_own():
    """What the ONNX graph is built from: Mish without Softplus is Mish (no NaN at any input),
    and the timestep's (1 + scale, shift) per block, computed once, give the network's output
    bit for bit."""
    x = torch.cat([torch.linspace(-100, 100, 20001), torch.tensor([-1e30, 1e30, 0.0])])
    want, got = torch.nn.functional.mish(x), exp_mish(x)
    assert torch.isfinite(got[:-3]).all() and not torch.isnan(got).any()
    assert float((want - got).abs().max()) < 1e-5
    assert float(((want - got).abs() / want.abs().clamp(min=1e-3))[:-3].max()) < 1e-5
    net = TemporalUNet(UNetConfig(x_ch=5, cond_ch=3, width=16)).eval()
    xt, cond, mask = torch.randn(2, WINDOW, 5), torch.randn(2, WINDOW, 3), torch.ones(2, WINDOW, 3)
    t = torch.tensor([999, 17])
    with torch.no_grad():
        assert torch.equal(net(xt, t, cond, mask), net(xt, None, cond, mask, films=net.films(t)))
        prepared = net.prepare(cond, mask)
        assert torch.equal(net(xt, t, prepared=prepared), net(xt, None, prepared=prepared, films=net.films(t)))


@needs_onnx
@needs_ckpt
def test_onnx_window_agrees_with_torch_physics_on(cache):
    """A whole window, both stages with the physics guidance (which differentiates through the
    forward kinematics of the x0 estimate only, so ORT runs every network evaluation)."""
    req = _request()
    a = Generator(runtime="torch").window(req, seed=2)
    fast = Generator(runtime="onnx")
    assert fast.runtime == "onnx" and fast.runtime_note is None
    b = fast.window(req, seed=2)
    assert np.abs(a.positions - b.positions).max() < 1e-4         # metres
    assert np.abs(a.rotations - b.rotations).max() < 1e-4


@needs_onnx
def test_export_is_cached_by_weights(tiny_ckpts, cache):
    gen = Generator.from_dir(tiny_ckpts, steps=3, runtime="onnx")
    paths = sorted((cache / "onnx").glob("unet_*.onnx"))
    stamp = {p: p.stat().st_mtime_ns for p in paths}
    again = Generator.from_dir(tiny_ckpts, steps=3, runtime="onnx")       # reuses, does not export
    assert {p: p.stat().st_mtime_ns for p in sorted((cache / "onnx").glob("unet_*.onnx"))} == stamp
    req = _request()
    assert np.array_equal(gen.window(req, seed=1).positions, again.window(req, seed=1).positions)


def test_runtime_choices_are_validated():
    with pytest.raises(ValueError, match="one of auto, onnx, torch"):
        resolve_runtime("tensorrt")
    with pytest.raises(ValueError, match="on the CPU"):
        resolve_runtime("onnx", device="cuda")
    assert resolve_runtime("torch") == ("torch", None)
    assert resolve_runtime(None, device="cuda") == ("torch", None)
    r = subprocess.run([sys.executable, "-m", "t2f.cli.retarget", str(FIXTURES / "human" / "bandai_walk_excerpt.bvh"),
                        "-o", "x.bvh", "--runtime", "tensorrt"], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 2 and "Traceback" not in r.stderr and "choose from 'onnx', 'torch'" in r.stderr


@needs_ckpt
def test_window_is_the_same_for_any_thread_count():
    gen = Generator(runtime="torch")
    req = _request()
    out = []
    for n in (1, 2):
        torch.set_num_threads(n)
        out.append(gen.window(req, seed=5))
    assert torch.get_num_threads() == 2                 # the caller's count is given back
    assert np.array_equal(out[0].positions, out[1].positions)
    assert np.array_equal(out[0].rotations, out[1].rotations)


@needs_ckpt
def test_retarget_bvh_is_the_same_for_any_thread_count(tmp_path):
    """t2f-retarget --threads 1 and 2 write the same bytes (issue 13: they differed, torch's
    convolutions summing in another order on 2 threads)."""
    digests = []
    for n in (1, 2):
        out = tmp_path / f"t{n}.bvh"
        r = subprocess.run([sys.executable, "-m", "t2f.cli.retarget", str(FIXTURES / "human" / "cmu_131_03_excerpt.bvh"),
                            "-o", str(out), "--threads", str(n), "--steps", "6", "--runtime", "torch"],
                           capture_output=True, text=True, cwd=ROOT, timeout=600,
                           env={**os.environ, "OMP_NUM_THREADS": "1"})
        assert r.returncode == 0, r.stderr[-2000:]
        digests.append(hashlib.md5(out.read_bytes()).hexdigest())
    assert digests[0] == digests[1]
