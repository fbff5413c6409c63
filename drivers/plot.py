"""Pictures of the joint-angle convention and of a streamed clip (matplotlib, Agg)."""
from __future__ import annotations

import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from capture.cliutil import save_figure  # noqa: E402
from drivers.mapping import LEG_CHAINS, NEUTRAL_DEG, SERVO_NAMES  # noqa: E402
from t2f.dogmotion import dog_fk  # noqa: E402
from t2f.skeleton import DOG  # noqa: E402


def _rest_lengths() -> np.ndarray:
    """(4, 2) metres: hip-knee and knee-paw distances of the MANN rest skeleton."""
    eye = np.broadcast_to(np.eye(3), (1, DOG.n_joints, 3, 3)).copy()
    _, pos = dog_fk(eye, np.zeros((1, 3)))
    p = pos[0]
    return np.array([[np.linalg.norm(p[k] - p[h]), np.linalg.norm(p[q] - p[k])]
                     for h, k, q in LEG_CHAINS])


def _arc(ax, centre, r, a0, a1, text, colour) -> None:
    """An arc in the (forward, down) picture plane; angles from 'down', + towards forward."""
    t = np.linspace(a0, a1, 30)
    ax.plot(centre[0] + r * np.sin(t), centre[1] - r * np.cos(t), color=colour, lw=1.5)
    tm = 0.5 * (a0 + a1)
    side = 1.0 if tm >= 0 else -1.0
    ax.annotate(text, (centre[0] + 1.3 * r * np.sin(tm) + side * 0.05, centre[1] - 1.3 * r * np.cos(tm)),
                color=colour, fontsize=8, ha="left" if side > 0 else "right", va="center")


