"""``plot-train label --engine ray`` on a local 2-CPU Ray: the same bytes as the serial run, resumable,
a worker killed mid-window retried elsewhere, a corrupt frame reported once and not retried."""

from __future__ import annotations

import os
import re
import shutil
from pathlib import Path

import pytest

from plot_train.plot import sequence
from tests.cluster.conftest import label_args, output_differences

pytest.importorskip("ray")

RAY = ("--engine", "ray", "--workers", "2")


def _label(*args: str) -> int:
    from plot_train.cli import main

    return main(list(args))


@pytest.fixture(scope="module")
def serial_out(tiny_world, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("serial") / "labels"
    assert _label(*label_args(tiny_world, out)) == 0
    return out


def test_ray_run_equals_the_serial_run_byte_for_byte(ray_local, tiny_world, serial_out, tmp_path, capsys):
    out = tmp_path / "ray"
    assert _label(*label_args(tiny_world, out, *RAY)) == 0
    text = capsys.readouterr().out
    assert output_differences(serial_out, out) == []
    # 2 sequences x 2 windows; both later windows are linked to their sequence's first camera
    assert len(list((out / "windows").glob("*.json"))) == 4
    assert all((out / "sequences" / s / "poses.txt").is_file() for s in ("0000", "0001"))
    assert "| engine | ray |" in text and "windows labeled | 4" in text
    rows = [line for line in text.splitlines() if re.match(r"\| w\d+ \|", line)]
    assert len(rows) == 2 and sum(int(r.split("|")[3]) for r in rows) == 4  # per-worker counts add up


class _DyingFactory(sequence.WorkerFactory):
    """A worker factory whose worker process exits in the middle of window 0000_000006, once: after
    its label files and sidecars are written, before its finished marker."""

    def __call__(self):
        inner = super().__call__()
        flag = Path(self.store.root).parent / "died_once"

        def call(task):
            if task.name != "0000_000006" or flag.exists():
                return inner(task)
            import plot_train.data.atomic as atomic

            def exit_at_marker(path, *args, **kwargs):
                if Path(path).parent.name == "windows":
                    flag.touch()
                    os._exit(1)  # the worker process is gone, as if killed or out of memory
                return write_json(path, *args, **kwargs)

            write_json, atomic.atomic_write_json = atomic.atomic_write_json, exit_at_marker
            try:
                return inner(task)
            finally:
                atomic.atomic_write_json = write_json

        return call


def test_a_worker_killed_mid_window_is_retried_on_another(ray_local, tiny_world, serial_out, tmp_path, capsys,
                                                           monkeypatch):
    import sys

    ray_local.cloudpickle.register_pickle_by_value(sys.modules[__name__])  # the actors need not import tests/
    monkeypatch.setattr(sequence, "WorkerFactory", _DyingFactory)
    out = tmp_path / "ray"
    assert _label(*label_args(tiny_world, out, *RAY)) == 0
    text = capsys.readouterr().out
    assert (tmp_path / "died_once").is_file()  # the hook did kill a worker mid-window
    assert output_differences(serial_out, out) == []  # no torn, missing or duplicated output
    assert "| worker deaths | 1 |" in text and "| windows retried after a worker death | 1 |" in text
    assert "windows labeled | 4" in text and "windows failed | 0" in text
    assert text.count("| died |") == 1  # the dead worker's row; a replacement took its window


def test_a_corrupt_frame_fails_its_window_once_and_resume_finishes(ray_local, tiny_world, serial_out, tmp_path,
                                                                  capsys):
    world = tmp_path / "world"
    shutil.copytree(tiny_world, world, ignore=shutil.ignore_patterns("label_cache"))
    frame = world / "sequences" / "0001" / "image_02" / "000008.png"
    good = frame.read_bytes()
    frame.write_bytes(good[:64])  # a truncated PNG: the loader cannot decode it
    out = tmp_path / "ray"
    one = ("--engine", "ray", "--workers", "1")  # failure semantics need no second actor (fewer processes)
    assert _label(*label_args(world, out, *one)) == 1
    text = capsys.readouterr()
    assert "windows labeled | 3" in text.out and "windows failed | 1" in text.out
    assert "error FileNotFoundError | 1" in text.out  # the worker's own exception, as the serial run reports it
    assert "| worker deaths | 0 |" in text.out and "| windows retried after a worker death | 0 |" in text.out
    assert "window 0001_000006 failed" in text.err
    assert not (out / "windows" / "0001_000006.json").exists()

    frame.write_bytes(good)  # repaired: the rerun labels that window alone
    assert _label(*label_args(world, out, *one)) == 0
    text = capsys.readouterr().out
    assert "windows already done (skipped) | 3" in text and "windows labeled | 1" in text
    # the same bytes as the serial run on the original world, once the copy's folder name is put back
    assert output_differences(serial_out, out, rename=(str(world), str(tiny_world))) == []
