"""``--rerun`` and ``view`` on the real KITTI raw clip (../shared/data/kitti_raw_clip; skips where absent).

The first 5 frames, one window: 2D boxes of the Velodyne vehicle clusters (as tools/snapshot_outputs.py
makes them, here per frame without the ICP trajectory), LiDAR depth, the flow tracker; and the same
clip with --segmenter none, whose point tracks the view reads back from tracks/<window>.npz.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rerun")

from plot_train.data.kitti.labels import read_label_file  # noqa: E402
from tests.viz.rrd import read_recording  # noqa: E402

FRAMES = 5


def _clip() -> Path:
    env = os.environ.get("PLOT_TRAIN_SHARED_DATA")
    return (Path(env) if env else Path(__file__).resolve().parents[2].parent / "shared" / "data") / "kitti_raw_clip"


CLIP = _clip()
pytestmark = [pytest.mark.realdata,
              pytest.mark.skipif(not CLIP.is_dir(), reason=f"real KITTI raw clip not found at {CLIP} "
                                                           f"(set PLOT_TRAIN_SHARED_DATA to the shared data folder)")]


def _main(*argv):
    from plot_train.cli import main

    return main([str(a) for a in argv])


def _lidar_boxes(out: Path) -> Path:
    from plot_train.data.kitti.labels import write_label_file
    from plot_train.data.kitti.objects import KittiObject
    from plot_train.data.loaders.kitti_raw import load_kitti_raw
    from plot_train.data.loaders.lidar_odometry import clusters_to_boxes2d, vehicle_clusters
    from plot_train.data.loaders.velodyne import read_velodyne_bin

    seq = load_kitti_raw(CLIP)[0]
    for rec in seq.records[:FRAMES]:
        pts = read_velodyne_bin(rec.lidar_path)
        boxes, _ = clusters_to_boxes2d(pts, vehicle_clusters(pts), seq.velo_to_cam, rec.K, 1242, 375)
        write_label_file(out / seq.name / f"{rec.key[1]:010d}.txt", [KittiObject("Car", bbox=b, score=1.0) for b in boxes])
    return out


def _label(out: Path, *backends) -> Path:
    assert _main("label", "--data", CLIP, "--layout", "kitti-raw", "--out", out, *backends, "--depth", "lidar",
                 "--tracker", "flow", "--frames", FRAMES, "--limit", 1, "--rerun", out / "live.rrd") == 0
    assert _main("view", out, "--out", out / "view.rrd") == 0
    return out


def test_real_clip_boxes_live_and_offline(tmp_path):
    out = _label(tmp_path / "boxes", "--segmenter", "boxes", "--boxes", _lidar_boxes(tmp_path / "lidar_boxes"),
                 "--pictures")
    (marker,) = (out / "windows").glob("*.json")
    info = json.loads(marker.read_text())
    cam = np.array(info["cam_to_ref"])
    assert np.linalg.norm(cam[-1, :3, 3]) > 0.3  # the ego car creeps forward: poses are not all identity
    from plot_train.data.loaders.kitti_raw import load_kitti_raw

    # label files are in rectified camera 0; the recording shows them in the image's camera (+ t_2)
    t2 = load_kitti_raw(CLIP)[0].frames([0])[0].rect_to_cam_offset
    n_boxes = 0
    for which in ("live.rrd", "view.rrd"):
        rec = read_recording(out / which)
        assert rec.frames("/world/labels") == list(range(FRAMES))
        assert rec.frames("/world/camera/image") == list(range(FRAMES))  # images, read back from the clip offline
        assert rec.frames("/world/clouds") == [0]
        for t, name in enumerate(info["frames"]):
            objs = read_label_file(out / "clip_sync" / "label_2" / f"{name}.txt")
            n_boxes += len(objs)
            want = np.array([o.location + t2 - [0, o.dims[0] / 2, 0] for o in objs]).reshape(-1, 3) @ cam[t, :3, :3].T \
                + cam[t, :3, 3]
            got = np.array(rec.at("/world/labels", "Boxes3D:centers", t)).reshape(-1, 3)
            np.testing.assert_allclose(got, want, atol=1e-5, err_msg=f"{which} frame {t}")
    assert n_boxes > 20
    live = read_recording(out / "live.rrd")
    depth = live.at("/world/camera/image/depth", "DepthImage:format", 0)
    assert depth is not None and len(live.at("/world/camera/image/detections", "Boxes2D:centers", 0)) > 0


def test_real_clip_tracks_of_segmenter_none(tmp_path):
    """--segmenter none: no boxes; the tracks are all background, live and from tracks/<window>.npz."""
    out = _label(tmp_path / "none", "--segmenter", "none")
    (npz,) = (out / "tracks").glob("*.npz")
    with np.load(npz) as z:
        visible = z["visibility"][3]
        xy = z["tracks"][3][visible]
    for which in ("live.rrd", "view.rrd"):
        rec = read_recording(out / which)
        assert rec.at("/world/labels", "Boxes3D:centers", 3) == []
        got = np.array(rec.at("/world/camera/image/tracks/background", "Points2D:positions", 3))
        np.testing.assert_allclose(got, xy, atol=1e-3)
        assert len(rec.at("/world/camera/image/tracks/object", "Points2D:positions", 3) or []) == 0
