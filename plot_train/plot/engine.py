"""STAND-IN, written by helper G (issue #18) for helper B's ``plot/engine.py``, which is not merged yet.

The lead keeps B's module and carries over from this one what it lacks: ``EngineRun`` (what ``run``
returns: wall time and per-worker counts, for the closing table) and ``WorkerTally``.

The engine protocol (``SerialEngine`` here, ``RayEngine`` in :mod:`plot_train.plot.engine_ray`)::

    engine.run(tasks, make_worker, on_result) -> EngineRun

- ``tasks``: picklable, self-contained window tasks (each labeled and written without the others);
- ``make_worker()``: builds the callable holding the perception backends (called once per worker
  process); ``worker(task)`` labels one task, writes its outputs atomically and returns a JSON-able
  summary dict;
- ``on_result(task, summary_or_exception)``: called in the calling process once per task, as tasks
  finish (progress bar, closing table); an exception is the task's own failure, already final.
"""

from __future__ import annotations

import os
import socket
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any


@dataclass
class WorkerTally:
    """What one worker did: windows labeled / failed, seconds spent in ``worker(task)``."""

    name: str
    where: str = "-"  # host:pid of the worker process
    windows: int = 0
    failed: int = 0
    seconds: float = 0.0
    died: bool = False


@dataclass
class EngineRun:
    """The outcome of one ``engine.run``: wall seconds, per-worker tallies and worker failures.

    ``worker_deaths``: worker processes that died mid-window; ``retried``: windows run again after
    such a death; ``lost``: windows given up after their workers died too often (reported failed).
    """

    engine: str
    seconds: float
    workers: list[WorkerTally] = field(default_factory=list)
    worker_deaths: int = 0
    retried: int = 0
    lost: int = 0

    @property
    def windows_per_s(self) -> float:
        done = sum(w.windows for w in self.workers)
        return done / self.seconds if self.seconds > 0 else 0.0

    def tables(self) -> list[tuple[str, str]]:
        """(heading, markdown) of the closing engine table and the per-worker table."""
        from plot_train.report import markdown_table

        rows = [("engine", self.engine), ("workers started", len(self.workers)),
                ("windows / s (wall)", f"{self.windows_per_s:.3f}"), ("worker deaths", self.worker_deaths),
                ("windows retried after a worker death", self.retried), ("windows lost (workers died)", self.lost)]
        per = [(w.name, w.where, w.windows, w.failed, f"{w.seconds:.1f}", "died" if w.died else "ok")
               for w in self.workers]
        return [("Engine", markdown_table(["engine", ""], rows)),
                ("Workers", markdown_table(["worker", "host:pid", "windows", "failed", "busy s", "state"], per))]


class SerialEngine:
    """Every task in this process, in order: one worker, no retries."""

    name = "serial"

    def run(self, tasks: Iterable[Any], make_worker: Callable[[], Callable[[Any], dict]],
            on_result: Callable[[Any, Any], None]) -> EngineRun:
        t_start = time.perf_counter()
        worker = make_worker()
        tally = WorkerTally("serial", f"{socket.gethostname()}:{os.getpid()}")
        for task in tasks:
            t0 = time.perf_counter()
            try:
                result = worker(task)
                tally.windows += 1
            except Exception as exc:  # one bad window must not lose the others
                result = exc
                tally.failed += 1
            tally.seconds += time.perf_counter() - t0
            on_result(task, result)
        return EngineRun(self.name, time.perf_counter() - t_start, [tally])
