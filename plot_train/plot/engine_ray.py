"""Label windows on a pool of Ray actors: ``plot-train label --engine ray`` (issue #18).

:class:`RayEngine` keeps the engine protocol of :mod:`plot_train.plot.engine`
(``run(tasks, make_worker, on_result) -> EngineRun``). Each actor calls ``make_worker()`` once, so
the perception backends are loaded once per actor (on its own GPU when ``gpus_per_worker > 0``: Ray
sets the actor's ``CUDA_VISIBLE_DEVICES``, so a backend's device ``auto`` picks that GPU), and then
labels one window at a time. The task list goes to the object store once and each actor reads it
once; a call names a window by its index. The driver keeps one window in flight per actor, so an
actor that dies takes exactly one window with it.

Failures, told apart by what Ray raises:

- the worker raises (``RayTaskError``: a corrupt frame, a window the labeler cannot handle): the
  window is reported to ``on_result`` with the original exception and not retried, since the same
  input raises again;
- the actor dies (``RayActorError``: killed, out of memory, its node lost; or any other ``RayError``
  about the process): the window goes back to the front of the queue and runs on another actor, and a
  replacement actor is started; after ``max_attempts`` deaths on one window it is reported as
  :class:`WorkerLost`. Outputs are written by the worker with atomic renames and the window's
  finished marker last, so a window cut short leaves no torn file and its rerun writes the same bytes;
- ``make_worker()`` raises inside an actor (backends cannot load on that node): the run stops with
  :class:`WorkerStartError` naming the cause, rather than starting actors forever.

Every worker writes its outputs itself, so on a cluster ``--out`` (and a label cache) must be a path
every node sees (shared storage): see docs/label_at_scale.md. Ray is imported inside
:meth:`RayEngine.run` only: importing this module does not import ray.
"""

from __future__ import annotations

import argparse
import functools
import os
import socket
import sys
import time
from collections import deque
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

from plot_train.plot.engine import EngineRun, SerialEngine, WorkerTally

ENGINES = ("serial", "ray")


class WorkerLost(RuntimeError):
    """A window whose worker process died ``max_attempts`` times while labeling it."""


class WorkerStartError(RuntimeError):
    """A Ray actor could not build its worker (``make_worker()`` raised), or none is left to run on."""


class _WindowActor:
    """The body of one Ray actor: one worker, the run's task list, one window per call."""

    def __init__(self, make_worker: Callable[[], Callable[[Any], dict]], tasks: list) -> None:
        self._tasks = tasks
        self._worker = make_worker()

    def ready(self) -> str:
        return f"{socket.gethostname()}:{os.getpid()}"

    def label(self, index: int) -> tuple[dict, float]:
        t0 = time.perf_counter()
        summary = self._worker(self._tasks[index])
        return summary, time.perf_counter() - t0


@dataclass
class _Slot:
    """One actor of the pool and its tally."""

    actor: Any
    tally: WorkerTally


class RayEngine:
    """Windows on a pool of Ray actors (module docstring).

    ``address``: None starts a local Ray on this machine (unless ``ray.init`` was called already, whose
    session is used), ``"auto"`` joins the cluster this node belongs to, ``"HOST:PORT"`` a given head.
    ``workers``: actors in the pool (None: as many as the cluster's CPUs / GPUs hold at once);
    ``gpus_per_worker`` / ``cpus_per_worker``: what each actor reserves (fractions allowed);
    ``max_attempts``: runs of one window before its workers' deaths make it :class:`WorkerLost`;
    ``max_worker_starts``: actors started in all, replacements included (None: 2 x workers + max_attempts).
    """

    name = "ray"

    def __init__(self, address: str | None = None, *, workers: int | None = None, gpus_per_worker: float = 0.0,
                 cpus_per_worker: float = 1.0, max_attempts: int = 3, max_worker_starts: int | None = None) -> None:
        if workers is not None and workers < 1:
            raise ValueError(f"RayEngine: workers = {workers}: need at least 1")
        if gpus_per_worker < 0 or cpus_per_worker < 0:
            raise ValueError(f"RayEngine: gpus_per_worker = {gpus_per_worker}, cpus_per_worker = {cpus_per_worker}: "
                             "must be >= 0")
        if max_attempts < 1:
            raise ValueError(f"RayEngine: max_attempts = {max_attempts}: need at least 1")
        self.address = address
        self.workers = workers
        self.gpus_per_worker = float(gpus_per_worker)
        self.cpus_per_worker = float(cpus_per_worker)
        self.max_attempts = int(max_attempts)
        self.max_worker_starts = max_worker_starts

    def run(self, tasks: Iterable[Any], make_worker: Callable[[], Callable[[Any], dict]],
            on_result: Callable[[Any, Any], None]) -> EngineRun:
        """Label every task on the actor pool; ``on_result`` is called here, once per task, as each finishes."""
        ray = _import_ray()
        tasks = list(tasks)
        t0 = time.perf_counter()
        if not tasks:
            return EngineRun(self.name, 0.0)
        started_here = _connect(ray, self.address)
        scheduler = None
        try:
            n = min(self._pool_size(ray), len(tasks))
            starts = self.max_worker_starts if self.max_worker_starts is not None else 2 * n + self.max_attempts
            scheduler = _Scheduler(ray, tasks, make_worker, on_result, self._actor_options(), self.max_attempts,
                                   max(starts, n))
            scheduler.start(n)
            scheduler.loop()
            return EngineRun(self.name, time.perf_counter() - t0, [s.tally for s in scheduler.slots],
                             worker_deaths=scheduler.deaths, retried=scheduler.retried, lost=scheduler.lost)
        finally:
            if scheduler is not None:
                scheduler.close()
            if started_here:
                ray.shutdown()

    def _actor_options(self) -> dict:
        # max_restarts=0: a dead actor stays dead and its window is rescheduled here, on another actor
        return {"num_cpus": self.cpus_per_worker, "num_gpus": self.gpus_per_worker, "max_restarts": 0}

    def _pool_size(self, ray) -> int:
        have = ray.cluster_resources()
        cpus, gpus = float(have.get("CPU", 0.0)), float(have.get("GPU", 0.0))
        if self.workers is not None:
            n = self.workers
        else:
            fits = [cpus / self.cpus_per_worker] if self.cpus_per_worker > 0 else []
            fits += [gpus / self.gpus_per_worker] if self.gpus_per_worker > 0 else []
            n = max(1, int(min(fits))) if fits else 1
        if cpus < self.cpus_per_worker or gpus < self.gpus_per_worker:
            # an autoscaling cluster may add the nodes later; a fixed one never runs these actors
            print(f"plot-train label: the Ray cluster has {cpus:g} CPUs and {gpus:g} GPUs now, less than one worker "
                  f"needs ({self.cpus_per_worker:g} CPUs, {self.gpus_per_worker:g} GPUs); waiting for the "
                  "autoscaler", file=sys.stderr)
        return n


