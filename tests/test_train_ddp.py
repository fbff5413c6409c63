"""Training past one CPU process (issue 16): torchrun DDP on gloo, the global batch, resume across
world sizes, devices and the named model sizes."""
from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest
import torch
from conftest import FIXTURES, ROOT

from t2f.data.mann import load_dataset
from t2f.train import TrainConfig, train
from t2f.unet import (
    MODEL_CONFIGS,
    TemporalUNet,
    UNetConfig,
    config_name,
    model_config,
    n_params,
)

STEPS, BATCH = 20, 8
TINY = {"stage": "trajectory", "batch": BATCH, "width": 16, "val_every": 10, "ckpt_every": 10, "val_windows": 32,
        "normalizer_windows": 256, "log_every": 1, "device": "cpu", "seed": 0}
CLI_TINY = ["--stage", "trajectory", "--batch", str(BATCH), "--width", "16", "--val-every", "10",
            "--ckpt-every", "10", "--val-windows", "32", "--normalizer-windows", "256", "--log-every", "1",
            "--device", "cpu", "--data", str(FIXTURES / "dog")]


def _env(cache) -> dict:
    env = dict(os.environ, T2F_CACHE=str(cache), OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1")
    for k in ("WORLD_SIZE", "RANK", "LOCAL_RANK", "MASTER_ADDR", "MASTER_PORT"):
        env.pop(k, None)
    return env


def _losses(log_file) -> dict[int, float]:
    recs = [json.loads(line) for line in log_file.read_text().splitlines()]
    return {r["step"]: r["loss"] for r in recs if "loss" in r}


@pytest.fixture(scope="module")
def two_procs(tmp_path_factory, fixture_cache):
    """The issue's command: torchrun --standalone --nproc_per_node 2 -m t2f.cli.train ... (gloo)."""
    out = tmp_path_factory.mktemp("ddp2")
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node", "2",
           "-m", "t2f.cli.train", *CLI_TINY, "--steps", str(STEPS), "--out", str(out)]
    r = subprocess.run(cmd, check=False, cwd=ROOT, env=_env(fixture_cache), capture_output=True, text=True, timeout=150)
    assert r.returncode == 0, r.stderr[-3000:]
    return out, r


def test_two_processes_write_one_checkpoint(two_procs):
    out, r = two_procs
    assert sorted(p.name for p in out.iterdir()) == ["trajectory.history.json", "trajectory.log", "trajectory.pt",
                                                     "trajectory_loss.png"]
    assert r.stdout.count("stage trajectory: 20 steps") == 1          # rank 0 alone reports
    ck = torch.load(out / "trajectory.pt", map_location="cpu", weights_only=False)
    assert ck["step"] == STEPS and ck["final"] and ck["run"]["world_size"] == 2
    assert ck["run"]["per_rank_batch"] == BATCH // 2 and ck["config"]["batch"] == BATCH
    assert ck["config"]["model"] == "small" and ck["unet"]["width"] == 16
    starts = [json.loads(x) for x in (out / "trajectory.log").read_text().splitlines() if '"start"' in x]
    assert len(starts) == 1 and starts[0]["world_size"] == 2 and starts[0]["device"] == "cpu"


def test_one_process_at_2b_matches_two_at_b(two_procs, fixture_cache, tmp_path):
    """Same data and noise stream (drawn for the global batch, sharded by rank): the curves differ
    only by the per-rank normalisation of the masked losses and float summation order."""
    out, _ = two_procs
    ds = load_dataset(FIXTURES / "dog", progress=False)
    train(TrainConfig(steps=STEPS, out=str(tmp_path), **TINY), ds, progress=False)
    one, two = _losses(tmp_path / "trajectory.log"), _losses(out / "trajectory.log")
    assert sorted(one) == sorted(two) == list(range(1, STEPS + 1))
    a, b = np.array([one[s] for s in sorted(one)]), np.array([two[s] for s in sorted(two)])
    rel = np.abs(a - b) / a
    noise = np.abs(np.diff(a)).mean()        # step-to-step variation of the loss itself
    print("1 x 2B:", np.round(a, 4).tolist())
    print("2 x B :", np.round(b, 4).tolist())
    print(f"max rel diff {rel.max():.4f}, mean |diff| {np.abs(a - b).mean():.4f}, step-to-step {noise:.4f}")
    assert rel.max() < 0.1
    assert np.abs(a - b).mean() < 0.1 * noise
    assert abs(a.mean() - b.mean()) < 0.02 * a.mean()


