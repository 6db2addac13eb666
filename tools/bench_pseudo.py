"""Data loading of PLOT labels: seconds per sample on a label-cache miss vs a hit, and the hit's share
of a training step of the small detector (target: at most 5 %).

    OMP_NUM_THREADS=1 .venv/bin/python tools/bench_pseudo.py [--repeats 5] [--tracker flow]

A miss labels the sample's whole 20-frame window (PLOT with the simulated segmenter and depth and
the chosen tracker) and then builds the sample; a hit reads the cache entry and builds the sample.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--tracker", default="flow", choices=["flow", "sim"])
    ap.add_argument("--width", type=int, default=624)
    ap.add_argument("--height", type=int, default=188)
    args = ap.parse_args()

    import torch
    import yaml

    from plot_train.data.synthetic.config import WorldConfig
    from plot_train.data.synthetic.writer import write_world
    from plot_train.pseudo.source import build_label_source
    from plot_train.train.build import build_module
    from plot_train.train.config import config_from_dict
    from plot_train.train.datamodule import KittiDataModule
    from plot_train.train.kitti_dataset import collate

    torch.set_num_threads(1)
    tmp = Path(tempfile.mkdtemp(prefix="bench_pseudo_"))
    world = tmp / "world"
    write_world(world, sequences=args.repeats + 1, seed=5,
                config=WorldConfig(width=args.width, height=args.height, frames=20, n_objects=14, keyframe_stride=2,
                                   keyframe_margin=0, val_fraction=0.0), log=None)
    raw = yaml.safe_load((Path(__file__).resolve().parents[1] / "configs" / "demo.yaml").read_text())
    raw.pop("world")
    raw["data"]["root"] = str(world / "object" / "training")
    raw["pseudo"]["cache"] = str(tmp / "cache")
    raw["pseudo"]["perception"]["tracker"] = args.tracker
    cfg = config_from_dict(raw)
    dm = KittiDataModule(cfg=cfg)
    source = build_label_source(cfg, cfg.data.root, "train", pseudo=cfg.pseudo.to_dict())
    ds = dm._dataset("train", True, source)
    # one sample per window: the first touches an uncached window (miss), the second its cached twin (hit)
    by_window: dict[tuple, list[int]] = {}
    for i, fid in enumerate(ds.ids):
        by_window.setdefault((source.specs[fid].sequence, source.specs[fid].start), []).append(i)
    miss, hit = [], []
    for idx in list(by_window.values())[: args.repeats]:
        t0 = time.perf_counter()
        ds[idx[0]]
        miss.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        ds[idx[1]]
        hit.append(time.perf_counter() - t0)
    module = build_module(cfg)
    opt = torch.optim.AdamW(module.parameters(), lr=2e-4)
    batch = collate([ds[i] for i in range(cfg.data.batch_size)])
    steps = []
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        _, losses = module._losses(batch)
        opt.zero_grad()
        losses.total.backward()
        opt.step()
        steps.append(time.perf_counter() - t0)
    m_miss, m_hit, m_step = (statistics.median(v) for v in (miss, hit, steps))
    bs = cfg.data.batch_size
    print(f"| measure ({args.width}x{args.height} world, tracker {args.tracker}, 1 thread) | median |")
    print("|---|---|")
    print(f"| sample on a cache miss (labels its 20-frame window) | {m_miss:.3f} s |")
    print(f"| sample on a cache hit | {m_hit * 1000:.1f} ms |")
    print(f"| training step, batch {bs}, small config | {m_step:.3f} s |")
    print(f"| loading share of a step on hits ({bs} samples / step, no workers) | {100 * m_hit * bs / (m_step + m_hit * bs):.1f} % |")
    print(f"| loading share of a step on misses | {100 * m_miss * bs / (m_step + m_miss * bs):.1f} % |")


if __name__ == "__main__":
    main()
