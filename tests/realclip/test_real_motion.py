"""PLOT's camera motion on the real KITTI raw clip against the LiDAR ICP reference (issue 10, last bullet).

Setting: the first 20 frames (one 20-frame window, the paper's window) of
``../shared/data/kitti_raw_clip``; DIS flow tracker; LiDAR depth; reference = Open3D point-to-plane
ICP of the Velodyne scans with the vehicle clusters removed; boxes for ``--segmenter boxes`` = the
2D boxes of those vehicle clusters (``write_lidar_boxes``). The ego car creeps 3.9 m forward in
these 20 frames among vehicles that fill much of the image.

Error measure: ``position_rmse`` (the camera positions' RMSE with no alignment; both trajectories
start at the identity). The SE(3)-aligned ATE of ``trajectory_errors`` is not used for the
pass/fail decision: on a near-straight drive its alignment may rotate a trajectory that runs
backwards by 180 degrees onto the reference (it does on this clip: see docs/bench/real_motion.md).
Bounds: boxes run < 1.0 m (a quarter of the 3.9 m travel; 0.44-0.50 m measured over seeds 0-3
with whole-box background), the none run at least 3x worse (4.4 m measured: it runs backwards),
forward travel within 30 % of the reference (+10-15 % measured), RTE under half the none run's.
Figures and the analysis: docs/bench/real_motion.md.
"""

from __future__ import annotations

import numpy as np
import pytest

from tests.realclip._helpers import load_tool, shared_data

FRAMES = 20
ATE_BOUND_M = 1.0
RATIO = 3.0




CLIP = shared_data() / "kitti_raw_clip"




brm = load_tool("bench_real_motion")


# ------------------------------------------------------------------ no data needed
def test_fill_depth_nearest_against_truth():
    """Sparse samples (every 4th row, 3rd column) of two fronto-parallel surfaces, 10 m left of
    column 40 and 30 m from it on: filled pixels take the right surface's depth; columns 40-41, whose
    5 x 5 squares hold samples of both (columns 39 and 42), stay empty although their nearest
    sample (column 42, 30 m) is within the radius; given samples are untouched."""
    h, w = 30, 80
    truth = np.where(np.arange(w)[None, :] < 40, 10.0, 30.0) * np.ones((h, 1))
    sparse = np.zeros((h, w), np.float32)
    sparse[::4, ::3] = truth[::4, ::3]
    out = brm.fill_depth_nearest(sparse, radius=2.0, edge=0.1)
    valid = sparse > 0
    assert np.array_equal(out[valid], sparse[valid])
    filled = (out > 0) & ~valid
    assert filled.sum() > 0.5 * (~valid).sum()
    assert np.allclose(out[filled], truth[filled])  # no pixel took the other surface's depth
    assert not filled[:, 40:42].any()
    blind = brm.fill_depth_nearest(sparse, radius=2.0, edge=1e9)  # no edge check: column 41 takes 30 m
    assert np.all(blind[1::4, 41] == 30.0)
    assert np.array_equal(brm.fill_depth_nearest(sparse, radius=0), sparse)


def test_position_rmse_sees_a_reversed_straight_drive():
    """A camera driving 4 m backwards where the reference drives 4 m forwards: the unaligned
    position RMSE is the true error (RMS of 2 * travel), whatever the SE(3)-aligned ATE says."""
    z = np.linspace(0.0, 4.0, 20)
    ref = np.tile(np.eye(4), (20, 1, 1))
    ref[:, 2, 3] = z
    est = ref.copy()
    est[:, 2, 3] = -z
    assert brm.position_rmse(est, ref) == pytest.approx(float(np.sqrt(np.mean((2 * z) ** 2))))
    assert brm.position_rmse(ref, ref) == 0.0


# ------------------------------------------------------------------ the real clip
@pytest.fixture(scope="module")
def clip(tmp_path_factory):
    if not (CLIP / "2011_09_26").is_dir():
        pytest.skip(f"real KITTI raw clip not found at {CLIP} (set PLOT_TRAIN_SHARED_DATA to the shared data folder)")
    import cv2

    from plot_train.data.loaders.lidar_odometry import lidar_reference_trajectory, write_lidar_boxes
    from plot_train.plot.config import PlotConfig

    cv2.setNumThreads(1)
    seq = brm.load_clip(CLIP, FRAMES)
    ref = lidar_reference_trajectory(seq, remove_vehicles=True)
    boxes = tmp_path_factory.mktemp("lidar_boxes")
    write_lidar_boxes(ref, seq, boxes)
    cfg = PlotConfig()
    names = ("none", "boxes", "boxes+wholebox")
    bundles = brm.build_perceptions(seq, boxes, names=names, share_tracker=True)
    perceived = {n: brm.perceive(seq, bundles[n], cfg, chain=False) for n in names}
    return {"ref": ref["poses"], "cfg": cfg, "perceived": perceived, "errors": {}}


def _errors(clip, name, mode="labeler", **kw):
    key = (name, mode, tuple(sorted(kw.items())))
    if key not in clip["errors"]:
        run = brm.camera_motion(clip["perceived"][name], clip["cfg"], name=name, mode=mode, **kw)
        clip["errors"][key] = brm.evaluate(run, clip["ref"])
    return clip["errors"][key]


def _check_follows(none, boxes):
    assert boxes["registered_fraction"] == 1.0
    assert boxes["chained"]["ate0_m"] < ATE_BOUND_M, boxes["chained"]
    assert none["chained"]["ate0_m"] > RATIO * boxes["chained"]["ate0_m"], (none["chained"], boxes["chained"])
    # it follows the reference forwards (3.9 m), not just somewhere near it
    assert boxes["travel_est_m"] == pytest.approx(boxes["travel_ref_m"], rel=0.3)
    assert boxes["chained"]["rte_m"] < 0.5 * none["chained"]["rte_m"]


@pytest.mark.realdata
def test_labeler_boxes_run_follows_lidar_odometry(clip):
    """Issue 10: with the box masks the camera motion follows the LiDAR odometry; registered on
    everything (--segmenter none) it does not. The labeler's camera motion exactly as it is
    (``label_from_perception``)."""
    _check_follows(_errors(clip, "none"), _errors(clip, "boxes"))


@pytest.mark.realdata
def test_boxes_run_follows_lidar_odometry_with_whole_box_background(clip):
    """The same claim with the one change docs/bench/real_motion.md proposes, emulated outside
    plot_train/plot: background queries sampled outside the whole boxes (masks replaced by their
    boxes), the rest of the labeler as it is (its own sparse-depth handling included)."""
    _check_follows(_errors(clip, "none"), _errors(clip, "boxes+wholebox"))


@pytest.mark.realdata
def test_camera_motion_stage_needs_depth_search_on_lidar(clip):
    """The camera-motion function on raw projected LiDAR (3.5 % of the pixels) registers almost no
    frame; with the nearest LiDAR depth within 3 px (not across depth edges, ``fill_depth_nearest``)
    and whole-box background it follows the reference as above. Guards the depth handling the
    labeler needs on sparse depth, independently of how the labeler implements it."""
    raw = _errors(clip, "boxes+wholebox", mode="stage", depth_fill=0.0)
    assert raw["registered_fraction"] < 0.2
    _check_follows(_errors(clip, "none", mode="stage", depth_fill=3.0),
                   _errors(clip, "boxes+wholebox", mode="stage", depth_fill=3.0))
