"""Timing of fsi.output.Progress (moved out of the test suite: no timing assertions in tests).

Prints the cost of one ``Progress.update`` call (median of repeats) and how often a
progress line comes out when the steps are slow after a burst of fast ones, with the real
clock. Run: ``.venv/bin/python benchmarks/bench_output.py``.
"""

from __future__ import annotations

import io
import statistics
import time

from fsi.output import Progress


def update_cost(n: int = 200_000, repeats: int = 5) -> list[float]:
    """Seconds per update() call, one figure per repeat."""
    out = []
    for _ in range(repeats):
        p = Progress(1e9, stream=io.StringIO(), interval_s=3600.0)
        t0 = time.perf_counter()
        for k in range(n):
            p.update(float(k), k)
        out.append((time.perf_counter() - t0) / n)
    return out


def lines_after_fast_start(sleep_s: float = 0.003) -> int:
    """Lines printed (interval 0.01 s) by 20 instant steps, then 80 steps of ``sleep_s``."""
    s = io.StringIO()
    p = Progress(1.0, stream=s, interval_s=0.01)
    for k in range(1, 21):
        p.update(k * 1e-3, k)
    for k in range(21, 101):
        time.sleep(sleep_s)
        p.update(k * 1e-3, k)
    return len(s.getvalue().splitlines())


def main() -> None:
    costs = update_cost()
    print(
        f"Progress.update: median {statistics.median(costs) * 1e6:.3f} us/call "
        f"(min {min(costs) * 1e6:.3f}, max {max(costs) * 1e6:.3f}; 200,000 calls x {len(costs)})"
    )
    print(f"lines after a fast start, 80 steps of 3 ms at 0.01 s: {lines_after_fast_start()}")


if __name__ == "__main__":
    main()
