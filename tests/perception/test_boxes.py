"""The boxes segmenter: file formats and errors, depth-refined masks against exact masks."""

import os
from pathlib import Path

import numpy as np
import pytest

from plot_train.data.frames import Frame
from plot_train.data.loaders import FileFormatError
from plot_train.perception.boxes import (
    BoxSegmenter,
    KittiBoxFolder,
    MotDetections,
    box_mask,
    depth_clusters,
    read_kitti_boxes,
    refine_boxes,
)
from plot_train.perception.protocols import DepthPrediction, Segmenter

H, W = 120, 200


def iou(a, b):
    return np.logical_and(a, b).sum() / np.logical_or(a, b).sum()


def scene():
    """Depth of a street: ground below the horizon (row 40) at f h / (v - 40) (f = 100 px, h = 1.65 m,
    capped at 80 m), a facade at 30 m above it; an elliptic object at 10 m and a square one at 15 m."""
    v, u = np.mgrid[0:H, 0:W].astype(np.float64)
    depth = np.where(v > 40, np.minimum(100 * 1.65 / np.maximum(v - 40, 1e-6), 80.0), 30.0)
    depth = np.minimum(depth, 30.0)
    near = ((u - 70) / 30) ** 2 + ((v - 70) / 22) ** 2 <= 1  # ellipse, box [40, 48, 100, 92]
    far = (u >= 90) & (u < 150) & (v >= 45) & (v < 85)  # square, box [90, 45, 150, 85], behind `near`
    far_visible = far & ~near
    depth[far] = 15.0 + 0.02 * (u[far] - 90)  # a slanted surface, 15-16.2 m
    depth[near] = 10.0 + 0.5 * ((u[near] - 70) / 30) ** 2
    return depth.astype(np.float32), near, far_visible


NEAR_BOX = np.array([40.0, 48.0, 100.0, 92.0])
FAR_BOX = np.array([90.0, 45.0, 150.0, 85.0])


class FixedDepth:
    name = "fixed"

    def __init__(self, depth):
        self.depth = depth
        self.calls = 0

    def estimate(self, frame, estimate_intrinsics=False):
        self.calls += 1
        return DepthPrediction(self.depth)


def test_depth_clusters_nearest_first():
    z = np.r_[np.full(30, 10.0), np.full(50, 30.0), np.full(20, 10.3)]
    cl = depth_clusters(z)
    assert len(cl) == 2 and set(cl[0]) == set(range(30)) | set(range(80, 100))


def test_refined_masks_beat_raw_boxes_and_nearer_object_wins():
    depth, near, far_visible = scene()
    masks, src, mode = refine_boxes(np.stack([FAR_BOX, NEAR_BOX]), depth)
    assert src == ["depth_mode", "depth_mode"] and mode[1] < mode[0]
    # The near ellipse fills 30 % of the far box: the far box must still find its own surface.
    assert iou(masks[1], near) > 0.95 and iou(masks[0], far_visible) > 0.95
    assert iou(box_mask(NEAR_BOX, W, H), near) < 0.8
    assert not (masks[0] & masks[1]).any()
    assert (masks[1] & box_mask(FAR_BOX, W, H)).sum() > 0  # shared pixels went to the nearer object


def test_sparse_lidar_like_depth_fills_the_mask():
    depth, near, _ = scene()
    sparse = np.zeros_like(depth)
    sparse[::4, ::2] = depth[::4, ::2]
    masks, src, _ = refine_boxes(NEAR_BOX[None], sparse)
    assert src == ["depth_mode"] and iou(masks[0], near) > 0.85


def test_missing_depth_falls_back_to_the_eroded_box():
    masks, src, mode = refine_boxes(NEAR_BOX[None], np.zeros((H, W), np.float32))
    assert src == ["eroded_box"] and np.isinf(mode[0])
    ys, xs = np.nonzero(masks[0])
    # 10 % of 60 x 44 px off each side: columns 46..93, rows 52..87 (pixel centres inside).
    assert (xs.min(), xs.max(), ys.min(), ys.max()) == (46, 93, 52, 87)


def test_segmenter_reads_kitti_folder_filters_prompts_and_caches_depth(tmp_path):
    (tmp_path / "0000000007.txt").write_text(
        "Car 0.00 0 -1.0 40.0 48.0 100.0 92.0 1.5 1.6 3.9 0 1.6 10 0.0 0.9\n"
        "Pedestrian 0.00 0 -1.0 90.0 45.0 150.0 85.0 1.7 0.6 0.8 0 1.6 15 0.0 0.4\n"
        "DontCare -1 -1 -10 1 1 5 5 -1 -1 -1 -1000 -1000 -1000 -10\n")
    depth, near, _ = scene()
    est = FixedDepth(depth)
    seg = BoxSegmenter(boxes=KittiBoxFolder(tmp_path), depth=est)
    assert isinstance(seg, Segmenter) and seg.identity()["depth"] == "fixed"
    frame = Frame(image=np.zeros((H, W, 3), np.uint8), K=np.eye(3), key=("seq", 7))
    inst = seg.segment(frame, ["car", "person"])
    assert inst.classes == ["Car", "Pedestrian"] and np.allclose(inst.scores, [0.9, 0.4])
    assert inst.source == ["depth_mode", "depth_mode"] and iou(inst.masks[0], near) > 0.95
    assert seg.segment(frame, ["car."]).classes == ["Car"]
    assert est.calls == 1  # depth cached per frame key
    assert len(seg.segment(Frame(image=frame.image, K=np.eye(3), key=("seq", 8)), ["car"])) == 0


