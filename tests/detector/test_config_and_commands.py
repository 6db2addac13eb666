"""The YAML configs validate, build, and the train -> predict commands run end to end."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml
from monodetr import MonoDETRConfig, build_model, config_from_dict, count_parameters

from plot_train.train.config import load_config

from .conftest import TINY_MODEL

CONFIGS = Path(__file__).resolve().parents[2] / "configs"


@pytest.mark.parametrize("name", ["monodetr_kitti.yaml", "monodetr_small.yaml"])
def test_shipped_configs_load(name):
    cfg = load_config(CONFIGS / name)
    m = cfg.model  # parsed once, by load_config
    assert isinstance(m, MonoDETRConfig) and m == config_from_dict(yaml.safe_load((CONFIGS / name).read_text())["model"])
    assert m.num_classes == len(cfg.data.classes)
    if name == "monodetr_kitti.yaml":  # the official numbers
        assert (m.d_model, m.enc_layers, m.dec_layers, m.nheads, m.dim_feedforward) == (256, 3, 3, 8, 256)
        assert (m.num_queries, m.group_num, m.depth.num_bins, m.depth.depth_max) == (50, 11, 80, 60.0)
        assert cfg.data.resolution == (1280, 384) and m.backbone.name == "resnet50"
        assert (cfg.optim.lr, cfg.optim.weight_decay) == (2e-4, 1e-4)


def test_small_config_builds_resnet18():
    m = build_model(load_config(CONFIGS / "monodetr_small.yaml").model)
    n = count_parameters(m)
    assert 11e6 < n["total"] < 14e6 and n["backbone"] == 11176512  # torchvision resnet18 minus fc


def test_unknown_yaml_key_names_file_and_key(tmp_path):
    p = tmp_path / "bad.yaml"
    p.write_text(yaml.safe_dump({"data": {"batchsize": 2}}))
    with pytest.raises(ValueError, match=r"bad\.yaml.*data.*batchsize"):
        load_config(p)
    p.write_text(yaml.safe_dump({"model": {"encoder_layers": 2}}))
    with pytest.raises(ValueError, match="encoder_layers"):
        load_config(p)


def test_train_then_predict_commands(synthetic_kitti, tmp_path):
    from plot_train.cli import main
    from plot_train.data.kitti.labels import read_label_file

    cfg = {"seed": 0, "model": dict(TINY_MODEL, num_classes=1),
           "data": {"root": str(synthetic_kitti), "train_split": "all", "val_split": "all",
                    "resolution": [128, 64], "classes": ["Car"], "batch_size": 2, "num_workers": 0},
           "trainer": {"max_epochs": 1, "log_every_n_steps": 1}, "eval": {"iou_thresholds": [0.5]}}
    cpath = tmp_path / "tiny.yaml"
    cpath.write_text(yaml.safe_dump(cfg))
    out = tmp_path / "run"
    assert main(["train", "--pseudo", "gt", "--config", str(cpath), "--out", str(out)]) == 0
    ckpt = out / "checkpoints" / "last.ckpt"
    assert ckpt.is_file() and (out / "config.yaml").is_file()
    metrics = next((out / "logs").rglob("metrics.csv")).read_text()
    assert "train/loss" in metrics and "val/AP3d_R40/Car/0.5/moderate" in metrics
    # resume for one more epoch from the checkpoint
    assert main(["train", "--pseudo", str(synthetic_kitti / "label_2"), "--config", str(cpath), "--out", str(out),
                 "--max-epochs", "2", "--resume", str(ckpt)]) == 0
    pred = tmp_path / "pred"
    assert main(["predict", "--ckpt", str(ckpt), "--data", str(synthetic_kitti), "--out", str(pred),
                 "--split", "all"]) == 0
    files = sorted((pred / "data").glob("*.txt"))
    assert [f.stem for f in files] == ["000000", "000001", "000002", "000003"]
    for f in files:
        for o in read_label_file(f):
            assert o.type == "Car" and o.score is not None


def test_last_checkpoint_is_the_last_epoch_not_the_best(synthetic_kitti, tmp_path):
    """runner.fit returns (and writes) the weights of the final epoch, whatever validation AP did.

    With a monitored ModelCheckpoint, Lightning's own ``save_last`` writes last.ckpt only when a
    top-k checkpoint is saved, i.e. at the best epoch; the comparisons must not score that
    validation-picked model on the same validation frames.
    """
    import torch

    from plot_train.train.config import config_from_dict as train_config
    from plot_train.train.runner import fit

    cfg = train_config({"seed": 0, "model": dict(TINY_MODEL, num_classes=1),
                        "data": {"root": str(synthetic_kitti), "train_split": "all", "val_split": "all",
                                 "resolution": [128, 64], "classes": ["Car"], "batch_size": 2, "num_workers": 0},
                        "trainer": {"max_epochs": 3, "log_every_n_steps": 1, "check_val_every_n_epoch": 2},
                        "eval": {"iou_thresholds": [0.5]}})
    result = fit(cfg, tmp_path / "run", progress=False)
    module, last = result.module, result.last_checkpoint
    assert last is not None and last.name == "last.ckpt"
    state = torch.load(str(last), map_location="cpu", weights_only=False)
    assert state["epoch"] == 2  # epochs 0, 1 (validated), 2: the last one, not the validated one
    best = sorted((tmp_path / "run" / "checkpoints").glob("best-*.ckpt"))
    assert [p.name for p in best] == ["best-epoch=1.ckpt"]
    for name, w in module.state_dict().items():  # the returned module is the last epoch's too
        assert torch.equal(w, state["state_dict"][name]), name
