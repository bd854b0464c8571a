"""TFRecord files: resolve inputs, read and write records. The only tensorflow import.

A TFRecord is a sequence of ``uint64 length | uint32 masked_crc32c(length) | data |
uint32 masked_crc32c(data)``. Local files are framed here in Python (google-crc32c makes
the CRC checks run at several GB/s, faster than ``tf.data``); TensorFlow is imported only
for URLs (``gs://``, ``ram://``, ...) that its file system understands, and only to open
and list them.
"""

from __future__ import annotations

import glob as _glob
import os
import struct
from collections.abc import Iterator, Sequence
from typing import BinaryIO

import google_crc32c

from ..errors import CorruptRecordError, FramingError, InputError, TruncatedFileError

_HEADER = struct.Struct("<QI")
_MASK_DELTA = 0xA282EAD8
# WOMD records are ~0.2-5 MB; anything beyond this is a broken length header, not data.
MAX_RECORD_BYTES = 1 << 31


def masked_crc32c(data: bytes) -> int:
    crc = google_crc32c.value(data)
    return (((crc >> 15) | (crc << 17)) + _MASK_DELTA) & 0xFFFFFFFF


def is_url(path: str) -> bool:
    return "://" in path and not path.startswith("file://")


def _local(path: str) -> str:
    return path[len("file://"):] if path.startswith("file://") else path


def _tf_gfile():
    import tensorflow as tf  # noqa: PLC0415 - heavy; URLs only

    return tf.io.gfile


def open_binary(path: str) -> BinaryIO:
    """Open a local path or a TensorFlow-file-system URL for binary reading."""
    if is_url(path):
        try:
            return _tf_gfile().GFile(path, "rb")
        except Exception as e:  # TF raises its own NotFoundError etc.
            raise InputError(f"{path}: cannot open ({type(e).__name__}: {e})") from None
    try:
        return open(_local(path), "rb")
    except OSError as e:
        raise InputError(f"{path}: cannot open ({e.strerror or e})") from None


def file_size(path: str) -> int:
    if is_url(path):
        return int(_tf_gfile().stat(path).length)
    return os.path.getsize(_local(path))


def expand_inputs(inputs: Sequence[str]) -> list[str]:
    """Files, directories and globs -> sorted unique paths. A directory means its regular
    files whose name contains "tfrecord" (as every WOMD shard's does); use a glob for others.

    The order is deterministic (sorted within each argument, arguments in the order given),
    because the store's part ids follow it.
    """
    out: list[str] = []
    for arg in inputs:
        arg = str(arg)
        if is_url(arg):
            found = _expand_url(arg)
        else:
            found = _expand_local(_local(arg))
        if not found:
            raise InputError(f"{arg}: no input files found")
        out.extend(p for p in found if p not in out)
    return out


def _is_record_name(name: str) -> bool:
    return not name.startswith(".") and "tfrecord" in name.lower() and not name.endswith(".tmp")


def _expand_local(arg: str) -> list[str]:
    if os.path.isdir(arg):
        names = sorted(n for n in os.listdir(arg) if _is_record_name(n))
        return [os.path.join(arg, n) for n in names if os.path.isfile(os.path.join(arg, n))]
    if any(c in arg for c in "*?["):
        return sorted(p for p in _glob.glob(arg) if os.path.isfile(p))
    if os.path.isfile(arg):
        return [arg]
    raise InputError(f"{arg}: no such file or directory")


def _expand_url(arg: str) -> list[str]:
    gfile = _tf_gfile()
    try:
        if any(c in arg for c in "*?["):
            return sorted(gfile.glob(arg))
        if gfile.isdir(arg):
            base = arg.rstrip("/")
            return [f"{base}/{n}" for n in sorted(gfile.listdir(arg))
                    if _is_record_name(n) and not gfile.isdir(f"{base}/{n}")]
        if gfile.exists(arg):
            return [arg]
    except Exception as e:
        raise InputError(f"{arg}: cannot list ({type(e).__name__}: {e})") from None
    raise InputError(f"{arg}: no such file or directory")


