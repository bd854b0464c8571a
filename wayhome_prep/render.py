"""A picture of one sample: what the model sees and what it must predict (matplotlib, Agg).

One panel per top view scale: road channels in distinct colours, the other agents' history
fading with age (grey), the target's history (red), the heatmaps of the horizons drawn at
that scale overlaid, the ground-truth positions (crosses), the full future (dotted), and,
if given, sampled points (circles). Works from a sample dict (a store row or a freshly
built sample) plus the horizons and the horizon -> top view index.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .geometry import pixel_from_agent
from .layout import NUM_ROAD_CHANNELS, OTHERS_CHANNEL0, TARGET_CHANNEL0
from .womd import NUM_HISTORY, ROAD_CHANNEL_NAMES

ROAD_COLOURS = {  # RGB 0..1, drawn in this order (later on top)
    "crosswalks": (0.55, 0.75, 0.95),
    "lane_centers": (0.70, 0.70, 0.70),
    "road_edges": (0.15, 0.15, 0.15),
    "white_lines": (0.45, 0.45, 0.85),
    "yellow_lines": (0.95, 0.75, 0.10),
}
HORIZON_COLOURS = ((0.10, 0.60, 0.10), (0.85, 0.45, 0.00), (0.60, 0.10, 0.60), (0.10, 0.45, 0.75))


def compose_rgb(topview: np.ndarray) -> np.ndarray:
    """uint8 [27, H, W] -> float RGB [H, W, 3] on white."""
    h, w = topview.shape[1:]
    rgb = np.ones((h, w, 3))
    order = ("crosswalks", "lane_centers", "road_edges", "white_lines", "yellow_lines")
    for name in order:
        a = topview[ROAD_CHANNEL_NAMES.index(name)][..., None] / 255.0
        rgb = rgb * (1 - a) + np.array(ROAD_COLOURS[name]) * a
    for t in range(NUM_HISTORY):  # oldest first, so the current step ends on top
        fade = 0.25 + 0.75 * (t + 1) / NUM_HISTORY
        a = topview[OTHERS_CHANNEL0 + t][..., None] / 255.0 * fade
        rgb = rgb * (1 - a) + np.array((0.25, 0.25, 0.25)) * a
        a = topview[TARGET_CHANNEL0 + t][..., None] / 255.0 * fade
        rgb = rgb * (1 - a) + np.array((0.85, 0.05, 0.05)) * a
    return rgb


def render_sample(sample: dict, horizons_s: Sequence[float], horizon_topview: Sequence[int],
                  anchor_rc: tuple[float, float], path: str, title: str = "",
                  picks: np.ndarray | None = None, dpi: int = 110) -> str:
    """Write a PNG of ``sample`` to ``path``; picks: optional [T, K, 2] pixel (row, col)."""
    import matplotlib  # noqa: PLC0415 - plotting only here

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415

    topview, heat = sample["topview"], sample["heatmap"].astype(np.float32)
    ppm = np.asarray(sample["ppm"], np.float64)
    future = np.asarray(sample["future"], np.float64)
    s_count = topview.shape[0]
    fig, axes = plt.subplots(1, s_count, figsize=(5.2 * s_count, 5.6), squeeze=False)
    for s in range(s_count):
        ax = axes[0, s]
        ax.imshow(compose_rgb(topview[s]), interpolation="nearest")
        mine = [t for t, v in enumerate(horizon_topview) if v == s]
        for j, t in enumerate(mine):
            colour = HORIZON_COLOURS[j % len(HORIZON_COLOURS)]
            _overlay(ax, heat[t], colour)
            if sample["target_valid"][t]:
                r, c = sample["target_px"][t]
                ax.plot(c, r, "+", color=colour, ms=14, mew=1.2, label=f"{horizons_s[t]:g} s ground truth")
            if picks is not None:
                ax.plot(picks[t, :, 1], picks[t, :, 0], "o", mfc="none", color=colour, ms=9, mew=1.2)
        ok = future[:, 5] > 0
        rc = pixel_from_agent(future[ok, :2], ppm[s], anchor_rc)
        ax.plot(rc[:, 1], rc[:, 0], ":", color=(0.85, 0.05, 0.05), lw=1.2)
        ax.set_xlim(-0.5, topview.shape[3] - 0.5)
        ax.set_ylim(topview.shape[2] - 0.5, -0.5)
        ax.set_title(f"top view {s}: {ppm[s]:.3g} px/m", fontsize=10)
        ax.set_xticks([])
        ax.set_yticks([])
        if mine:
            ax.legend(loc="lower right", fontsize=8, framealpha=0.8)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path


def _overlay(ax, heat: np.ndarray, colour) -> None:
    if heat.max() <= 0:
        return
    rgba = np.zeros(heat.shape + (4,))
    rgba[..., :3] = colour
    rgba[..., 3] = np.sqrt(heat / heat.max())  # sqrt: the tails stay visible
    ax.imshow(rgba, interpolation="nearest")


def legend_text() -> str:
    names = ", ".join(ROAD_CHANNEL_NAMES[:NUM_ROAD_CHANNELS])
    return f"road channels ({names}); grey = other agents, red = target (fading with age)"
