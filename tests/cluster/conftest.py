"""Fixtures of the cluster tests: one local Ray for the session (loopback, 2 CPUs) and a tiny world."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from plot_train.data.synthetic.config import WorldConfig
from plot_train.data.synthetic.writer import write_world

# 2 sequences x 12 frames at 416 x 128 px: with 6-frame windows, 4 windows, 2 of them linked to a previous one
TINY = dict(width=416, height=128, frames=12, n_objects=6, keyframe_stride=3, threads=1)
TIMING_PREFIXES = ("seconds",)


@pytest.fixture(scope="session")
def ray_local():
    """A local Ray of 2 CPUs on the loopback address, without the dashboard (started once)."""
    ray = pytest.importorskip("ray")
    if not ray.is_initialized():
        ray.init(num_cpus=2, include_dashboard=False, _node_ip_address="127.0.0.1", log_to_driver=False)
    yield ray
    ray.shutdown()


@pytest.fixture(scope="session")
def tiny_world(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("cluster") / "world"
    write_world(out, sequences=2, seed=7, config=WorldConfig(**TINY), log=None)
    return out


def label_args(world: Path, out: Path, *extra: str) -> list[str]:
    """``plot-train label`` on the tiny world: synthetic layout, sim backends (default preset), 6-frame windows."""
    return ["label", "--data", str(world), "--layout", "synthetic", "--backend", "sim", "--out", str(out),
            "--frames", "6", *extra]


def without_timings(obj):
    """A JSON value with the keys that hold wall-clock seconds dropped (they differ between any two runs)."""
    if isinstance(obj, dict):
        return {k: without_timings(v) for k, v in obj.items() if not str(k).startswith(TIMING_PREFIXES)}
    if isinstance(obj, list):
        return [without_timings(v) for v in obj]
    return obj


def output_differences(a: Path, b: Path, rename: tuple[str, str] | None = None) -> list[str]:
    """Files that differ between two ``plot-train label`` folders (report.md aside).

    Label files, sidecars, poses, tracking files and point tracks must be equal byte for byte; the
    finished markers are too, once their timing fields (``stats.seconds_*``) are dropped. ``rename``
    (old, new) replaces a folder name in ``b``'s files first (a world labeled from another path).
    """
    names_a = {p.relative_to(a).as_posix() for p in a.rglob("*") if p.is_file() and p.name != "report.md"}
    names_b = {p.relative_to(b).as_posix() for p in b.rglob("*") if p.is_file() and p.name != "report.md"}
    diffs = [f"only in {a if n in names_a else b}: {n}" for n in sorted(names_a ^ names_b)]
    for name in sorted(names_a & names_b):
        x, y = (a / name).read_bytes(), (b / name).read_bytes()
        if rename is not None:
            y = y.replace(rename[0].encode(), rename[1].encode())
        if name.startswith("windows/"):
            same = without_timings(json.loads(x)) == without_timings(json.loads(y))
        else:
            same = x == y
        if not same:
            diffs.append(f"differs: {name}")
    return diffs
