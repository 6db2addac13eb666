"""Label stores (plot/label_store.py) read back what they wrote; the pose chain of a sequence
(plot/sequence.py) on hand-made windows; a killed ``plot-train label`` run resumes to the same files."""

from __future__ import annotations

import json

import numpy as np
import pytest

from plot_train.data.frames import Frame, Window
from plot_train.data.kitti.labels import format_label_line
from plot_train.data.kitti.objects import KittiObject
from plot_train.plot.label_store import KittiFolderStore, LabelCacheStore
from plot_train.plot.pipeline import TrackSummary, WindowLabels
from plot_train.plot.sequence import FinishedWindow, LabeledWindow, chain_windows
from plot_train.plot.windows import SyntheticSpan, WindowTask


def _car(x: float, score: float) -> KittiObject:
    return KittiObject("Car", 0.0, 0, -1.2, np.array([100.0, 80.0, 180.0, 140.0]), np.array([1.5, 1.6, 3.9]),
                       np.array([x, 1.6, 14.0]), -1.5, score)


def _labeled() -> tuple[WindowTask, LabeledWindow]:
    """A 3-frame window of sequence 0007 (frames 10-12): a car in frames 10 and 11, nothing in 12."""
    task = WindowTask("0007_000010", "sequence", "0007", ("000010", "000011", "000012"), "sequences/0007/label_2",
                      SyntheticSpan("/nowhere", "0007", 10, 13), seq_index=1)
    frames = [Frame(np.zeros((4, 6, 3), np.uint8), np.eye(3), ("0007", t)) for t in (10, 11, 12)]
    labels = WindowLabels.empty("0007", [10, 11, 12], "window 0007:10-12 (3 frames)")
    labels.objects[0], labels.objects[1] = [_car(2.0, 0.9)], [_car(2.5, 0.8)]
    labels.track_ids[0], labels.track_ids[1] = [4], [4]
    labels.motion[0], labels.motion[1] = ["moving"], ["moving"]
    labels.flags[0], labels.flags[1] = [[]], [["recovered"]]
    labels.tracks = [TrackSummary(4, "Car", 0.85, True, 3.0, 0, 500, [0, 1])]
    labels.cam_to_ref[1][:3, 3] = [0.0, 0.0, 1.0]
    return task, LabeledWindow(Window("0007", frames), labels, np.eye(4))


def _lines(objs) -> list[str]:
    return [format_label_line(o) for o in objs]


def test_both_stores_read_back_what_they_wrote(tmp_path):
    task, labeled = _labeled()
    folder = KittiFolderStore(tmp_path / "out", provenance={"run": "test"})
    cache = LabelCacheStore(tmp_path / "cache", {"window": 3}, {"segmenter": "sim"})
    for store in (folder, cache):
        assert not store.done(task)
        assert store.write_window(task, labeled) == 2
        assert store.done(task)
        assert _lines(store.read_frame(task, 10)) == _lines([_car(2.0, 0.9)])
        assert _lines(store.read_frame(task, 11)) == _lines([_car(2.5, 0.8)])
        assert store.read_frame(task, 12) == []
    assert (tmp_path / "out" / "sequences" / "0007" / "label_2" / "000011.txt").is_file()
    side = json.loads((tmp_path / "out" / "sequences" / "0007" / "label_2" / "000011.json").read_text())
    assert side["track_ids"] == [4] and side["flags"] == [["recovered"]] and side["frame_in_window"] == 1
    marker = json.loads(folder.marker(task).read_text())
    assert marker["frames"] == ["000010", "000011", "000012"] and marker["n_tracks"] == 1 and marker["objects"] == 2
    finished = folder.read_finished(task)
    assert [f for f, _ in finished.frames] == [10, 11, 12] and finished.n_tracks == 1
    assert [tid for tid, _ in finished.frames[1][1]] == [4] and np.allclose(finished.cam_to_ref, labeled.labels.cam_to_ref)
    # a keyframe task reads its keyframe (its one label file; the cache's frame is the task's keyframe)
    other = WindowTask("object_000003", "keyframe", "0007", ("000003",), "training/label_2",
                       SyntheticSpan("/nowhere", "0007", 10, 13), keyframe=11)
    labeled.window.keyframe = 1
    for store in (folder, cache):
        store.write_window(other, labeled)
        assert _lines(store.read_frame(other)) == _lines([_car(2.5, 0.8)])
    assert sorted(p.name for p in (tmp_path / "out" / "training" / "label_2").glob("*.txt")) == ["000003.txt"]


