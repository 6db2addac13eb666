"""The boxes segmenter on a tiny synthetic world: refined masks vs true instance masks."""

import numpy as np
import pytest

pytest.importorskip("plot_train.data.synthetic.writer")

from plot_train.data.synthetic.loader import load_synthetic_sequence  # noqa: E402
from plot_train.perception.boxes import BoxSegmenter, KittiBoxFolder, box_mask  # noqa: E402
from plot_train.perception.protocols import DepthPrediction  # noqa: E402


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    from plot_train.data.synthetic.config import WorldConfig
    from plot_train.data.synthetic.writer import write_world

    root = tmp_path_factory.mktemp("boxes_world")
    cfg = WorldConfig(width=621, height=188, frames=4, n_objects=10, threads=1)
    write_world(root, sequences=1, seed=4, config=cfg, log=lambda *a: None)
    return root


class TruthDepth:
    name = "truth"

    def __init__(self, gt):
        self.gt = gt

    def estimate(self, frame, estimate_intrinsics=False):
        return DepthPrediction(self.gt.depth(frame.key[1]).astype(np.float32))


def _iou(a, b):
    return np.logical_and(a, b).sum() / max(np.logical_or(a, b).sum(), 1)


def test_refined_masks_clearly_beat_raw_boxes(world, tmp_path):
    from plot_train.data.kitti.labels import write_label_file

    frames, gt = load_synthetic_sequence(world, "0000")
    # The world's 2D boxes as per-frame KITTI label_2 files, the way a user would hand them over.
    for t, objs in gt.labels.items():
        write_label_file(tmp_path / f"{t:06d}.txt", [o for _, o in objs])
    seg = BoxSegmenter(boxes=KittiBoxFolder(tmp_path), depth=TruthDepth(gt))
    refined, raw = [], []
    for f in frames:
        t = f.key[1]
        objs = [(tid, o) for tid, o in gt.labels.get(t, []) if o.type != "DontCare"]
        inst = seg.segment(f, [])
        assert len(inst) == len(objs)
        for k, (tid, o) in enumerate(objs):
            truth = gt.instance(t) == tid + 1
            refined.append(_iou(inst.masks[k], truth))
            raw.append(_iou(box_mask(o.bbox, f.width, f.height), truth))
    assert len(refined) >= 10
    assert np.mean(refined) > np.mean(raw) + 0.15, (np.mean(refined), np.mean(raw))
