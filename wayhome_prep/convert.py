"""``convert``: inputs -> plan -> store -> execute -> summary. Wiring only.

I/O happens at the ends: resolving and scanning the inputs (record counts, each file's
format from its first readable record), preparing the store (resume or overwrite), then
``execute`` runs ``part.run_part`` per unit, and the summary is aggregated from the parts'
own metadata, so a resumed conversion reports the same totals as a clean one.
"""

from __future__ import annotations

import functools
import time
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

from .errors import InputError, RecordError, StoreError
from .execute import execute
from .io.tfrecord import expand_inputs, file_size, is_url, iter_records, scan_records
from .parse import FORMATS, detect_format
from .part import ON_ERROR, Job, run_part
from .plan import Unit, plan_units
from .specs import BuildSpec
from .store.fs import StoreFS
from .store.schema import DEFAULT_SHARD_SIZE
from .store.store import check_resumable, read_root, root_attributes, scan_parts, write_root
from .store.writer import PARTS


@dataclass(frozen=True)
class ConvertOptions:
    workers: int = 1
    scheduler: str | None = None
    resume: bool = True
    overwrite: bool = False
    on_error: str = "fail"
    limit: int | None = None
    shard_size: int = DEFAULT_SHARD_SIZE
    records_per_part: int | None = None
    fmt: str | None = None  # force a format for every input
    fast_parse: bool = True

    def __post_init__(self):
        if self.on_error not in ON_ERROR:
            raise ValueError(f"on_error {self.on_error!r}: expected one of {ON_ERROR}")
        if self.fmt is not None and self.fmt not in FORMATS:
            raise ValueError(f"format {self.fmt!r}: expected one of {FORMATS}")


@dataclass
class Progress:
    """What a progress display needs, updated after every part."""

    parts_total: int = 0
    parts_done: int = 0
    parts_resumed: int = 0
    samples: int = 0
    resumed_samples: int = 0
    started: float = field(default_factory=time.perf_counter)
    peak_rss_mb: float = 0.0

    @property
    def seconds(self) -> float:
        return time.perf_counter() - self.started


def plan_inputs(inputs: Sequence[str], opts: ConvertOptions) -> tuple[list[str], list[Unit], dict]:
    """(files, units, record counts per local file: None for URLs)."""
    paths = expand_inputs(inputs)
    counts: dict[str, int | None] = {}
    formats: dict[str, str | None] = {}
    for p in paths:
        if is_url(p):
            counts[p] = None
        else:
            n, err = scan_records(p)
            # a framing problem at record n: plan it too, so the run reports it
            counts[p] = n + 1 if err is not None else n
        formats[p] = opts.fmt or _file_format(p)
    units = plan_units(paths, counts, opts.records_per_part, opts.limit)
    units = [Unit(u.part_id, u.path, u.file_index, u.start, u.stop, formats[u.path]) for u in units]
    return paths, units, counts


def _file_format(path: str, tries: int = 8) -> str | None:
    """The format of a file, from its first readable record (None if none of the first
    ``tries`` can be read: the run then reports those records)."""
    start = 0
    for _ in range(tries):
        try:
            for idx, data in iter_records(path, start, start + 1):
                return detect_format(data, path, idx)
            return None
        except RecordError as e:
            if e.ends_file or e.record is None:
                return None
            start = e.record + 1
    return None


def _unit_bytes(u: Unit, counts: dict) -> float:
    """Estimated input bytes of a unit (its share of the file), for scheduling."""
    try:
        size = file_size(u.path)
    except (OSError, InputError):
        return 0.0
    n = counts.get(u.path)
    if u.stop is None or not n:
        return float(size)
    return size * (u.stop - u.start) / n


