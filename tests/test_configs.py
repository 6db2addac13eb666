"""Every shipped config loads through the loader of the command that reads it (unknown keys fail)."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

CONFIGS = Path(__file__).resolve().parents[1] / "configs"


@pytest.mark.parametrize("name", ["demo.yaml", "demo_long.yaml", "monodetr_kitti.yaml", "monodetr_small.yaml"])
def test_training_configs_load(name):
    from plot_train.train.config import load_config

    cfg = load_config(CONFIGS / name)
    assert cfg.data.resolution[0] % 32 == 0 and cfg.model


def test_demo_config_has_both_worlds_and_a_valid_pseudo_section():
    from plot_train.pseudo.source import PseudoSettings

    raw = yaml.safe_load((CONFIGS / "demo.yaml").read_text())
    assert {"full", "quick"} <= set(raw["world"])
    s = PseudoSettings.from_dict(raw["pseudo"])
    assert s.window == 20 and s.perception["tracker"] == "flow"  # the real tracker, as the mission says


@pytest.mark.parametrize("name", ["kitti_plot.yaml", "kitti360_plot.yaml"])
def test_label_configs_load(name):
    from plot_train.perception.arguments import perception_settings
    from plot_train.plot.config import PlotConfig

    raw = yaml.safe_load((CONFIGS / name).read_text())
    cfg = PlotConfig.from_dict(raw["plot"])
    assert cfg.memory.hungarian_iou == 0.4 and cfg.window == 20
    assert perception_settings(raw)["segmenter"]


def test_ablation_config_loads():
    from plot_train.ablation.config import load_config

    assert load_config(CONFIGS / "ablation.yaml") is not None


def test_unknown_training_key_names_the_file_and_key(tmp_path):
    from plot_train.train.config import load_config

    raw = yaml.safe_load((CONFIGS / "monodetr_small.yaml").read_text())
    raw["data"]["batchsize"] = 3
    p = tmp_path / "bad.yaml"
    p.write_text(yaml.safe_dump(raw))
    with pytest.raises(ValueError, match=r"bad\.yaml.*batchsize"):
        load_config(p)


def test_official_config_keeps_the_official_recipe_and_the_small_ones_depart():
    """configs/monodetr_kitti.yaml runs MonoDETR's recipe (only the mean depth supervised, the map
    read with align_corners True over all bins, default depth init, norm scales decayed); the small
    configs switch to the recipe of issue 17 (docs/RESULTS.md 'The demo over seeds')."""
    from plot_train.train.config import load_config

    official = load_config(CONFIGS / "monodetr_kitti.yaml")
    m = official.model
    assert (m.loss.depth_branch_weight, m.depth.align_corners, m.depth.sample_in_range, m.direct_depth_prior,
            m.initial_box, official.optim.decay_norms) == (0.0, True, False, None, None, True)
    for name in ("demo.yaml", "monodetr_small.yaml"):
        small = load_config(CONFIGS / name)
        m = small.model
        assert (m.loss.depth_branch_weight, m.depth.align_corners, m.depth.sample_in_range, m.direct_depth_prior,
                m.initial_box, small.optim.decay_norms) == (1.0, False, True, 20.0, (0.09, 0.2), False), name


def test_demo_recipe_body_groups_and_weight_average():
    """The demo's CPU recipe (issue 17): the lighter RegNetX body, the official 50 queries x 11
    groups, the moving average of the weights, lr 1e-3 after MonoDETR's 5-epoch warmup; the
    official config keeps resnet50, the raw weights (ema_decay null) and no warmup."""
    from plot_train.train.config import load_config

    demo = load_config(CONFIGS / "demo.yaml")
    assert (demo.model.backbone.name, demo.model.num_queries, demo.model.group_num, demo.optim.ema_decay,
            demo.optim.lr, demo.optim.warmup_epochs) == ("regnet_x_400mf", 50, 11, 0.995, 1e-3, 5)
    official = load_config(CONFIGS / "monodetr_kitti.yaml")
    assert (official.model.backbone.name, official.model.num_queries, official.model.group_num,
            official.optim.ema_decay, official.optim.warmup_epochs) == ("resnet50", 50, 11, None, 0)
