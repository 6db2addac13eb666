"""The ablation bench on a tiny world: tables are written in the agreed layout, and the harness
(frame naming, 2D rescaling, window tiling, K and camera-motion transforms) measures what it claims.

One tiny world (8 frames, 310x94) is written once per module (~10 s); the whole file stays < 45 s.
"""

from __future__ import annotations

import argparse
import dataclasses
import json

import numpy as np
import pytest

TINY = """
world: {seeds: [7], sequences_per_seed: 1, frames: 8, width: 310, height: 94, n_objects: 8}
window: 4
frames_windows: [1, 4]
classes: [Car, Pedestrian]
focal_errors: [0.0, 0.1]
timing: {objects: [3], frames: 4, seed: 9}
quick:
  window: 4
"""


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    root = tmp_path_factory.mktemp("ablation")
    cfg_path = root / "tiny.yaml"
    cfg_path.write_text(TINY)
    return root, cfg_path


def _args(cfg_path, out, tables):
    from plot_train import ablate

    p = argparse.ArgumentParser()
    ablate.add_arguments(p)
    return p.parse_args(["--table", *tables, "--config", str(cfg_path), "--out", str(out),
                         "--worlds", str(out.parent / "worlds"), "--quick"])


def test_quick_tables_write_markdown_and_json(tiny):
    from plot_train import ablate

    root, cfg_path = tiny
    out = root / "out"
    assert ablate.run(_args(cfg_path, out, ["gom", "frames", "camera-motion"])) == 0
    for name, first_col in (("gom", "GOM"), ("frames", "#Fr."), ("camera-motion", "Cam. motion")):
        md = (out / f"{name}.md").read_text()
        assert f"| {first_col} | AP_3D@0.3 Easy |" in md
        assert "Command: `" in md
        doc = json.loads((out / f"{name}.json").read_text())
        assert {"table", "paper_source", "quick", "command", "date", "seconds", "config", "validation", "rows",
                "paper", "notes"} <= set(doc)
        assert doc["table"] == name and doc["quick"] is True
        assert doc["validation"]["frames"] == 8
        for row in doc["rows"]:
            for key in ("AP_3D@0.3", "AP_BEV@0.3", "AP_3D@0.5", "AP_BEV@0.5"):
                assert len(row[key]) == 3
                assert all(v is None or 0.0 <= v <= 100.0 for v in row[key])
    frames = json.loads((out / "frames.json").read_text())
    assert [r["name"] for r in frames["rows"]] == ["1", "+3"]
    assert set(frames["rows"][0]["seconds_per_frame"]) == {"3"}
    # the gom markdown carries the paper's KITTI-360 numbers beside ours
    assert "(54.78)" in (out / "gom.md").read_text()
    # without camera-motion compensation every pose is the identity: its ATE is the ego travel,
    # larger than PLOT's estimate on a moving camera
    cm = {r["name"]: r for r in json.loads((out / "camera-motion.json").read_text())["rows"]}
    assert cm["without"]["pose_ate"] > cm["with"]["pose_ate"]


