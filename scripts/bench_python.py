"""Python-side figures for the Python package (issue: Python API), measured in one run.

1. The overhead of a Python call over the Rust call it makes: the wall time of
   `pnlk.register` around the call against the `elapsed_ms` the Rust side measures inside it
   (subsampling, template, loop), at 1000 points, median over repeats.
2. Ray with 2 local workers over 64 pairs against the same pairs registered serially in this
   process, and whether the results are identical.

Run with a release build of the package (e.g. `maturin develop --release` in a venv that has
ray): `python scripts/bench_python.py [--pairs 64] [--repeats 30]`. Prints one JSON object.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "crates", "pnlk-py", "tests"))
from conftest import apply, chair, rigid  # noqa: E402  (the tests' shapes)

import pnlk  # noqa: E402


def pairs_of(n: int, points: int):
    out = []
    for i in range(n):
        g = rigid([np.sin(i), np.cos(i), 0.5], 5 + (i * 7) % 40, [0.01 * (i % 5), 0, 0.02])
        out.append((apply(g, chair(points, 100 + i)), chair(points, 200 + i)))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pairs", type=int, default=64)
    ap.add_argument("--repeats", type=int, default=30)
    ap.add_argument("--workers", type=int, default=2)
    a = ap.parse_args()

    source, template = pairs_of(1, 1000)[0]
    pnlk.register(source, template)  # warm-up: the model parsed, pages touched
    overhead = []
    for _ in range(a.repeats):
        t0 = time.perf_counter()
        r = pnlk.register(source, template)
        wall = (time.perf_counter() - t0) * 1e3
        overhead.append((wall - r.elapsed_ms) / r.elapsed_ms)
    rust_ms = statistics.median([pnlk.register(source, template).elapsed_ms for _ in range(5)])

    import ray
    from pnlk import distributed

    pairs = pairs_of(a.pairs, 1000)
    t0 = time.perf_counter()
    serial = [pnlk.register(s, t) for s, t in pairs]
    serial_s = time.perf_counter() - t0
    ray.init(num_cpus=a.workers, include_dashboard=False, log_to_driver=False)
    distributed.register_pairs(pairs[: a.workers * 2])  # warm-up: workers started
    t0 = time.perf_counter()
    remote = distributed.register_pairs(pairs)
    ray_s = time.perf_counter() - t0
    ray.shutdown()
    identical = all(np.array_equal(x.transform, y.transform) for x, y in zip(serial, remote))
    print(
        json.dumps(
            {
                "register_ms_rust": round(rust_ms, 2),
                "python_overhead_median": round(statistics.median(overhead), 4),
                "python_overhead_max": round(max(overhead), 4),
                "pairs": a.pairs,
                "serial_s": round(serial_s, 2),
                "ray_s": round(ray_s, 2),
                "ray_workers": a.workers,
                "ray_speedup": round(serial_s / ray_s, 2),
                "identical": identical,
            }
        )
    )


if __name__ == "__main__":
    main()
