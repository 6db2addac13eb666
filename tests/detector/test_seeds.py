"""``--seeds N``: the seed spread of the standalone comparison and of self-training.

- ``seed_summary``: element-wise mean and sample std of AP JSON, checked against numpy;
- on a tiny synthetic world, ``plot-train selftrain --rounds 1 --seeds 2 --json``: the JSON's
  shape, per-seed AP that differ (the seed reaches the detector) on labels that do not (made once),
  mean / std equal to numpy's over per_seed;
- resume: a third seed trains one detector, not three, and keeps the first two's numbers;
  ``plot-train standalone`` on the same folder is round 0 of it and trains nothing.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from plot_train.eval.seed_stats import seed_summary

from .conftest import TINY_MODEL

# ---------------------------------------------------------------- seed_summary


def _ap(values) -> dict:
    return {"Car": {"3d": {"R40": {"0.5": list(values[:3])}, "R11": {"0.5": list(values[3:])}}}}


def test_seed_summary_is_elementwise_mean_and_sample_std():
    runs = [[10.0, 20.0, 30.0, 1.0, None, 3.0], [12.0, 20.0, 27.0, 2.0, 5.0, 3.0], [14.0, 23.0, 24.0, 6.0, 5.0, 3.0]]
    got = seed_summary([_ap(r) for r in runs])
    arr = np.array([[v if v is not None else np.nan for v in r] for r in runs])
    mean, std = arr.mean(0), arr.std(0, ddof=1)  # sample std: n - 1
    flat_mean = got["mean"]["Car"]["3d"]["R40"]["0.5"] + got["mean"]["Car"]["3d"]["R11"]["0.5"]
    flat_std = got["std"]["Car"]["3d"]["R40"]["0.5"] + got["std"]["Car"]["3d"]["R11"]["0.5"]
    for j in range(6):
        if j == 4:  # undefined in one seed: undefined, not the mean of the others
            assert flat_mean[j] is None and flat_std[j] is None
        else:
            assert flat_mean[j] == pytest.approx(mean[j], abs=1e-4)
            assert flat_std[j] == pytest.approx(std[j], abs=1e-4)
    assert flat_std[0] == pytest.approx(2.0)  # 10, 12, 14: sample std 2 (population 1.63)
    assert got["per_seed"] == [_ap(r) for r in runs]


def test_one_seed_has_no_spread_and_shapes_must_agree():
    one = seed_summary([_ap([1.0, 2.0, 3.0, 4.0, 5.0, 6.0])])
    assert one["mean"] == _ap([1.0, 2.0, 3.0, 4.0, 5.0, 6.0])
    assert one["std"]["Car"]["3d"]["R40"]["0.5"] == [None, None, None]
    other = {"Car": {"bev": {"R40": {"0.5": [1, 2, 3]}, "R11": {"0.5": [1, 2, 3]}}}}
    with pytest.raises(ValueError, match="seed 1"):
        seed_summary([_ap([1.0] * 6), other])
    with pytest.raises(ValueError, match="no seeds"):
        seed_summary([])


# ---------------------------------------------------------------- the commands on a tiny world

PERCEPTION = {"segmenter": "sim", "depth": "sim", "tracker": "sim", "segmenter_options": {"preset": "clean"},
              "depth_options": {"preset": "clean"}, "tracker_options": {"preset": "clean"}}


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    """A 2-sequence, 12-frame world (6 train / 6 val keyframes), the tiny detector for 1 epoch;
    ``selftrain --rounds 1 --seeds 2``. Decoding keeps every query (threshold 0) and AP is taken
    at IoU 0.1, so that a 1-epoch detector scores above 0 and seeds can differ in AP."""
    from plot_train.cli import main
    from plot_train.data.synthetic.config import WorldConfig
    from plot_train.data.synthetic.writer import write_world

    tmp = tmp_path_factory.mktemp("seeds")
    write_world(tmp / "world", sequences=2, seed=3, log=None,
                config=WorldConfig(width=416, height=128, frames=12, n_objects=6, keyframe_stride=2,
                                   keyframe_margin=0, threads=1))
    cfg = {"seed": 0, "model": dict(TINY_MODEL, num_classes=1, decode={"topk": 16, "threshold": 0.0}),
           "data": {"root": str(tmp / "world" / "object" / "training"), "train_split": "train", "val_split": "val",
                    "resolution": [128, 64], "classes": ["Car"], "batch_size": 2, "num_workers": 0},
           "trainer": {"max_epochs": 1, "log_every_n_steps": 1}, "eval": {"iou_thresholds": [0.1]},
           "pseudo": {"cache": str(tmp / "cache"), "window_mode": "sequence", "window": 12, "perception": PERCEPTION}}
    (tmp / "cfg.yaml").write_text(yaml.safe_dump(cfg))
    argv = ["selftrain", "--config", str(tmp / "cfg.yaml"), "--out", str(tmp / "run"), "--rounds", "1"]
    assert main([*argv, "--seeds", "2", "--json", str(tmp / "out.json")]) == 0
    return tmp, argv, json.loads((tmp / "out.json").read_text())


def _flat(tree) -> list:
    if isinstance(tree, dict):
        return [v for k in tree for v in _flat(tree[k])]
    return list(tree)


def _check_summary(summary: dict, n: int) -> None:
    """mean / std of the summary are numpy's mean / sample std over its per_seed, element-wise."""
    assert set(summary) == {"mean", "std", "per_seed"} and len(summary["per_seed"]) == n
    per = np.array([_flat(p) for p in summary["per_seed"]], float)
    np.testing.assert_allclose(_flat(summary["mean"]), per.mean(0), atol=1e-4)
    np.testing.assert_allclose(_flat(summary["std"]), per.std(0, ddof=1), atol=1e-4)


