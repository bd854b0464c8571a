"""A tiny WayHome-style training loop on a wayhome-prep store, with PyTorch.

    python examples/train_torch.py STORE [--steps 20] [--batch 8] [--workers 2]

The store's reader is a map-style Dataset as it is (``len`` and ``ds[i]``), picklable, so a
``DataLoader`` with worker processes just works. The model maps the top view(s) to one
heatmap per horizon; after training, the paper's sampler decodes 6 points per horizon, they
are mapped back to metres with what the store holds, and Waymo's miss rate is computed.
"""

from __future__ import annotations

import argparse

import numpy as np
import torch
from torch import nn
from torch.utils.data import DataLoader

from wayhome_prep.decode import pixels_to_agent, sample_heatmap
from wayhome_prep.metrics import evaluate
from wayhome_prep.reader import open_store

FIELDS = ["topview", "heatmap", "target_valid", "target_in_grid", "kernel_px", "ppm", "future", "speed",
          "object_type"]


class TinyHome(nn.Module):
    """Top views [B, S*27, H, W] -> heatmap logits [B, T, H, W] (a toy, not the paper's model)."""

    def __init__(self, channels: int, horizons: int):
        super().__init__()
        self.net = nn.Sequential(
            nn.Conv2d(channels, 32, 3, padding=1), nn.ReLU(),
            nn.Conv2d(32, 32, 3, padding=2, dilation=2), nn.ReLU(),
            nn.Conv2d(32, 32, 3, padding=4, dilation=4), nn.ReLU(),
            nn.Conv2d(32, horizons, 1),
        )

    def forward(self, x):
        return self.net(x)


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser()
    ap.add_argument("store")
    ap.add_argument("--steps", type=int, default=20)
    ap.add_argument("--batch", type=int, default=8)
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args(argv)

    ds = open_store(args.store, fields=FIELDS)
    cfg = ds.config
    s, t = cfg["num_topviews"], len(cfg["horizons_s"])
    loader = DataLoader(ds, batch_size=args.batch, shuffle=True, num_workers=args.workers,
                        generator=torch.Generator().manual_seed(0), persistent_workers=args.workers > 0)
    torch.manual_seed(0)
    model = TinyHome(27 * s, t)
    opt = torch.optim.Adam(model.parameters(), lr=2e-3)
    losses = []
    step = 0
    while step < args.steps:
        for batch in loader:
            x = batch["topview"].float().flatten(1, 2) / 255.0
            y = batch["heatmap"].float()
            logits = model(x)
            # pixel-wise focal-style BCE against the gaussian targets (HOME uses a focal loss)
            p = torch.sigmoid(logits)
            loss = (nn.functional.binary_cross_entropy_with_logits(logits, y, reduction="none")
                    * (y - p).abs() ** 2).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
            losses.append(loss.detach().item())
            step += 1
            if step % 5 == 0 or step == 1:
                print(f"step {step:4d}  loss {losses[-1]:.5f}")
            if step >= args.steps:
                break

    # evaluate on one batch: decode 6 points per horizon, map to metres, Waymo miss rate
    model.eval()
    b = ds.batch(np.arange(min(len(ds), 32)))
    with torch.no_grad():
        heat = torch.sigmoid(model(torch.from_numpy(b["topview"]).float().flatten(1, 2) / 255.0)).numpy()
    rc, _ = sample_heatmap(heat, b["kernel_px"])                      # [B, T, 6, 2]
    ppm = b["ppm"][:, cfg["horizon_topview"]]                         # [B, T]
    pred = pixels_to_agent(rc, ppm, tuple(cfg["grid"]["anchor_rc"]))  # agent frame
    rows = np.array(cfg["horizon_steps"]) - 11
    gt = b["future"][:, rows]                                         # [B, T, 6]
    measured = [h for h in cfg["horizons_s"] if h in (3.0, 5.0, 8.0)]
    cols = [cfg["horizons_s"].index(h) for h in measured]
    result = evaluate(pred[:, cols], gt[:, cols, :2], gt[:, cols, 2], gt[:, cols, 5] > 0, b["speed"],
                      b["object_type"], horizons_s=measured)
    for h in measured:
        r = result[h]["all"]
        print(f"{h:g} s: miss rate {r['miss_rate']:.3f}  minFDE {r['min_fde']:.2f} m  (n={r['n']})")
    return {"losses": losses, "metrics": result}


if __name__ == "__main__":
    main()
