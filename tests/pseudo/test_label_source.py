"""The PLOT label source (the training data set's labels), on a tiny synthetic world.

- a cache miss labels the window once, every other keyframe of that window is a hit;
- labels on the fly equal the labels `plot-train label` writes for the same windows;
- a changed labeler config relabels, an unchanged one never does;
- the source survives pickling (DataLoader workers) and labels the same in a worker process.
"""

from __future__ import annotations

import pickle
from pathlib import Path

import numpy as np
import pytest

from plot_train.data.kitti.labels import format_label_line, read_label_file
from plot_train.data.kitti.splits import read_split
from plot_train.data.synthetic.config import WorldConfig
from plot_train.data.synthetic.writer import write_world
from plot_train.plot.windows import synthetic_keyframe_tasks
from plot_train.pseudo.source import build_label_source

TINY = dict(width=416, height=128, frames=32, n_objects=6, keyframe_stride=3, threads=1)
PERCEPTION = {"segmenter": "sim", "depth": "sim", "tracker": "sim",
              "segmenter_options": {"preset": "clean"}, "depth_options": {"preset": "clean"},
              "tracker_options": {"preset": "clean"}}


@pytest.fixture(scope="module")
def world(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("pseudo") / "world"
    write_world(out, sequences=1, seed=3, config=WorldConfig(**TINY), log=None)
    return out


def _lines(objs) -> list[str]:
    return [format_label_line(o) for o in objs]


def test_specs_share_sequence_windows(world: Path):
    ids = read_split(world / "object" / "training", "trainval")
    specs = synthetic_keyframe_tasks(world, ids, mode="sequence", size=20)
    windows = {(s.sequence, s.start, s.stop) for s in specs.values()}
    # 32 frames = windows [0, 20) and [20, 32); keyframes of one window share it
    assert windows <= {("0000", 0, 20), ("0000", 20, 32)} and len(windows) < len(ids)
    assert all(s.start <= s.keyframe < s.stop for s in specs.values())
    centred = synthetic_keyframe_tasks(world, ids, mode="keyframe", size=5)
    for s in centred.values():
        assert s.stop - s.start == 5 and s.start <= s.keyframe < s.stop


def test_miss_then_hits_and_config_change_relabels(world: Path, tmp_path: Path):
    pseudo = {"cache": str(tmp_path / "cache"), "perception": PERCEPTION}
    src = build_label_source(None, world / "object" / "training", "trainval", pseudo)
    ids = sorted(src.specs)
    first = src(ids[0])
    assert src.cache.stats.misses == 1
    for fid in ids[1:]:
        src(fid)
    assert src.cache.stats.misses == 1 and src.cache.stats.hits == len(ids) - 1
    # the clean world's keyframe labels find its ground-truth cars
    gt = [o for o in read_label_file(world / "object" / "training" / "label_2" / f"{ids[0]}.txt") if o.type == "Car"]
    assert gt and first, "the tiny world's first keyframe should have cars and labels (else nothing is checked)"
    d = np.min(np.linalg.norm(np.array([o.location for o in first])[:, None, [0, 2]]
                              - np.array([o.location for o in gt])[None, :, [0, 2]], axis=-1), axis=0)
    assert np.median(d) < 2.0
    # same config, fresh process state: a hit
    again = build_label_source(None, world / "object" / "training", "trainval", pseudo)
    assert _lines(again(ids[0])) == _lines(first) and again.cache.stats.misses == 0
    # a changed labeler config is a different key: it relabels
    changed = build_label_source(None, world / "object" / "training", "trainval",
                                 {**pseudo, "plot": {"hungarian_iou": 0.5}})
    changed(ids[0])
    assert changed.cache.stats.misses == 1


def test_pickled_source_labels_the_same(world: Path, tmp_path: Path):
    from plot_train.pseudo.source import LabelSource

    pseudo = {"cache": str(tmp_path / "cache"), "perception": PERCEPTION}
    src = build_label_source(None, world / "object" / "training", "trainval", pseudo)
    assert isinstance(src, LabelSource)  # what training depends on
    assert not isinstance(lambda fid: [], LabelSource)  # a plain callable has no prefetch
    fid = sorted(src.specs)[0]
    before = _lines(src(fid))
    clone = pickle.loads(pickle.dumps(src))
    assert clone._perception is None  # backends are rebuilt per process
    assert _lines(clone(fid)) == before


def test_prelabeled_equals_on_the_fly(world: Path, tmp_path: Path):
    from plot_train.cli import main

    out = tmp_path / "labels"
    rc = main(["label", "--data", str(world), "--layout", "synthetic", "--backend", "sim", "--preset", "clean",
               "--out", str(out)])
    assert rc == 0
    on_the_fly = build_label_source(None, world / "object" / "training", "trainval",
                                    {"cache": str(tmp_path / "cache"), "perception": PERCEPTION})
    prelabeled = build_label_source(None, world / "object" / "training", "trainval",
                                    {"cache": str(tmp_path / "cache2"), "perception": PERCEPTION,
                                     "labels_dir": str(out)})
    n_objects = 0
    for fid in sorted(on_the_fly.specs):
        assert _lines(prelabeled(fid)) == _lines(on_the_fly(fid)), fid
        n_objects += len(on_the_fly(fid))
    assert n_objects > 0  # equal because both are empty would prove nothing
    # with labels_dir nothing is labeled, not even by prefetch (it only checks the files are there)
    assert prelabeled.prefetch(progress=False)["labeled now"] == 0
    assert not list((tmp_path / "cache2").rglob("*.json"))


def test_rewritten_world_gets_new_window_keys(world: Path, tmp_path: Path):
    import json
    import shutil

    copy = tmp_path / "world"
    shutil.copytree(world, copy)
    ids = read_split(copy / "object" / "training", "trainval")
    before = synthetic_keyframe_tasks(copy, ids)
    assert synthetic_keyframe_tasks(copy, ids) == before  # same files, same keys
    meta = json.loads((copy / "world.json").read_text())
    meta["seed"] += 1  # as if `plot-train synth` rewrote the folder with another seed
    (copy / "world.json").write_text(json.dumps(meta))
    after = synthetic_keyframe_tasks(copy, ids)
    assert all(before[f].identity() != after[f].identity() for f in ids)


def test_pseudo_label_dataset_yields_plot_labels_and_names_unlabeled_frames(world: Path, tmp_path: Path):
    """The training data set over a PLOT source: its targets are the source's labels for the frame
    (the same boxes, as the label source returns them), and a frame with no PLOT window is refused
    up front, naming the folder and the frame."""
    from plot_train.train.pseudo_dataset import PseudoLabelDataset, WindowedLabelSource

    root = world / "object" / "training"
    src = build_label_source(None, root, "trainval", {"cache": str(tmp_path / "cache"), "perception": PERCEPTION})
    assert isinstance(src, WindowedLabelSource)
    ids = sorted(src.specs)
    ds = PseudoLabelDataset(source=src, root=root, split=ids[:3], resolution=(416, 128), classes=("Car",))
    assert len(ds) == 3
    for i, fid in enumerate(ids[:3]):
        want = [o for o in src(fid) if o.type == "Car"]
        assert int(ds[i].targets.labels.numel()) <= len(want)  # the filters may drop far / tiny boxes
    assert sum(int(ds[i].targets.labels.numel()) for i in range(3)) > 0
    with pytest.raises(KeyError, match="no PLOT window.*999999"):
        PseudoLabelDataset(source=src, root=root, split=[ids[0], "999999"], resolution=(416, 128), classes=("Car",))
