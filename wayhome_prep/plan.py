"""Planning the work: inputs -> units, one unit per part of the store. Pure arithmetic.

A unit is a range of records of one input file. Its part id is derived from the file's
position in the (sorted) input list and the range, so a rerun with the same inputs and
settings plans the same parts and resumes where it stopped.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

DEFAULT_RECORDS_PER_PART = 128


@dataclass(frozen=True)
class Unit:
    """Records ``start <= i < stop`` of ``path`` (stop None: to the end of the file)."""

    part_id: str
    path: str
    file_index: int
    start: int
    stop: int | None
    fmt: str | None = None  # forced format; None = detected from the file's first record

    def to_dict(self) -> dict:
        return asdict(self)

    @staticmethod
    def from_dict(d: dict) -> "Unit":
        return Unit(**d)


def part_id(file_index: int, start: int) -> str:
    return f"f{file_index:05d}-r{start:07d}"


def plan_units(paths: list[str], counts: dict[str, int | None], records_per_part: int | None = None,
               limit: int | None = None, fmt: str | None = None) -> list[Unit]:
    """Split every file into units of ``records_per_part`` records (whole files when the count
    is unknown, e.g. for URLs). ``limit`` keeps only the first ``limit`` records overall."""
    per = records_per_part or DEFAULT_RECORDS_PER_PART
    if per < 1:
        raise ValueError(f"records per part {per}: must be >= 1")
    units: list[Unit] = []
    left = limit
    for i, path in enumerate(paths):
        if left is not None and left <= 0:
            break
        n = counts.get(path)
        if n is None:  # unknown length: one unit, limited by the stop only
            stop = left
            units.append(Unit(part_id(i, 0), path, i, 0, stop, fmt))
            if left is not None:
                left = 0  # the rest of the budget is spent here (length unknown)
            continue
        if left is not None:
            n = min(n, left)
            left -= n
        for start in range(0, n, per):
            units.append(Unit(part_id(i, start), path, i, start, min(start + per, n), fmt))
        if n == 0:
            units.append(Unit(part_id(i, 0), path, i, 0, 0, fmt))
    return units
