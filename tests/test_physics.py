"""Physics-aware sampling (t2f.physics): penalties on real MANN poses, guidance on real windows."""
import numpy as np
import pytest
import torch

from t2f import physics as P
from t2f.dogmotion import load_dog_bvh
from t2f.features import CONTEXT, WINDOW, pack, to_window, window_frame
from t2f.generator import Generator, WindowRequest
from t2f.rollout import default_pose
from t2f.skeleton import DOG

FIX = "tests/fixtures"


@pytest.fixture(scope="module")
def gens():
    torch.set_num_threads(1)
    return Generator(physics=False), Generator()


def _mann_window(lift_m=0.0):
    """32 frames of the standing MANN fixture as normalised stage-2 features (window frame)."""
    d = load_dog_bvh(f"{FIX}/dog/D1_005_KAN01_001_excerpt.bvh")
    pos = torch.as_tensor(d.positions[:WINDOW], dtype=torch.float32)[None]
    rot = torch.as_tensor(d.rotations[:WINDOW], dtype=torch.float32)[None]
    origin, yaw = window_frame(pos[:, 0, 0], rot[:, 0, 0])
    wpos, wrot = to_window(pos, rot, origin, yaw)
    planted = (wpos[..., list(DOG.paws), 2] < 0.03).float()      # MANN-style height labels
    wpos = wpos + torch.tensor([0.0, 0.0, lift_m])
    return pack(wpos, wrot, planted)


def _leaning_window(norm):
    """The standing MANN fixture with every leg swung 45 deg to its left and the dog put back on
    the floor, the front-right paw unplanted: the centre of mass is off the support of the three
    planted paws (a dog that would topple)."""
    d = load_dog_bvh(f"{FIX}/dog/D1_005_KAN01_001_excerpt.bvh")
    pos = torch.as_tensor(d.positions[:WINDOW], dtype=torch.float32)[None]
    rot = torch.as_tensor(d.rotations[:WINDOW], dtype=torch.float32)[None]
    wpos, wrot = to_window(pos, rot, *window_frame(pos[:, 0, 0], rot[:, 0, 0]))
    on_legs = P._ANC[list(DOG.paws)].sum(0) == 1                   # bones on one leg's chain
    c, s = np.cos(np.radians(45)), np.sin(np.radians(45))
    roll = torch.tensor([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]], dtype=torch.float32)
    for p in {int(DOG.parents[e]) for e in torch.nonzero(on_legs)[:, 0]}:
        wrot[..., p, :, :] = roll @ wrot[..., p, :, :]
    planted = torch.tensor([1.0, 0.0, 1.0, 1.0]).expand(1, WINDOW, 4)
    paws = P.key_points(norm.norm(pack(wpos, wrot, planted)), norm)[0]
    return norm.norm(pack(wpos - torch.tensor([0.0, 0.0, float(paws[..., 2].max()) + 0.005]), wrot, planted))


def test_config_validated():
    with pytest.raises(ValueError):
        P.PhysicsConfig(step=0.0)
    with pytest.raises(ValueError):
        P.PhysicsConfig(float_weight=-1.0)
    with pytest.raises(ValueError):
        P.PhysicsConfig(start_frac=1.5)
    with pytest.raises(TypeError):
        Generator(physics="yes")


@pytest.mark.parametrize("lift", [0.0, 0.10])
def test_penalties_on_a_real_standing_dog(gens, lift):
    norm, cfg = gens[0].norm, P.PhysicsConfig()
    x = norm.norm(_mann_window(lift))
    paws, root, com = P.key_points(x, norm)
    # the compact FK agrees with the full one
    full, con = P.joint_positions(x, norm)
    assert torch.allclose(paws, full[..., list(DOG.paws), :], atol=1e-4)
    p = P.penalties(paws, root, com, con, torch.zeros(1, WINDOW, dtype=torch.bool), cfg)
    if lift == 0.0:        # a real dog standing on the floor asks for nothing impossible
        for k in ("floor", "float", "balance"):
            assert float(p[k]) < 1e-6, (k, float(p[k]))
        assert float(p["contact_height"]) < 1e-3
    else:                  # the same pose 10 cm up floats and its planted paws hover
        assert float(p["float"]) > 0.1 and float(p["contact_height"]) > 0.1
        assert float(P.float_fraction(paws, torch.zeros(1, WINDOW, dtype=torch.bool), cfg)) == 1.0
        # ... unless stage 1 put the root in a ballistic arc
        fly = torch.ones(1, WINDOW, dtype=torch.bool)
        assert float(P.penalties(paws, root, com, con, fly, cfg)["float"]) == 0.0


