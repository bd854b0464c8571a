"""``make demo``: the main job on built-in sample data, as a short tour of the commands.

    python -m wayhome_prep.demo OUT_DIR

synthesizes WOMD TFRecords (both formats), converts them with the default (velocity-scaled)
build and with the paper's time-scaled table, inspects and validates the store, writes the
coverage report and renders a sample. Each step prints the command it runs.
"""

from __future__ import annotations

import shlex
import shutil
import sys
import time
from pathlib import Path

import click

from .cli import main as cli


def run(*args: str) -> None:
    click.secho("$ wayhome-prep " + " ".join(shlex.quote(a) for a in args), fg="cyan", err=True)
    t = time.perf_counter()
    try:
        cli.main(list(args), prog_name="wayhome-prep", standalone_mode=False)
    except SystemExit as e:  # a command that exits non-zero stops the demo
        if e.code:
            raise
    click.secho(f"  ({time.perf_counter() - t:.1f} s)", dim=True, err=True)


def main(argv: list[str] | None = None) -> None:
    argv = sys.argv[1:] if argv is None else argv
    out = Path(argv[0] if argv else "demo-out")
    if out.exists():
        shutil.rmtree(out)
    raw, store = out / "womd", out / "store.zarr"
    run("synth", "-o", str(raw / "scenario"), "--scenarios", "48", "--files", "4", "--seed", "7")
    run("synth", "-o", str(raw / "tf_example"), "--scenarios", "16", "--files", "1", "--seed", "8",
        "--format", "tf_example")
    run("convert", str(raw / "scenario"), str(raw / "tf_example"), "-o", str(store), "--workers", "2",
        "--records-per-part", "8")
    run("inspect", str(store))
    run("validate", str(store))
    run("render", str(store), "-i", "0", "-o", str(out / "sample-0.png"))
    run("coverage-report", str(raw / "scenario"), "-o", str(out / "coverage"), "--workers", "2", "--oracle-samples", "8")
    run("convert", str(raw / "scenario"), "-o", str(out / "store-time.zarr"), "--config", "time",
        "--time-scales", str(out / "coverage" / "coverage.json"), "--workers", "2", "--limit", "12")
    run("render", str(out / "store-time.zarr"), "-i", "3", "-o", str(out / "sample-time-3.png"))
    click.secho(f"\ndemo done: see {out}/ (store.zarr, sample-0.png, sample-time-3.png, coverage/)", fg="green", err=True)


if __name__ == "__main__":
    main()