class _Scheduler:
    """The driver side of one run: the queue, the actor pool, retries and tallies."""

    def __init__(self, ray, tasks: list, make_worker, on_result, actor_options: dict, max_attempts: int,
                 max_starts: int) -> None:
        self.ray, self.tasks, self.make_worker, self.on_result = ray, tasks, make_worker, on_result
        self.actor_cls = ray.remote(_WindowActor).options(**actor_options)
        self.tasks_ref = ray.put(tasks)
        self.max_attempts, self.starts_left = max_attempts, max_starts
        self.pending: deque[int] = deque(range(len(tasks)))
        self.attempts = [0] * len(tasks)
        self.inflight: dict[Any, tuple[_Slot, int | None]] = {}  # ObjectRef -> (actor, window index; None: ready)
        self.slots: list[_Slot] = []
        self.idle: deque[_Slot] = deque()
        self.finished = 0
        self.deaths = self.retried = self.lost = 0

    def start(self, n: int) -> None:
        for _ in range(n):
            self._start_actor()

    def _start_actor(self) -> None:
        self.starts_left -= 1
        slot = _Slot(self.actor_cls.remote(self.make_worker, self.tasks_ref), WorkerTally(f"w{len(self.slots)}"))
        self.slots.append(slot)
        self.inflight[slot.actor.ready.remote()] = (slot, None)

    def loop(self) -> None:
        while self.finished < len(self.tasks):
            while self.idle and self.pending:
                slot, index = self.idle.popleft(), self.pending.popleft()
                self.inflight[slot.actor.label.remote(index)] = (slot, index)
            if not self.inflight:  # every actor died and no start is left: what remains is lost
                while self.pending:
                    self._lost(self.pending.popleft(), "no Ray worker left to run it (all died)")
                break
            (ref,), _ = self.ray.wait(list(self.inflight), num_returns=1)
            slot, index = self.inflight.pop(ref)
            self._collect(ref, slot, index)

    def _collect(self, ref, slot: _Slot, index: int | None) -> None:
        from ray.exceptions import RayActorError, RayError, RayTaskError

        try:
            value = self.ray.get(ref)
        except RayTaskError as err:  # the window's own failure: reported, never retried
            cause = err.cause if isinstance(err.cause, BaseException) and index is not None else err
            if index is None:
                raise WorkerStartError(f"Ray worker {slot.tally.name} failed to start: {cause}") from err
            slot.tally.failed += 1
            self.idle.append(slot)
            self._finish(index, cause)
            return
        except RayActorError as err:
            if getattr(err, "actor_init_failed", False):  # make_worker raised in the actor
                raise WorkerStartError(f"Ray worker {slot.tally.name} could not build its worker "
                                       f"(make_worker raised): {err}") from err
            self._died(slot, index, err)
            return
        except RayError as err:  # the process, not the window: out of memory, worker crashed, object lost
            self._died(slot, index, err)
            return
        if index is None:
            slot.tally.where = value
        else:
            summary, seconds = value
            slot.tally.windows += 1
            slot.tally.seconds += seconds
            self._finish(index, summary)
        self.idle.append(slot)

    def _died(self, slot: _Slot, index: int | None, err: Exception) -> None:
        slot.tally.died = True
        self.deaths += 1
        self.ray.kill(slot.actor)  # an unreachable actor must not go on writing while its window reruns
        if index is not None:
            self.attempts[index] += 1
            if self.attempts[index] < self.max_attempts:
                self.pending.appendleft(index)  # next free actor; this one is gone, so another worker
                self.retried += 1
            else:
                self._lost(index, f"its Ray worker died {self.attempts[index]} times (last: "
                                  f"{type(err).__name__}: {str(err).splitlines()[0] if str(err) else ''})")
        if self.pending and self.starts_left > 0:
            self._start_actor()

    def _lost(self, index: int, why: str) -> None:
        self.lost += 1
        self._finish(index, WorkerLost(why))

    def _finish(self, index: int, result: Any) -> None:
        self.finished += 1
        self.on_result(self.tasks[index], result)

    def close(self) -> None:
        for slot in self.slots:
            self.ray.kill(slot.actor)


