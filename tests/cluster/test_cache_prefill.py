"""Labels made on Ray feed training: a label cache pre-filled by RayEngine gives ``train --pseudo plot``'s
label source 100 % hits, with the entries a serial prefetch writes."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tests.cluster.conftest import without_timings

pytest.importorskip("ray")

PERCEPTION = {"segmenter": "sim", "depth": "sim", "tracker": "sim", "segmenter_options": {"preset": "clean"},
              "depth_options": {"preset": "clean"}, "tracker_options": {"preset": "clean"}}


def _source(world: Path, cache: Path):
    from plot_train.pseudo.source import build_label_source

    pseudo = {"cache": str(cache), "window": 6, "perception": PERCEPTION}
    return build_label_source(None, world / "object" / "training", "trainval", pseudo)


def _entries(cache: Path) -> dict[str, dict]:
    return {p.name: without_timings(json.loads(p.read_text())["body"]) for p in cache.glob("??/*.json")}


def test_a_ray_prefilled_cache_is_all_hits_for_training(ray_local, tiny_world, tmp_path):
    from plot_train.plot.engine_ray import RayEngine, prefill_label_cache

    source = _source(tiny_world, tmp_path / "ray")
    n = len({(s.sequence, s.start) for s in source.specs.values()})  # windows of the split's keyframes
    assert n >= 2
    counts = prefill_label_cache(source, RayEngine(workers=2), progress=False)
    assert counts["windows"] == n and counts["labeled now"] == n and counts["failed"] == 0

    # what training does (experiment.label_split / the datamodule): a fresh source, same settings
    fresh = _source(tiny_world, tmp_path / "ray")
    again = fresh.prefetch(progress=False)
    assert again["windows"] == n and again["cache hits"] == n and again["labeled now"] == 0
    assert fresh.cache.stats.misses == 0

    serial = _source(tiny_world, tmp_path / "serial")
    assert serial.prefetch(progress=False)["labeled now"] == n
    ray_entries, serial_entries = _entries(tmp_path / "ray"), _entries(tmp_path / "serial")
    assert len(ray_entries) == n and ray_entries == serial_entries  # same keys, same bodies (timings aside)