def test_ground_truth_as_labels_are_all_true_positives(tiny):
    """The harness end to end: GT objects handed in as labels are all true positives."""
    from plot_train.ablation.bench_set import ground_truth, kitti_scaled, load_bench
    from plot_train.ablation.runner import ap_row, kitti_ap
    from plot_train.eval.kitti_ap import KittiEvalConfig, evaluate_kitti
    from plot_train.eval.labelset import LabelSet

    root, _ = tiny
    seqs = load_bench(root / "worlds", [7], 1, frames=8, width=310, height=94, n_objects=8)
    gt, moving, names = ground_truth(seqs)
    labels, k = {}, 0
    for s in seqs:
        for t in range(s.truth.frames):
            objs = []
            for _, o in s.truth.labels.get(t, []):
                if o.type != "DontCare":
                    k += 1  # distinct scores: KITTI's threshold sampling is ill-defined on ties
                    objs.append(dataclasses.replace(o, score=1.0 - 1e-3 * k))
            labels[s.frame_name(t)] = objs
    # valid hard cars by hand: height >= 25 px at 375 rows, occlusion <= 2, truncation <= 0.5
    car = gt.type == "Car"
    h375 = (gt.bbox[:, 3] - gt.bbox[:, 1]) * 375.0 / 94
    assert (car & (h375 > 25) & (gt.occluded <= 2) & (gt.truncated <= 0.5)).sum() >= 1
    det = LabelSet.from_objects([labels.get(n, []) for n in names], names)
    cfg = KittiEvalConfig(classes=("Car",), iou_thresholds=(0.3,), metrics=("3d", "bev"))
    res = evaluate_kitti(kitti_scaled(gt, 94), kitti_scaled(det, 94), cfg)
    for metric in ("3d", "bev"):
        c = res.curves[("Car", metric, "0.3", "hard", None)]
        assert c.n_gt >= 1
        # every sampled recall point has precision 1; the devkit samples one threshold per true
        # positive, so with n_gt < 41 the curve stops after n_gt points (AP R40 = (n_gt - 1) / 40)
        assert len(c.thresholds) == min(c.n_gt, 41)
        np.testing.assert_allclose(c.precision[: len(c.thresholds)], 1.0)
        assert c.ap_r40 == pytest.approx(100.0 * (min(c.n_gt, 41) - 1) / 40.0)
    # ap_row reads the same numbers out of the JSON
    assert ap_row(kitti_ap(gt, labels, names, 94, ("Car",)))["3d"][2] == pytest.approx(
        res.curves[("Car", "3d", "0.3", "hard", None)].ap_r40, abs=1e-3)
    assert moving.shape == (len(gt),)


def test_kitti_scaled_rescales_heights_to_375_rows():
    from plot_train.ablation.bench_set import kitti_scaled
    from plot_train.data.kitti.objects import KittiObject
    from plot_train.eval.labelset import LabelSet

    o = KittiObject("Car", 0.0, 0, 0.1, (10.0, 20.0, 30.0, 40.0), (1.5, 1.6, 3.9), (1.0, 1.6, 10.0), 0.2, None)
    ls = kitti_scaled(LabelSet.from_objects([[o]]), 125)
    # 20 px tall at 125 rows is 60 px at 375 rows (Easy needs > 40 px): bbox x3, 3D box untouched
    np.testing.assert_allclose(ls.bbox[0], [30.0, 60.0, 90.0, 120.0])
    np.testing.assert_allclose(ls.box7[0], [1.0, 1.6, 10.0, 1.5, 1.6, 3.9, 0.2])


def test_tile_covers_every_frame_once():
    from plot_train.ablation.runner import tile

    for n in range(1, 50):
        for size in (1, 3, 9, 10, 21):
            spans = tile(n, size)
            covered = [t for a, b in spans for t in range(a, b)]
            assert covered == list(range(n))
            assert all(b - a <= size + min(5, size) - 1 for a, b in spans)
    assert tile(42, 21) == [(0, 21), (21, 42)]
    assert tile(21, 10) == [(0, 10), (10, 21)]  # a 1-frame remainder joins the last window


def test_focal_error_scales_fx_fy_only():
    from plot_train.ablation.runner import focal_error
    from plot_train.data.frames import Frame, Window

    K = np.array([[700.0, 0.0, 600.0], [0.0, 710.0, 180.0], [0.0, 0.0, 1.0]])
    win = Window("s", [Frame(image=np.zeros((4, 4, 3), np.uint8), K=K.copy(), key=("s", 0))])
    w2, _ = focal_error(0.1)(None, win, None)
    np.testing.assert_allclose(w2.frames[0].K, [[770.0, 0, 600.0], [0, 781.0, 180.0], [0, 0, 1]])
    np.testing.assert_allclose(win.frames[0].K, K)  # the input is not modified


def test_config_errors_name_the_field(tmp_path):
    from plot_train.ablation.config import config_from_dict

    with pytest.raises(ValueError, match="world.frames"):
        config_from_dict({"world": {"frames": 0}})
    with pytest.raises(ValueError, match="unknown key"):
        config_from_dict({"windw": 3})
    with pytest.raises(ValueError, match="standalone.sequences"):
        config_from_dict({"standalone": {"sequences": 1}})
    with pytest.raises(ValueError, match="preset"):
        config_from_dict({"preset": "no-such-preset"})
    cfg = config_from_dict({"window": 20, "quick": {"window": 5}}, quick=True)
    assert cfg.window == 5 and cfg.quick
