"""``plot-train label`` on Ray: windows/s with 1 and 2 workers against the serial loop, and Ray's
overhead per window, measured in one run (one process, one local Ray, the same world and windows).

    OMP_NUM_THREADS=1 .venv/bin/python tools/bench_ray.py [--sequences 2 --frames 40 --window 10]
                                                          [--backend flow] [--noop 200] [--keep DIR]

Each configuration runs the real command (``plot-train label --layout synthetic``) into its own
folder: ``serial``, ``--engine ray --workers 1`` and ``--engine ray --workers 2`` on a local Ray of 2
CPUs started once before them (its start-up is timed apart). Per configuration: the command's wall
time, the engine's wall time (labeling only, Ray actors' start-up and backends included), windows/s
over that, and the seconds spent inside the workers' ``worker(task)`` calls. Ray's overhead per window
is (engine wall of ray x 1 - engine wall of serial) / windows; the per-call cost alone is measured
with ``--noop`` empty tasks on one actor. The Ray outputs are checked against the serial ones (label
files, sidecars, poses byte for byte; markers without their timing fields).
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


class _Recorder:
    """Wraps the engine ``plot-train label`` builds, to keep its EngineRun."""

    def __init__(self) -> None:
        self.runs: list = []

    def patch(self):
        from plot_train.plot import engine_ray

        original = engine_ray.engine_from_args

        def engine_from_args(args):
            engine = original(args)
            run = engine.run

            def recorded(*a, **k):
                result = run(*a, **k)
                self.runs.append(result)
                return result

            engine.run = recorded
            return engine

        engine_ray.engine_from_args = engine_from_args
        return original


def _label(world: Path, out: Path, args, extra: list[str]) -> float:
    from plot_train.cli import main

    cmd = ["label", "--data", str(world), "--layout", "synthetic", "--backend", args.backend, "--out", str(out),
           "--frames", str(args.window), *extra]
    t0 = time.perf_counter()
    with contextlib.redirect_stdout(io.StringIO()):
        rc = main(cmd)
    if rc != 0:
        raise SystemExit(f"bench_ray: plot-train {' '.join(cmd)} returned {rc}")
    return time.perf_counter() - t0


def _noop_overhead(ray, n: int) -> float:
    """Seconds per task of RayEngine with a worker that does nothing (1 actor, ``n`` tasks)."""
    from plot_train.plot.engine_ray import RayEngine

    run = RayEngine(workers=1).run(list(range(n)), _NoopWorker, lambda task, r: None)
    busy = sum(w.seconds for w in run.workers)
    return (run.seconds - busy) / n, run.seconds


class _NoopWorker:
    def __call__(self, task) -> dict:
        return {"task": task}


def _differences(a: Path, b: Path) -> list[str]:
    def scrub(o):
        if isinstance(o, dict):
            return {k: scrub(v) for k, v in o.items() if not str(k).startswith("seconds")}
        return [scrub(v) for v in o] if isinstance(o, list) else o

    files = {p.relative_to(a) for p in a.rglob("*") if p.is_file() and p.name != "report.md"}
    files_b = {p.relative_to(b) for p in b.rglob("*") if p.is_file() and p.name != "report.md"}
    out = [str(n) for n in files ^ files_b]
    for n in files & files_b:
        x, y = (a / n).read_bytes(), (b / n).read_bytes()
        same = scrub(json.loads(x)) == scrub(json.loads(y)) if n.parts[0] == "windows" else x == y
        if not same:
            out.append(str(n))
    return sorted(out)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sequences", type=int, default=2)
    ap.add_argument("--frames", type=int, default=40, help="frames per sequence")
    ap.add_argument("--window", type=int, default=10, help="frames per window")
    ap.add_argument("--resolution", type=int, nargs=2, default=(621, 188), metavar=("W", "H"))
    ap.add_argument("--backend", default="flow", choices=("sim", "flow"))
    ap.add_argument("--noop", type=int, default=200, help="empty tasks for the per-call overhead")
    ap.add_argument("--json", type=Path, default=None, help="write the figures here")
    ap.add_argument("--keep", type=Path, default=None, help="work folder to keep (default: a temporary one, removed)")
    args = ap.parse_args()

    import ray

    from plot_train.data.synthetic.config import WorldConfig
    from plot_train.data.synthetic.writer import write_world
    from plot_train.report import markdown_table

    work = args.keep or Path(tempfile.mkdtemp(prefix="bench_ray_"))
    world = work / "world"
    from plot_train.data.synthetic.writer import world_is_complete
    if not world_is_complete(world):
        write_world(world, sequences=args.sequences, seed=11, log=None,
                    config=WorldConfig(width=args.resolution[0], height=args.resolution[1], frames=args.frames,
                                       n_objects=10, threads=1))
    figures = {"load_average_before": [round(v, 1) for v in os.getloadavg()]}
    t0 = time.perf_counter()
    ray.init(num_cpus=2, include_dashboard=False, _node_ip_address="127.0.0.1", log_to_driver=False)
    t_init = time.perf_counter() - t0
    rec = _Recorder()
    rec.patch()
    rows = []
    figures["ray_init_s"] = round(t_init, 2)
    try:
        per_call, _ = _noop_overhead(ray, args.noop)
        for name, extra in (("serial", []), ("ray, 1 worker", ["--engine", "ray", "--workers", "1"]),
                            ("ray, 2 workers", ["--engine", "ray", "--workers", "2"])):
            out = work / name.replace(", ", "_").replace(" ", "")
            shutil.rmtree(out, ignore_errors=True)
            wall = _label(world, out, args, extra)
            run = rec.runs[-1]
            n = sum(w.windows for w in run.workers)
            busy = sum(w.seconds for w in run.workers)
            figures[name] = {"windows": n, "command_s": round(wall, 2), "engine_s": round(run.seconds, 2),
                             "windows_per_s": round(run.windows_per_s, 3), "busy_s": round(busy, 2),
                             "per_worker": {w.name: w.windows for w in run.workers}}
            rows.append([name, n, f"{wall:.1f}", f"{run.seconds:.1f}", f"{run.windows_per_s:.3f}", f"{busy:.1f}",
                         " / ".join(str(w.windows) for w in run.workers)])
        serial_engine = figures["serial"]["engine_s"]
        n = figures["serial"]["windows"]
        figures["ray, 1 worker"]["overhead_s_per_window_vs_serial"] = round(
            (figures["ray, 1 worker"]["engine_s"] - serial_engine) / n, 3)
        one = figures["ray, 1 worker"]
        one["outside_worker_calls_s_per_window"] = round((one["engine_s"] - one["busy_s"]) / n, 3)
        figures["ray, 2 workers"]["speedup_vs_serial"] = round(serial_engine / figures["ray, 2 workers"]["engine_s"], 2)
        figures["noop_s_per_task"] = round(per_call, 4)
        figures["identical_to_serial"] = {name: _differences(work / "serial", work / name.replace(", ", "_")
                                                             .replace(" ", "")) == []
                                          for name in ("ray, 1 worker", "ray, 2 workers")}
    finally:
        ray.shutdown()
    figures["load_average_after"] = [round(v, 1) for v in os.getloadavg()]
    print(markdown_table(["configuration", "windows", "command s", "engine s", "windows/s", "busy s (workers)",
                          "windows per worker"], rows))
    print(f"\nray.init (local, 2 CPUs): {t_init:.1f} s; empty task round trip on 1 actor: "
          f"{1000 * figures['noop_s_per_task']:.1f} ms; ray x 1 overhead per window vs serial: "
          f"{figures['ray, 1 worker']['overhead_s_per_window_vs_serial']:.3f} s (of which outside the worker's calls, "
          f"actor start-up included: {figures['ray, 1 worker']['outside_worker_calls_s_per_window']:.3f} s); "
          f"ray x 2 speedup over serial: "
          f"{figures['ray, 2 workers']['speedup_vs_serial']:.2f}x; "
          f"outputs identical to serial: {figures['identical_to_serial']}; load average (1/5/15 min) before "
          f"{figures['load_average_before']}, after {figures['load_average_after']}")
    if args.json:
        args.json.write_text(json.dumps(figures, indent=1))
    if args.keep is None:
        shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
