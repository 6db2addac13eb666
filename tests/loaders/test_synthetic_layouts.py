"""The loaders read the synthetic world's layouts and agree with its own loader (written by another module)."""

import numpy as np
import pytest

pytest.importorskip("plot_train.data.synthetic.writer")


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    from plot_train.data.synthetic.config import WorldConfig
    from plot_train.data.synthetic.writer import write_world

    root = tmp_path_factory.mktemp("loader_world")
    cfg = WorldConfig(width=207, height=63, frames=24, n_objects=4, threads=1)
    write_world(root, sequences=2, seed=2, config=cfg, log=lambda *a: None)
    return root


def test_sequences_read_as_raw_drives(world):
    from plot_train.data.loaders import open_sequences, sequence_windows
    from plot_train.data.synthetic.loader import load_synthetic_sequence

    seqs = open_sequences("kitti-raw", world / "sequences")
    assert [s.name for s in seqs] == ["0000", "0001"]
    frames, gt = load_synthetic_sequence(world, "0001")
    seq = seqs[1]
    assert np.allclose(seq.poses, gt.poses) and np.allclose(seq.records[0].K, gt.K)
    w = list(sequence_windows(seq, size=20))  # 24 frames: a 4-frame rest merges into the first window
    assert [len(x) for x in w] == [24]
    assert all(np.array_equal(a.image, b.image) and a.key == b.key for a, b in zip(w[0].frames, frames))


def test_object_keyframe_windows_match_the_world_loader(world):
    from plot_train.data.loaders.kitti_object import KittiObjectAdjacent, KittiObjectSet
    from plot_train.data.synthetic.loader import keyframe_window

    objs = KittiObjectSet(world / "object")
    adj = KittiObjectAdjacent.from_mapping_dir(raw_root=world / "sequences", mapping_dir=world / "object" / "devkit" / "mapping",
                                               size=7)
    for i in objs.indices:
        ours, theirs = adj.window(i), keyframe_window(world, i, size=7)
        assert ours.sequence == theirs.sequence and ours.frame_ids == theirs.frame_ids
        assert ours.keyframe == theirs.keyframe
        assert np.array_equal(ours.frames[ours.keyframe].image, objs.frame(i).image)
