"""Timing of the geometry core: Umeyama, RANSAC-Umeyama, box corners and 2D boxes.

Usage: OMP_NUM_THREADS=2 .venv/bin/python tools/bench_geometry.py [--repeats 15]
Prints a markdown table of medians (wall and CPU milliseconds per call) over ``--repeats`` runs.
Inputs: an object-sized point cloud ~20 m away, a random rigid (or similarity) transform,
1 cm noise and 30 % outliers displaced by 1-4 m (RANSAC threshold 0.3 m, 200 hypotheses).
"""

from __future__ import annotations

import argparse
import os
import platform
import time


def _median_ms(fn, repeats: int) -> tuple[float, float]:
    """Median wall-clock and process-CPU milliseconds per call (CPU time is steadier on a
    shared machine; it also counts the time of any BLAS threads)."""
    import numpy as np

    fn()  # warm-up
    wall, cpu = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        fn()
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return float(np.median(wall) * 1e3), float(np.median(cpu) * 1e3)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=15)
    args = parser.parse_args()

    import numpy as np

    from plot_train.geometry.boxes import box2d_from_corners, box7_corners
    from plot_train.geometry.registration import ransac_umeyama, ransac_umeyama_batch, umeyama
    from plot_train.geometry.rotations import random_rotation

    rng = np.random.default_rng(0)
    rows = []
    for n in (200, 2000, 20000):
        R = random_rotation(rng)
        src = rng.normal(size=(n, 3)) * [2.0, 0.8, 1.0] + [1.0, 1.5, 20.0]
        for with_scale in (False, True):
            s = 1.2 if with_scale else 1.0
            dst = s * src @ R.T + [0.5, 0.0, 1.0] + rng.normal(scale=0.01, size=src.shape)
            out = rng.random(n) < 0.3
            dst[out] += rng.uniform(1, 4, size=(out.sum(), 3)) * rng.choice([-1, 1], size=(out.sum(), 3))
            kind = "Sim(3)" if with_scale else "SE(3)"
            t_u = _median_ms(lambda a=src, b=dst, ws=with_scale: umeyama(a, b, with_scale=ws), args.repeats)
            t_r = _median_ms(lambda a=src, b=dst, ws=with_scale: ransac_umeyama(a, b, with_scale=ws), args.repeats)
            reg = ransac_umeyama(src, dst, with_scale=with_scale)
            agree = float((reg.inliers == ~out).mean())
            rows.append((f"umeyama {kind}", n, t_u, ""))
            rows.append((f"ransac_umeyama {kind}, 200 hyp.", n, t_r, f"inlier mask agrees on {agree:.1%}"))
    # PLOT's object registrations: 12 frame pairs of one track registered to one reference
    # (300 tracked points, 60 hypotheses, threshold 0.25 m), pair by pair vs batched
    pairs = []
    for _ in range(12):
        R = random_rotation(rng)
        src = rng.normal(size=(300, 3)) * [1.8, 0.7, 0.9] + [2.0, 1.2, 15.0]
        dst = src @ R.T + [0.3, 0.0, 0.8] + rng.normal(scale=0.05, size=src.shape)
        dst[:60] += rng.uniform(0.5, 3.0, size=(60, 3))
        pairs.append((src, dst))
    seeds = list(range(len(pairs)))
    t_loop = _median_ms(lambda: [ransac_umeyama(a, b, threshold=0.25, iterations=60, seed=sd)
                                 for (a, b), sd in zip(pairs, seeds)], args.repeats)
    t_batch = _median_ms(lambda: ransac_umeyama_batch(pairs, threshold=0.25, iterations=60, seeds=seeds),
                         args.repeats)
    same = all(np.array_equal(x.inliers, y.inliers) for x, y in zip(
        [ransac_umeyama(a, b, threshold=0.25, iterations=60, seed=sd) for (a, b), sd in zip(pairs, seeds)],
        ransac_umeyama_batch(pairs, threshold=0.25, iterations=60, seeds=seeds)))
    rows.append(("12 x ransac_umeyama SE(3), 60 hyp., pair by pair", 300, t_loop, ""))
    rows.append(("ransac_umeyama_batch of the same 12 pairs", 300, t_batch,
                 f"{t_loop[0] / t_batch[0]:.2f}x faster (wall); inlier masks {'identical' if same else 'DIFFER'}"))
    K = np.array([[707.0, 0, 604.0], [0, 707.0, 180.0], [0, 0, 1]])
    boxes = np.c_[rng.uniform(-20, 20, (10000, 1)), np.full((10000, 1), 1.6), rng.uniform(2, 60, (10000, 1)),
                  np.tile([1.5, 1.7, 4.0], (10000, 1)), rng.uniform(-np.pi, np.pi, (10000, 1))]
    corners = box7_corners(boxes)
    rows.append(("box7_corners", 10000, _median_ms(lambda: box7_corners(boxes), args.repeats), ""))
    rows.append(("box2d_from_corners (near-plane clip)", 10000,
                 _median_ms(lambda: box2d_from_corners(corners, K, 1242, 375), args.repeats), ""))

    threads = {k: os.environ.get(k, "unset") for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS")}
    print(f"Machine: {platform.machine()}, {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.1f}; "
          f"Python {platform.python_version()}, numpy {np.__version__}; {threads}; "
          f"median of {args.repeats} runs.\n")
    print("| operation | N | median wall ms | median CPU ms | note |")
    print("|---|---:|---:|---:|---|")
    for name, n, (wall, cpu), note in rows:
        print(f"| {name} | {n:,} | {wall:.2f} | {cpu:.2f} | {note} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
