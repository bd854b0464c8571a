"""Pictures for the docs: ``python -m wayhome_prep.docimages`` (re-run when the drawing
changes; not byte-stable across matplotlib versions, so not part of the drift test)."""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np

from .coverage import CoverageSpec
from .coverage_report import coverage_report
from .layout import NUM_CHANNELS
from .render import compose_rgb, render_sample
from .sample import ScenarioSamples
from .specs import BuildSpec, load_spec
from .synth import generate_scenario, write_synthetic

OUT = Path(__file__).resolve().parent.parent / "docs" / "images"


def _scene():
    """A synthetic intersection scene and the index of a moving vehicle target in it."""
    for idx in range(40):
        scn = generate_scenario(21, idx)
        ss = ScenarioSamples(scn, BuildSpec())
        for k in range(len(ss)):
            s = ss.build(k)
            if 6.0 < float(s["speed"]) < 11.0 and s["target_in_grid"].all() and int(s["object_type"]) == 1:
                return scn, k
    raise RuntimeError("no suitable synthetic target found")


def conventions(path: Path) -> None:
    import matplotlib  # noqa: PLC0415

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415

    scn, k = _scene()
    specs = [("static, 1 px/m", load_spec("static"), 0), ("velocity: 1 / gamma(v) px/m", load_spec("velocity"), 0),
             ("time: 3 s at 3 px/m", load_spec("time"), 0)]
    fig, axes = plt.subplots(1, 3, figsize=(15.5, 5.6))
    for ax, (title, spec, view) in zip(axes, specs):
        s = ScenarioSamples(scn, spec).build(k)
        r0, c0 = spec.grid.anchor
        ax.imshow(compose_rgb(s["topview"][view]), interpolation="nearest")
        for t, colour in zip(range(len(spec.horizons)), ("tab:green", "tab:orange", "tab:purple")):
            if spec.horizon_topview[t] == view and s["target_valid"][t]:
                r, c = s["target_px"][t]
                ax.plot(c, r, "+", color=colour, ms=14, mew=1.5, label=f"ground truth {spec.horizons[t]:g} s")
        ax.plot(c0, r0, "o", mfc="none", mec="blue", ms=10, mew=1.5, label=f"anchor (r0, c0) = ({r0:g}, {c0:g})")
        ax.annotate("", xy=(c0 + 40, r0), xytext=(c0, r0), arrowprops=dict(arrowstyle="->", color="blue", lw=1.5))
        ax.annotate("", xy=(c0, r0 - 40), xytext=(c0, r0), arrowprops=dict(arrowstyle="->", color="blue", lw=1.5))
        ax.text(c0 + 42, r0 + 10, "+x (heading)", color="blue", fontsize=8)
        ax.text(c0 + 4, r0 - 44, "+y (left)", color="blue", fontsize=8)
        ax.set_title(f"{title}  ({float(s['ppm'][view]):.2f} px/m, {256 / float(s['ppm'][view]):.0f} m wide)", fontsize=10)
        ax.set_xticks([0, 64, 128, 192, 255])
        ax.set_yticks([0, 64, 128, 192, 255])
        ax.tick_params(labelsize=7)
        ax.legend(loc="lower right", fontsize=7, framealpha=0.85)
    fig.suptitle("Agent frame and grid: col = c0 + x * ppm, row = r0 - y * ppm; the same target at three scalings", fontsize=11)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def sample(path: Path) -> None:
    from .decode import sample_heatmap  # noqa: PLC0415

    scn, k = _scene()
    spec = load_spec("time")
    s = ScenarioSamples(scn, spec).build(k)
    rc, conf = sample_heatmap(s["heatmap"].astype(np.float32), s["kernel_px"])
    picks = np.where((conf > 0)[..., None], rc, np.nan)
    render_sample(s, spec.horizons, spec.horizon_topview, spec.grid.anchor, str(path),
                  f"one sample, time scaling: {NUM_CHANNELS}-channel top views at 3, 2, 1 px/m; "
                  "ground truth (+) and the sampler's points (o)", picks, dpi=90)


def coverage(path: Path) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        files = write_synthetic(tmp + "/in", 240, files=2, seed=4)
        coverage_report(files, tmp + "/out", CoverageSpec(oracle_per_unit=0), workers=2)
        Path(path).write_bytes(Path(tmp + "/out/coverage.png").read_bytes())


def main() -> None:
    OUT.mkdir(parents=True, exist_ok=True)
    for name, fn in (("conventions.png", conventions), ("sample.png", sample), ("coverage.png", coverage)):
        fn(OUT / name)
        print(OUT / name)


if __name__ == "__main__":
    main()
