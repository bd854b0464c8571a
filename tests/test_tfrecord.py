"""TFRecord framing: reading, writing, resolving inputs, and every kind of broken file."""

from __future__ import annotations

import pytest

from wayhome_prep.errors import CorruptRecordError, FramingError, InputError, TruncatedFileError
from wayhome_prep.io.tfrecord import (
    count_records,
    expand_inputs,
    iter_records,
    scan_records,
    write_records,
)

RECORDS = [b"alpha", b"", b"x" * 1000, bytes(range(256))]


@pytest.fixture()
def good(tmp_path):
    p = tmp_path / "good.tfrecord"
    write_records(str(p), RECORDS)
    return p


def test_round_trip_and_ranges(good):
    assert [d for _, d in iter_records(str(good))] == RECORDS
    assert [i for i, _ in iter_records(str(good), 1, 3)] == [1, 2]
    assert count_records(str(good)) == 4
    assert scan_records(str(good)) == (4, None)


def test_real_files_are_tfrecords(scenario_file, example_file):
    assert count_records(str(scenario_file)) == 1
    assert count_records(str(example_file)) == 1


def test_truncated_file(good, tmp_path):
    bad = tmp_path / "cut.tfrecord"
    bad.write_bytes(good.read_bytes()[:-10])
    with pytest.raises(TruncatedFileError, match=r"cut\.tfrecord, record 3: file ends inside the record"):
        list(iter_records(str(bad)))
    n, err = scan_records(str(bad))
    assert n == 3 and isinstance(err, TruncatedFileError) and err.record == 3 and err.ends_file
    bad.write_bytes(good.read_bytes() + b"\x01\x02\x03")
    with pytest.raises(TruncatedFileError, match="record 4: file ends inside the record header"):
        list(iter_records(str(bad)))


def test_corrupted_record_is_recoverable(good, tmp_path):
    raw = bytearray(good.read_bytes())
    raw[12 + 2] ^= 0xFF  # a data byte of record 0
    bad = tmp_path / "flip.tfrecord"
    bad.write_bytes(bytes(raw))
    with pytest.raises(CorruptRecordError, match=r"flip\.tfrecord, record 0: data CRC32C mismatch") as e:
        list(iter_records(str(bad)))
    assert not e.value.ends_file
    assert [i for i, _ in iter_records(str(bad), 1)] == [1, 2, 3]  # the rest is readable


def test_not_a_tfrecord(tmp_path):
    p = tmp_path / "notes.tfrecord"
    p.write_text("this is not a TFRecord file at all")
    with pytest.raises(FramingError, match=r"notes\.tfrecord, record 0: bad length header"):
        list(iter_records(str(p)))
    assert scan_records(str(p))[0] == 0


def test_expand_inputs(tmp_path, good):
    d = tmp_path / "dir"
    d.mkdir()
    for name in ("b.tfrecord-00001-of-00002", "a.tfrecord-00000-of-00002", "README.md", ".hidden.tfrecord"):
        (d / name).write_bytes(good.read_bytes())
    got = expand_inputs([str(d)])
    assert [p.rsplit("/", 1)[1] for p in got] == ["a.tfrecord-00000-of-00002", "b.tfrecord-00001-of-00002"]
    assert expand_inputs([str(d / "*.md")]) == [str(d / "README.md")]
    assert expand_inputs([str(good), str(good)]) == [str(good)]
    with pytest.raises(InputError, match="no such file"):
        expand_inputs([str(tmp_path / "missing.tfrecord")])
    with pytest.raises(InputError, match="no input files"):
        expand_inputs([str(tmp_path / "*.nothing")])


def test_tensorflow_file_system_urls(good):
    """URLs go through TensorFlow's file system (ram:// needs no network)."""
    url = "ram://wayhome-test/records.tfrecord"
    write_records(url, RECORDS)
    assert expand_inputs(["ram://wayhome-test/"]) == [url]
    assert [d for _, d in iter_records(url)] == RECORDS
    assert [i for i, _ in iter_records(url, 2)] == [2, 3]
    assert count_records(url) == 4
