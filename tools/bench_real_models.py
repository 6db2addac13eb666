"""Benchmark of the real-model adapters' own cost (not the models'): prints markdown tables (medians).

No real weights exist on the build machines, so the models are the tiny random ones the tests
build (tests/perception/test_real_adapters.py); what is timed is everything around them: the
processors' resizing, post-processing back to 1242 x 375, mask clipping, NMS, depth resizing,
and the chunked tracking scheduler with a trivial runner. Real-model inference time adds to
these and depends on the GPU; measure it with your weights and ``--weights DIR``.

    OMP_NUM_THREADS=2 .venv/bin/python tools/bench_real_models.py --repeats 5
    OMP_NUM_THREADS=2 .venv/bin/python tools/bench_real_models.py --weights DIR   # real models, if you have them
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
DATA = ROOT.parent / "shared" / "data" / "kitti_object_tiny" / "training"


def median_time(fn, repeats: int) -> float:
    fn()  # warm-up (first call allocates)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def load_frames(n: int):
    import cv2

    from plot_train.data.frames import Frame

    paths = sorted((DATA / "image_2").glob("*.png"))[:n]
    if not paths:
        raise SystemExit(f"no KITTI frames at {DATA}")
    return [Frame(image=cv2.imread(str(p))[:, :, ::-1].copy(), K=np.eye(3), key=("bench", i))
            for i, p in enumerate(paths)]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--weights", type=Path, default=None, help="real weights folder (else tiny random models)")
    args = ap.parse_args()

    import torch

    from plot_train.perception.depth_models import HFDepth
    from plot_train.perception.grounded_sam import GroundedSam
    from plot_train.perception.point_trackers import track_in_chunks

    torch.set_num_threads(2)
    frames = load_frames(3)
    tmp = None
    weights = args.weights
    if weights is None:
        sys.path.insert(0, str(ROOT / "tests" / "perception"))
        import test_real_adapters as tiny  # the tests' tiny-model builders

        tmp = tempfile.TemporaryDirectory()
        weights = Path(tmp.name)
        tiny.build_tiny_grounding_dino(weights / "grounding-dino")
        tiny.build_tiny_sam(weights / "sam")
        tiny.build_tiny_depth_anything(weights / "depth")

    seg = GroundedSam.from_weights(weights, device="cpu")
    dep = HFDepth.from_weights(weights, device="cpu")
    H, W = frames[0].image.shape[:2]
    n_inst = len(seg.segment(frames[0], ["Car", "Pedestrian"]))
    rows = [
        ("grounded-sam segment (detect + SAM + clip)", median_time(lambda: seg.segment(frames[0], ["Car", "Pedestrian"]),
                                                                   args.repeats), f"{n_inst} instances"),
        ("grounded-sam detect only", median_time(lambda: seg.detect(frames[0], ["Car", "Pedestrian"]), args.repeats), ""),
        ("hf-depth estimate", median_time(lambda: dep.estimate(frames[0]), args.repeats), ""),
    ]
    kind = "real weights" if args.weights else "tiny random models"
    print(f"\n### Adapters on a {W} x {H} KITTI frame, CPU, 2 threads ({kind})\n")
    print("| step | median s / frame | note |\n|---|---|---|")
    for name, t, note in rows:
        print(f"| {name} | {t:.3f} | {note} |")

    # chunked tracking scheduler: runner moves every point +1 px / frame (cost ~ 0), 40 frames, 2000 points
    calls = []

    def runner(start, end, q):
        calls.append((end - start, len(q)))
        t = np.arange(end - start)[:, None] - q[None, :, 0]
        tr = np.stack([q[None, :, 1] + t, np.broadcast_to(q[None, :, 2], t.shape)], axis=-1).astype(np.float32)
        return tr, np.ones(t.shape, bool)

    rng = np.random.default_rng(0)
    T, N = 40, 2000
    q = np.stack([rng.integers(0, T, N), rng.uniform(0, W, N), rng.uniform(0, H, N)], axis=1).astype(float)
    print(f"\n### Chunked tracking scheduler, {T} frames x {N} queries (trivial runner)\n")
    print("| max_frames | max_points | median s | runner calls | largest call (frames x points) |")
    print("|---|---|---|---|---|")
    for mf, mp in ((None, None), (20, None), (8, None), (8, 500)):
        calls.clear()
        track_in_chunks(T, q, runner, max_frames=mf, max_points=mp)
        n_calls, biggest = len(calls), max(a * b for a, b in calls)
        big = max(calls, key=lambda c: c[0] * c[1])
        t = median_time(lambda mf=mf, mp=mp: track_in_chunks(T, q, runner, max_frames=mf, max_points=mp), args.repeats)
        print(f"| {mf} | {mp} | {t:.4f} | {n_calls} | {big[0]} x {big[1]} ({biggest} point-frames) |")
    if tmp is not None:
        tmp.cleanup()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