def prepare_store(url: str, spec: BuildSpec, opts: ConvertOptions, paths: list[str],
                  units: list[Unit]) -> tuple[StoreFS, dict]:
    """Create, overwrite or reopen the store; returns (fs, complete parts by id)."""
    fs = StoreFS(url)
    plan = [u.to_dict() for u in units]
    if fs.exists("zarr.json") and not opts.overwrite:
        if not opts.resume:
            raise StoreError(f"{url} exists; pass --resume to continue it or --overwrite to replace it")
        attrs = read_root(fs)
        check_resumable(fs, attrs, spec, opts.shard_size, paths)
        if attrs.get("plan") != plan:
            raise StoreError(f"{url} was planned differently (another --limit or --records-per-part?); "
                             "use --overwrite to rebuild it")
    else:
        if opts.overwrite and fs.exists("zarr.json"):
            read_root(fs)  # never delete something that is not one of our stores
            fs.remove_tree(PARTS)
        write_root(fs, root_attributes(spec, opts.shard_size, paths, plan))
    complete, leftovers = scan_parts(fs)
    for name in leftovers:  # killed runs: half-written parts go, they are redone
        fs.remove_tree(f"{PARTS}/{name}")
    planned = {u.part_id: u.to_dict() for u in units}
    done = {}
    for p in complete:
        if planned.get(p.part_id) == p.attrs.get("unit"):
            done[p.part_id] = p.attrs
        else:
            fs.remove_tree(f"{PARTS}/{p.part_id}")
    return fs, done


def summarize(fs: StoreFS, units: list[Unit]) -> dict:
    """Totals over the store's complete parts (deterministic)."""
    complete, _ = scan_parts(fs)
    by_id = {p.part_id: p.attrs for p in complete}
    keys = ("records", "scenarios", "tracks_to_predict", "predict_written", "extra_written")
    total = Counter()
    skipped, failed = Counter(), Counter()
    errors_by_file: dict[str, list[str]] = {}
    for u in units:
        a = by_id.get(u.part_id)
        if a is None:
            continue
        st = a["stats"]
        total.update({k: st[k] for k in keys})
        skipped.update(st["skipped"])
        failed.update(st["records_failed"])
        if st["errors"]:
            errors_by_file.setdefault(u.path, []).extend(st["errors"])
    samples = sum(int(a["num_samples"]) for a in by_id.values())
    return {
        "parts_planned": len(units),
        "parts_complete": sum(1 for u in units if u.part_id in by_id),
        "samples": samples,
        **{k: int(total[k]) for k in keys},
        "skipped": dict(sorted(skipped.items())),
        "records_failed": dict(sorted(failed.items())),
        "errors_by_file": errors_by_file,
        "accounted": int(total["predict_written"]) + sum(skipped.values()) == int(total["tracks_to_predict"]),
    }


def convert(inputs: Sequence[str], store_url: str, spec: BuildSpec, opts: ConvertOptions,
            on_progress: Callable[[Progress], None] | None = None) -> tuple[dict, Progress]:
    """Run a whole conversion; returns (summary, progress facts). Raises the first error under
    ``on_error = fail`` after recording what was completed."""
    paths, units, counts = plan_inputs(inputs, opts)
    fs, done = prepare_store(store_url, spec, opts, paths, units)
    todo = [u for u in units if u.part_id not in done]
    if opts.workers > 1 or opts.scheduler:  # biggest first, so the workers finish together
        todo.sort(key=lambda u: _unit_bytes(u, counts), reverse=True)
    prog = Progress(parts_total=len(units), parts_done=len(done), parts_resumed=len(done))
    prog.samples = prog.resumed_samples = sum(int(a["num_samples"]) for a in done.values())
    job = Job(store_url, spec, opts.shard_size, opts.on_error, opts.fast_parse)

    def on_done(unit: Unit, result: tuple[dict, dict]) -> None:
        attrs, runtime = result
        prog.parts_done += 1
        prog.samples += int(attrs["num_samples"])
        prog.peak_rss_mb = max(prog.peak_rss_mb, runtime["peak_rss_mb"])
        if on_progress:
            on_progress(prog)

    if on_progress:
        on_progress(prog)
    try:
        execute(todo, functools.partial(run_part, job=job), on_done, opts.workers, opts.scheduler)
    finally:
        attrs = read_root(fs)
        attrs["summary"] = summarize(fs, units)
        write_root(fs, attrs)
    return attrs["summary"], prog
