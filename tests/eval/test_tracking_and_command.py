"""Tracking consistency on a hand-built sequence, and the ``plot-train evaluate`` command end to end."""

from __future__ import annotations

import json

import numpy as np
import pytest

from plot_train.data.kitti.objects import KittiObject

motmetrics = pytest.importorskip("motmetrics")


def obj(x, z, score=None, typ="Car", bbox=(100, 100, 200, 200)):
    return KittiObject(type=typ, bbox=np.array(bbox, float), dims=np.array([1.5, 1.6, 4.0]),
                       location=np.array([x, 1.5, z]), ry=0.0, alpha=0.0, score=score)


def hand_sequence():
    """GT tracks A (x=0) and B (x=10) over 10 frames. Labels: A is id 1 in frames 0-4 and id 2 in 5-9
    (one ID switch); B is id 3, missing in frame 3 (one miss, one fragmentation)."""
    gt, pred = {}, {}
    for f in range(10):
        gt[f] = [(0, obj(0.0, 20.0)), (1, obj(10.0, 20.0))]
        pred[f] = [(1 if f < 5 else 2, obj(0.1, 20.0, 0.9))]
        if f != 3:
            pred[f].append((3, obj(10.0, 20.2, 0.9)))
    return gt, pred


def test_hand_sequence_metrics():
    from plot_train.eval.tracking import evaluate_tracking, tracking_to_json

    res = tracking_to_json(evaluate_tracking({"0000": hand_sequence()}, classes=("Car",)))
    r = res["0000"]
    # MOTA = 1 - (FN + FP + IDSW) / GT = 1 - (1 + 0 + 1) / 20 = 90 %.
    assert (r["IDSW"], r["FRAG"], r["FN"], r["FP"], r["GT"]) == (1, 1, 1, 0, 20)
    assert r["MOTA"] == pytest.approx(90.0)
    # IDF1: best one-to-one track assignment A-1 (5 frames) and B-3 (9): IDTP 14, IDFN 6, IDFP 19 - 14 = 5
    # -> 2 * 14 / (2 * 14 + 5 + 6) = 28 / 39.
    assert r["IDF1"] == pytest.approx(100 * 28 / 39, abs=1e-3)
    assert res["OVERALL"]["IDSW"] == 1


def _write_label_dir(path, frames):
    from plot_train.data.kitti.labels import write_label_file

    path.mkdir(parents=True, exist_ok=True)
    for name, objs in frames.items():
        if objs is not None:
            write_label_file(path / f"{name}.txt", objs)


def test_command_kitti_json_shape_and_keys(tmp_path, capsys):
    from plot_train.cli import main

    gt = {f"{i:06d}": [obj(0.0, 10.0)] for i in range(41)}
    pred = {f"{i:06d}": [obj(0.0, 10.0, score=round(0.99 - 0.001 * i, 4))] for i in range(40)}
    pred["000040"] = None  # missing prediction file: no detections there
    _write_label_dir(tmp_path / "gt", gt)
    _write_label_dir(tmp_path / "pred", pred)
    out = tmp_path / "res.json"
    rc = main(["evaluate", "--gt", str(tmp_path / "gt"), "--pred", str(tmp_path / "pred"), "--classes", "Car",
               "--iou", "0.50", "0.3", "--ranges", "--json", str(out)])
    assert rc == 0
    text = capsys.readouterr().out
    assert "AP_BEV@0.50 Easy" in text and "| Car |" in text
    j = json.loads(out.read_text())
    assert list(j) == ["Car"]
    assert set(j["Car"]) == {"3d", "bev", "bbox", "aos"}
    assert set(j["Car"]["3d"]) == {"R40", "R11"}
    assert list(j["Car"]["3d"]["R40"]) == ["0.50", "0.3"]  # keys as typed
    # 40 of 41 found, precision 1: 40 thresholds (k = 40) -> R40 = 39/40 = 97.5 %.
    assert j["Car"]["3d"]["R40"]["0.50"] == pytest.approx([97.5] * 3)
    ranges = json.loads((tmp_path / "res.ranges.json").read_text())
    assert list(ranges) == ["0-30", "30-50", "50+"]
    assert ranges["30-50"]["Car"]["3d"]["R40"]["0.3"] == [0.0, 0.0, 0.0]


def test_command_labels_and_tracking_modes(tmp_path, capsys):
    from plot_train.cli import main
    from plot_train.data.kitti.tracking import write_tracking_labels

    gt, pred = hand_sequence()
    (tmp_path / "gt").mkdir()
    (tmp_path / "pred").mkdir()
    write_tracking_labels(tmp_path / "gt" / "0000.txt", gt)
    write_tracking_labels(tmp_path / "pred" / "0000.txt", pred)
    out = tmp_path / "trk.json"
    assert main(["evaluate", "--tracking", "--gt", str(tmp_path / "gt"), "--pred", str(tmp_path / "pred"),
                 "--classes", "Car", "--json", str(out)]) == 0
    assert json.loads(out.read_text())["Car"]["0000"]["IDSW"] == 1
    out2 = tmp_path / "acc.json"
    assert main(["evaluate", "--labels", "--format", "tracking", "--gt", str(tmp_path / "gt"), "--pred",
                 str(tmp_path / "pred"), "--classes", "Car", "--json", str(out2)]) == 0
    acc = json.loads(out2.read_text())["Car"]
    assert set(acc) == {"all", "static"}
    # 19 of 20 objects labelled at < 0.5 m: every label a hit.
    assert acc["all"]["all"]["n_gt"] == 20 and acc["all"]["all"]["AP2D"] > 90
    assert "AP2D" in capsys.readouterr().out


def test_command_rejects_scoreless_predictions(tmp_path, capsys):
    from plot_train.cli import main

    _write_label_dir(tmp_path / "gt", {"000000": [obj(0, 10)]})
    _write_label_dir(tmp_path / "pred", {"000000": [obj(0, 10)]})
    assert main(["evaluate", "--gt", str(tmp_path / "gt"), "--pred", str(tmp_path / "pred")]) == 2
    err = capsys.readouterr().err
    assert "plot-train evaluate: error:" in err and "score" in err and "Traceback" not in err
    assert main(["evaluate", "--gt", str(tmp_path / "gt"), "--pred", str(tmp_path / "pred"),
                 "--default-score", "1"]) == 0
