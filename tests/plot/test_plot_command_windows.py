"""Window tasks (plot/windows.py): one type for ``plot-train label`` and training, self-contained,
round-tripping through JSON and pickle; and the engine seam (plot/engine.py)."""

from __future__ import annotations

import dataclasses
import json
import pickle

import numpy as np
import pytest

from plot_train.plot import windows as W
from plot_train.plot.engine import SerialEngine
from plot_train.plot.windows import WindowTask


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    """One 12-frame sequence with a keyframe every 3 frames (no margin: keyframes near both ends)."""
    from plot_train.data.synthetic.config import WorldConfig
    from plot_train.data.synthetic.writer import write_world

    out = tmp_path_factory.mktemp("windows") / "world"
    write_world(out, sequences=1, seed=5, config=WorldConfig(width=416, height=128, frames=12, n_objects=6,
                                                             keyframe_stride=3, keyframe_margin=0, threads=1), log=None)
    return out


@pytest.fixture(scope="module")
def frame_folder(tmp_path_factory):
    """7 small frames with distinct content (a video as a frame folder)."""
    import cv2

    d = tmp_path_factory.mktemp("frames")
    rng = np.random.default_rng(0)
    for i in range(7):
        cv2.imwrite(str(d / f"f{i}.png"), rng.integers(0, 255, (24, 32, 3), dtype=np.uint8))
    return d


def _round_trips(task: WindowTask) -> None:
    again = WindowTask.from_dict(json.loads(json.dumps(task.to_dict())))
    assert again == task and again.identity() == task.identity()
    assert pickle.loads(pickle.dumps(task)) == task


def test_synthetic_tasks_round_trip_and_load_the_same_frames(world):
    tasks = W.synthetic_sequence_tasks(world, 5)
    # 12 frames, size 5: [0,5) [5,10) and a 2-frame rest merged into the second (min_last = 5)
    assert [(t.start, t.stop, t.seq_index) for t in tasks] == [(0, 5, 0), (5, 12, 1)]
    assert tasks[1].frame_names == tuple(f"{i:06d}" for i in range(5, 12))
    assert tasks[1].label_dir == "sequences/0000/label_2" and tasks[1].name == "0000_000005"
    for t in tasks:
        _round_trips(t)
    again = WindowTask.from_dict(json.loads(json.dumps(tasks[1].to_dict())))
    a, b = tasks[1].load(), again.load()
    assert a.frame_ids == b.frame_ids == list(range(5, 12))
    assert all(np.array_equal(f.image, g.image) for f, g in zip(a.frames, b.frames))
    # the link frame is the previous window's last frame, loaded by the task itself
    prev_last = tasks[0].load().frames[-1]
    link = tasks[1].load_previous_last_frame()
    assert link.key == prev_last.key == ("0000", 4) and np.array_equal(link.image, prev_last.image)
    assert not tasks[0].links_to_previous()
    with pytest.raises(ValueError, match="first of its sequence"):
        tasks[0].load_previous_last_frame()


def test_training_and_label_windows_are_one_type(world):
    """A training keyframe's sequence window is `plot-train label`'s window, the keyframe marked; its
    identity (the label-cache key's window part) keeps the fields the cache was keyed by."""
    label = {t.name: t for t in W.synthetic_sequence_tasks(world, 5)}
    train = W.synthetic_keyframe_tasks(world, ["000000", "000001", "000002"], mode="sequence", size=5)
    from plot_train.data.synthetic.loader import object_mapping

    mapping = object_mapping(world)
    for fid, task in train.items():
        seq, t = mapping[int(fid)]
        assert task.keyframe == t and task.start <= t < task.stop
        assert dataclasses.replace(task, keyframe=None) == label[task.name]
    task = next(iter(train.values()))
    assert task.identity() == {"layout": "synthetic", "root": str(world.resolve()), "sequence": "0000",
                               "start": task.start, "stop": task.stop,
                               "content": W.synthetic_content_fingerprint(world, "0000")}
    centred = W.synthetic_keyframe_tasks(world, ["000001"], mode="keyframe", size=5)["000001"]
    t = mapping[1][1]
    assert (centred.kind, centred.frame_names, centred.label_dir) == ("keyframe", ("000001",), "training/label_2")
    assert centred.stop - centred.start == 5 and centred.load().keyframe == t - centred.start
    _round_trips(centred)
    with pytest.raises(ValueError, match="window mode"):
        W.synthetic_keyframe_tasks(world, ["000001"], mode="centre")


def test_real_sequence_task_reopens_its_sequence_and_keeps_K(frame_folder):
    from plot_train.data.loaders import open_sequences

    ref = W.SequenceRef("video", str(frame_folder), frame_folder.name, options=(("fps", 5.0),))
    (seq,) = open_sequences("video", frame_folder, fps=5.0)
    tasks = W.sequence_tasks([seq], [ref], 3)
    assert [(t.start, t.stop) for t in tasks] == [(0, 3), (3, 7)]  # 1-frame rest merged (min_last = 3)
    K = np.array([[40.0, 0, 16], [0, 41.0, 12], [0, 0, 1]])
    tasks = W.with_intrinsics(tasks, {seq.name: K})
    shipped = [WindowTask.from_dict(json.loads(json.dumps(t.to_dict()))) for t in tasks]
    W._OPENED.clear()  # as in a fresh worker process: the task indexes its sequence itself
    win = shipped[1].load()
    assert win.frame_ids == [3, 4, 5, 6]
    assert np.array_equal(win.frames[0].image, seq.frame(3).image)
    assert all(np.array_equal(f.K, K) for f in win.frames)
    prev = shipped[1].load_previous_last_frame()
    assert prev.key == (seq.name, 2) and np.array_equal(prev.K, K)
    assert shipped[1].identity()["K"] == K.ravel().tolist()
    gone = dataclasses.replace(tasks[0], source=dataclasses.replace(
        tasks[0].source, ref=dataclasses.replace(ref, path=str(frame_folder / "missing"))))
    with pytest.raises(FileNotFoundError, match="missing"):
        gone.load()


def test_kitti_object_task_round_trips_and_bad_input_names_the_field():
    (task,) = W.kitti_object_tasks("/data/raw", "/data/mapping", [42], 7)
    assert (task.name, task.frame_names, task.kind) == ("object_000042", ("000042",), "keyframe")
    assert task.start is None and task.keyframe is None  # known once its drive is indexed
    _round_trips(task)
    with pytest.raises(ValueError, match="kind 'frame'"):
        dataclasses.replace(task, kind="frame")
    with pytest.raises(ValueError, match="source layout 'lidar'"):
        WindowTask.from_dict({**task.to_dict(), "source": {"layout": "lidar"}})


def test_serial_engine_reports_every_task_and_survives_a_failure():
    made, seen = [], []

    def make_worker():
        made.append(1)

        def worker(task):
            if task == "b":
                raise RuntimeError("bad window")
            return {"window": task}

        return worker

    SerialEngine().run(["a", "b", "c"], make_worker, lambda task, r: seen.append((task, r)))
    assert len(made) == 1 and [t for t, _ in seen] == ["a", "b", "c"]
    assert seen[0][1] == {"window": "a"} and isinstance(seen[1][1], RuntimeError) and seen[2][1] == {"window": "c"}
    SerialEngine().run([], make_worker, lambda task, r: seen.append(r))
    assert len(made) == 1  # nothing to do: no worker (no backends) built
