"""Export a training checkpoint for shipping: EMA weights, config, normaliser, history, card.

usage: python -m t2f.export runs/trajectory.pt runs/fullbody.pt [--out t2f/checkpoints]

The shipped file is a plain dict like the training checkpoint minus the optimiser state and
the raw weights (the generator uses the EMA weights), so it stays well under 25 MB.  A model
card (MODEL_CARD.md) with parameters, steps, batch, wall time, losses and the data split is
written beside it, and the loss curves are copied as PNGs.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import torch

from t2f.plots import plot_loss_curve
from t2f.unet import config_name


def export(src: Path, out_dir: Path) -> dict:
    ck = torch.load(src, map_location="cpu", weights_only=False)
    ship = {k: ck[k] for k in ("ema", "config", "unet", "normalizer", "step", "history", "wall_s",
                               "n_params", "val_clips", "final")}
    if "run" in ck:                     # device, processes, precision of the training run
        ship["run"] = ck["run"]
    ship["ema"] = {k: v.clone() for k, v in ck["ema"].items()}
    out_dir.mkdir(parents=True, exist_ok=True)
    stage = ck["config"]["stage"]
    dst = out_dir / f"{stage}.pt"
    torch.save(ship, dst)
    plot_loss_curve(ck["history"], out_dir / f"{stage}_loss.png", title=f"{stage} ({ck['n_params']:,} params)")
    h = ck["history"]
    run = ck.get("run", {})
    return {
        "model": config_name(ck["unet"], stage), "time_dim": ck["unet"].get("time_dim", 128),
        "device": run.get("device", "cpu"), "world_size": run.get("world_size", 1), "amp": run.get("amp", "fp32"),
        "stage": stage, "file": dst.name, "mb": dst.stat().st_size / 1e6, "params": ck["n_params"],
        "steps": ck["step"], "batch": ck["config"]["batch"], "width": ck["unet"]["width"],
        "mults": ck["unet"]["mults"], "lr": ck["config"]["lr"], "wall_min": ck.get("wall_s", 0) / 60,
        "train_loss": h["train"][-1] if h["train"] else None, "val_loss": h["val"][-1] if h["val"] else None,
        "val_clips": ck["val_clips"], "threads": ck["config"]["threads"],
    }


def _f4(v) -> str:
    return "-" if v is None else f"{v:.4f}"


def card(rows: list[dict], notes: list[str] = ()) -> str:
    out = ["# Two2Four checkpoints (shipped with the kit)", "",
           "Trained here on the 2-core CPU with `t2f-train` (seeded, AdamW, cosine decay, EMA 0.999),",
           "one torch thread per stage, both stages at once. Data: the 46 MANN clips in `../shared/data/mann`",
           "(26.7 min, 60 fps; Zhang et al. 2018, research use), despiked, mirrored left/right at random.",
           "Weights: the EMA weights only (no optimiser state).", "",
           "| stage | file | model | params | width x mults | steps | batch | wall (min) | final train loss | final val loss | size MB |",
           "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        out.append(f"| {r['stage']} | {r['file']} | {r['model']} | {r['params']:,} | {r['width']} x {tuple(r['mults'])} | "
                   f"{r['steps']} | {r['batch']} | {r['wall_min']:.0f} | {_f4(r['train_loss'])} | {_f4(r['val_loss'])} | "
                   f"{r['mb']:.1f} |")
    out += ["", "Losses are the weighted sums of `t2f.train.LOSS_WEIGHTS` (recons + cond, plus FK and sliding",
            "for the full-body stage); validation uses 512 fixed windows of the validation clips with fixed",
            "noise and timesteps, EMA weights.", "",
            "Validation split (by clip, ~10 % of frames): " + ", ".join(rows[0]["val_clips"]) +
            " (`t2f/splits/mann_validation.txt`); every other clip is training data.", "",
            "Loss curves: " + ", ".join(f"`{r['stage']}_loss.png`" for r in rows) + ".", "",
            "Model: the named size of `t2f.unet.MODEL_CONFIGS` (`t2f-train --model small|paper`; custom: "
            "another width). Trained on: " + "; ".join(
                f"{r['stage']} {r['device']} x {r['world_size']} process(es), {r['amp']}" for r in rows) + "."]
    if notes:
        out += ["", "Notes:"] + [f"- {n}" for n in notes]
    return "\n".join(out) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m t2f.export", description=__doc__.split("\n\n")[0])
    ap.add_argument("checkpoints", nargs="+")
    ap.add_argument("--out", default=str(Path(__file__).resolve().parent / "checkpoints"))
    ap.add_argument("--note", action="append", default=[], help="a line for the model card's notes (repeatable)")
    a = ap.parse_args(argv)
    rows = []
    for c in a.checkpoints:
        p = Path(c)
        if not p.is_file():
            print(f"python -m t2f.export: error: {p}: no such checkpoint", file=sys.stderr)
            return 2
        rows.append(export(p, Path(a.out)))
    (Path(a.out) / "MODEL_CARD.md").write_text(card(rows, a.note))
    for r in rows:
        print(f"{r['stage']}: {r['steps']} steps, {r['mb']:.1f} MB -> {Path(a.out) / r['file']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
