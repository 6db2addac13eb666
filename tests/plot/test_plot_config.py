"""PlotConfig: the appendix defaults, YAML loading and validation."""

import pytest

from plot_train.plot.config import PlotConfig, preset


def test_defaults_are_the_papers_appendix():
    c = PlotConfig()
    # PLOT.tex appendix "Hyperparameters for Pseudo-labeling"
    assert c.window == 20
    assert c.visibility_threshold == 0.6
    assert c.background_max_depth == 50.0
    assert c.hungarian_iou == 0.4
    assert c.max_missed == 4
    assert c.min_track_length == 5
    assert c.moving_displacement == 2.0
    assert c.with_scale is False  # SE(3) by default
    assert c.prompts == ("Car", "Pedestrian")


def test_yaml_round_trip_and_plot_section(tmp_path):
    p = tmp_path / "c.yaml"
    p.write_text("plot:\n  window: 10\n  outlier_filter: dbscan\n  prompts: [Car]\n")
    c = PlotConfig.from_yaml(p)
    assert (c.window, c.outlier_filter, c.prompts) == (10, "dbscan", ("Car",))
    assert PlotConfig.from_dict(c.to_dict()) == c


def test_unknown_key_is_named(tmp_path):
    p = tmp_path / "bad.yaml"
    p.write_text("window: 20\nhungarian_iuo: 0.5\n")
    with pytest.raises(ValueError, match="hungarian_iuo") as e:
        PlotConfig.from_yaml(p)
    assert str(p) in str(e.value)


@pytest.mark.parametrize("field,value", [("hungarian_iou", 1.5), ("outlier_filter", "median"),
                                         ("window", 0), ("static_yaw", "guess")])
def test_bad_values_name_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        PlotConfig.from_dict({field: value})


def test_presets():
    assert preset("default") == PlotConfig()
    assert preset("no_gom").gom_relink is False
    with pytest.raises(ValueError, match="nope"):
        preset("nope")
