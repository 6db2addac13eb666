"""RayEngine on its own, with toy workers: a worker killed from outside (SIGKILL) has its task rerun on
another actor, a task that kills every worker is given up after max_attempts, a task that raises is
reported once, and a worker that cannot start stops the run."""

from __future__ import annotations

import os
import signal
import sys
import threading
import time
from pathlib import Path

import pytest

pytest.importorskip("ray")

from plot_train.plot.engine_ray import RayEngine, WorkerLost, WorkerStartError  # noqa: E402


@pytest.fixture(autouse=True)
def _by_value(ray_local):
    ray_local.cloudpickle.register_pickle_by_value(sys.modules[__name__])  # the actors need not import tests/


class _Toy:
    """Squares ``task["x"]``; ``task["hang"]``: writes its pid there and sleeps (once: a flag beside it);
    ``task["exit"]``: the process exits every time; ``task["raise"]``: raises ValueError."""

    def __call__(self, task: dict) -> dict:
        if task.get("hang"):
            pid_file = Path(task["hang"])
            if not pid_file.with_suffix(".done").exists():
                pid_file.with_suffix(".done").touch()
                pid_file.write_text(str(os.getpid()))
                time.sleep(60)
        if task.get("exit"):
            os._exit(3)
        if task.get("raise"):
            raise ValueError(f"bad input {task['x']}")
        return {"y": task["x"] ** 2, "pid": os.getpid()}


def _run(engine, tasks):
    results = {}
    run = engine.run(tasks, _Toy, lambda task, r: results.setdefault(task["x"], r))
    return run, results


def test_a_worker_killed_from_outside_is_replaced_and_its_task_rerun(ray_local, tmp_path):
    pid_file = tmp_path / "busy.pid"
    tasks = [{"x": i} for i in range(6)]
    tasks[2]["hang"] = str(pid_file)

    def kill_when_busy():
        for _ in range(600):
            if pid_file.is_file() and pid_file.read_text():
                os.kill(int(pid_file.read_text()), signal.SIGKILL)  # as the kernel's OOM killer would
                return
            time.sleep(0.05)

    killer = threading.Thread(target=kill_when_busy)
    killer.start()
    run, results = _run(RayEngine(workers=2), tasks)
    killer.join()
    assert {x: r["y"] for x, r in results.items()} == {i: i * i for i in range(6)}
    assert results[2]["pid"] != int(pid_file.read_text())  # rerun in another process
    assert (run.worker_deaths, run.retried, run.lost) == (1, 1, 0)
    assert len(run.workers) == 3 and sum(w.died for w in run.workers) == 1  # a replacement was started
    assert sum(w.windows for w in run.workers) == 6


def test_a_task_that_kills_every_worker_is_lost_after_max_attempts(ray_local):
    tasks = [{"x": i, "exit": i == 1} for i in range(4)]
    run, results = _run(RayEngine(workers=2, max_attempts=2), tasks)
    assert isinstance(results[1], WorkerLost) and "died 2 times" in str(results[1])
    assert {x: results[x]["y"] for x in (0, 2, 3)} == {0: 0, 2: 4, 3: 9}
    assert (run.worker_deaths, run.retried, run.lost) == (2, 1, 1)


def test_a_task_that_raises_is_reported_once(ray_local):
    tasks = [{"x": i, "raise": i == 2} for i in range(4)]
    run, results = _run(RayEngine(workers=2), tasks)
    assert type(results[2]) is ValueError and str(results[2]) == "bad input 2"  # the worker's own exception
    assert (run.worker_deaths, run.retried, run.lost) == (0, 0, 0)
    assert sum(w.failed for w in run.workers) == 1 and sum(w.windows for w in run.workers) == 3


def _no_backends():
    raise FileNotFoundError("weights/sam: no such folder")


def test_a_worker_that_cannot_start_stops_the_run(ray_local):
    with pytest.raises(WorkerStartError, match="weights/sam"):
        RayEngine(workers=1).run([{"x": 1}], _no_backends, lambda task, r: None)


def test_bad_pool_settings_fail_at_construction():
    for kwargs in ({"workers": 0}, {"gpus_per_worker": -1}, {"max_attempts": 0}):
        with pytest.raises(ValueError, match="RayEngine"):
            RayEngine(**kwargs)
