"""The progress line of a sweep: points done, failed, rate and ETA."""

import math
import sys
import time


class Progress:
    """Points done, failed, rate and ETA on a stream (stderr): one line redrawn on a terminal,
    a new line every 10 % (or 30 s) otherwise."""

    def __init__(self, total, stream=None, enabled=True):
        self.total, self.done, self.failed = total, 0, 0
        self.stream = stream or sys.stderr
        self.enabled = enabled and total > 0
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self.start = self._last = time.perf_counter()
        self._last_done = 0

    def update(self, n, failed):
        self.done += n
        self.failed += failed
        if not self.enabled:
            return
        now = time.perf_counter()
        if self.tty or self.done == self.total or self.done - self._last_done >= self.total / 10 \
                or now - self._last >= 30:
            self._last, self._last_done = now, self.done
            self.stream.write(("\r" if self.tty else "") + self.line(now) + ("" if self.tty else "\n"))
            self.stream.flush()

    def line(self, now=None):
        elapsed = (now or time.perf_counter()) - self.start
        rate = self.done / elapsed if elapsed > 0 else 0.0
        eta = (self.total - self.done) / rate if rate > 0 else math.inf
        width = 24
        bar = "#" * int(width * self.done / self.total) if self.total else ""
        return (f"[{bar:<{width}}] {self.done}/{self.total} points, {self.failed} failed, {rate:.3g} points/s, "
                f"ETA {_duration(eta)}")

    def close(self):
        if self.enabled and self.tty:
            self.stream.write("\n")
            self.stream.flush()


def _duration(s):
    if not math.isfinite(s):
        return "?"
    s = int(round(s))
    return f"{s // 3600}h{s % 3600 // 60:02d}m" if s >= 3600 else f"{s // 60}m{s % 60:02d}s" if s >= 60 else f"{s}s"


