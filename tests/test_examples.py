"""The PyTorch example trains on a real store through a DataLoader with worker processes."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from wayhome_prep.convert import ConvertOptions, convert
from wayhome_prep.specs import BuildSpec

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "train_torch.py"


def test_torch_example_trains_with_worker_processes(tmp_path, scenario_file, example_file):
    pytest.importorskip("torch", reason="torch is installed by `make test`; not a runtime dependency")
    store = tmp_path / "s"
    convert([str(scenario_file), str(example_file)], str(store), BuildSpec(), ConvertOptions())
    r = subprocess.run([sys.executable, str(EXAMPLE), str(store), "--steps", "4", "--batch", "4", "--workers", "2"],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    assert "step    1  loss" in r.stdout and "3 s: miss rate" in r.stdout
