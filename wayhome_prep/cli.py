"""The ``wayhome-prep`` command line. Thin: parse options, call the library, print.

Heavy libraries are imported inside the commands, so ``--help`` and ``--version`` answer
instantly. Only this module turns errors into exit codes and one-line messages: 0 = done,
1 = failed (bad input, a store problem, errors under ``--on-error fail``), 2 = usage.
"""

from __future__ import annotations

import functools
import json
import os
import sys

import click

from . import __version__

EXIT_FAILED = 1


def _errors_to_exit(fn):
    """Domain errors -> one line on stderr and exit 1; never a traceback."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        from .errors import WayhomeError  # noqa: PLC0415

        try:
            return fn(*args, **kwargs)
        except WayhomeError as e:
            click.echo(f"error: {e}", err=True)
            sys.exit(EXIT_FAILED)
        except KeyboardInterrupt:
            click.echo("interrupted; rerun the same command to resume", err=True)
            sys.exit(130)

    return wrapper


@click.group(context_settings={"help_option_names": ["-h", "--help"], "max_content_width": 100})
@click.version_option(__version__, "--version", prog_name="wayhome-prep")
def main():
    """Turn Waymo Open Motion Dataset TFRecords into WayHome training samples: agent-centric
    27-channel top views on dynamically scaled grids, agent features, heatmap targets, in a
    sharded Zarr v3 store that `wayhome_prep.reader.open_store` serves to any trainer."""


# ----------------------------------------------------------------------------- convert
def _build_spec(config, scaling, ppm, base_ppm, time_scales, horizons, target, sigma_px, grid,
                anchor, all_agents, antialias):
    from .specs import GridSpec, ScalingSpec, SelectSpec, load_spec  # noqa: PLC0415
    from .specs import RasterSpec, TargetSpec, load_time_table, parse_horizons  # noqa: PLC0415

    spec = load_spec(config)
    sc = spec.scaling
    changes = {}
    if scaling or ppm is not None or base_ppm is not None or time_scales:
        table = load_time_table(time_scales) if time_scales else sc.time_table
        mode = scaling or ("time" if time_scales else sc.mode)
        changes["scaling"] = ScalingSpec(mode=mode, ppm=ppm if ppm is not None else sc.ppm,
                                         time_table=table,
                                         base_ppm=base_ppm if base_ppm is not None else sc.base_ppm)
    if horizons:
        changes["horizons"] = parse_horizons(horizons)
    if target or sigma_px is not None:
        changes["target"] = TargetSpec(kind=target or spec.target.kind,
                                       sigma_px=sigma_px if sigma_px is not None else spec.target.sigma_px)
    if grid or anchor:
        h, w = _grid_size(grid) if grid else (spec.grid.height, spec.grid.width)
        r, c = _anchor(anchor) if anchor else (None, None)
        changes["grid"] = GridSpec(h, w, r, c)
    if all_agents:
        changes["select"] = SelectSpec(all_agents=True)
    if antialias:
        changes["raster"] = RasterSpec(antialias=True)
    return spec.with_(**changes)


def _grid_size(text: str) -> tuple[int, int]:
    from .errors import SettingsError  # noqa: PLC0415

    try:
        parts = [int(x) for x in text.lower().split("x")]
    except ValueError:
        raise SettingsError(f"--grid {text!r}: expected N or HxW, e.g. 256 or 256x256") from None
    if len(parts) == 1:
        parts *= 2
    if len(parts) != 2:
        raise SettingsError(f"--grid {text!r}: expected N or HxW")
    return parts[0], parts[1]


def _anchor(text: str) -> tuple[float, float]:
    from .errors import SettingsError  # noqa: PLC0415

    try:
        r, c = (float(x) for x in text.split(","))
    except ValueError:
        raise SettingsError(f"--anchor {text!r}: expected ROW,COL in pixels, e.g. 128,64") from None
    return r, c


@main.command()
@click.argument("inputs", nargs=-1, required=True)
@click.option("-o", "--output", "store", required=True, help="Store path or fsspec URL (s3://, gs://, memory://).")
@click.option("--config", help="Preset name (velocity, time, static) or a TOML build file. Default: velocity.")
@click.option("--scaling", type=click.Choice(["static", "time", "velocity"]), help="Grid scaling mode.")
@click.option("--ppm", type=float, help="Pixels per metre for static scaling.")
@click.option("--base-ppm", type=float, help="Base pixels per metre for velocity scaling (ppm = base / gamma).")
@click.option("--time-scales", help="Time scaling table 'H:PPM,...' (e.g. 3:3,5:2,8:1) or a coverage-report JSON.")
@click.option("--horizons", help="Horizons in seconds, e.g. 3,5,8, or 'all' for the 80 future steps.")
@click.option("--target", type=click.Choice(["gaussian", "onehot"]), help="Heatmap target kind.")
@click.option("--sigma-px", type=float, help="Gaussian sigma in pixels.")
@click.option("--grid", help="Grid size N or HxW (default 256).")
@click.option("--anchor", help="Anchor pixel ROW,COL of the target (default H/2,W/4).")
@click.option("--all-agents", is_flag=True, help="Also make samples of every valid vehicle/pedestrian/cyclist.")
@click.option("--antialias", is_flag=True, help="Anti-aliased drawing (cv2.LINE_AA).")
@click.option("--shard-size", type=int, default=64, show_default=True, help="Samples per shard file.")
@click.option("--records-per-part", type=int, help="Records per part (unit of work and of resume); default 128.")
@click.option("--format", "fmt", type=click.Choice(["scenario", "tf_example"]), help="Force the input format (default: detected per file).")
@click.option("--workers", type=int, help="Local Dask worker processes (default: all cores; 1 = in this process).")
@click.option("--scheduler", help="Address of an existing dask.distributed scheduler, e.g. tcp://host:8786.")
@click.option("--resume/--no-resume", default=True, show_default=True, help="Continue a store made with the same settings.")
@click.option("--overwrite", is_flag=True, help="Replace an existing store.")
@click.option("--on-error", type=click.Choice(["fail", "skip"]), default="fail", show_default=True,
              help="fail: stop at the first bad record; skip: count it, report it, convert the rest.")
@click.option("--limit", type=int, help="Convert only the first N records (quick trials).")
@click.option("-q", "--quiet", is_flag=True, help="No progress line.")
@_errors_to_exit
def convert(inputs, store, config, scaling, ppm, base_ppm, time_scales, horizons, target, sigma_px, grid,
            anchor, all_agents, antialias, shard_size, records_per_part, fmt, workers, scheduler, resume,
            overwrite, on_error, limit, quiet):
    """Convert WOMD TFRecords (files, directories, globs, URLs; Scenario protos or tf.Example)
    into a sharded Zarr v3 store of training samples."""
    from .convert import ConvertOptions, convert as run  # noqa: PLC0415
    from .progress import ProgressLine  # noqa: PLC0415

    spec = _build_spec(config, scaling, ppm, base_ppm, time_scales, horizons, target, sigma_px, grid,
                       anchor, all_agents, antialias)
    opts = ConvertOptions(workers=workers or os.cpu_count() or 1, scheduler=scheduler, resume=resume,
                          overwrite=overwrite, on_error=on_error, limit=limit, shard_size=shard_size,
                          records_per_part=records_per_part, fmt=fmt)
    line = ProgressLine("convert", "parts", enabled=not quiet)

    def show(p):
        line.update(p.parts_done, p.parts_total, p.samples - p.resumed_samples, "samples",
                    base_done=p.parts_resumed, extra=f" | {p.samples} samples")

    try:
        summary, prog = run(inputs, store, spec, opts, show)
    finally:
        line.close()
    _print_summary(summary, prog, store)


def _print_summary(summary: dict, prog, store: str) -> None:
    seconds = prog.seconds
    fresh = prog.samples - prog.resumed_samples
    rate = fresh / seconds if seconds > 0 else 0.0
    click.echo(f"wrote {store}: {summary['samples']} samples in {summary['parts_complete']}/"
               f"{summary['parts_planned']} parts ({prog.parts_resumed} resumed) "
               f"in {seconds:.1f} s, {rate:.0f} samples/s, peak worker memory {prog.peak_rss_mb:.0f} MB")
    click.echo(f"tracks to predict: {summary['tracks_to_predict']} = {summary['predict_written']} written + "
               f"{sum(summary['skipped'].values())} skipped"
               + "".join(f", {k}: {v}" for k, v in summary["skipped"].items())
               + (f"; extra agents written: {summary['extra_written']}" if summary["extra_written"] else ""))
    if summary["records_failed"]:
        click.echo("records lost: " + ", ".join(f"{k}: {v}" for k, v in summary["records_failed"].items()))
        for path, msgs in summary["errors_by_file"].items():
            for m in msgs[:5]:
                click.echo(f"  {m}")
            if len(msgs) > 5:
                click.echo(f"  ... and {len(msgs) - 5} more in {path}")


# ----------------------------------------------------------------------- inspect etc.
@main.command()
@click.argument("store")
@click.option("--json", "as_json", is_flag=True, help="Print JSON.")
@_errors_to_exit
def inspect(store, as_json):
    """What a store holds: samples, parts, settings, sizes on disk, skip reasons."""
    from .store.check import inspect_store  # noqa: PLC0415

    info = inspect_store(store)
    if as_json:
        click.echo(json.dumps(info, indent=2, sort_keys=True))
        return
    spec = info["spec"]
    sc = spec["scaling"]
    scale = {"static": f"static {sc['ppm']:g} px/m", "velocity": f"velocity, base {sc['base_ppm']:g} px/m",
             "time": "time " + ", ".join(f"{h:g}s->{p:g}" for h, p in sc["time_table"])}[sc["mode"]]
    click.echo(f"store      {store}")
    click.echo(f"samples    {info['samples']} in {info['parts_complete']}/{info['parts_planned']} parts"
               f" ({info['parts_incomplete']} incomplete) from {info['inputs']} input files")
    click.echo(f"grid       {spec['grid']['height']}x{spec['grid']['width']}, anchor "
               f"({spec['grid']['anchor_row']:g}, {spec['grid']['anchor_col']:g}); scaling {scale}; "
               f"{info['num_topviews']} top view(s)")
    click.echo(f"horizons   {', '.join(f'{h:g}' for h in info['horizons_s'])} s -> top views {info['horizon_topview']}")
    click.echo(f"target     {spec['target']['kind']} (sigma {spec['target']['sigma_px']:g} px)")
    per = info["bytes_per_sample"]
    click.echo(f"size       {info['bytes_on_disk'] / 1e6:.1f} MB on disk, {per / 1e3:.1f} KB per sample")
    n = max(info["samples"], 1)
    for name, b in info["bytes_per_array"].items():
        click.echo(f"  {name:16s} {b / n / 1e3:8.2f} KB/sample")
    s = info["summary"]
    if s:
        skipped = ", ".join(f"{k}: {v}" for k, v in s["skipped"].items()) or "none"
        click.echo(f"accounting {s['tracks_to_predict']} tracks to predict = {s['predict_written']} written + "
                   f"{sum(s['skipped'].values())} skipped ({skipped}); records lost: "
                   + (", ".join(f"{k}: {v}" for k, v in s["records_failed"].items()) or "none"))


@main.command()
@click.argument("store")
@click.option("--quick", is_flag=True, help="Metadata, schema and counts only (do not read every sample).")
@_errors_to_exit
def validate(store, quick):
    """Check a store: schema, completeness, counts, value sanity. Exit 1 on any problem."""
    from .progress import ProgressLine  # noqa: PLC0415
    from .store.check import validate_store  # noqa: PLC0415

    line = ProgressLine("validate", "parts")
    problems = validate_store(store, full=not quick, on_part=lambda d, t: line.update(d, t))
    line.close()
    if problems:
        click.echo(f"{store}: {len(problems)} problem(s)", err=True)
        for p in problems:
            click.echo(f"  - {p}", err=True)
        sys.exit(EXIT_FAILED)
    click.echo(f"{store}: valid")


@main.command()
@click.argument("store")
@click.option("-i", "--index", type=int, default=0, show_default=True, help="Sample index.")
@click.option("-o", "--output", required=True, help="PNG path.")
@click.option("--picks/--no-picks", default=True, show_default=True,
              help="Overlay the 6 points the paper's sampler decodes from the sample's own heatmaps.")
@_errors_to_exit
def render(store, index, output, picks):
    """A picture of one sample: road channels, agent history, heatmaps, ground truth."""
    import numpy as np  # noqa: PLC0415

    from .decode import sample_heatmap  # noqa: PLC0415
    from .reader import open_store  # noqa: PLC0415
    from .render import render_sample  # noqa: PLC0415

    ds = open_store(store)
    s = ds[index]
    cfg = ds.config
    pts = None
    if picks:
        rc, conf = sample_heatmap(s["heatmap"].astype("float32"), s["kernel_px"])
        pts = np.where((conf > 0)[..., None], rc, np.nan)  # zero-confidence picks are no points
    title = (f"sample {index}: scenario {s['scenario_id'].decode()} track {int(s['track_id'])} "
             f"({_type_name(int(s['object_type']))}), {float(s['speed']):.1f} m/s")
    render_sample(s, cfg["horizons_s"], cfg["horizon_topview"], tuple(cfg["grid"]["anchor_rc"]), output,
                  title, pts)
    click.echo(output)


def _type_name(t: int) -> str:
    from .womd import ObjectType  # noqa: PLC0415

    try:
        return ObjectType(t).name.lower()
    except ValueError:
        return str(t)


@main.command("coverage-report")
@click.argument("inputs", nargs=-1, required=True)
@click.option("-o", "--output", required=True, help="Directory for coverage.json, coverage.md, coverage.png.")
@click.option("--candidates", default="0.5,1,1.5,2,3,4", show_default=True, help="Candidate pixels per metre.")
@click.option("--base-ppm", type=float, default=1.0, show_default=True, help="Base of the velocity rule (base / gamma).")
@click.option("--grid", default="256", show_default=True, help="Grid size N or HxW.")
@click.option("--anchor", "anchors", multiple=True,
              help="Anchor pixel ROW,COL to compare (repeatable; default H/2,W/4 and the centre).")
@click.option("--horizons", default="all", show_default=True, help="Horizons in seconds, or 'all' (the 80 steps).")
@click.option("--threshold", type=float, default=0.999, show_default=True, help="Coverage a recommended scale must reach.")
@click.option("--object-types", default="vehicle,pedestrian,cyclist", show_default=True)
@click.option("--sigma-px", type=float, default=2.0, show_default=True, help="Gaussian sigma of the oracle's heatmaps.")
@click.option("--oracle-samples", type=int, default=64, show_default=True,
              help="Targets per unit of work scored by the oracle (0 = no oracle).")
@click.option("--workers", type=int, help="Local Dask worker processes (default: all cores).")
@click.option("--scheduler", help="Address of an existing dask.distributed scheduler.")
@click.option("--limit", type=int, help="Only the first N records.")
@click.option("-q", "--quiet", is_flag=True)
@_errors_to_exit
def coverage_report(inputs, output, candidates, base_ppm, grid, anchors, horizons, threshold, object_types,
                    sigma_px, oracle_samples, workers, scheduler, limit, quiet):
    """Share of ground-truth positions inside the grid per scale, horizon and object type
    (raw TFRecords or a converted store), the recommended px/m per horizon, and the oracle
    miss-rate floor. Its coverage.json is a table for `convert --time-scales`."""
    from .coverage import CoverageSpec  # noqa: PLC0415
    from .coverage_report import coverage_report as run  # noqa: PLC0415
    from .errors import SettingsError  # noqa: PLC0415
    from .progress import ProgressLine  # noqa: PLC0415
    from .specs import parse_horizons  # noqa: PLC0415

    h, w = _grid_size(grid)
    names = {"vehicle": 1, "pedestrian": 2, "cyclist": 3}
    try:
        types = tuple(names[t.strip().lower()] for t in object_types.split(","))
        cands = tuple(float(c) for c in candidates.split(","))
    except (KeyError, ValueError):
        raise SettingsError(f"--object-types {object_types!r} / --candidates {candidates!r}: "
                            "expected names from vehicle, pedestrian, cyclist and numbers") from None
    steps = tuple(round(x * 10) for x in parse_horizons(horizons))
    spec = CoverageSpec(h, w, cands, base_ppm, tuple(_anchor(a) for a in anchors), steps, threshold, types,
                        sigma_px, oracle_samples)
    line = ProgressLine("coverage", "units", enabled=not quiet)
    doc = run(inputs, output, spec, workers or os.cpu_count() or 1, scheduler, limit,
              lambda d, t, n: line.update(d, t, n, "targets"))
    line.close()
    rec = doc["recommended"]
    picks = [(hh, p) for hh, p in rec["time_table"] if abs(hh - round(hh)) < 1e-9]
    click.echo(f"{doc['input']['targets']} targets from {doc['input']['scenarios']} scenarios; recommended px/m "
               f"(>= {100 * rec['threshold']:g} % inside, anchor {rec['anchor']}): "
               + ", ".join(f"{hh:g}s->{'none' if p is None else f'{p:g}'}" for hh, p in picks))
    for name in ("coverage.json", "coverage.md", "coverage.png"):
        click.echo(os.path.join(output, name))


@main.command()
@click.option("-o", "--output", required=True, help="Directory to write TFRecords into.")
@click.option("--scenarios", type=int, default=32, show_default=True)
@click.option("--files", type=int, default=1, show_default=True)
@click.option("--format", "fmt", type=click.Choice(["scenario", "tf_example"]), default="scenario", show_default=True)
@click.option("--seed", type=int, default=0, show_default=True)
@_errors_to_exit
def synth(output, scenarios, files, fmt, seed):
    """Write realistic synthetic WOMD TFRecords (roads, lanes, agents, signals)."""
    from .progress import ProgressLine  # noqa: PLC0415
    from .synth import write_synthetic  # noqa: PLC0415

    line = ProgressLine("synth", "scenarios")
    paths = write_synthetic(output, scenarios, files, fmt, seed,
                            progress=lambda n: line.update(n, scenarios))
    line.close()
    for p in paths:
        click.echo(p)


if __name__ == "__main__":  # pragma: no cover
    main()
