#!/usr/bin/env python
"""Time per image of measuring against only decoding the same files.

Usage::

    python scripts/bench_speed.py                 # 12 phantoms of ~2000x2500 px (0.1 mm)
    python scripts/bench_speed.py --images DIR    # your own files
    python scripts/bench_speed.py --real ../shared/data/real

Reports, per image: decode time, decode + measure time with one worker (in
this process, after a warm-up image so that start-up and JIT compilation are
excluded), their ratio (target: at most 2), and the wall time of a batch
with every core against one worker (the speed-up).
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
import warnings
from pathlib import Path

from xrayjoints.batch import find_images, run_batch
from xrayjoints.io import load_radiograph
from xrayjoints.measure import measure
from xrayjoints.synth import make_phantom, write_image


def _phantom_dir(n: int, spacing: float) -> Path:
    tmp = Path(tempfile.mkdtemp(prefix="xj-speed-"))
    for i in range(n):
        ph = make_phantom(9000 + i, preset="realistic", spacing_mm=spacing)
        write_image(tmp / f"p{i:03d}", ph.pixels, "png16", ph.spacing_mm, ph.side)
    return tmp


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--images", help="folder of images (default: phantoms)")
    ap.add_argument("--real", help="the shared real set (uses its dha and rsna images)")
    ap.add_argument("-n", type=int, default=12, help="phantoms to make (default 12)")
    ap.add_argument("--spacing", type=float, default=0.1, help="phantom pixel size, mm")
    ap.add_argument("--repeat", type=int, default=2, help="timing repeats (best is kept)")
    args = ap.parse_args(argv)
    if args.real:
        items, _ = find_images(
            [Path(args.real) / "dha" / "images", Path(args.real) / "rsna" / "images"]
        )
    else:
        folder = Path(args.images) if args.images else _phantom_dir(args.n, args.spacing)
        items, _ = find_images([folder])
    paths = [i.path for i in items]
    warnings.simplefilter("ignore")
    measure(load_radiograph(paths[0]))  # warm-up: imports, numba compilation
    decode, full = [], []
    for p in paths:
        best_d = best_f = float("inf")
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            rg = load_radiograph(p)
            t1 = time.perf_counter()
            measure(rg)
            t2 = time.perf_counter()
            best_d = min(best_d, t1 - t0)
            best_f = min(best_f, t2 - t0)
        decode.append(best_d)
        full.append(best_f)
    shape = load_radiograph(paths[0]).shape
    md, mf = statistics.median(decode), statistics.median(full)
    print(f"{len(paths)} images, e.g. {shape[1]}x{shape[0]} px")
    print(f"decode only        : {1000 * md:7.1f} ms/image (median)")
    print(f"decode + measure   : {1000 * mf:7.1f} ms/image (median, one worker)")
    print(f"ratio              : {mf / md:7.2f} x decode (target <= 2)")
    cores = os.cpu_count() or 1
    times = {}
    for workers in sorted({1, cores}):
        with tempfile.TemporaryDirectory() as out:
            t0 = time.perf_counter()
            run_batch(items, out, workers=workers, overlays=False, progress=False)
            times[workers] = time.perf_counter() - t0
        print(
            f"batch, {workers} worker(s): {times[workers]:7.2f} s for {len(items)} images "
            f"({len(items) / times[workers]:.2f} images/s)"
        )
    if cores > 1:
        print(f"speed-up with {cores} workers: {times[1] / times[cores]:.2f} x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
