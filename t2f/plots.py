"""Plots shared by the t2f commands (matplotlib, Agg backend, PNG files)."""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from capture.cliutil import save_figure  # noqa: E402


def plot_loss_curve(history: dict, path: str | Path, title: str = "") -> None:
    fig, ax = plt.subplots(figsize=(6, 3.5), dpi=100)
    ax.plot(history["step"], history["train"], label="train (running mean)")
    if history.get("val"):
        ax.plot(history["val_step"], history["val"], "o-", ms=3, label="validation (EMA weights)")
    ax.set_yscale("log")
    ax.set_xlabel("step")
    ax.set_ylabel("weighted loss")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend()
    save_figure(fig, path)
