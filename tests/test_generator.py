"""Diffusion schedule, U-Net, tiny seeded training on the fixture, generation, rollout, BVH out."""
import numpy as np
import pytest
import torch

from conftest import FIXTURES
from t2f.bvh import read_bvh
from t2f.data.mann import load_dataset
from t2f.diffusion import DiffusionSchedule, impose
from t2f.dogmotion import load_dog_bvh, save_dog_bvh
from t2f.features import WINDOW
from t2f.generator import Generator, WindowRequest
from t2f.rollout import default_pose, run
from t2f.skeleton import DOG
from t2f.train import TrainConfig, train
from t2f.unet import TemporalUNet, UNetConfig, n_params


def test_schedule_and_ddim():
    s = DiffusionSchedule(1000)
    assert len(s.alpha_bar) == 1000 and s.alpha_bar[0] > 0.99 and s.alpha_bar[-1] < 1e-3
    ts = s.ddim_timesteps(25)
    assert ts[0] == 999 and len(ts) == 25 and all(a > b for a, b in zip(ts, ts[1:]))
    # a perfect denoiser returns its target exactly, and sampling is seeded
    target = torch.randn(2, 8, 3, generator=torch.Generator().manual_seed(5))
    out1 = s.sample(lambda x, t: target, (2, 8, 3), 10, torch.Generator().manual_seed(1))
    out2 = s.sample(lambda x, t: target, (2, 8, 3), 10, torch.Generator().manual_seed(1))
    assert torch.allclose(out1, target, atol=1e-5) and torch.equal(out1, out2)


def test_inpainting_follows_the_equation():
    s = DiffusionSchedule(1000)
    z = torch.full((1, 4, 2), 3.0)
    m = torch.zeros_like(z)
    m[..., 0] = 1
    seen = []

    def denoise(x, t):
        seen.append((int(t[0]), x.clone()))
        return torch.zeros_like(x)

    s.sample(denoise, (1, 4, 2), 10, torch.Generator().manual_seed(0), inpaint=lambda x0, done: (z, m), tau=0.8)
    for i, (t, x) in enumerate(seen):
        ab = float(s.alpha_bar[t])
        if i < 8:   # first 80 % of the steps: x_t|z = sqrt(ab) z + sqrt(1-ab) eps
            dev = (x[..., 0] - ab ** 0.5 * 3.0) / (1 - ab) ** 0.5
            assert dev.abs().max() < 5
        else:       # released: the model's x0 (zeros here) drives the masked entries
            assert x[..., 0].abs().max() < 3.0 * ab ** 0.5
    x = impose(torch.zeros(1, 4, 2), z, m, 1.0, torch.zeros(1, 4, 2))
    assert torch.equal(x[..., 0], z[..., 0]) and torch.equal(x[..., 1], torch.zeros(1, 4))


def test_unet_shapes():
    cfg = UNetConfig(x_ch=27, cond_ch=31, width=16)
    m = TemporalUNet(cfg)
    y = m(torch.randn(3, 32, 27), torch.tensor([0, 10, 999]), torch.randn(3, 32, 31), torch.ones(3, 32, 31))
    assert y.shape == (3, 32, 27) and n_params(m) > 1000
    with pytest.raises(ValueError, match="multiple of 8"):
        UNetConfig(x_ch=1, cond_ch=1, width=12)


def test_resume_continues(tiny_ckpts, fixture_cache):
    ds = load_dataset(FIXTURES / "dog", progress=False)
    cfg = TrainConfig(stage="trajectory", steps=8, batch=4, width=16, val_every=4, ckpt_every=4,
                      val_windows=8, normalizer_windows=64, out=str(tiny_ckpts), seed=0)
    res = train(cfg, ds, resume=True, progress=False)
    assert res["step"] == 8
    ck = torch.load(tiny_ckpts / "trajectory.pt", weights_only=False)
    assert set(ck) >= {"model", "ema", "optimizer", "config", "normalizer", "step"} and ck["step"] == 8


