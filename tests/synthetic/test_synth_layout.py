"""Files of `plot-train synth`: both KITTI layouts, the devkit mapping, determinism."""

from __future__ import annotations

import hashlib
import re

import numpy as np
import pytest

from plot_train.data.kitti.calib import read_calib_file
from plot_train.data.kitti.labels import read_label_file
from plot_train.data.kitti.poses import read_poses
from plot_train.data.synthetic.config import WorldConfig
from plot_train.data.synthetic.loader import keyframe_window, list_sequences, load_truth, object_mapping
from plot_train.data.synthetic.writer import write_world


def _digest(root):
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file()}


def test_same_seed_gives_identical_files_and_another_seed_does_not(tmp_path):
    cfg = WorldConfig(width=320, height=96, frames=8, n_objects=6, keyframe_stride=4, keyframe_margin=2, threads=1)
    for name, seed, n in (("a", 3, 2), ("b", 3, 2), ("c", 4, 1)):
        write_world(tmp_path / name, sequences=n, seed=seed, config=cfg, log=None)
    da, db, dc = (_digest(tmp_path / n) for n in "abc")
    assert da == db
    assert len(da) > 40
    assert da["sequences/0000/image_02/000000.png"] != dc["sequences/0000/image_02/000000.png"]


def test_raw_layout_files_and_formats(small_world):
    seq = small_world / "sequences" / "0000"
    gt = load_truth(small_world, "0000")
    T = gt.frames
    for sub, ext in (("image_02", "png"), ("depth", "npy"), ("instance", "png")):
        assert sorted(p.name for p in (seq / sub).iterdir()) == [f"{t:06d}.{ext}" for t in range(T)]
    d = np.load(seq / "depth" / "000000.npy")
    assert d.dtype == np.float16 and d.shape == (128, 416)
    assert (d == 0).any() and (d > 0).mean() > 0.5  # sky is 0, most pixels hit something
    import cv2

    inst = cv2.imread(str(seq / "instance" / "000000.png"), cv2.IMREAD_UNCHANGED)
    assert inst.dtype == np.uint16
    calib = read_calib_file(seq / "calib.txt")
    np.testing.assert_allclose(calib.K, WorldConfig(width=416, height=128).K, rtol=1e-9)
    assert np.allclose(calib.p2_offset, 0.0)
    poses = read_poses(seq / "poses.txt")
    assert poses.shape == (T, 4, 4) and np.allclose(poses[0], np.eye(4))
    # level camera at 1.65 m: the height never changes, rotations are about y only
    assert np.allclose(poses[:, 1, 3], 0.0, atol=1e-9) and np.allclose(poses[:, 1, :3], [0, 1, 0], atol=1e-9)
    # ego speed from the poses stays within 0..15 m/s
    speed = np.linalg.norm(np.diff(poses[:, :3, 3], axis=0), axis=1) * 10.0
    assert speed.max() <= 15.0 + 1e-6
    for p in ("motion.json", "world.json", "label_02.txt", "gt.npz"):
        assert (seq / p).is_file()


def test_object_layout_mapping_and_splits(small_world):
    obj = small_world / "object"
    mapping = (obj / "devkit" / "mapping" / "train_mapping.txt").read_text().splitlines()
    rand = [int(x) for x in (obj / "devkit" / "mapping" / "train_rand.txt").read_text().strip().split(",")]
    # KITTI devkit format: 'DATE DRIVE FRAME' lines, one comma-separated 1-based permutation line
    assert all(re.fullmatch(r"synthetic \d{4} \d{10}", ln) for ln in mapping)
    assert sorted(rand) == list(range(1, len(mapping) + 1))
    images = sorted((obj / "training" / "image_2").iterdir())
    assert [p.name for p in images] == [f"{i:06d}.png" for i in range(len(rand))]
    pairs = object_mapping(small_world)
    for i, (seq, t) in enumerate(pairs):
        raw = small_world / "sequences" / seq / "image_02" / f"{t:06d}.png"
        assert raw.read_bytes() == images[i].read_bytes()
        labels = read_label_file(obj / "training" / "label_2" / f"{i:06d}.txt")
        gt = load_truth(small_world, seq)
        assert len(labels) == int((gt.written[t] > 0).sum())
        assert 6 <= t <= gt.frames - 1 - 10 or gt.frames < 21  # room for a 21-frame window (margin 10)
        read_calib_file(obj / "training" / "calib" / f"{i:06d}.txt")
    sets = {n: (obj / "ImageSets" / f"{n}.txt").read_text().split() for n in ("train", "val", "trainval")}
    assert sorted(sets["train"] + sets["val"]) == sets["trainval"] == [f"{i:06d}" for i in range(len(rand))]
    seq_of = {f"{i:06d}": s for i, (s, _) in enumerate(pairs)}
    assert not {seq_of[i] for i in sets["train"]} & {seq_of[i] for i in sets["val"]}
    assert sets["val"]


def test_keyframe_window_is_centred(small_world):
    seq, t = object_mapping(small_world)[0]
    w = keyframe_window(small_world, 0, size=21)
    assert w.sequence == seq and w.frames[w.keyframe].key == (seq, t)
    assert w.frame_ids == list(range(w.frame_ids[0], w.frame_ids[0] + len(w)))
    assert len(w) == min(21, load_truth(small_world, seq).frames)
    assert list_sequences(small_world) == ["0000", "0001"]


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_world_agents_never_overlap_and_keep_kitti_sizes(seed):
    from plot_train.data.synthetic.world import _footprint_corners, _overlap, generate_world

    w = generate_world(seed, WorldConfig(frames=40, n_objects=30))
    assert len(w.agents) >= 15
    fps = [_footprint_corners(a.x, a.z, a.ry, a.dims[2], a.dims[1], 0.0) for a in w.agents]
    for i in range(len(fps)):
        for j in range(i):
            assert not _overlap(fps[i], fps[j]), (seed, i, j)
    kinds = {a.kind for a in w.agents}
    assert {"parked", "moving"} <= kinds or seed  # at least the common kinds appear in seed 0
    for a in w.agents:
        assert a.cls in ("Car", "Pedestrian", "Cyclist")
        if a.cls == "Car":
            assert 1.1 < a.dims[0] < 2.0 and 1.3 < a.dims[1] < 1.95 and 2.7 < a.dims[2] < 5.0
        assert np.all(a.speed * 10 < 16.0)


def test_frame_figure_writes_a_png(small_world, tmp_path):
    from plot_train.data.synthetic.figure import frame_figure

    out = frame_figure(small_world, "0000", -1, tmp_path / "f.png")
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_an_interrupted_world_is_not_taken_for_a_finished_one(tmp_path, monkeypatch):
    """world.json is written first (it marks the folder as a synthetic world) but says "complete"
    only once the object layout is written: a run killed mid-way leaves world_is_complete False,
    and a rerun into the same folder finishes it."""
    from plot_train.data.synthetic import writer
    from plot_train.data.synthetic.writer import world_is_complete

    cfg = WorldConfig(width=160, height=48, frames=4, n_objects=2)
    assert not world_is_complete(tmp_path / "w")

    def killed(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(writer, "write_object_layout", killed)
    with pytest.raises(KeyboardInterrupt):
        write_world(tmp_path / "w", sequences=1, seed=3, config=cfg, log=None)
    assert (tmp_path / "w" / "world.json").is_file() and not world_is_complete(tmp_path / "w")
    monkeypatch.undo()
    write_world(tmp_path / "w", sequences=1, seed=3, config=cfg, log=None)
    assert world_is_complete(tmp_path / "w")
    assert list_sequences(tmp_path / "w") == ["0000"]
