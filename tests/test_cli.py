"""The command line: instant help, one-line errors (never a traceback), the commands."""

from __future__ import annotations

import subprocess
import sys
import time

import pytest
from click.testing import CliRunner

from tests.conftest import small_scene, write_scenarios
from wayhome_prep import __version__
from wayhome_prep.cli import main
from wayhome_prep.io.tfrecord import write_records

CLI = [sys.executable, "-m", "wayhome_prep.cli"]


def run(*args):
    return CliRunner().invoke(main, list(args), catch_exceptions=False)


def test_help_and_version_are_instant():
    t = time.perf_counter()
    r = subprocess.run(CLI + ["--help"], capture_output=True, text=True)
    assert r.returncode == 0 and "convert" in r.stdout and "coverage-report" in r.stdout
    r = subprocess.run(CLI + ["--version"], capture_output=True, text=True)
    assert r.stdout.strip() == f"wayhome-prep, version {__version__}"
    assert time.perf_counter() - t < 5  # no tensorflow / dask / cv2 import behind --help
    code = "import sys, wayhome_prep.cli; print(sorted(m for m in ('tensorflow','cv2','dask','zarr','matplotlib') if m in sys.modules))"
    assert subprocess.run([sys.executable, "-c", code], capture_output=True, text=True).stdout.strip() == "[]"


@pytest.fixture()
def inputs(tmp_path):
    return write_scenarios(tmp_path / "in.tfrecord", [small_scene(seed=i, scenario_id=f"{i:016x}").build()
                                                      for i in range(3)])


def test_convert_inspect_validate_render(inputs, tmp_path):
    store = tmp_path / "s"
    r = run("convert", str(inputs), "-o", str(store), "--workers", "1", "-q")
    assert r.exit_code == 0, r.output
    assert "9 samples" in r.output and "tracks to predict: 9 = 9 written + 0 skipped" in r.output
    r = run("inspect", str(store))
    assert r.exit_code == 0 and "samples    9" in r.output and "KB per sample" in r.output
    r = run("inspect", str(store), "--json")
    assert '"samples": 9' in r.output
    r = run("validate", str(store))
    assert r.exit_code == 0 and "valid" in r.output
    png = tmp_path / "x.png"
    r = run("render", str(store), "-i", "2", "-o", str(png))
    assert r.exit_code == 0 and png.stat().st_size > 10_000


def test_convert_options_reach_the_spec(inputs, tmp_path):
    store = tmp_path / "t"
    r = run("convert", str(inputs), "-o", str(store), "--workers", "1", "-q", "--time-scales", "3:4,5:2,8:1",
            "--grid", "128", "--target", "onehot", "--horizons", "3,5,8")
    assert r.exit_code == 0, r.output
    from wayhome_prep.reader import open_store

    ds = open_store(str(store))
    spec = ds.config["spec"]
    assert spec["scaling"]["mode"] == "time" and spec["scaling"]["time_table"] == [[3.0, 4.0], [5.0, 2.0], [8.0, 1.0]]
    assert ds[0]["topview"].shape == (3, 27, 128, 128) and spec["target"]["kind"] == "onehot"


@pytest.mark.parametrize("args, message", [
    (["convert", "nope.tfrecord", "-o", "X"], "error: nope.tfrecord: no such file or directory"),
    (["convert", "IN", "-o", "X", "--horizons", "3,4.55"], "error: horizons = 4.55: a horizon must be a multiple of 0.1 s"),
    (["convert", "IN", "-o", "X", "--scaling", "time", "--horizons", "4"],
     "error: scaling.time_table has no entry for horizon 4 s"),
    (["convert", "IN", "-o", "X", "--grid", "big"], "error: --grid 'big': expected N or HxW"),
    (["convert", "IN", "-o", "X", "--config", "fancy"], "error: config 'fancy': no such preset"),
    (["inspect", "NOSTORE"], "error: NOSTORE: not a store (no zarr.json)"),
])
def test_bad_settings_and_paths(inputs, tmp_path, args, message):
    args = [str(inputs) if a == "IN" else str(tmp_path / "x") if a == "X" else a for a in args]
    args = [a if a != "NOSTORE" else str(tmp_path / "nostore") for a in args]
    message = message.replace("NOSTORE", str(tmp_path / "nostore"))
    r = subprocess.run(CLI + args, capture_output=True, text=True, cwd=tmp_path)
    assert r.returncode == 1, r.stderr
    assert r.stderr.strip().splitlines()[-1].startswith(message), r.stderr
    assert "Traceback" not in r.stderr


def _bad_files(tmp_path, inputs):
    raw = inputs.read_bytes()
    cut = tmp_path / "truncated.tfrecord"
    cut.write_bytes(raw[:-100])
    flip = bytearray(raw)
    flip[200] ^= 0xFF
    crc = tmp_path / "corrupt.tfrecord"
    crc.write_bytes(bytes(flip))
    junk = tmp_path / "junk.tfrecord"
    write_records(str(junk), [b"\x08\x96\x01 definitely not a scenario"])
    return {"truncated": (cut, "truncated.tfrecord, record 2: file ends inside the record"),
            "corrupt": (crc, "corrupt.tfrecord, record 0: data CRC32C mismatch"),
            "not_womd": (junk, "junk.tfrecord, record 0: not a WOMD record")}


@pytest.mark.parametrize("case", ["truncated", "corrupt", "not_womd"])
def test_bad_input_one_line_errors(inputs, tmp_path, case):
    path, message = _bad_files(tmp_path, inputs)[case]
    r = subprocess.run(CLI + ["convert", str(path), "-o", str(tmp_path / "s"), "--workers", "1", "-q"],
                       capture_output=True, text=True)
    assert r.returncode == 1
    assert "Traceback" not in r.stderr
    last = r.stderr.strip().splitlines()[-1]
    assert last.startswith("error: ") and message in last, r.stderr


def test_skip_policy_reports_losses(inputs, tmp_path):
    bad = _bad_files(tmp_path, inputs)
    args = [str(inputs)] + [str(p) for p, _ in bad.values()]
    r = subprocess.run(CLI + ["convert", *args, "-o", str(tmp_path / "s"), "--workers", "1", "-q",
                              "--on-error", "skip"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert "records lost: corrupt_record: 1, not_womd: 1, truncated_file: 1" in r.stdout
    assert "truncated.tfrecord, record 2" in r.stdout


def test_missing_waymo_protos(tmp_path, inputs):
    """Without the protos, a Scenario-format input fails with the install command."""
    blocker = tmp_path / "site"
    blocker.mkdir()
    (blocker / "sitecustomize.py").write_text(
        "import sys\n"
        "class _Block:\n"
        "    def find_spec(self, name, path=None, target=None):\n"
        "        if name == 'waymo_open_dataset' or name.startswith('waymo_open_dataset.'):\n"
        "            raise ImportError('blocked for the test')\n"
        "sys.meta_path.insert(0, _Block())\n")
    import os

    env = dict(os.environ, PYTHONPATH=str(blocker) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    r = subprocess.run(CLI + ["convert", str(inputs), "-o", str(tmp_path / "s"), "--workers", "1", "-q"],
                       capture_output=True, text=True, env=env)
    assert r.returncode == 1 and "Traceback" not in r.stderr, r.stderr
    assert "pip install --no-deps waymo-open-dataset-tf-2-12-0==1.6.7" in r.stderr