def test_generate_window_deterministic(tiny_ckpts, tmp_path):
    gen = Generator(tiny_ckpts / "trajectory.pt", tiny_ckpts / "fullbody.pt", steps=5)
    pose = default_pose("stand")
    req = WindowRequest(pose.positions, pose.rotations, pose.contacts,
                        target_xy=pose.positions[-1, 0, :2] + [0.5, 0.0], target_heading=0.2,
                        head_rot=np.repeat(pose.rotations[-1:, DOG.head], WINDOW, 0))
    a, b = gen.window(req, seed=3), gen.window(req, seed=3)
    c = gen.window(req, seed=4)
    assert a.positions.shape == (WINDOW, DOG.n_joints, 3) and np.isfinite(a.positions).all()
    assert np.array_equal(a.positions, b.positions) and not np.array_equal(a.positions, c.positions)
    # a warm-up window (t2f-live's, before its source starts) changes nothing that follows
    gen.retries = 2
    assert gen.warm_up(pose) > 0 and gen.retries == 2
    assert np.array_equal(gen.window(req, seed=3).positions, a.positions)
    # positions come from FK with the MANN bone lengths
    bl = np.linalg.norm(a.positions[:, 1:] - a.positions[:, DOG.parents[1:]], axis=-1)
    assert np.allclose(bl, DOG.bone_lengths()[1:], atol=1e-4)


def test_rollout_and_bvh(tiny_ckpts, tmp_path):
    gen = Generator(tiny_ckpts / "trajectory.pt", tiny_ckpts / "fullbody.pt", steps=3)

    class Three:
        def request(self, k, start, ctx):
            return None if k >= 3 else WindowRequest(ctx.positions, ctx.rotations, ctx.contacts)
    m = run(gen, Three(), default_pose("stand"))
    assert m.n_frames == 2 + 3 * 30 and np.isfinite(m.positions).all()
    save_dog_bvh(tmp_path / "dog.bvh", m)
    back = load_dog_bvh(tmp_path / "dog.bvh")
    assert np.abs(back.positions - m.positions).max() < 1e-4
    assert read_bvh(tmp_path / "dog.bvh").names[:3] == ["Hips", "Spine", "Spine1"]


def test_prepared_conditions_match_the_plain_forward():
    torch.manual_seed(0)
    m = TemporalUNet(UNetConfig(x_ch=27, cond_ch=31, width=16)).eval()
    x, c = torch.randn(1, 32, 27), torch.randn(1, 32, 31)
    mk = (torch.rand(1, 32, 31) > 0.5).float()
    t = torch.tensor([321])
    with torch.inference_mode():
        assert torch.allclose(m(x, t, c, mk), m(x, t, prepared=m.prepare(c, mk)), atol=1e-5)


def test_inpainting_targets_compose_in_order_and_static_ones_once(tiny_ckpts):
    """The stage-1 inpainter: a later target overrides an earlier one where both mask a value,
    a target is released once ``done`` reaches its tau, and a window of targets that never read
    the estimate (``static``) gives the same values whether composed fresh or remembered; one
    that reads it (JumpPropagation) follows the estimate."""
    from t2f.features import STAGE1_CH, STAGE1_PAW_Z, STAGE1_ROOT_Z
    from t2f.transfer import targets
    gen = Generator(tiny_ckpts / "trajectory.pt", tiny_ckpts / "fullbody.pt", steps=5)
    norm = gen.trajectory_stage.norm
    on = np.ones(WINDOW, bool)
    late = np.zeros(WINDOW, bool)
    late[20:] = True
    low, high = targets.RootHeight(np.full(WINDOW, 0.2), on, tau=0.5), targets.RootHeight(np.full(WINDOW, 0.4), late)
    paws = targets.PawHeight(np.full((WINDOW, 2), 0.3), np.ones((WINDOW, 2), bool), tau=1.0)
    assert low.static and paws.static and not targets.JumpPropagation.static
    fn = gen._inpainter("trajectory", [low, high, paws], norm, STAGE1_CH)
    for done in (0.0, 0.2, 0.6, 0.9, 0.2):
        z, m = fn(None, done)
        zd = norm.denorm(z)[0]
        root = zd[:, STAGE1_ROOT_Z].numpy()
        want = np.where(late, 0.4, 0.2) if done < 0.5 else np.where(late, 0.4, 0.0)
        if done >= gen.tau:
            want = np.zeros(WINDOW)
        live = (want != 0)
        assert np.allclose(root[live], want[live], atol=1e-5) and np.array_equal(m[0, :, STAGE1_ROOT_Z].numpy() > 0, live)
        assert np.allclose(zd[:, list(STAGE1_PAW_Z)].numpy(), 0.3, atol=1e-5)      # tau 1: every step
    jump = targets.JumpPropagation(np.full(WINDOW, 0.6), on, tau=1.0)
    fj = gen._inpainter("trajectory", [jump], norm, STAGE1_CH)
    x = torch.zeros(1, WINDOW, STAGE1_CH)
    a, b = fj(x, 0.1)[0], fj(x + 0.5, 0.1)[0]
    assert not torch.equal(a, b)
