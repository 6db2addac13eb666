"""Benchmark of the MonoDETR-style detector on this machine's CPU (or a GPU with --device cuda).

Prints markdown tables: parameter counts; forward+backward seconds per image (median over
iterations, training mode with Group-DETR, one synthetic target per image) and the peak resident
memory of a process that builds and trains the model; optionally the overfit curve on rendered
frames (loss per step, then KITTI AP on those frames).

    OMP_NUM_THREADS=2 .venv/bin/python tools/bench_detector.py [--configs configs/monodetr_small.yaml ...]
        [--batch 2] [--iters 5] [--overfit-steps 400]

Old vs new in one process (``--ab``): the config as it is ("old") and with the ``speed:`` switches
named ("new", e.g. ``--ab channels_last fused_optimizer``) built from the same weights, their
training steps interleaved (old, new, old, new, ...) so that both see the same machine load;
median wall and CPU seconds per image of each, the ratio, and both loss curves. ``--profile N``
adds torch.profiler's top-N operator table of the new variant's steps (where the time goes).

    OMP_NUM_THREADS=2 .venv/bin/python tools/bench_detector.py --configs --ab-config configs/monodetr_small.yaml \
        --ab channels_last fused_optimizer --batch 4 --iters 5 --profile 15

End to end (``--ab-fit DIR``): the real training loop instead of the bare step: a Lightning fit of
``--iters`` batches (one epoch, no validation) on the KITTI-layout folder DIR (split ``all``) with
the real DataLoader (decode, augmentation, targets, labels), old and new each as whole runs,
alternated ``--reps`` times (old, new, old, new) after one untimed warm-up fit, so that neither's
DataLoader workers prefetch during the other's steps; images/s over the training epoch (data loading + step + Lightning's
bookkeeping), the last logged loss of each. ``--ab-workers N`` gives the new variant N DataLoader
workers (the old one keeps the config's ``data.num_workers``).

    OMP_NUM_THREADS=1 .venv/bin/python tools/bench_detector.py --ab fused_optimizer --ab-workers 1 \
        --ab-fit ../shared/data/kitti_object_tiny/training --batch 4 --iters 6 --reps 2

``--ab-new-config FILE`` builds the new variant from another config (a different recipe, e.g. the
demo's body against the old one) instead of the old one with switches; both still run interleaved
in one process.

    OMP_NUM_THREADS=2 .venv/bin/python tools/bench_detector.py --ab fused_optimizer --ab-config OLD.yaml \
        --ab-new-config configs/demo.yaml --batch 4 --iters 8
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def measure(config_path: str, batch: int, iters: int, device: str) -> dict:
    """Runs in a fresh process (so the peak memory is this config's own)."""
    import resource

    import torch
    from monodetr import (
        EncodedBoxes,
        build_criterion,
        build_model,
        count_parameters,
        encode_boxes,
    )

    from plot_train.train.config import load_config

    cfg_all = load_config(config_path)
    cfg = cfg_all.model
    W, H = cfg_all.data.resolution
    torch.manual_seed(0)
    model = build_model(cfg).to(device).train()
    crit = build_criterion(cfg)
    params = count_parameters(model)
    f = 721.5 * W / 1242
    P2 = torch.tensor([[f, 0, W / 2, 0.06 * f], [0, f, H / 2, 0], [0, 0, 1, 0]], device=device).expand(batch, 3, 4)
    images = torch.randn(batch, 3, H, W, device=device)
    t = encode_boxes(labels=torch.tensor([0]), location=torch.tensor([[1.0, 1.6, 15.0]]),
                     dims=torch.tensor([[1.5, 1.6, 3.9]]), ry=torch.tensor([0.3]),
                     boxes2d_px=torch.tensor([[W * 0.5, H * 0.45, W * 0.6, H * 0.65]]), P2=P2[0].cpu(),
                     image_size=(H, W), heading=model.heading_coder)
    targets = [t if i % 2 == 0 else EncodedBoxes.empty() for i in range(batch)]
    opt = torch.optim.AdamW([p for p in model.parameters() if p.requires_grad], lr=1e-5)
    times, cpu_times = [], []
    for i in range(iters + 1):
        if device.startswith("cuda"):
            torch.cuda.synchronize()
        t0, c0 = time.perf_counter(), time.process_time()
        out = model(images, P2)
        loss = crit(out, targets, H).total
        opt.zero_grad()
        loss.backward()
        opt.step()
        if device.startswith("cuda"):
            torch.cuda.synchronize()
        if i > 0:  # the first iteration warms up allocators and kernels
            times.append((time.perf_counter() - t0) / batch)
            cpu_times.append((time.process_time() - c0) / batch)
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    res = {"config": config_path, "resolution": f"{W}x{H}", "backbone": cfg.backbone.name, "d_model": cfg.d_model,
           "params_total": params["total"], "params_backbone": params["backbone"],
           "sec_per_image": statistics.median(times),
           "cpu_sec_per_image": statistics.median(cpu_times), "batch": batch, "iters": iters, "peak_rss_mb": peak_mb,
           "threads": torch.get_num_threads(), "device": device}
    if device.startswith("cuda"):
        res["peak_cuda_mb"] = torch.cuda.max_memory_allocated() / 2**20
    return res


def _ab_variant(cfg_all, speed: dict, batch: int):
    """One variant's training step closure (module built through plot_train.train.build, seed 0)."""
    import dataclasses

    import torch
    from lightning.pytorch import seed_everything
    from monodetr import encode_boxes

    from plot_train.train.build import build_module
    from plot_train.train.config import SpeedConfig

    cfg = dataclasses.replace(cfg_all, speed=SpeedConfig(**speed))
    seed_everything(0, verbose=False)
    module = build_module(cfg).train()
    opt = module.configure_optimizers()["optimizer"]
    W, H = cfg.data.resolution
    f = 721.5 * W / 1242
    P2 = torch.tensor([[f, 0, W / 2, 0.06 * f], [0, f, H / 2, 0], [0, 0, 1, 0]]).expand(batch, 3, 4)
    g = torch.Generator().manual_seed(0)
    images = torch.randn(batch, 3, H, W, generator=g)
    t = encode_boxes(labels=torch.tensor([0, 0]), location=torch.tensor([[1.0, 1.6, 15.0], [-4.0, 1.6, 25.0]]),
                     dims=torch.tensor([[1.5, 1.6, 3.9]] * 2), ry=torch.tensor([0.3, 1.2]),
                     boxes2d_px=torch.tensor([[W * 0.5, H * 0.45, W * 0.6, H * 0.65],
                                              [W * 0.2, H * 0.45, W * 0.26, H * 0.56]]),
                     P2=P2[0], image_size=(H, W), heading=module.model.heading_coder)
    targets = [t] * batch

    def step() -> float:
        out = module.model(images, P2)
        loss = module.criterion(out, targets, H).total
        opt.zero_grad()
        loss.backward()
        opt.step()
        return float(loss.detach())

    return step


def run_ab(config_path: str, switches: list[str], batch: int, iters: int, profile: int,
           new_config: str | None = None) -> None:
    """Old (switches off) vs new (``switches`` on; built from ``new_config`` when given), interleaved;
    prints a markdown table."""
    import torch

    from plot_train.train.config import load_config

    cfg_all = load_config(config_path)
    cfg_new = load_config(new_config) if new_config else cfg_all
    variants = {"old": _ab_variant(cfg_all, {}, batch), "new": _ab_variant(cfg_new, dict.fromkeys(switches, True), batch)}
    load0 = os.getloadavg()[0]
    wall: dict = {k: [] for k in variants}
    cpu: dict = {k: [] for k in variants}
    losses: dict = {k: [] for k in variants}
    for i in range(iters + 1):
        for name, step in variants.items():
            t0, c0 = time.perf_counter(), time.process_time()
            losses[name].append(step())
            if i > 0:  # the first step warms up allocators and kernels
                wall[name].append((time.perf_counter() - t0) / batch)
                cpu[name].append((time.process_time() - c0) / batch)
    print("| variant | config | speed switches | fwd+bwd+AdamW wall s/image (median) | images/s | CPU s/image | losses |")
    print("|---|---|---|---|---|---|---|")
    for name in variants:
        sw = ", ".join(switches) if name == "new" and switches else "(none)"
        w = statistics.median(wall[name])
        path = (new_config or config_path) if name == "new" else config_path
        print(f"| {name} | {path} | {sw} | {w:.3f} | {1 / w:.2f} | {statistics.median(cpu[name]):.3f} | "
              f"{', '.join(f'{v:.4f}' for v in losses[name])} |")
    ratio = statistics.median(wall["old"]) / statistics.median(wall["new"])
    print(f"\nnew / old images/s: {ratio:.2f}x; batch {batch}, {iters} interleaved steps each after one "
          f"warm-up, torch threads {torch.get_num_threads()}, load average {load0:.1f} at the start, "
          f"{os.getloadavg()[0]:.1f} at the end "
          f"({os.cpu_count()} CPUs)")
    if profile:
        from torch.profiler import ProfilerActivity
        from torch.profiler import profile as torch_profile

        with torch_profile(activities=[ProfilerActivity.CPU]) as prof:
            for _ in range(2):
                variants["new"]()
        print("\n" + prof.key_averages().table(sort_by="self_cpu_time_total", row_limit=profile))


def _fit_images_per_s(cfg, iters: int) -> tuple[float, float, float]:
    """One Lightning fit of ``iters`` training batches (one epoch, no validation) -> (images/s over
    the training epoch, its seconds, the last logged train/loss)."""
    import tempfile

    import lightning as L

    from plot_train.train.build import build_datamodule, build_module, build_trainer

    class EpochTimer(L.Callback):
        def on_train_epoch_start(self, trainer, pl_module) -> None:
            self.t0 = time.perf_counter()

        def on_train_epoch_end(self, trainer, pl_module) -> None:
            self.seconds = time.perf_counter() - self.t0

    L.seed_everything(cfg.seed, workers=True, verbose=False)
    dm, module = build_datamodule(cfg), build_module(cfg)
    with tempfile.TemporaryDirectory() as out:
        trainer = build_trainer(cfg, out, progress=False, limit_train_batches=iters)
        timer = EpochTimer()
        trainer.callbacks.insert(0, timer)  # first: the checkpoint written at the epoch's end is not timed
        trainer.fit(module, datamodule=dm)
    n_images = min(iters * cfg.data.batch_size, len(dm.train_dataset))
    return n_images / timer.seconds, timer.seconds, float(trainer.callback_metrics["train/loss"])


def run_ab_fit(config_path: str, switches: list[str], workers: int | None, data_root: str, batch: int, iters: int,
               reps: int, new_config: str | None = None) -> None:
    """Old vs new through the real training loop (see the module docstring); prints a markdown table."""
    import dataclasses

    import torch

    from plot_train.train.config import SpeedConfig, load_config

    def variant(cfg, speed: dict, num_workers: int | None):
        """``cfg`` as one timed epoch on ``data_root`` (no validation), its own data settings
        (resolution, classes, augmentation) kept, with the ``speed:`` switches ``speed``."""
        trainer = dataclasses.replace(cfg.trainer, max_epochs=1, check_val_every_n_epoch=2, accelerator="cpu",
                                      devices="1")
        data = dataclasses.replace(cfg.data, root=data_root, train_split="all", val_split="all", batch_size=batch)
        if num_workers is not None:
            data = dataclasses.replace(data, num_workers=num_workers)
        return dataclasses.replace(cfg, data=data, trainer=trainer, speed=SpeedConfig(**speed))

    base = load_config(config_path)
    old = variant(base, {}, None)
    new = variant(load_config(new_config) if new_config else base, dict.fromkeys(switches, True), workers)
    _fit_images_per_s(old, 1)  # untimed: the process's first fit pays one-off set-up (imports, kernels)
    load0 = os.getloadavg()[0]
    got: dict = {"old": [], "new": []}
    for _ in range(reps):
        for name, cfg in (("old", old), ("new", new)):
            got[name].append(_fit_images_per_s(cfg, iters))
    print("| variant | speed switches | DataLoader workers | images/s over the training epoch (median) | "
          "epoch seconds | last train/loss |")
    print("|---|---|---|---|---|---|")
    for name, cfg in (("old", old), ("new", new)):
        sw = ", ".join(switches) if name == "new" and switches else "(none)"
        rate = statistics.median(r[0] for r in got[name])
        print(f"| {name} | {sw} | {cfg.data.num_workers} | {rate:.2f} | "
              f"{', '.join(f'{r[1]:.1f}' for r in got[name])} | {', '.join(f'{r[2]:.4f}' for r in got[name])} |")
    ratio = statistics.median(r[0] for r in got["new"]) / statistics.median(r[0] for r in got["old"])
    print(f"\nnew / old images/s: {ratio:.2f}x; {config_path} vs {new_config or config_path} on {data_root}, batch {batch}, {iters} batches per "
          f"fit, {reps} fits each (alternated), torch threads {torch.get_num_threads()}, load average {load0:.1f} at "
          f"the start, {os.getloadavg()[0]:.1f} at the end ({os.cpu_count()} CPUs)")


def overfit_curve(steps: int) -> tuple[list[tuple], dict]:
    import tempfile

    sys.path.insert(0, str(ROOT))
    from tests.detector.conftest import write_synthetic_kitti
    from tests.detector.test_overfit import overfit

    curve: list[tuple] = []

    def log(s, loss, t, ap):
        curve.append((s, loss, t, ap))
        extra = "" if ap is None else " " + json.dumps({k: round(v, 1) for k, v in ap.items() if "moderate" in k})
        print(f"step {s} loss {loss:.3f} {t:.0f} s{extra}", file=sys.stderr, flush=True)

    with tempfile.TemporaryDirectory() as tmp:
        root = write_synthetic_kitti(Path(tmp), n_frames=4, seed=3)
        _, ap = overfit(root, steps, log=log, eval_every=50)
    return curve, ap


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--configs", nargs="*", default=["configs/monodetr_small.yaml", "configs/monodetr_kitti.yaml"])
    p.add_argument("--batch", type=int, default=2)
    p.add_argument("--iters", type=int, default=5)
    p.add_argument("--device", default="cpu")
    p.add_argument("--overfit-steps", type=int, default=0)
    p.add_argument("--ab", nargs="*", default=None, metavar="SWITCH",
                   help="old vs new in one run: the speed: switches the new variant turns on")
    p.add_argument("--ab-config", default="configs/monodetr_small.yaml")
    p.add_argument("--ab-new-config", default=None, metavar="FILE",
                   help="with --ab: build the new variant from this config (default: --ab-config)")
    p.add_argument("--profile", type=int, default=0, help="with --ab: top-N operator table of the new variant")
    p.add_argument("--ab-fit", default=None, metavar="DIR",
                   help="with --ab: old vs new through Lightning fits on this KITTI folder (real DataLoader)")
    p.add_argument("--ab-workers", type=int, default=None, help="with --ab-fit: the new variant's DataLoader workers")
    p.add_argument("--reps", type=int, default=2, help="with --ab-fit: fits per variant")
    p.add_argument("--_child", default=None, help=argparse.SUPPRESS)
    a = p.parse_args()
    if a.ab is not None and a.ab_fit:
        run_ab_fit(a.ab_config, a.ab, a.ab_workers, a.ab_fit, a.batch, a.iters, a.reps, a.ab_new_config)
        return 0
    if a.ab is not None:
        run_ab(a.ab_config, a.ab, a.batch, a.iters, a.profile, a.ab_new_config)
        return 0
    if a._child:
        print(json.dumps(measure(a._child, a.batch, a.iters, a.device)))
        return 0
    rows = []
    for c in a.configs:
        cmd = [sys.executable, __file__, "--_child", c, "--batch", str(a.batch), "--iters", str(a.iters),
               "--device", a.device]
        out = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, check=True).stdout
        rows.append(json.loads(out.strip().splitlines()[-1]))
    if rows:
        cuda = a.device.startswith("cuda")
        print("| config | backbone | input | d_model | params (total / backbone) | fwd+bwd wall s/image (median) | "
              "fwd+bwd CPU s/image (all threads) | peak RSS MB |" + (" peak CUDA MB |" if cuda else ""))
        print("|---|---|---|---|---|---|---|---|" + ("---|" if cuda else ""))
        for r in rows:
            line = (f"| {r['config']} | {r['backbone']} | {r['resolution']} | {r['d_model']} | "
                    f"{r['params_total'] / 1e6:.2f} M / {r['params_backbone'] / 1e6:.2f} M | "
                    f"{r['sec_per_image']:.3f} | {r['cpu_sec_per_image']:.3f} | {r['peak_rss_mb']:.0f} |")
            if cuda:
                line += f" {r['peak_cuda_mb']:.0f} |"
            print(line)
        print(f"\nbatch {a.batch}, {a.iters} timed iterations after one warm-up, device {a.device}, "
              f"torch threads {rows[0]['threads']}, load average {os.getloadavg()[0]:.1f} at the end "
              f"({os.cpu_count()} CPUs)")
    if a.overfit_steps:
        curve, ap = overfit_curve(a.overfit_steps)
        k2d, kbev = "AP2d_R40/Car/0.5/moderate", "APbev_R40/Car/0.3/moderate"
        print(f"\n| step | loss | seconds | {k2d} | {kbev} |\n|---|---|---|---|---|")
        for s, loss, t, step_ap in curve:
            a2, ab = (f"{step_ap[k2d]:.1f}", f"{step_ap[kbev]:.1f}") if step_ap else ("", "")
            print(f"| {s} | {loss:.3f} | {t:.0f} | {a2} | {ab} |")
        print("\n| metric | AP (%) |\n|---|---|")
        for k, v in ap.items():
            if k.endswith("moderate"):
                print(f"| {k} | {v:.1f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
