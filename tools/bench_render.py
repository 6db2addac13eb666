"""Benchmark of the synthetic world: generation, ray casting, shading, labels, file writing.

    OMP_NUM_THREADS=1 .venv/bin/python tools/bench_render.py [--frames 20] [--objects 10 20 40]
        [--resolution 1242 375] [--threads 1]

Prints a markdown table of medians per frame (milliseconds) and frames per second of the
renderer alone (RGB + depth + instances) and of the whole writer (with labels and PNG/NPY files).
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path


def bench(width: int, height: int, objects: int, frames: int, threads: int, seed: int = 0) -> dict:
    import open3d as o3d

    from plot_train.data.synthetic.annotate import annotate_frame
    from plot_train.data.synthetic.config import WorldConfig
    from plot_train.data.synthetic.render import Renderer
    from plot_train.data.synthetic.world import generate_world
    from plot_train.data.synthetic.writer import write_sequence

    cfg = WorldConfig(width=width, height=height, frames=frames, n_objects=objects, threads=threads)
    t0 = time.perf_counter()
    world = generate_world(seed, cfg)
    t_gen = time.perf_counter() - t0
    r = Renderer(world)
    r.render(0)  # warm-up (first-touch allocations)
    render, render_cpu, build, label = [], [], [], []
    for t in range(frames):
        verts, faces, _, _ = r._frame_tables(t)
        a = time.perf_counter()
        sc = o3d.t.geometry.RaycastingScene(nthreads=threads)
        sc.add_triangles(o3d.core.Tensor(verts), o3d.core.Tensor(faces))
        sc.cast_rays(o3d.core.Tensor(r._work.rays[:1].copy()), nthreads=threads)  # forces the BVH build
        build.append(time.perf_counter() - a)
        a, c = time.perf_counter(), time.process_time()
        out = r.render(t)
        render.append(time.perf_counter() - a)
        render_cpu.append(time.process_time() - c)
        a = time.perf_counter()
        annotate_frame(world, r, t, out)
        label.append(time.perf_counter() - a)
    with tempfile.TemporaryDirectory() as tmp:
        a = time.perf_counter()
        write_sequence(Path(tmp) / "0000", world, threads=threads)
        t_write = (time.perf_counter() - a) / frames
    med = statistics.median
    tris = len(r.static.faces) + sum(len(m.faces) for m in r.object_meshes)
    return {"res": f"{width}x{height}", "objects": len(world.agents), "triangles": tris,
            "gen_ms": 1000 * t_gen / frames, "bvh_ms": 1000 * med(build), "render_ms": 1000 * med(render),
            "render_cpu_ms": 1000 * med(render_cpu),
            "label_ms": 1000 * med(label), "write_ms": 1000 * t_write, "fps": 1.0 / med(render)}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--frames", type=int, default=20)
    p.add_argument("--objects", type=int, nargs="+", default=[10, 20, 40])
    p.add_argument("--resolution", type=int, nargs=2, default=[1242, 375])
    p.add_argument("--threads", type=int, default=1)
    args = p.parse_args()
    rows = [bench(*args.resolution, n, args.frames, args.threads) for n in args.objects]
    import os

    print(f"threads={args.threads}, {args.frames} frames, medians per frame; load average "
          f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    print()
    print("| resolution | objects | triangles | world gen ms | BVH build ms | render ms (RGB+depth+inst) "
          "| render CPU ms | renderer fps | labels ms | full writer ms/frame |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['res']} | {r['objects']} | {r['triangles']} | {r['gen_ms']:.2f} | {r['bvh_ms']:.1f} | "
              f"{r['render_ms']:.1f} | {r['render_cpu_ms']:.1f} | {r['fps']:.1f} | {r['label_ms']:.1f} | {r['write_ms']:.1f} |")


if __name__ == "__main__":
    main()