def test_missing_frames_are_errors_naming_what_was_looked_for(tmp_path):
    task, labeled = _labeled()
    with pytest.raises(FileNotFoundError, match="not a `plot-train label` output folder"):
        KittiFolderStore(tmp_path / "empty").read_frame(task, 10)
    (tmp_path / "half" / "windows").mkdir(parents=True)
    with pytest.raises(FileNotFoundError, match="000010.txt - is the labeling finished"):
        KittiFolderStore(tmp_path / "half").read_frame(task, 10)
    with pytest.raises(KeyError, match="frame 9 is not one of its frames"):
        KittiFolderStore(tmp_path / "half").read_frame(task, 9)
    with pytest.raises(FileNotFoundError, match="not in the label cache"):
        LabelCacheStore(tmp_path / "cache", {}, {}).read_frame(task, 10)


def _shift(x=0.0, z=0.0) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = [x, 0.0, z]
    return T


def test_chain_windows_by_hand():
    a, b, c = _car(1.0, 0.9), _car(2.0, 0.9), _car(3.0, 0.9)
    first = FinishedWindow(np.stack([np.eye(4), _shift(x=1.0)]), None, 2, [(0, [(0, a)]), (1, [(1, b)])])
    second = FinishedWindow(np.stack([np.eye(4), _shift(z=2.0)]), _shift(x=0.5), 1, [(2, [(0, c)]), (3, [])])
    poses, by_frame = chain_windows([first, second])
    # window 2 starts at window 1's last camera (x = 1) moved by the link (x + 0.5), then z + 2
    assert np.allclose(poses[:, :3, 3], [[0, 0, 0], [1, 0, 0], [1.5, 0, 0], [1.5, 0, 2]])
    # ids of window 2 start past window 1's (n_tracks 2, + 1)
    assert {f: [tid for tid, _ in v] for f, v in by_frame.items()} == {0: [0], 1: [1], 2: [3]}
    # a failed link (None) chains with the identity: window 2's first camera is window 1's last
    failed = FinishedWindow(second.cam_to_ref, None, 1, second.frames)
    poses, _ = chain_windows([first, failed])
    assert np.allclose(poses[2:, :3, 3], [[1, 0, 0], [1, 0, 2]])
    assert chain_windows([])[0].shape == (0,)


def _outputs(out) -> dict[str, object]:
    """Every output but report.md, JSON with timings dropped (markers hold per-stage seconds)."""
    files = {}
    for p in sorted(out.rglob("*")):
        if p.is_file() and p.name != "report.md":
            rel = p.relative_to(out).as_posix()
            if p.suffix == ".json":
                d = json.loads(p.read_text())
                d.pop("stats", None)
                files[rel] = d
            else:
                files[rel] = p.read_bytes()
    return files


def test_killed_run_resumes_to_the_same_outputs(world, tmp_path, monkeypatch):
    from plot_train.cli import main

    def label(out):
        return main(["label", "--data", str(world), "--layout", "synthetic", "--backend", "sim", "--preset", "clean",
                     "--out", str(out), "--frames", "6"])

    assert label(tmp_path / "whole") == 0
    real_write = KittiFolderStore.write_window
    calls = []

    def killed_on_second(self, task, labeled):
        calls.append(task.name)
        if len(calls) == 2:
            raise KeyboardInterrupt  # the run is killed while labeling its second window
        return real_write(self, task, labeled)

    monkeypatch.setattr(KittiFolderStore, "write_window", killed_on_second)
    with pytest.raises(KeyboardInterrupt):
        label(tmp_path / "killed")
    monkeypatch.undo()
    assert [p.stem for p in (tmp_path / "killed" / "windows").glob("*.json")] == ["0000_000000"]
    assert not (tmp_path / "killed" / "sequences" / "0000" / "poses.txt").exists()
    assert label(tmp_path / "killed") == 0
    whole, resumed = _outputs(tmp_path / "whole"), _outputs(tmp_path / "killed")
    assert sorted(whole) == sorted(resumed) and len(whole) > 20
    assert [k for k in whole if whole[k] != resumed[k]] == []
