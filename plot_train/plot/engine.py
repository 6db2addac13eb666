"""How ``plot-train label`` runs its window tasks: the engine seam, and the serial engine.

An engine takes independent window tasks and runs each through a worker:

    engine.run(tasks, make_worker, on_result) -> EngineRun

``tasks``
    a list of :class:`plot_train.plot.windows.WindowTask`, the windows still to label (the caller
    has dropped the finished ones: ``store.done(task)``). Each is frozen, picklable and JSON-able
    (``to_dict`` / ``WindowTask.from_dict``) and self-contained: it loads its own frames, and a later
    window of a sequence loads the previous window's last frame itself for its pose link, so tasks
    may run in any order, in any process, on any machine that sees the data. The serial engine runs
    them in list order.
``make_worker``
    a callable with no arguments that returns ``worker``; called once per worker process, where
    that worker runs (the serial engine: once, here). It builds what is costly to build and must not
    be rebuilt per window: the perception backends (models on a device) and the label store. In
    ``plot-train label`` it is a :class:`plot_train.plot.sequence.WorkerFactory`: picklable; it
    builds the backends from ``perception_kwargs`` where it is called, and drops the backends it
    already holds (built in the command's process) when pickled.
``worker(task) -> dict``
    labels the window and writes it through the store (label files, sidecars, then the finished
    marker, each atomically; :class:`plot_train.plot.label_store.KittiFolderStore` or
    :class:`plot_train.plot.label_store.LabelCacheStore`) and returns a JSON-able summary:
    ``{"window": str, "frames": int, "objects": int, "reasons": list[str], "seconds": float}``
    (``reasons``: the window log's reasons, :func:`plot_train.plot.sequence.log_reasons`). It
    raises on failure; a failed window leaves no marker, so a rerun labels it again. Writing the same
    task twice gives the same files (atomic replace), so an engine may retry a failed task or run a
    straggler twice.
``on_result(task, result)``
    called in the caller's process exactly once per task, in completion order, with the worker's
    summary dict or the exception it raised (a remote engine passes the worker's own exception where
    it can, e.g. the cause of a wrapped remote error). It feeds the progress bar and the closing
    table; it should not raise. After ``run`` returns, the caller assembles per-sequence outputs
    (poses.txt, the tracking file) from the store
    (:func:`plot_train.plot.sequence.assemble_sequence`): only a finished prefix of each sequence's
    windows is chained, so no engine needs to order windows.

KeyboardInterrupt and SystemExit are not results: they stop the run (finished windows stay
finished: a rerun skips them).
"""

from __future__ import annotations

import os
import socket
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

from plot_train.plot.windows import WindowTask

Worker = Callable[[WindowTask], dict[str, Any]]
OnResult = Callable[[WindowTask, "dict[str, Any] | Exception"], None]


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
    """What ``engine.run`` returns: wall seconds, per-worker tallies and worker failures.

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
    """Runs the tasks one after the other in this process, with one worker (built only if there is work)."""

    name = "serial"

    def run(self, tasks: Sequence[WindowTask], make_worker: Callable[[], Worker], on_result: OnResult) -> EngineRun:
        t_start = time.perf_counter()
        if not tasks:
            return EngineRun(self.name, 0.0)
        worker = make_worker()
        tally = WorkerTally("serial", f"{socket.gethostname()}:{os.getpid()}")
        for task in tasks:
            t0 = time.perf_counter()
            try:
                result: dict[str, Any] | Exception = worker(task)
                tally.windows += 1
            except Exception as exc:  # one bad window must not lose the others
                result = exc
                tally.failed += 1
            tally.seconds += time.perf_counter() - t0
            on_result(task, result)
        return EngineRun(self.name, time.perf_counter() - t_start, [tally])
