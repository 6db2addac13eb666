"""The label cache: keys, torn entries, and two processes racing for one window."""

from __future__ import annotations

import multiprocessing as mp
import time
from pathlib import Path

from plot_train.plot.label_cache import LabelCache, cache_key

WINDOW = {"dataset": "synthetic", "sequence": "0001", "frames": list(range(20))}
CONFIG = {"window": 20, "hungarian_iou": 0.4}
BACKENDS = {"segmenter": {"name": "sim", "preset": "default"}, "depth": "sim", "tracker": "flow-dis"}


def test_key_changes_with_config_backends_and_window_only():
    k = cache_key(WINDOW, CONFIG, BACKENDS)
    assert k == cache_key(dict(WINDOW), dict(CONFIG), dict(BACKENDS))
    assert k == cache_key(WINDOW, {"hungarian_iou": 0.4, "window": 20}, BACKENDS)  # key order is irrelevant
    assert k != cache_key(WINDOW, {**CONFIG, "hungarian_iou": 0.5}, BACKENDS)
    assert k != cache_key(WINDOW, CONFIG, {**BACKENDS, "tracker": "cotracker3"})
    assert k != cache_key({**WINDOW, "frames": list(range(1, 21))}, CONFIG, BACKENDS)


def test_store_load_round_trip_and_hit_counting(tmp_path: Path):
    cache = LabelCache(tmp_path)
    key = cache_key(WINDOW, CONFIG, BACKENDS)
    calls = []

    def compute():
        calls.append(1)
        return {"frames": [{"objects": [["Car", 0.0, 0, 1.5]]}]}

    body, hit = cache.get_or_compute(key, compute)
    assert not hit and len(calls) == 1
    body2, hit2 = cache.get_or_compute(key, compute)
    assert hit2 and body2 == body and len(calls) == 1
    assert cache.stats.hits == 1 and cache.stats.misses == 1


def test_torn_entry_is_detected_and_recomputed(tmp_path: Path):
    cache = LabelCache(tmp_path)
    key = cache_key(WINDOW, CONFIG, BACKENDS)
    cache.store(key, {"value": 1})
    path = cache.path(key)
    text = path.read_text()
    path.write_text(text[: len(text) // 2])  # a truncated copy
    assert cache.load(key) is None and cache.stats.torn == 1 and not path.exists()

    cache.store(key, {"value": 1})
    path.write_text(path.read_text().replace('"value":1', '"value":2'))  # body no longer matches its checksum
    assert cache.load(key) is None

    body, hit = cache.get_or_compute(key, lambda: {"value": 3})
    assert body == {"value": 3} and not hit


def _worker(root: str, key: str, log_path: str, barrier) -> None:
    cache = LabelCache(root)
    barrier.wait()

    def compute():
        with open(log_path, "a") as fh:
            fh.write("computed\n")
        time.sleep(0.5)  # long enough that the other process arrives while we hold the lock
        return {"value": 42}

    body, _ = cache.get_or_compute(key, compute)
    assert body == {"value": 42}


def test_two_processes_never_label_the_same_window(tmp_path: Path):
    key = cache_key(WINDOW, CONFIG, BACKENDS)
    log_path = tmp_path / "log.txt"
    ctx = mp.get_context("spawn")
    barrier = ctx.Barrier(2)
    procs = [ctx.Process(target=_worker, args=(str(tmp_path / "cache"), key, str(log_path), barrier)) for _ in range(2)]
    for p in procs:
        p.start()
    for p in procs:
        p.join(60)
        assert p.exitcode == 0
    assert log_path.read_text().count("computed") == 1