def test_resume_across_world_sizes(two_procs, fixture_cache, tmp_path):
    """A checkpoint of the 2-process run continues in one process (and vice versa: the data
    stream depends on the step, not on the number of processes)."""
    out, _ = two_procs
    for f in out.iterdir():
        (tmp_path / f.name).write_bytes(f.read_bytes())
    ds = load_dataset(FIXTURES / "dog", progress=False)
    res = train(TrainConfig(steps=STEPS + 5, out=str(tmp_path), **TINY), ds, resume=True, progress=False)
    assert res["step"] == STEPS + 5 and res["world_size"] == 1
    ck = torch.load(tmp_path / "trajectory.pt", weights_only=False)
    assert ck["step"] == STEPS + 5 and ck["run"]["world_size"] == 1
    assert sorted(_losses(tmp_path / "trajectory.log")) == list(range(1, STEPS + 6))


def test_batch_must_divide(fixture_cache, tmp_path, monkeypatch):
    ds = load_dataset(FIXTURES / "dog", progress=False)
    from t2f import train as tr
    monkeypatch.setattr(tr, "setup_distributed", lambda device: (tr.Dist(rank=0, world=3), torch.device("cpu")))
    with pytest.raises(ValueError, match="divisible by the 3 processes"):
        train(TrainConfig(steps=2, out=str(tmp_path), **TINY), ds, progress=False)


@pytest.mark.skipif(torch.cuda.is_available(), reason="this machine has CUDA")
def test_device_cuda_without_cuda_is_one_line(fixture_cache, tmp_path):
    r = subprocess.run([sys.executable, "-m", "t2f.cli.train", *CLI_TINY, "--steps", "2", "--device", "cuda",
                        "--out", str(tmp_path)], check=False, cwd=ROOT, env=_env(fixture_cache), capture_output=True,
                       text=True, timeout=60)
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 1, r.stderr
    assert lines[0].startswith("t2f-train: error: --device cuda: CUDA is not available")
    assert not any(tmp_path.iterdir())


def test_named_model_sizes():
    shipped = {s: torch.load(ROOT / "t2f" / "checkpoints" / f"{s}.pt", map_location="cpu", weights_only=False)
               for s in ("trajectory", "fullbody")}
    for s, ck in shipped.items():               # "small" is what ships
        assert config_name(ck["unet"], s) == "small"
        small = model_config("small", s)
        assert ck["unet"]["width"] == small["width"] and tuple(ck["unet"]["mults"]) == small["mults"]
        assert TrainConfig(stage=s).unet(type("St", (), {"x_ch": ck["unet"]["x_ch"],
                                                        "cond_ch": ck["unet"]["cond_ch"]})).to_dict() == ck["unet"]
    sizes = {}
    for s, (x, c) in (("trajectory", (27, 31)), ("fullbody", (247, 280))):
        with torch.device("meta"):
            m = TemporalUNet(UNetConfig(x_ch=x, cond_ch=c, **model_config("paper", s)))
        sizes[s] = n_params(m)
        cfg = TrainConfig(stage=s, model="paper")
        assert (cfg.width, cfg.mults, cfg.time_dim) == (512, (1, 2, 3, 4), 256)
    assert 225e6 < sizes["trajectory"] < 245e6 and 225e6 < sizes["fullbody"] < 245e6   # CondMDI: ~235 M
    assert set(MODEL_CONFIGS) == {"small", "paper"}
    with pytest.raises(ValueError, match="model must be one of"):
        TrainConfig(stage="trajectory", model="huge")
    with pytest.raises(ValueError, match="device must be one of"):
        TrainConfig(stage="trajectory", device="tpu")


def test_checkpoint_loads_on_any_device_and_generator_default_is_cpu(tiny_ckpts):
    from t2f.generator import Generator
    g = Generator(tiny_ckpts / "trajectory.pt", tiny_ckpts / "fullbody.pt", steps=2)
    assert g.device == torch.device("cpu")
    assert next(g.fullbody_net.parameters()).device.type == "cpu"
    ck = torch.load(tiny_ckpts / "trajectory.pt", map_location="meta", weights_only=False)
    assert all(v.device.type == "meta" for v in ck["ema"].values())


def test_export_card_records_the_model(tiny_ckpts, tmp_path):
    from t2f.export import card, export
    rows = [export(tiny_ckpts / f"{s}.pt", tmp_path) for s in ("trajectory", "fullbody")]
    text = card(rows)
    assert "| model |" in text and "| trajectory | trajectory.pt | custom |" in text
    assert "cpu x 1 process(es), fp32" in text