def test_selftrain_seeds_json(tiny_run):
    tmp, _, js = tiny_run
    assert js["seeds"] == [0, 1] and js["std"] == "sample (n - 1)" and js["chains"] == "per_seed"
    assert set(js["raw"]["Car"]) == {"3d", "bev", "bbox", "aos"} and list(js["raw"]["Car"]["3d"]["R40"]) == ["0.1"]
    (rd,) = js["rounds"]
    assert rd["round"] == 0 and js["trained"] == rd["trained"]  # the last round is the headline
    for summary in (rd["trained"], rd["labels"]):
        _check_summary(summary, 2)
    # the seed reaches the detector: its AP differs; the labels were made once: theirs does not
    a, b = rd["trained"]["per_seed"]
    assert _flat(a) != _flat(b) and max(_flat(a)) > 0
    assert rd["labels"]["per_seed"][0] == rd["labels"]["per_seed"][1] and max(_flat(rd["labels"]["std"])) == 0
    # each seed's numbers are the ones it left on disk (what a resumed run reads back)
    for s, per in zip((0, 1), rd["trained"]["per_seed"]):
        assert json.loads((tmp / "run" / f"seed_{s}" / "round_0" / "result.json").read_text())["val"] == per
    assert json.loads((tmp / "run" / "selftrain.json").read_text()) == js


def test_more_seeds_resume_and_standalone_is_round_0(tiny_run, monkeypatch, capsys):
    from plot_train.cli import main
    from plot_train.train import runner

    tmp, argv, js = tiny_run
    real_fit, calls = runner.fit, []

    def counting_fit(cfg, out_dir, **kw):
        calls.append((cfg.seed, Path(out_dir)))
        return real_fit(cfg, out_dir, **kw)

    monkeypatch.setattr(runner, "fit", counting_fit)
    assert main([*argv, "--seeds", "3", "--json", str(tmp / "out3.json")]) == 0
    assert calls == [(2, tmp / "run" / "seed_2" / "round_0")]  # seeds 0 and 1 are read back
    three = json.loads((tmp / "out3.json").read_text())
    assert three["trained"]["per_seed"][:2] == js["trained"]["per_seed"] and three["raw"] == js["raw"]
    _check_summary(three["trained"], 3)
    capsys.readouterr()

    calls.clear()
    assert main(["standalone", "--config", str(tmp / "cfg.yaml"), "--out", str(tmp / "run"), "--seeds", "2",
                 "--json", str(tmp / "standalone.json")]) == 0
    assert calls == []  # round 0 of self-training, same folders and keys: nothing to train
    st = json.loads((tmp / "standalone.json").read_text())
    assert st["raw"] == js["raw"] and st["trained"] == js["trained"] and st["seeds"] == [0, 1]
    assert st["rounds"][0]["labels"] == js["rounds"][0]["labels"]["per_seed"][0]
    # the error analysis: its "none" row is the ordinary AP of the same boxes (raw labels; seed 0's detector)
    oracle = st["error_analysis_car"]
    assert set(oracle) == {"raw", "trained"} and set(oracle["raw"]) == {"none", "depth", "location", "dims", "heading",
                                                                         "all_but_depth"}
    assert oracle["raw"]["none"]["Car"] == st["raw"]["Car"]
    # the detector is scored as its written predictions read back, everywhere: the same AP
    assert oracle["trained"]["none"]["Car"] == st["trained"]["per_seed"][0]["Car"]
    printed = capsys.readouterr().out
    assert "all_but_depth" in printed
    m = st["trained"]["mean"]["Car"]["3d"]["R40"]["0.1"][1]
    s = st["trained"]["std"]["Car"]["3d"]["R40"]["0.1"][1]
    assert f"{m:.2f} ± {s:.2f}" in printed and math.isfinite(s)


def test_runs_are_scored_as_their_written_predictions():
    """A box 4 mm off the 1 cm grid is scored where the label file puts it: its line and the
    object read back agree, to the file's precision."""
    from plot_train.data.kitti.objects import KittiObject
    from plot_train.train.seeds import scored_as_written

    box = KittiObject(type="Car", bbox=np.array([10.0, 20.0, 50.0, 40.0]), dims=np.array([1.5, 1.6, 3.9]),
                      location=np.array([1.004, 1.6, 20.004]), ry=0.123456, alpha=0.1, score=0.333333)
    lines, objs = scored_as_written({"000001": [box]})
    (line,) = lines["000001"]
    (back,) = objs["000001"]
    assert line.split()[11:14] == ["1.00", "1.60", "20.00"]
    np.testing.assert_allclose(back.location, [1.0, 1.6, 20.0])
    assert back.score == pytest.approx(0.3333) and back.ry == pytest.approx(0.1235)


def test_last_validation_logs_the_figure_the_comparison_reports(tiny_run):
    """The training log's last validation AP and the run's scored result are the same number:
    both score the final weights' boxes as written."""
    import csv

    tmp, _, js = tiny_run
    rows = list(csv.DictReader((tmp / "run" / "seed_0" / "round_0" / "logs" / "version_0" / "metrics.csv").open()))
    logged = [float(r["val/AP3d_R40/Car/0.1/moderate"]) for r in rows if r.get("val/AP3d_R40/Car/0.1/moderate")]
    assert logged, "no validation AP in the log"
    reported = js["rounds"][0]["trained"]["per_seed"][0]["Car"]["3d"]["R40"]["0.1"][1]
    assert logged[-1] == pytest.approx(reported, abs=5e-4)  # the JSON keeps 4 decimals