def _import_ray():
    try:
        import ray
    except ImportError as exc:
        raise SystemExit("plot-train label --engine ray needs Ray: pip install 'plot-train[cluster]' "
                         f"(or pip install ray) ({exc})") from None
    return ray


def _connect(ray, address: str | None) -> bool:
    """Join (or start) a Ray session unless one is up; True when this call started it."""
    if ray.is_initialized():
        return False
    if address is None:
        ray.init(include_dashboard=False)  # a local single-machine Ray; the dashboard needs ray[default]
    else:
        ray.init(address=address)
    return True


# ---------------------------------------------------------------------------------- command line
def add_engine_arguments(parser: argparse.ArgumentParser) -> None:
    """``--engine serial|ray`` and the Ray pool's flags (cheap: imports nothing)."""
    g = parser.add_argument_group("engine (docs/label_at_scale.md)")
    g.add_argument("--engine", default="serial", choices=ENGINES,
                   help="serial (default): windows one after another in this process; ray: on a pool of Ray "
                        "actors (pip install 'plot-train[cluster]')")
    g.add_argument("--address", default=None,
                   help="ray: 'auto' (the cluster of this node), HOST:PORT of a head node; default: a local Ray")
    g.add_argument("--workers", type=int, default=None,
                   help="ray: actors in the pool (default: as many as the cluster's CPUs / GPUs hold)")
    g.add_argument("--gpus-per-worker", type=float, default=0.0, help="ray: GPUs each actor reserves (default 0)")
    g.add_argument("--cpus-per-worker", type=float, default=1.0, help="ray: CPUs each actor reserves (default 1)")


def engine_from_args(args: argparse.Namespace):
    """The engine the flags of :func:`add_engine_arguments` ask for; Ray flags without ``--engine ray`` fail."""
    if args.engine == "serial":
        given = [f for f, v in (("--address", args.address), ("--workers", args.workers)) if v is not None]
        if given:
            raise SystemExit(f"plot-train label: {', '.join(given)} apply to --engine ray")
        return SerialEngine()
    try:
        return RayEngine(args.address, workers=args.workers, gpus_per_worker=args.gpus_per_worker,
                         cpus_per_worker=args.cpus_per_worker)
    except ValueError as exc:
        raise SystemExit(f"plot-train label: {exc}") from None


# ---------------------------------------------------------------------------------- label cache
class _CacheWorker:
    """Labels one WindowSpec into the label cache through the label source (``window_body``)."""

    def __init__(self, source) -> None:
        self.source = source  # a PlotLabelSource: picklable, builds its backends once per process

    def __call__(self, spec) -> dict:
        _, hit = self.source.window_body(spec)
        return {"window": f"{spec.sequence}_{spec.start:06d}", "hit": bool(hit)}


def prefill_label_cache(source, engine, progress: bool = True) -> dict[str, Any]:
    """Label every window of a :class:`plot_train.pseudo.source.PlotLabelSource` into its cache on ``engine``.

    Each window goes through ``source.window_body`` (the same key, lock, atomic store and body as
    labeling on the fly), so a later ``train --pseudo plot`` with the same settings finds every window
    as a hit. ``engine`` is a :class:`RayEngine` or a ``SerialEngine``; returns counts for a table.
    """
    unique: dict[str, Any] = {}
    for spec in source.specs.values():
        unique.setdefault(spec.window_key(), spec)
    counts = {"windows": len(unique), "cache hits": 0, "labeled now": 0, "failed": 0}
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(unique), desc="PLOT labeling (cache)", unit="window", file=sys.stderr)

    def on_result(spec, result) -> None:
        if isinstance(result, BaseException):
            counts["failed"] += 1
            print(f"label cache: window {spec.sequence} {spec.start}-{spec.stop - 1} failed: {result}", file=sys.stderr)
        else:
            counts["cache hits" if result["hit"] else "labeled now"] += 1
        if bar is not None:
            bar.update(1)

    run = engine.run(list(unique.values()), functools.partial(_CacheWorker, source), on_result)
    if bar is not None:
        bar.close()
    counts["seconds"] = round(run.seconds, 1)
    return counts