def test_guidance_lowers_the_penalty(gens):
    norm, cfg = gens[0].norm, P.PhysicsConfig()
    x = norm.norm(_mann_window(0.10))
    g = P.PhysicsGuide(cfg, norm, torch.zeros(1, WINDOW, dtype=torch.bool), 25)

    def loss(v):
        paws, root, com = P.key_points(v, norm)
        return float(P.total(P.penalties(paws, root, com, v[..., -4:] * 0.5 + 0.5, g.flight_ok, cfg), cfg))
    before = loss(x)
    y = g(x, 0.96)          # the last step: final_iters gradient steps
    assert g.calls == cfg.final_iters
    assert loss(y) < 0.5 * before
    assert g(x, 0.1) is x    # outside start_frac nothing is touched


def test_plain_sampler_is_untouched(gens):
    plain, phys = gens
    pose = default_pose("stand")
    req = WindowRequest(pose.positions, pose.rotations, pose.contacts,
                        target_xy=pose.positions[-1, 0, :2] + np.array([0.6, 0.1]), target_heading=0.3)
    a = plain.window(req, seed=3)
    # physics=False is the sampler without any hook (guide=None)
    sched, calls = plain.sched, []
    orig = sched.sample

    def spy(*args, **kw):
        calls.append(kw.get("guide"))
        return orig(*args, **kw)
    sched.sample = spy
    try:
        b = plain.window(req, seed=3)
    finally:
        sched.sample = orig
    assert all(c is None for c in calls)
    assert np.array_equal(a.positions, b.positions)
    assert phys.physics is not None and plain.physics is None


def test_physics_keeps_the_dog_on_the_floor():
    """The hop clip (walk, CMU 131_03 hop, walk) floats less with physics."""
    from t2f.human import load_human
    from t2f.transfer.retarget import retarget
    torch.set_num_threads(1)
    h = load_human(f"{FIX}/human/cmu_131_03_hop_excerpt.bvh")
    out = {}
    for on in (False, True):
        dog = retarget(Generator(physics=on), h).dog
        low = dog.positions[:, list(DOG.paws), 2].min(1)
        out[on] = float((low > 0.03).mean())
    assert out[True] < out[False], out


def test_numpy_penalty_and_gradient_match_torch_autograd(gens):
    """t2f.physics_np (the guidance's penalty by hand) against the torch reference and its
    autograd gradient, on real MANN windows perturbed so that every term is active."""
    from t2f.physics_np import Penalty
    norm, cfg = gens[0].norm, P.PhysicsConfig()
    gen = torch.Generator().manual_seed(0)
    base = torch.cat([norm.norm(_mann_window(lift)) for lift in (0.10, -0.05, 0.0, 0.25)])
    x = base + 0.3 * torch.randn(base.shape, generator=gen)
    x[..., P.CONTACT_SLICE] = base[..., P.CONTACT_SLICE]            # planted paws stay planted
    x = torch.cat([x, _leaning_window(norm)])
    flight = torch.zeros(5, WINDOW, dtype=torch.bool)
    flight[3, 8:24] = True                                          # the lifted one is in the air
    z, m = torch.zeros(5, WINDOW, 5), torch.zeros(5, WINDOW, 5)
    z[:, :, 1], m[:, 10:, 1] = 0.3, 1.0                             # a front paw asked up
    tgt = P.Target(z, m)
    xg = x.clone().requires_grad_(True)
    paws, root, com = P.key_points(xg, norm)
    terms = P.penalties(paws, root, com, xg[..., P.CONTACT_SLICE] * 0.5 + 0.5, flight, cfg, tgt)
    for k, v in terms.items():
        assert float(v.detach().sum()) > 0, f"term {k} is not exercised"
    ref = P.total(terms, cfg)
    (gref,) = torch.autograd.grad(ref.sum(), xg)
    pen = Penalty(cfg, norm.mean.numpy(), norm.std.numpy(), flight.numpy(), z.numpy(), m.numpy())
    loss, g = pen(x.numpy())
    np.testing.assert_allclose(loss, ref.detach().numpy(), rtol=1e-4)
    np.testing.assert_allclose(g, gref.numpy(), rtol=1e-3, atol=1e-4 * float(gref.abs().max()))
    # candidates stacked candidate-major score as the reference on the window repeated
    c = torch.cat([x, x * 0.9, x + 0.1])
    paws, root, com = P.key_points(c, norm)
    cref = P.total(P.penalties(paws, root, com, c[..., P.CONTACT_SLICE] * 0.5 + 0.5, flight.repeat(3, 1), cfg,
                               P.Target(z.repeat(3, 1, 1), m.repeat(3, 1, 1))), cfg)
    np.testing.assert_allclose(pen(c.numpy(), grad=False)[0], cref.numpy(), rtol=1e-4)
    # and the full FK
    np.testing.assert_allclose(pen.joint_positions(x.numpy()), P.joint_positions(x, norm)[0].numpy(), atol=1e-5)
