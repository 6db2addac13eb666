"""The oracle error analysis (MonoDLE-style): each substitution fixes exactly its own error."""

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from plot_train.data.kitti.labels import box7_to_objects
from plot_train.eval.error_analysis import (
    SUBSTITUTIONS,
    match_to_ground_truth,
    oracle_ap,
    oracle_table,
    slide_along_ray,
    substitute,
)
from plot_train.eval.seed_stats import triple_of
from plot_train.geometry.boxes import ry_to_alpha

# KITTI's P2 (2011_09_26): camera 2 sits 6 cm left of rectified camera 0.
P2 = np.array([[721.5377, 0.0, 609.5593, 44.85728], [0.0, 721.5377, 172.854, 0.2163791], [0.0, 0.0, 1.0, 0.002745884]])
K = P2[:, :3]
OFFSET = np.linalg.solve(K, P2[:, 3])  # x_cam2 = x_rect + OFFSET
CAMERA_CENTRE = -OFFSET  # camera 2's centre in the rectified frame


def project(p):
    """Pixel of a rectified-frame point through P2."""
    q = P2 @ np.append(np.asarray(p, float), 1.0)
    return q[:2] / q[2]


def centre(o):
    return o.location - np.array([0.0, o.dims[0] / 2, 0.0])


@settings(max_examples=200, deadline=None)
@given(x=st.floats(-20, 20), y=st.floats(-2, 3), z=st.floats(3, 70), z_new=st.floats(3, 70))
def test_slide_along_ray_keeps_the_pixel_and_sets_z(x, y, z, z_new):
    p = np.array([x, y, z])
    q = slide_along_ray(p, z_new, CAMERA_CENTRE)
    assert q[2] == pytest.approx(z_new, abs=1e-9)
    np.testing.assert_allclose(project(q), project(p), atol=1e-6)


def test_slide_along_a_ray_parallel_to_the_image_plane_is_refused():
    with pytest.raises(ValueError, match="parallel"):
        slide_along_ray(np.array([1.0, 0.0, 0.0]), 10.0, np.zeros(3))


def scene(seed=0, n_frames=20, per_frame=4):
    """Ground-truth cars with 2D boxes projected through P2, on a 1242 x 375 image. 80 of them:
    KITTI's R40 sampling (as the devkit's get_thresholds) cannot reach 100 % with fewer than 41
    ground truths per difficulty, even for perfect boxes."""
    rng = np.random.default_rng(seed)
    gt = {}
    for f in range(n_frames):
        rows = []
        for i in range(per_frame):
            z = 8.0 + 7.0 * i + rng.uniform(0, 2)
            x = rng.uniform(-6, 6)
            rows.append([x, 1.6, z, 1.5, 1.6, 3.9, rng.uniform(-np.pi, np.pi)])
        gt[f"{f:06d}"] = box7_to_objects(np.array(rows), ["Car"] * per_frame, K, 1242, 375, p2_offset=OFFSET)
    return gt


def as_detections(gt, change, seed=1):
    """``change(obj, rng)`` applied to every ground truth, with descending scores and the 2D box kept."""
    rng = np.random.default_rng(seed)
    out, score = {}, 1.0
    for fid, objs in gt.items():
        out[fid] = []
        for o in objs:
            score -= 1e-3
            out[fid].append(dataclasses.replace(change(o, rng), score=score))
    return out


def farther(o, rng):
    """The same box 15 % farther along its ray (2D box and pixel unchanged): a depth error alone."""
    c = centre(o)
    c2 = slide_along_ray(c, c[2] * 1.15, CAMERA_CENTRE)
    return dataclasses.replace(o, location=c2 + np.array([0.0, o.dims[0] / 2, 0.0]))


def bigger(o, rng):
    """The same centre with a 35 % larger box: a size error alone."""
    dims = o.dims * 1.35
    return dataclasses.replace(o, dims=dims, location=centre(o) + np.array([0.0, dims[0] / 2, 0.0]))


def turned(o, rng):
    """The same box turned by 90 degrees: a heading error alone."""
    ry = float(o.ry + np.pi / 2)
    return dataclasses.replace(o, ry=ry, alpha=float(ry_to_alpha(ry, o.location[0], o.location[2])))


def mod(ap, sub, iou="0.5"):
    return triple_of(ap[sub], "Car", "3d", iou)[1]


def test_the_ground_truth_itself_scores_full_ap_under_every_substitution():
    gt = scene()
    ap = oracle_ap(gt, as_detections(gt, lambda o, rng: o), {f: CAMERA_CENTRE for f in gt})
    for s in SUBSTITUTIONS:
        assert mod(ap, s) == pytest.approx(100.0, abs=1e-6), s


