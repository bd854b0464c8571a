"""Run every benchmark with its default sizes (``make bench``); results land in
``benchmarks/results/*.json`` and are summarised in docs/benchmarks.md.

    python benchmarks/run_all.py [--quick]
"""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
QUICK = {"bench_parse.py": ["--repeat", "15"], "bench_sample.py": ["--repeat", "4"],
         "bench_convert.py": ["--synthetic", "120", "--copies", "30"],
         "bench_reader.py": ["--scenarios", "150", "--epochs", "1"], "bench_coverage.py": ["--scenarios", "150"]}


def main() -> int:
    quick = "--quick" in sys.argv
    failed = []
    for name in ("bench_parse.py", "bench_sample.py", "bench_convert.py", "bench_reader.py", "bench_coverage.py"):
        print(f"\n=== {name} ===", flush=True)
        t = time.perf_counter()
        r = subprocess.run([sys.executable, str(HERE / name)] + (QUICK[name] if quick else []))
        print(f"({time.perf_counter() - t:.0f} s)", flush=True)
        if r.returncode:
            failed.append(name)
    if failed:
        print("failed:", ", ".join(failed))
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