def test_kitti_and_mot_errors_name_file_and_line(tmp_path):
    p = tmp_path / "000001.txt"
    p.write_text("Car 0 0 0 1 2 3 4 1 1 1 0 0 0 0\nCar 0 0 0 1 2 3\n")
    with pytest.raises(FileFormatError, match=r"000001.txt.*line 2.*15 or 16"):
        read_kitti_boxes(p)
    p.write_text("Car 0 0 0 10 2 3 4 1 1 1 0 0 0 0\n")
    with pytest.raises(FileFormatError, match=r"line 1.*left <= right"):
        read_kitti_boxes(p)
    mot = tmp_path / "det.txt"
    mot.write_text("1,-1,10,20,30,40,0.9,-1,-1,-1\n3,-1,5,5,10,10,0.2\n")
    dets = MotDetections(mot, cls="Pedestrian")
    assert np.allclose(dets.detections(("x", 0))[0].box, [10, 20, 40, 60]) and dets.detections(("x", 1)) == []
    assert dets.detections(("x", 2))[0].cls == "Pedestrian"
    assert MotDetections(mot, min_score=0.5).detections(("x", 2)) == []
    mot.write_text("1,-1,10,20,30,40,0.9\n2,-1,a,20,30,40,0.9\n")
    with pytest.raises(FileFormatError, match=r"det.txt.*line 2"):
        MotDetections(mot)


def _shared_data():
    env = os.environ.get("PLOT_TRAIN_SHARED_DATA")
    return Path(env) if env else Path(__file__).resolve().parents[2].parent / "shared" / "data"


@pytest.mark.realdata
def test_real_clip_lidar_cluster_boxes_refined_by_lidar_depth():
    clip = _shared_data() / "kitti_raw_clip"
    if not clip.is_dir():
        pytest.skip(f"shared KITTI raw clip not found at {clip} (set PLOT_TRAIN_SHARED_DATA)")
    from plot_train.data.loaders.kitti_raw import load_kitti_raw
    from plot_train.data.loaders.lidar_odometry import clusters_to_boxes2d, vehicle_clusters
    from plot_train.data.loaders.velodyne import read_velodyne_bin, transform_points
    from plot_train.perception.lidar import LidarDepth

    seq = load_kitti_raw(clip)[0]
    frame = seq.frame(0)
    scan = read_velodyne_bin(seq.records[0].lidar_path)
    clusters = vehicle_clusters(scan)
    boxes, kept = clusters_to_boxes2d(scan, clusters, seq.velo_to_cam, frame.K, frame.width, frame.height)
    assert len(boxes) >= 3  # the truck, the car ahead and the car on the left at least
    depth = LidarDepth.from_sequences([seq]).estimate(frame).depth
    masks, src, _ = refine_boxes(boxes, depth)
    assert src.count("depth_mode") == len(boxes)
    # Truth on LiDAR pixels: which cluster a projected point belongs to (3D clustering, not depth modes).
    recalls = []
    for j, ci in enumerate(kept):
        P = transform_points(seq.velo_to_cam, scan[clusters[ci], :3].astype(np.float64))
        uv = P @ frame.K.T
        u = np.floor(uv[:, 0] / uv[:, 2] + 0.5).astype(int)
        v = np.floor(uv[:, 1] / uv[:, 2] + 0.5).astype(int)
        ok = (u >= 0) & (u < frame.width) & (v >= 0) & (v < frame.height)
        own = np.zeros(depth.shape, bool)
        own[v[ok], u[ok]] = True
        own &= depth > 0
        raw = box_mask(boxes[j], frame.width, frame.height) & (depth > 0)
        ref = masks[j] & (depth > 0)
        assert (own & ref).sum() / ref.sum() >= (own & raw).sum() / raw.sum() - 1e-9
        recalls.append((own & ref).sum() / own.sum())
    # Recall of each cluster's own pixels; the truck alongside (depth 3.5-9.4 m) keeps only its
    # nearest dense depth mode (the documented limit), the cars keep most of theirs.
    assert np.mean(recalls) > 0.6 and np.median(recalls) > 0.75, recalls