@pytest.mark.parametrize("error, fixed_by, not_fixed_by", [
    (farther, ("depth", "location"), ("dims", "heading", "all_but_depth")),
    (bigger, ("dims", "all_but_depth"), ("depth", "heading")),
    (turned, ("heading", "all_but_depth"), ("depth", "location", "dims")),
])
def test_each_substitution_repairs_only_its_own_error(error, fixed_by, not_fixed_by):
    gt = scene()
    det = as_detections(gt, error)
    ap = oracle_ap(gt, det, {f: CAMERA_CENTRE for f in gt})
    assert mod(ap, "none") < 50.0  # the error costs AP at IoU 0.5
    for s in fixed_by:
        assert mod(ap, s) == pytest.approx(100.0, abs=1e-6), s
    for s in not_fixed_by:
        assert mod(ap, s) == pytest.approx(mod(ap, "none"), abs=1e-6), s


def test_all_but_depth_keeps_exactly_the_depth_error():
    gt = scene()
    fid = next(iter(gt))
    box = farther(gt[fid][0], None)
    out = substitute(box, gt[fid][0], "all_but_depth", CAMERA_CENTRE)
    assert centre(out)[2] == pytest.approx(centre(box)[2])
    np.testing.assert_allclose(project(centre(out)), project(centre(gt[fid][0])), atol=1e-6)
    np.testing.assert_allclose(out.dims, gt[fid][0].dims)
    assert out.ry == pytest.approx(gt[fid][0].ry)
    # ... so its AP equals the AP of the pure depth error
    det = as_detections(gt, farther)
    ap = oracle_ap(gt, det, {f: CAMERA_CENTRE for f in gt})
    assert mod(ap, "all_but_depth") == pytest.approx(mod(ap, "none"), abs=1e-6)


def test_depth_substitution_keeps_the_projected_centre_size_and_heading():
    gt = scene()
    g = gt["000000"][2]
    box = bigger(turned(farther(g, None), None), None)
    out = substitute(box, g, "depth", CAMERA_CENTRE)
    assert centre(out)[2] == pytest.approx(centre(g)[2])
    np.testing.assert_allclose(project(centre(out)), project(centre(box)), atol=1e-6)
    np.testing.assert_allclose(out.dims, box.dims)
    assert out.ry == box.ry
    assert out.alpha == pytest.approx(float(ry_to_alpha(out.ry, out.location[0], out.location[2])))
    np.testing.assert_array_equal(out.bbox, box.bbox)


def test_unmatched_boxes_and_other_classes_are_left_as_they_are():
    gt = scene(n_frames=1)
    fid = "000000"
    far_away = dataclasses.replace(farther(gt[fid][0], None), bbox=np.array([0.0, 0.0, 5.0, 5.0]), score=0.9)
    pedestrian = dataclasses.replace(farther(gt[fid][1], None), type="Pedestrian", score=0.8)
    match = match_to_ground_truth([far_away, pedestrian, gt[fid][2]], gt[fid])
    assert match == [None, None, 2]
    with pytest.raises(ValueError, match="unknown substitution"):
        substitute(gt[fid][0], gt[fid][0], "colour", CAMERA_CENTRE)


def test_the_table_has_a_row_per_source_and_iou():
    gt = scene()
    ap = oracle_ap(gt, as_detections(gt, farther), {f: CAMERA_CENTRE for f in gt})
    table = oracle_table({"raw": ap, "detector": ap})
    lines = table.splitlines()
    assert len(lines) == 2 + 4
    assert lines[2].startswith("| raw (Car) | 0.5 |") and "| 100.00 |" in lines[2]


def test_evaluate_command_error_analysis_reads_calib_and_writes_json(tmp_path, capsys):
    """``plot-train evaluate --error-analysis`` on label_2 folders: camera 2's centre from the calib
    folder beside --gt, the JSON beside --json; a depth-only error is repaired by ``depth`` alone."""
    import json

    from plot_train.cli import main
    from plot_train.data.kitti.calib import write_calib_file
    from plot_train.data.kitti.labels import write_label_file
    from plot_train.data.synthetic.writer import make_calib

    gt = scene()
    det = as_detections(gt, farther)
    calib = dataclasses.replace(make_calib(K), P2=P2.copy())
    for fid in gt:
        write_label_file(tmp_path / "training" / "label_2" / f"{fid}.txt", gt[fid])
        write_label_file(tmp_path / "pred" / f"{fid}.txt", det[fid])
        write_calib_file(tmp_path / "training" / "calib" / f"{fid}.txt", calib)
    out = tmp_path / "ap.json"
    assert main(["evaluate", "--gt", str(tmp_path / "training" / "label_2"), "--pred", str(tmp_path / "pred"),
                 "--classes", "Car", "--error-analysis", "--json", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "| predictions (Car) | 0.5 |" in printed
    js = json.loads((tmp_path / "ap.error_analysis.json").read_text())
    assert set(js) == set(SUBSTITUTIONS)
    assert mod(js, "none") < 50.0 and mod(js, "depth") > 99.0  # written to 2 decimals, so not exactly 100
    assert js["none"] == json.loads(out.read_text())  # the ordinary row is the ordinary AP
    assert main(["evaluate", "--gt", str(tmp_path / "training" / "label_2"), "--pred", str(tmp_path / "pred"),
                 "--error-analysis", "--calib", str(tmp_path / "nowhere")]) == 2
    assert "--calib folder not found" in capsys.readouterr().err
