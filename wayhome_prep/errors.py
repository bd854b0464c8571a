"""One hierarchy of domain errors.

Every error is a ``WayhomeError`` and also subclasses the builtin that fits, so callers
that catch ``ValueError`` / ``OSError`` keep working. Messages carry the values: the
file, the record index, the field and the shape or value that was wrong. Only the CLI
turns these into exit codes and one-line messages.
"""

from __future__ import annotations


class WayhomeError(Exception):
    """Base of every error this package raises on purpose."""


class SettingsError(WayhomeError, ValueError):
    """A build setting is invalid (names the setting and the value)."""


class MissingDependencyError(WayhomeError, ImportError):
    """An optional dependency (e.g. the Waymo protos) is not installed."""


class InputError(WayhomeError, OSError):
    """An input path, glob or URL could not be resolved or opened."""


class RecordError(WayhomeError, ValueError):
    """A record of an input file is unreadable or not a valid WOMD scenario.

    ``path`` and ``record`` (0-based index, or None when the file itself is bad) say where.
    """

    ends_file = False  # True when nothing after this record of the file can be read

    def __init__(self, path: str, record: int | None, problem: str):
        self.path = str(path)
        self.record = record
        self.problem = problem
        where = self.path if record is None else f"{self.path}, record {record}"
        super().__init__(f"{where}: {problem}")

    def __reduce__(self):  # picklable across Dask workers
        return (type(self), (self.path, self.record, self.problem))


class TruncatedFileError(RecordError):
    """The file ends in the middle of a record; nothing after it can be read."""

    ends_file = True


class CorruptRecordError(RecordError):
    """A record's data CRC32C does not match its bytes; the next record is still readable."""


class FramingError(CorruptRecordError):
    """A record's length header is corrupt (or the file is no TFRecord): the rest of the
    file cannot be framed."""

    ends_file = True


class NotWomdError(RecordError):
    """A record parses as neither a WOMD Scenario proto nor a WOMD tf.Example."""


class ScenarioError(WayhomeError, ValueError):
    """A scenario's arrays are inconsistent (names the field and the shape seen)."""


class StoreError(WayhomeError, OSError):
    """A store is missing, incomplete, or does not match the schema."""


class SettingsMismatchError(StoreError):
    """Resuming into a store that was built with different settings."""
