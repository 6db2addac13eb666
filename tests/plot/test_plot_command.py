"""``plot-train label`` on a tiny synthetic world: layout, sidecars, poses, resumability, pictures."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from plot_train.data.kitti.labels import read_label_file
from plot_train.data.kitti.poses import read_poses
from plot_train.data.kitti.sidecar import read_sidecar


def _label(world, out, *extra):
    from plot_train.cli import main

    return main(["label", "--data", str(world), "--layout", "synthetic", "--backend", "sim", "--preset", "clean",
                 "--out", str(out), "--frames", "6", *extra])


def test_label_writes_the_gt_layout_and_resumes(world, tmp_path, capsys):
    out = tmp_path / "labels"
    assert _label(world, out, "--pictures") == 0
    seq = out / "sequences" / "0000"
    files = sorted((seq / "label_2").glob("*.txt"))
    assert [f.stem for f in files] == [f"{i:06d}" for i in range(12)]
    objs = read_label_file(files[3])
    side = read_sidecar(files[3])
    assert objs and len(side["track_ids"]) == len(objs) == len(side["motion"]) == len(side["flags"])
    assert side["provenance"]["perception"]["segmenter"]
    # poses: 12 rows, chained across the two windows, close to the world's (clean depth)
    est = read_poses(seq / "poses.txt")
    gt = read_poses(world / "sequences" / "0000" / "poses.txt")
    assert est.shape == (12, 4, 4)
    assert np.linalg.norm(est[:, :3, 3] - gt[:, :3, 3], axis=1).max() < 0.3
    assert (seq / "label_02.txt").is_file()  # tracking format, beside the GT's label_02.txt
    assert list((out / "pictures").glob("*_bev.png")) and list((out / "clouds").glob("*.ply"))
    text = capsys.readouterr().out
    assert "windows labeled | 2" in text

    # a second run redoes nothing; a lost marker redoes only its window
    stamp = files[0].stat().st_mtime_ns
    assert _label(world, out) == 0
    assert "windows already done (skipped) | 2" in capsys.readouterr().out
    assert files[0].stat().st_mtime_ns == stamp
    markers = sorted((out / "windows").glob("*.json"))
    markers[1].unlink()
    assert _label(world, out) == 0
    t = capsys.readouterr().out
    assert "windows labeled | 1" in t and "skipped) | 1" in t
    assert json.loads(markers[0].read_text())["window"] == "0000_000000"


def test_shards_split_the_windows(world, tmp_path, capsys):
    out = tmp_path / "sharded"
    assert _label(world, out, "--shard", "0/2") == 0
    assert _label(world, out, "--shard", "1/2") == 0
    assert len(list((out / "windows").glob("*.json"))) == 2
    assert read_poses(out / "sequences" / "0000" / "poses.txt").shape == (12, 4, 4)


def test_object_layout_and_bad_arguments(world, tmp_path, capsys):
    from plot_train.cli import main

    out = tmp_path / "obj"
    assert main(["label", "--data", str(world), "--layout", "kitti-object", "--backend", "sim", "--preset", "clean",
                 "--out", str(out), "--frames", "5", "--limit", "1"]) == 0
    assert (out / "training" / "label_2" / "000000.txt").is_file()
    with pytest.raises(SystemExit):
        main(["label", "--data", str(world), "--layout", "synthetic", "--out", str(out), "--shard", "3/2"])
    bad = tmp_path / "bad.yaml"
    bad.write_text("windw: 3\n")
    assert main(["label", "--data", str(world), "--layout", "synthetic", "--out", str(out), "--config", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "plot-train label: error:" in err and "windw" in err


def test_help_is_cheap():
    r = subprocess.run([sys.executable, "-m", "plot_train.cli", "label", "--help"], capture_output=True, text=True,
                       cwd=Path(__file__).resolve().parents[2])
    assert r.returncode == 0 and "--shard" in r.stdout


def test_clean_synthetic_world_ate_and_box_match(world):
    """Against the synthetic world's own ground truth (clean sim preset): ATE and BEV matches."""
    from plot_train.data.synthetic.loader import load_truth, sequence_windows
    from plot_train.geometry.iou import iou_bev
    from plot_train.perception.sim import sim_perception
    from plot_train.plot.pipeline import label_window

    truth = load_truth(world, "0000")
    p = sim_perception(world, "clean", 0)
    hits = total = 0
    for w in sequence_windows(world, "0000", 12):
        lab = label_window(w, p)
        P = truth.poses[w.frame_ids]
        rel = np.linalg.inv(P[0]) @ P
        assert np.linalg.norm(lab.cam_to_ref[:, :3, 3] - rel[:, :3, 3], axis=1).max() < 0.05
        for i, f in enumerate(w.frame_ids):
            gt = [o for _, o in truth.labels.get(f, []) if o.type == "Car" and o.bbox[3] - o.bbox[1] > 25
                  and o.occluded <= 1 and o.truncated < 0.3]
            pr = [o for o in lab.objects[i] if o.type == "Car"]
            if not gt:
                continue
            total += len(gt)
            if pr:
                g7 = np.array([[*o.location, *o.dims, o.ry] for o in gt])
                p7 = np.array([[*o.location, *o.dims, o.ry] for o in pr])
                hits += int((iou_bev(g7, p7).max(1) >= 0.3).sum())
    print(f"clean synthetic world: {hits}/{total} unoccluded cars matched at BEV IoU 0.3")
    assert total >= 3 and hits / total >= 0.7
