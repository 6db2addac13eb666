"""tools/bench_real_labels.py (issue 14, item 2): its scoring on hand-made boxes with errors derived by
hand, its keyframe ICP on a synthetic scan sequence with a known motion, and its readers on the real
KITTI samples (devkit mapping, the labels tarball, the day's calibration, the parked vehicles'
ground truth). The whole bench (label runs included) only under ``-m slow``.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from tests.realclip._helpers import load_tool, shared_data

SHARED = shared_data()
CLIP = SHARED / "kitti_raw_clip"
LABELS = SHARED / "kitti_object_labels"




brl = load_tool("bench_real_labels")


def _need(path: Path) -> Path:
    if not path.exists():
        pytest.skip(f"real KITTI sample {path} not present (set PLOT_TRAIN_SHARED_DATA)")
    return path


def _obj(type_="Car", loc=(0.0, 1.5, 10.0), dims=(1.5, 2.0, 4.0), ry=0.0, bbox=(100, 100, 200, 130),
         truncated=0.0, occluded=0):
    from plot_train.data.kitti.objects import KittiObject

    return KittiObject(type=type_, truncated=truncated, occluded=occluded, bbox=np.array(bbox, float),
                       dims=np.array(dims, float), location=np.array(loc, float), ry=ry)


def _box7(x, length=4.0):
    # h 1.5, w 2, ry 0: the BEV rectangle is x in [x - l/2, x + l/2], z in [9, 11]
    return [x, 1.5, 10.0, 1.5, 2.0, length, 0.0]


# ------------------------------------------------------------------ scoring, no data
def test_match_boxes_maximises_total_iou_not_greedy():
    """Ground truth A at x = 0 and B at x = 3 (4 m long, 2 m wide, same z): BEV IoU is the 1-D IoU
    of the x intervals. Label 1 at x = 1.2: A (4 - 1.2) / (4 + 1.2) = 0.538, B 2.2 / 5.8 = 0.379.
    Label 2 at x = -1.3: A 2.7 / 5.3 = 0.509, B 0 (and 4.3 m away: outside the 2 m gate).
    Greedy by IoU gives A <- 1 and leaves 2 unmatched; the optimum is A <- 2, B <- 1 (0.888)."""
    from plot_train.geometry.iou import iou_bev

    gt = np.array([_box7(0.0), _box7(3.0)])
    lab = np.array([_box7(1.2), _box7(-1.3)])
    iou = iou_bev(gt, lab)
    assert iou == pytest.approx(np.array([[2.8 / 5.2, 2.7 / 5.3], [2.2 / 5.8, 0.0]]), abs=1e-9)
    assert brl.match_boxes(gt, lab) == [(0, 1), (1, 0)]
    # a no-overlap label inside the gate still matches (with IoU 0); outside it, it does not
    assert brl.match_boxes(np.array([_box7(0.0)]), np.array([_box7(5.0)]), gate_m=6.0) == [(0, 0)]
    assert brl.match_boxes(np.array([_box7(0.0)]), np.array([_box7(5.0)]), gate_m=2.0) == []
    assert brl.match_boxes(gt, np.zeros((0, 7))) == []


def test_score_frame_known_errors_and_camera0_shift():
    """GT Car at (0, 1.5, 10), h 1.5, w 2, l 4, ry 0, moderate (30 px tall, not occluded); GT Van at
    x = 8, occluded 2 (not moderate), no label near it: missed. The label: x = 1, l = 5, ry = -pi.
    BEV: x in [-1.5, 3.5] vs [-2, 2]: 3.5 x 2 = 7 / (8 + 10 - 7) = 7 / 11; same heights: 3D IoU 7 / 11.
    Centre error 1 m; heading |wrap(-pi - 0)| = 180 deg: flipped; size error (0 + 0 + 1 / 4) / 3.
    Shifted by (1, 0, 0) (the P2 offset's role) the label spans [-2.5, 2.5]: IoU 8 / 10, centre 0."""
    gt = brl.GroundTruthFrame(7, "001497", "", [
        _obj("Car", bbox=(100, 100, 200, 130)),
        _obj("Van", loc=(8.0, 1.5, 10.0), occluded=2),
        _obj("DontCare", bbox=(0, 0, 10, 10)),
    ])
    label = _obj("Car", loc=(1.0, 1.5, 10.0), dims=(1.5, 2.0, 5.0), ry=-math.pi)
    side = {"motion": ["static"], "flags": [["mask:depth_mode", "size_prior_axis"]]}
    car, van = brl.score_frame(gt, [label], side)
    assert (car.moderate, van.moderate) == (True, False)
    assert car.label_index == 0 and van.label_index is None
    assert car.bev_iou == pytest.approx(7 / 11) and car.iou_3d == pytest.approx(7 / 11)
    assert car.centre_error_m == pytest.approx(1.0)
    assert car.heading_error_deg == pytest.approx(180.0) and car.flipped
    assert car.size_error == pytest.approx(0.25 / 3)
    assert car.motion == "static" and car.flags == ("mask:depth_mode", "size_prior_axis")
    moved, _ = brl.score_frame(gt, [label], side, shift=np.array([1.0, 0.0, 0.0]))
    assert moved.bev_iou == pytest.approx(0.8) and moved.centre_error_m == pytest.approx(0.0, abs=1e-12)
    # one attribute from the ground truth: its location (l 5 about x 0: 8 / 10), its size (l 4 about
    # x 1: [-1, 3] vs [-2, 2], 3 / 5), its heading (the same rectangle: 7 / 11); the whole ground
    # truth at the label's depth (the same z): 1
    assert car.oracle_iou_3d == pytest.approx({"none": 7 / 11, "depth": 7 / 11, "location": 0.8, "dims": 0.6,
                                               "heading": 7 / 11, "all_but_depth": 1.0})
    assert van.oracle_iou_3d == {}
    # a label only too far along its ray (from camera 2 at -t_2): the ground truth's depth repairs it alone
    cam = np.array([-0.06, 0.0, 0.0])
    far = _obj("Car", loc=tuple(cam + (np.array([0.0, 0.75, 10.0]) - cam) * 1.2 + np.array([0.0, 0.75, 0.0])))
    (far_car, _) = brl.score_frame(gt, [far], side, camera_centre=cam, gate_m=3.0)
    assert far_car.iou_3d < 0.5
    assert far_car.oracle_iou_3d["depth"] == pytest.approx(1.0) and far_car.oracle_iou_3d["location"] == pytest.approx(1.0)
    assert far_car.oracle_iou_3d["all_but_depth"] == pytest.approx(far_car.iou_3d, abs=0.05)
    # a Pedestrian label is not a vehicle: nothing to match
    ped = _obj("Pedestrian", loc=(0.0, 1.5, 10.0))
    assert brl.score_frame(gt, [ped])[0].label_index is None


def test_heading_error_wraps_and_flags_flips():
    """ry -3.1 vs 3.1: 2 pi - 6.2 = 0.0832 rad = 4.77 deg; 0.5 vs 0.5 + pi - 0.1: 180 - 5.73 deg, flipped."""
    err, flip = brl.heading_error_deg(-3.1, 3.1)
    assert err == pytest.approx(math.degrees(2 * math.pi - 6.2)) and not flip
    err, flip = brl.heading_error_deg(0.5 + math.pi - 0.1, 0.5)
    assert err == pytest.approx(180 - math.degrees(0.1)) and flip


def test_summarise_recall_and_medians():
    """3D IoU 0.6, 0.4, 0.2 and one missed: recall 1/4 at 0.5 and 2/4 at 0.3; medians over the three
    matched (centre 0.1 / 0.5 / 2.0 -> 0.5), 3D IoU median over all four (0.4, 0.2, 0.6, 0 -> 0.3)."""
    S = brl.ObjectScore
    scores = [S(7, 0, "Car", True, 9.0, 0, 0.7, 0.6, 0.1, 2.0, False, 0.1, flags=("size_prior_axis",)),
              S(7, 1, "Van", True, 12.0, 1, 0.5, 0.4, 0.5, 170.0, True, 0.2),
              S(7, 2, "Car", True, 30.0, 2, 0.3, 0.2, 2.0, 10.0, False, 0.3),
              S(7, 3, "Car", True, 40.0)]
    m = brl.summarise(scores)
    assert (m.n, m.matched) == (4, 3)
    assert m.recall == {"0.5": 0.25, "0.3": 0.5}
    assert m.median_centre_error_m == pytest.approx(0.5) and m.median_iou_3d == pytest.approx(0.3)
    assert m.median_heading_error_deg == pytest.approx(10.0) and m.flipped == 1
    assert m.size_prior_boxes == 1
    # oracle recall: over all four, the missed one counting 0
    scores[2] = S(7, 2, "Car", True, 30.0, 2, 0.3, 0.2, 2.0, 10.0, False, 0.3, oracle_iou_3d={"depth": 0.55})
    assert brl.summarise(scores).oracle_recall["depth"] == {"0.5": 0.25, "0.3": 0.25}


def test_trajectory_scores_shift_and_path_share():
    """Reference: 11 cameras 0.2 m apart along z (path 2 m); estimate: the same shifted 0.1 m in x.
    Unaligned ATE 0.1 m = 5 % of the path; the SE(3) alignment removes the shift (ATE ~ 0)."""
    ref = np.repeat(np.eye(4)[None], 11, axis=0)
    ref[:, 2, 3] = 0.2 * np.arange(11)
    est = ref.copy()
    est[:, 0, 3] += 0.1
    s = brl.trajectory_scores(est, ref)
    assert s["ate_unaligned_m"] == pytest.approx(0.1) and s["ate_unaligned_pct"] == pytest.approx(5.0)
    assert s["path_m"] == pytest.approx(2.0) and s["ate_m"] < 1e-6


def test_parked_ego_motion_on_hand_made_frames():
    """Three parked cars (distinct sizes) seen from a camera that moved 2 m forward (+z) appear 2 m
    nearer; a fourth car drove 3 m forward meanwhile (1 m further); a van is only in frame a.
    The parked set is the three, the travel 2 m, the residual 0."""
    dims = [(1.5, 1.6, 3.9), (1.4, 1.7, 4.2), (1.6, 1.8, 4.5), (1.5, 1.6, 4.0)]
    locs = [(-3.0, 1.6, 12.0), (3.5, 1.6, 20.0), (-3.2, 1.6, 30.0), (0.0, 1.6, 9.0)]
    a = [_obj("Car", loc=p, dims=d) for p, d in zip(locs, dims)] + [_obj("Van", loc=(4.0, 1.6, 8.0))]
    moved = [(x, y, z - 2.0) for x, y, z in locs[:3]] + [(0.0, 1.6, 10.0)]
    b = [_obj("Car", loc=p, dims=d) for p, d in zip(moved, dims)]
    chk = brl.parked_ego_motion(brl.GroundTruthFrame(0, "a", "", a), brl.GroundTruthFrame(5, "b", "", b))
    assert sorted(chk.pairs) == [(0, 0), (1, 1), (2, 2)]
    assert chk.travel_m == pytest.approx(2.0, abs=1e-9) and chk.residual_m < 1e-9
    assert chk.a_from_b[:3, 3] == pytest.approx([0.0, 0.0, 2.0], abs=1e-9)
    # a trajectory that stood still leaves each parked car 2 m off
    assert chk.residual_of(np.eye(4)) == pytest.approx(2.0)


def _corridor_scene(rng) -> np.ndarray:
    """World points (Velodyne axes: x forward, y left, z up): a ground plane, two side walls, a wall
    across the road ahead with a gap, and poles: enough structure to fix all 6 degrees of freedom."""
    g = rng.uniform([-10, -8], [40, 8], size=(6000, 2))
    ground = np.c_[g, np.full(len(g), -1.7) + 0.01 * rng.standard_normal(len(g))]
    walls = []
    for y in (-8.0, 8.0):
        w = rng.uniform([-10, -1.7], [40, 3.0], size=(3000, 2))
        walls.append(np.c_[w[:, 0], np.full(len(w), y), w[:, 1]])
    a = rng.uniform([-8, -1.7], [8, 3.0], size=(3000, 2))
    a = a[np.abs(a[:, 0]) > 2.0]
    walls.append(np.c_[np.full(len(a), 35.0), a])
    poles = []
    for px, py in ((8, -5), (15, 4), (22, -3), (28, 5), (12, 2.5)):
        t = rng.uniform(0, 2 * np.pi, 300)
        poles.append(np.c_[px + 0.3 * np.cos(t), py + 0.3 * np.sin(t), rng.uniform(-1.7, 3.0, 300)])
    return np.vstack([ground, *walls, *poles])


def test_keyframe_icp_recovers_a_known_motion():
    """11 scans of a static scene from a sensor moving 0.25 m per frame forward while turning 0.3 deg
    per frame: keyframes 0, 5, 10 registered in a chain, the frames between onto their keyframe;
    every recovered pose velo_t -> velo_0 within 2 cm and 0.05 deg of the truth."""
    rng = np.random.default_rng(0)
    world = _corridor_scene(rng)
    truth = []
    for t in range(11):
        yaw = math.radians(0.3 * t)
        R = np.array([[math.cos(yaw), -math.sin(yaw), 0], [math.sin(yaw), math.cos(yaw), 0], [0, 0, 1]])
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = R, [0.25 * t, 0.02 * t, 0.0]
        truth.append(T)
    scans = [(world - T[:3, 3]) @ T[:3, :3] for T in truth]  # p_t = R^T (p_w - c_t)
    ref = brl.keyframe_icp(scans, brl.KeyframeIcpConfig(keyframe_every=5))
    assert ref.target == [-1, 0, 0, 0, 0, 0, 5, 5, 5, 5, 5]
    for t, T in enumerate(truth):
        assert np.linalg.norm(ref.poses_velo[t][:3, 3] - T[:3, 3]) < 0.02, t
        d = ref.poses_velo[t][:3, :3].T @ T[:3, :3]
        assert math.degrees(math.acos(np.clip((np.trace(d) - 1) / 2, -1, 1))) < 0.05, t
    with pytest.raises(ValueError, match="keyframe_every"):
        brl.keyframe_icp(scans, brl.KeyframeIcpConfig(keyframe_every=0))


# ------------------------------------------------------------------ real data readers
@pytest.mark.realdata
def test_object_frames_of_drive_from_the_devkit_mapping():
    """train_rand.txt entries 1497 / 4587 / 1206 / 1966 point at lines 6433-6436 of train_mapping.txt,
    drive 0052's raw frames 7 / 14 / 21 / 31 (the data README)."""
    got = brl.object_frames_of_drive(_need(LABELS / "mapping"))
    assert got == {7: "001497", 14: "004587", 21: "001206", 31: "001966"}


@pytest.mark.realdata
def test_tar_reader_on_the_real_labels():
    """001497 (raw frame 7): 10 lines, 4 Car, 3 Van, 1 Truck, 2 DontCare; the car ahead at
    (0.21, 1.67, 9.30), ry -1.57. Over the four frames: 31 vehicles, 20 moderate (the issue's count);
    the devkit's Moderate (truncation <= 0.3) picks the same 20 here."""
    tar = _need(LABELS / "label_2.tar.gz")
    text, objs = brl.read_tar_labels(tar, ["001497"])["001497"]
    assert len(text.splitlines()) == 10 and [o.type for o in objs].count("DontCare") == 2
    types = [o.type for o in brl.GroundTruthFrame(7, "001497", text, objs).vehicles()]
    assert (types.count("Car"), types.count("Van"), types.count("Truck")) == (4, 3, 1)
    assert objs[0].location == pytest.approx([0.21, 1.67, 9.30]) and objs[0].ry == pytest.approx(-1.57)
    paths = brl.BenchPaths(CLIP, tar, LABELS / "mapping", brl.DRIVE, Path("."))
    frames = brl.load_ground_truth(paths, range(40))
    veh = [o for g in frames for o in g.vehicles()]
    assert len(veh) == 31
    assert sum(brl.ModerateRule().holds(o) for o in veh) == 20
    assert sum(brl.ModerateRule(max_truncation=0.3).holds(o) for o in veh) == 20
    with pytest.raises(KeyError, match="999999"):
        brl.read_tar_labels(tar, ["999999"])


@pytest.mark.realdata
def test_p2_offset_on_the_real_calibration():
    """P_rect_02 = [[721.5377, 0, 609.5593, 44.85728], [0, 721.5377, 172.854, 0.2163791], [0, 0, 1,
    0.002745884]]: t_2 = K^-1 p_4 = ((44.85728 - 609.5593 * 0.002745884) / 721.5377,
    (0.2163791 - 172.854 * 0.002745884) / 721.5377, 0.002745884) = (0.059849, -0.000358, 0.002746) m."""
    t = brl.p2_offset_m(_need(CLIP / "2011_09_26"))
    assert t == pytest.approx([0.059849, -0.000358, 0.002746], abs=2e-6)


@pytest.mark.realdata
def test_parked_vehicles_give_the_ego_travel_between_frames_7_and_31():
    """The five vehicles seen at frames 7 and 31 with one common displacement are parked; the ego car
    travelled 4.74 m (the issue: 4.74 m), with a 6 cm RMS annotation residual."""
    paths = brl.BenchPaths(CLIP, _need(LABELS / "label_2.tar.gz"), LABELS / "mapping", brl.DRIVE, Path("."))
    frames = {g.raw_index: g for g in brl.load_ground_truth(paths, range(40))}
    chk = brl.parked_ego_motion(frames[7], frames[31])
    assert len(chk.pairs) == 5
    assert chk.travel_m == pytest.approx(4.74, abs=0.01) and chk.residual_m < 0.1


@pytest.mark.realdata
def test_missing_scan_or_calibration_names_the_file(tmp_path):
    seq = brl.load_clip(_need(CLIP), frames=5)
    day = brl.clip_view(seq, tmp_path / "view")
    (day / "clip_sync" / "velodyne_points" / "data" / "0000000003.bin").unlink()
    with pytest.raises(FileNotFoundError, match=r"velodyne_points/data/0000000003\.bin"):
        brl.load_clip(day)
    (day / "calib_velo_to_cam.txt").unlink()
    with pytest.raises(FileNotFoundError, match=r"calib_velo_to_cam\.txt"):
        brl.load_clip(day)


@pytest.mark.realdata
def test_gt_boxes_missing_file_and_empty_file_mean_the_same(tmp_path):
    """The gt source writes the four labeled frames' boxes (class Car) and nothing else, or empty files
    for the other frames; the boxes segmenter's folder reader gives no detections for both."""
    from plot_train.perception.boxes import KittiBoxFolder

    seq = brl.load_clip(_need(CLIP))
    paths = brl.BenchPaths(CLIP, _need(LABELS / "label_2.tar.gz"), LABELS / "mapping", brl.DRIVE, tmp_path)
    gt = brl.load_ground_truth(paths, range(40))
    sparse = brl.write_gt_boxes(seq, gt, tmp_path / "none", empty_other_frames=False)
    dense = brl.write_gt_boxes(seq, gt, tmp_path / "empty", empty_other_frames=True)
    assert [p.name for p in sparse] == ["0000000007.txt", "0000000014.txt", "0000000021.txt", "0000000031.txt"]
    assert len(dense) == 40
    for folder in ("none", "empty"):
        src = KittiBoxFolder(tmp_path / folder)
        assert src.detections(("clip_sync", 8)) == []
        dets = src.detections(("clip_sync", 7))
        assert len(dets) == 8 and {d.cls for d in dets} == {"Car"}


# ------------------------------------------------------------------ the whole bench
@pytest.mark.realdata
@pytest.mark.slow
def test_full_bench_run(tmp_path):
    """Both box sources labeled through ``plot-train label`` and scored; the keyframe ICP reference
    agrees with the parked vehicles' ground truth (4.74 m from frame 7 to 31) within 0.1 m."""
    _need(CLIP)
    _need(LABELS / "label_2.tar.gz")
    assert brl.main(["--work", str(tmp_path)]) == 0
    res = json.loads((tmp_path / "results.json").read_text())
    assert res["labeled_frames"] == {"7": "001497", "14": "004587", "21": "001206", "31": "001966"}
    for name in ("lidar", "gt"):
        src = res["sources"][name]
        assert src["as_written"]["all"]["n"] == 31 and src["as_written"]["moderate"]["n"] == 20
        assert src["as_written"]["all"]["matched"] > 10
        assert (tmp_path / "pictures" / f"bev_{name}.png").is_file()
    rows = res["camera_motion"]["rows"]
    ref = next(v for k, v in rows.items() if k.endswith("(reference)"))
    assert ref["travel_ab_m"] == pytest.approx(res["camera_motion"]["parked"]["travel_m"], abs=0.1)
    assert ref["parked_residual_m"] < 0.15


@pytest.mark.realdata
def test_boxes_from_copies_earlier_boxes_and_names_a_missing_folder(tmp_path):
    """--boxes-from reuses an earlier work folder's box files byte for byte (no LiDAR clustering:
    no chained poses), and a folder without that source's boxes is a SystemExit naming it."""
    seq = brl.load_clip(_need(CLIP), frames=10)
    paths = brl.BenchPaths(CLIP, _need(LABELS / "label_2.tar.gz"), LABELS / "mapping", brl.DRIVE, tmp_path)
    gt = brl.load_ground_truth(paths, range(10))
    brl.write_gt_boxes(seq, gt, tmp_path / "old" / "boxes_gt", empty_other_frames=False)
    args = brl.parse_args(["--work", str(tmp_path / "new"), "--sources", "gt", "--boxes-from", str(tmp_path / "old")])
    assert brl.prepare_boxes(args, seq, gt, tmp_path / "new") is None
    old = sorted((tmp_path / "old" / "boxes_gt").rglob("*.txt"))
    new = sorted((tmp_path / "new" / "boxes_gt").rglob("*.txt"))
    assert [p.name for p in new] == [p.name for p in old] == ["0000000007.txt"]
    assert new[0].read_bytes() == old[0].read_bytes()
    args = brl.parse_args(["--work", str(tmp_path / "x"), "--sources", "lidar", "--boxes-from", str(tmp_path / "old")])
    with pytest.raises(SystemExit, match="boxes_lidar"):
        brl.prepare_boxes(args, seq, gt, tmp_path / "x")
