"""cyclictest (rt-tests) as the timing baseline: run it in the environment under test, at the
controller's interval, priority and CPU, and read its latency histogram (1 us buckets)."""

from __future__ import annotations

import re
import subprocess
from dataclasses import dataclass, field

import numpy as np

HIST_MAX_US = 20000  # cyclictest -h: buckets of 1 us up to 20 ms; later wake-ups are overflows


@dataclass
class LatencyBaseline:
    """Wake-up latency of cyclictest at `interval_us` [us]: percentiles and the histogram."""

    interval_us: int
    loops: int
    p50_us: float
    p99_us: float
    p999_us: float
    max_us: float
    overflows: int
    buckets_us: np.ndarray = field(default_factory=lambda: np.zeros(0))  # latency of bucket
    counts: np.ndarray = field(default_factory=lambda: np.zeros(0))  # samples in it
    text: str = ""  # cyclictest's output, as read

    def fraction_above(self, threshold_us: float) -> float:
        """Fraction of wake-ups later than `threshold_us` (overflows count as later)."""
        total = float(self.counts.sum())
        return float(self.counts[self.buckets_us > threshold_us].sum()) / total if total else 0.0


def _from_histogram(
    buckets: np.ndarray,
    hist: np.ndarray,
    interval_us: int,
    loops: int,
    max_us: float,
    overflows: int,
    text: str,
) -> LatencyBaseline:
    cdf = np.cumsum(hist) / hist.sum()

    def pct(q: float) -> float:
        return float(buckets[int(np.searchsorted(cdf, q))])

    return LatencyBaseline(
        interval_us, loops, pct(0.5), pct(0.99), pct(0.999), max_us, overflows, buckets, hist, text
    )


def pool(a: LatencyBaseline, b: LatencyBaseline) -> LatencyBaseline:
    """One baseline of two runs at the same interval: their histograms added."""
    if a.interval_us != b.interval_us:
        raise ValueError(f"cannot pool cyclictest at {a.interval_us} and {b.interval_us} us")
    buckets = np.union1d(a.buckets_us, b.buckets_us)
    hist = np.zeros(buckets.size)
    for x in (a, b):
        np.add.at(hist, np.searchsorted(buckets, x.buckets_us), x.counts)
    return _from_histogram(
        buckets,
        hist,
        a.interval_us,
        a.loops + b.loops,
        max(a.max_us, b.max_us),
        a.overflows + b.overflows,
        a.text + b.text,
    )


def parse_histogram(text: str, interval_us: int, loops: int) -> LatencyBaseline:
    """Percentiles from `cyclictest -h N` output (lines 'bucket_us count', one thread)."""
    counts: dict[int, int] = {}
    for line in text.splitlines():
        m = re.match(r"^(\d+)\s+(\d+)\s*$", line)
        if m:
            counts[int(m.group(1))] = int(m.group(2))
    over = re.search(r"# Histogram Overflows: (\d+)", text)
    mx = re.search(r"# Max Latencies: (\d+)", text)
    if not counts or mx is None:
        raise RuntimeError(f"cannot parse cyclictest output:\n{text[-2000:]}")
    buckets = np.array(sorted(counts))
    hist = np.array([counts[b] for b in buckets], dtype=float)
    overflows = int(over.group(1)) if over else 0
    # Overflows are beyond the last bucket: count them at the maximum, never drop them.
    buckets = np.append(buckets, int(mx.group(1)))
    hist = np.append(hist, overflows)
    return _from_histogram(buckets, hist, interval_us, loops, float(mx.group(1)), overflows, text)


def measure(
    interval_us: int = 2000, loops: int = 2500, priority: int = 80, cpu: int | None = None
) -> LatencyBaseline:
    """Runs cyclictest once: SCHED_FIFO `priority` where permitted, mlockall, one thread (pinned
    to `cpu` if given), histogram of 1 us buckets."""
    cmd = ["cyclictest", "-m", "-q", "-p", str(priority), "-i", str(interval_us), "-l", str(loops)]
    cmd += ["-h", str(HIST_MAX_US), "-t", "1"]
    if cpu is not None:
        cmd += ["-a", str(cpu)]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=loops * interval_us / 1e6 + 60)
    if r.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed ({r.returncode}): {r.stderr.strip()}")
    return parse_histogram(r.stdout, interval_us, loops)
