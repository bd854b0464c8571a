"""One unit of work end to end: read its records -> build samples -> write its part.

``run_part`` is the whole semantics of a conversion; the serial executor maps it over the
plan and the Dask executor runs the same function on workers, so a Dask run equals the
serial one array for array.
"""

from __future__ import annotations

import resource
import time
from collections import Counter
from dataclasses import dataclass

from .errors import FramingError, MissingDependencyError, NotWomdError, RecordError, TruncatedFileError
from .io.tfrecord import iter_records
from .parse import detect_format, parse_record
from .plan import Unit
from .sample import ScenarioSamples
from .specs import BuildSpec
from .store.fs import StoreFS
from .store.writer import PartWriter

ON_ERROR = ("fail", "skip")
MAX_MESSAGES = 20


@dataclass(frozen=True)
class Job:
    """What every unit of a conversion shares."""

    store_url: str
    spec: BuildSpec
    shard_size: int
    on_error: str = "fail"
    fast_parse: bool = True


def error_reason(e: RecordError) -> str:
    if isinstance(e, TruncatedFileError):
        return "truncated_file"
    if isinstance(e, FramingError):
        return "bad_framing"
    if isinstance(e, NotWomdError):
        return "not_womd"
    if type(e).__name__ == "CorruptRecordError":
        return "corrupt_record"
    return "bad_scenario"


class Tally:
    """Counts that end up in the part's metadata (deterministic: no timings)."""

    def __init__(self):
        self.records = 0
        self.scenarios = 0
        self.tracks_to_predict = 0
        self.predict_written = 0
        self.extra_written = 0
        self.skipped: Counter = Counter()
        self.failed: Counter = Counter()
        self.messages: list[str] = []

    def fail(self, e: RecordError) -> None:
        self.failed[error_reason(e)] += 1
        if len(self.messages) < MAX_MESSAGES:
            self.messages.append(str(e))

    def as_dict(self) -> dict:
        return {"records": self.records, "scenarios": self.scenarios,
                "tracks_to_predict": self.tracks_to_predict,
                "predict_written": self.predict_written, "extra_written": self.extra_written,
                "skipped": dict(sorted(self.skipped.items())),
                "records_failed": dict(sorted(self.failed.items())), "errors": self.messages}


def unit_records(unit: Unit, tally: Tally, on_error: str):
    """(index, bytes) of the unit's readable records; CRC failures skip one record, framing
    failures end the file (each counted; raised under ``fail``)."""
    start = unit.start
    while True:
        try:
            for idx, data in iter_records(unit.path, start, unit.stop):
                yield idx, data
            return
        except RecordError as e:
            if on_error == "fail":
                raise
            tally.fail(e)
            if e.ends_file or e.record is None:
                return
            start = e.record + 1
            if unit.stop is not None and start >= unit.stop:
                return


def run_part(unit: Unit, job: Job) -> tuple[dict, dict]:
    """Convert one unit; returns (part attributes as stored, runtime facts: seconds, peak RSS)."""
    t0 = time.perf_counter()
    writer = PartWriter(StoreFS(job.store_url), unit.part_id, job.spec, job.shard_size)
    tally = Tally()
    try:
        for idx, data in unit_records(unit, tally, job.on_error):
            tally.records += 1
            try:
                fmt = unit.fmt or detect_format(data, unit.path, idx)
                scn = parse_record(data, fmt, unit.path, idx, fast=job.fast_parse)
            except MissingDependencyError:
                raise
            except RecordError as e:
                if job.on_error == "fail":
                    raise
                tally.fail(e)
                continue
            tally.scenarios += 1
            samples = ScenarioSamples(scn, job.spec, reuse_buffers=True)  # the writer copies
            tally.tracks_to_predict += int(scn.predict_indices.size)
            tally.skipped.update(samples.skipped)
            for k in range(len(samples)):
                writer.add(samples.build(k))
                if samples.selection.is_predict[k]:
                    tally.predict_written += 1
                else:
                    tally.extra_written += 1
        attrs = writer.close({"unit": unit.to_dict(), "stats": tally.as_dict()})
    except BaseException:
        writer.abort()
        raise
    runtime = {"seconds": time.perf_counter() - t0,
               "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0}
    return attrs, runtime
