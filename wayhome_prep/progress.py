"""A dependency-free progress line on stderr: a bar on a terminal, periodic lines in logs."""

from __future__ import annotations

import sys
import time


def _fmt_time(s: float) -> str:
    s = max(0, int(s))
    return f"{s // 3600:d}:{s % 3600 // 60:02d}:{s % 60:02d}" if s >= 3600 else f"{s // 60:d}:{s % 60:02d}"


class ProgressLine:
    """``update(done, total, **counters)``; ``close()`` ends the line."""

    def __init__(self, label: str, unit: str = "items", stream=None, every_s: float = 2.0,
                 enabled: bool = True):
        self.label = label
        self.unit = unit
        self.stream = stream or sys.stderr
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self.every_s = every_s if not self.tty else 0.1
        self.enabled = enabled
        self.t0 = time.perf_counter()
        self.last = 0.0
        self.shown = False

    def update(self, done: int, total: int, rate_count: int | None = None, rate_unit: str = "",
               base_done: int = 0, extra: str = "", force: bool = False) -> None:
        if not self.enabled:
            return
        now = time.perf_counter()
        if not force and now - self.last < self.every_s and done < total:
            return
        self.last = now
        elapsed = now - self.t0
        frac = done / total if total else 1.0
        width = 24
        bar = "#" * int(width * frac) + "-" * (width - int(width * frac))
        fresh = done - base_done
        eta = elapsed / fresh * (total - done) if fresh > 0 and done < total else 0.0
        rate = f" {rate_count / elapsed:.0f} {rate_unit}/s" if rate_count is not None and elapsed > 0 else ""
        text = (f"{self.label} [{bar}] {done}/{total} {self.unit}{rate}"
                f" elapsed {_fmt_time(elapsed)} eta {_fmt_time(eta)}{extra}")
        if self.tty:
            self.stream.write("\r" + text + "\x1b[K")
        else:
            self.stream.write(text + "\n")
        self.stream.flush()
        self.shown = True

    def close(self) -> None:
        if self.enabled and self.shown and self.tty:
            self.stream.write("\n")
            self.stream.flush()