def _read_exact(f: BinaryIO, n: int) -> bytes:
    data = f.read(n)
    if len(data) == n or not data:
        return data
    chunks = [data]  # file objects of remote file systems may return short reads
    got = len(data)
    while got < n:
        more = f.read(n - got)
        if not more:
            break
        chunks.append(more)
        got += len(more)
    return b"".join(chunks)


def _read_header(f: BinaryIO, path: str, index: int) -> int | None:
    """Length of record ``index``, or None at a clean end of file."""
    head = _read_exact(f, _HEADER.size)
    if not head:
        return None
    if len(head) < _HEADER.size:
        raise TruncatedFileError(
            path, index, f"file ends inside the record header ({len(head)} of 12 bytes)"
        )
    length, length_crc = _HEADER.unpack(head)
    if masked_crc32c(head[:8]) != length_crc or length > MAX_RECORD_BYTES:
        raise FramingError(
            path, index,
            "bad length header (CRC mismatch): not a TFRecord file, or corrupted; "
            "the rest of the file cannot be read",
        )
    return length


def iter_records(
    path: str, start: int = 0, stop: int | None = None, verify: bool = True
) -> Iterator[tuple[int, bytes]]:
    """Yield ``(record_index, data)`` for records ``start <= index < stop``.

    Raises TruncatedFileError / CorruptRecordError naming the file and record. A data CRC
    mismatch is raised *after* the framing is known, so a caller that catches it may keep
    iterating a fresh iterator from ``index + 1``.
    """
    with open_binary(path) as f:
        index = 0
        while stop is None or index < stop:
            length = _read_header(f, path, index)
            if length is None:
                return
            if index < start:
                f.seek(length + 4, os.SEEK_CUR)
                index += 1
                continue
            body = _read_exact(f, length + 4)
            if len(body) < length + 4:
                raise TruncatedFileError(
                    path, index,
                    f"file ends inside the record ({len(body)} of {length + 4} bytes)",
                )
            if index >= start:
                data = body[:length]
                if verify and masked_crc32c(data) != struct.unpack_from("<I", body, length)[0]:
                    raise CorruptRecordError(path, index, "data CRC32C mismatch (corrupted record)")
                yield index, data
            index += 1


def scan_records(path: str) -> tuple[int, Exception | None]:
    """(number of complete records, the framing error that stopped the scan or None), from
    the headers alone (seeks over the data of local files; CRCs of data are not checked)."""
    n = 0
    with open_binary(path) as f:
        size = file_size(path)
        pos = 0
        while True:
            try:
                length = _read_header(f, path, n)
            except (TruncatedFileError, FramingError) as e:
                return n, e
            if length is None:
                return n, None
            pos += _HEADER.size + length + 4
            if pos > size:
                got = size - (pos - length - 4)
                return n, TruncatedFileError(
                    path, n, f"file ends inside the record ({got} of {length + 4} bytes)")
            f.seek(pos)
            n += 1


def count_records(path: str) -> int:
    """Number of records; raises the framing error of a truncated or corrupted file."""
    n, err = scan_records(path)
    if err is not None:
        raise err
    return n


def frame_record(data: bytes) -> bytes:
    head = struct.pack("<Q", len(data))
    return head + struct.pack("<I", masked_crc32c(head)) + data + struct.pack("<I", masked_crc32c(data))


def write_records(path: str, records: Sequence[bytes] | Iterator[bytes]) -> int:
    """Write records to a local path or TF URL; returns the number written."""
    n = 0
    if is_url(path):
        with _tf_gfile().GFile(path, "wb") as f:
            for r in records:
                f.write(frame_record(r))
                n += 1
        return n
    tmp = _local(path) + ".tmp"
    with open(tmp, "wb") as f:
        for r in records:
            f.write(frame_record(r))
            n += 1
    os.replace(tmp, _local(path))
    return n