def plot_convention(path: str | os.PathLike) -> None:
    """Write a PNG explaining hip abduction, hip flexion and knee, drawn at the neutral pose."""
    lengths = _rest_lengths()
    neutral = np.radians(NEUTRAL_DEG).reshape(4, 3)
    fig, (ax_side, ax_front) = plt.subplots(1, 2, figsize=(12, 5.2),
                                            gridspec_kw={"width_ratios": [1.6, 1]})
    # side view: forward to the right, up is up; hips at y=0
    hips_x = {0: 0.45, 2: 0.0}                 # front_left, hind_left
    ax_side.plot([-0.1, 0.55], [0.02, 0.02], color="0.4", lw=6, solid_capstyle="round")
    ax_side.annotate("forward  f", (0.56, 0.05), fontsize=9, color="0.3")
    ax_side.annotate("", (0.62, 0.02), (0.50, 0.02),
                     arrowprops=dict(arrowstyle="->", color="0.3"))
    for leg, x0 in hips_x.items():
        _, flex, knee = neutral[leg]
        l1, l2 = lengths[leg]
        h = np.array([x0, 0.0])
        k = h + l1 * np.array([np.sin(flex), -np.cos(flex)])
        p = k + l2 * np.array([np.sin(flex + knee), -np.cos(flex + knee)])
        ax_side.plot(*np.stack([h, k, p]).T, "-o", color="tab:blue", lw=3, ms=6)
        for pt, name in ((h, "hip H"), (k, "knee K"), (p, "paw P")):
            ax_side.annotate(name, pt + np.array([0.015, 0.0]), fontsize=8)
        ax_side.plot([h[0], h[0]], [h[1], h[1] - 0.2], "--", color="0.6", lw=1)
        ext = k + 0.12 * (k - h) / np.linalg.norm(k - h)
        ax_side.plot([k[0], ext[0]], [k[1], ext[1]], ":", color="0.6", lw=1)
        _arc(ax_side, h, 0.07, 0.0, flex, f"hip flexion\n{np.degrees(flex):+.0f}°", "tab:red")
        _arc(ax_side, k, 0.06, flex, flex + knee, f"knee\n{np.degrees(knee):+.0f}°", "tab:green")
        ax_side.annotate(("front" if leg == 0 else "hind") + " leg", (p[0], p[1] - 0.05),
                         fontsize=10, ha="center", weight="bold")
        ax_side.annotate("down", (h[0] - 0.005, h[1] - 0.2), fontsize=7, color="0.5", ha="right")
    ax_side.set_xlim(-0.25, 0.75)
    ax_side.set_ylim(-0.6, 0.12)
    ax_side.set_title("side view, in the leg plane (dog's neutral standing pose)\n"
                      "hip flexion: upper leg H→K from the body's down axis, + = forward\n"
                      "knee: lower leg K→P relative to the upper leg, 0 = straight, + = forward",
                      fontsize=9)
    # front view: outward to the right (left legs seen from the front: +left)
    abd = np.radians(15.0)
    ax_front.add_patch(plt.Rectangle((-0.12, -0.02), 0.24, 0.12, color="0.85"))
    for side, sx in (("left", 1.0), ("right", -1.0)):
        h = np.array([0.08 * sx, 0.0])
        a = abd if side == "left" else 0.0
        p = h + 0.45 * np.array([sx * np.sin(a), -np.cos(a)])
        ax_front.plot(*np.stack([h, p]).T, "-o", color="tab:blue", lw=3, ms=6)
        ax_front.plot([h[0], h[0]], [h[1], h[1] - 0.3], "--", color="0.6", lw=1)
        if a:
            t = np.linspace(0.0, a, 20)
            ax_front.plot(h[0] + 0.15 * np.sin(t), h[1] - 0.15 * np.cos(t), color="tab:purple")
            ax_front.annotate("hip abduction\n+15° (outward)", h + np.array([0.06, -0.21]),
                              color="tab:purple", fontsize=8)
    ax_front.annotate("up  u", (0.0, 0.17), ha="center", fontsize=9, color="0.3")
    ax_front.annotate("", (0.0, 0.16), (0.0, 0.1), arrowprops=dict(arrowstyle="->", color="0.3"))
    ax_front.set_xlim(-0.3, 0.4)
    ax_front.set_ylim(-0.55, 0.22)
    ax_front.set_title("front view (body's left/up plane)\nhip abduction: paw P from H, "
                       "+ = away from the midline, both sides", fontsize=9)
    for ax in (ax_side, ax_front):
        ax.set_aspect("equal")
        ax.axis("off")
    txt = "  ".join(f"{n} {d:+.1f}°" + ("\n" if k % 6 == 5 else "")
                    for k, (n, d) in enumerate(zip(SERVO_NAMES, NEUTRAL_DEG)))
    fig.text(0.01, 0.005, "angles sent to servos are relative to this neutral pose (0 = standing). "
             "neutral geometric angles:\n" + txt, fontsize=6.5, color="0.3")
    save_figure(fig, path, dpi=110, tight=False)


def plot_stream(path: str | os.PathLike, times_s: np.ndarray, angles_rad: np.ndarray,
                sent_rad: np.ndarray) -> None:
    """Wanted (clamped) vs sent servo angles over time, one panel per leg."""
    fig, axes = plt.subplots(4, 1, figsize=(10, 8), sharex=True)
    for leg, ax in enumerate(axes):
        for j, c in enumerate(("tab:purple", "tab:red", "tab:green")):
            k = 3 * leg + j
            ax.plot(times_s, np.degrees(angles_rad[:, k]), color=c, lw=0.8, alpha=0.5)
            ax.plot(times_s, np.degrees(sent_rad[:, k]), color=c, lw=1.5,
                    label=SERVO_NAMES[k].split(".")[1])
        ax.set_ylabel(SERVO_NAMES[3 * leg].split(".")[0] + "\n(deg)", fontsize=8)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7, ncol=3, loc="upper right")
    axes[0].set_title("servo angles: wanted (thin) and sent after clamp + slew limit (thick)")
    axes[-1].set_xlabel("time (s)")
    save_figure(fig, path, dpi=100)
