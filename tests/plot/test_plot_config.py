"""PlotConfig: the appendix defaults, the sections, the flat serialised form, YAML loading and validation."""

import dataclasses
import json

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from plot_train.plot.config import (
    FLAT_KEYS,
    FLAT_ORDER,
    OUTLIER_FILTERS,
    PRESETS,
    SECTIONS,
    STATIC_YAW_METHODS,
    BoxConfig,
    CameraConfig,
    FusionConfig,
    PlotConfig,
    preset,
)

# The flat dict of the revision before the sections (0f34a35), written out by hand: the label cache
# key and every sidecar hash this form, so keys, order and values must stay exactly these.
FLAT_DEFAULTS_BEFORE_SECTIONS = {
    "window": 20, "prompts": ["Car", "Pedestrian"], "seed": 0, "object_points": 48, "object_mask_erode": 1,
    "background_points": 600, "background_query_every": 5, "background_margin": 8,
    "background_exclude_boxes": True, "hungarian_iou": 0.4, "min_tracked_points": 3,
    "visibility_threshold": 0.6, "background_max_depth": 50.0, "with_scale": False,
    "camera_ransac_threshold": 0.3, "camera_ransac_iterations": 200, "camera_min_common": 30,
    # issue 14's camera-motion switches (added since; defaults chosen on the real clip, docs/bench/real_labels.md)
    "camera_track_visibility": "pair", "camera_depth_noise": "relative", "camera_ransac_threshold_absolute": 0.1,
    "camera_static_ground": False, "camera_ground_band": 0.25, "camera_exclude_object_tracks": False,
    "camera_sparse_depth": "triangles", "camera_triangle_max_edge": 12.0, "camera_triangle_depth_ratio": 1.25,
    "camera_link_rule": "consistent",
    "object_ransac_threshold": 0.25, "object_ransac_iterations": 60, "object_yaw_only": True,
    "ego_relative_gate": 0.05, "object_min_common": 6, "moving_displacement": 2.0, "yaw_smoothing_frames": 3,
    "static_yaw": "auto", "resolve_static_flip": True, "static_shape_cue": False, "shape_cue_margin": 1.0,
    # issue 14's static-heading fields (added after the sections; cache keys of earlier runs differ)
    "lshape_trim": 5.0, "face_axis": True, "face_max_width": {"Car": 2.0, "Cyclist": 1.0}, "face_max_depth_ratio": 0.5,
    "axis_tie_cue": True, "creep_cue": True, "creep_min_displacement": 0.5, "creep_min_consistency": 0.9,
    "tau": 0.5, "max_missed": 4, "min_track_length": 5, "gom_class_vote": True, "gom_merge_duplicates": True,
    "gom_relink": True, "gom_discard_incoherent": True, "merge_iou": 0.5, "merge_min_fraction": 0.5,
    "relink_distance": 2.0, "incoherent_max_size": 12.0, "incoherent_depth_jump": 0.35, "fusion": True,
    "static_ego_registration": True, "fusion_ref_candidates": 3, "fusion_points_per_frame": 400,
    "fusion_mask_erode": 1, "depth_gate": 4.0, "outlier_filter": "statistical", "statistical_neighbors": 20,
    "statistical_std_ratio": 2.0, "radius_radius": 0.5, "radius_min_points": 5, "dbscan_eps": 0.6,
    "dbscan_min_points": 5, "recovered_score_factor": 0.8, "extent_low": 5.0, "extent_high": 95.0,
    "height_low": 1.0, "height_high": 99.0, "min_box_points": 10, "size_prior_fallback": True,
    "complete_flat_axes": True, "flat_axis_fraction": 0.6,
    "size_priors": {"Car": [1.52, 1.63, 3.88], "Pedestrian": [1.76, 0.66, 0.84], "Cyclist": [1.74, 0.6, 1.76]},
    # added since, at the end (issue 14: boxes where the fused object projects, plot/projection.py)
    "project_fused": True, "projected_min_visible": 0.5, "projected_min_height": 25.0,
    "projected_min_unoccluded": 0.3, "projected_max_drift": 0.5,
    # placement from partial clouds (issue 14), appended after the sections
    "anchor_visible_faces": True, "completion": "one_sided", "ground_bottom": True, "ground_max_gap": 0.5,
    "ground_radius": 5.0, "ground_min_support": 20, "ground_inlier": 0.1, "ground_max_tilt": 10.0,
    # issue 15, appended: the naive-association arm of the GOM ablation, Sim(3) per registration
    "gom_association": "memory", "camera_with_scale": False, "object_with_scale": False,
    "object_scale": "camera", "gom_merge_short": True,
}


def test_defaults_are_the_papers_appendix():
    c = PlotConfig()
    # PLOT.tex appendix "Hyperparameters for Pseudo-labeling"
    assert c.window == 20
    assert c.camera.visibility_threshold == 0.6
    assert c.camera.background_max_depth == 50.0
    assert c.memory.hungarian_iou == 0.4
    assert c.memory.max_missed == 4
    assert c.memory.min_track_length == 5
    assert c.motion.moving_displacement == 2.0
    assert c.with_scale is False  # SE(3) by default
    assert c.prompts == ("Car", "Pedestrian")


def test_flat_dict_is_exactly_the_one_before_the_sections():
    flat = PlotConfig().to_dict()
    assert json.dumps(flat) == json.dumps(FLAT_DEFAULTS_BEFORE_SECTIONS)  # same keys, order and values
    assert list(flat) == list(FLAT_ORDER)


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_every_preset_round_trips_flat_and_sectioned(name):
    cfg = preset(name)
    flat = cfg.to_dict()
    assert flat == {**FLAT_DEFAULTS_BEFORE_SECTIONS, **PRESETS[name]}
    assert PlotConfig.from_dict(flat) == cfg
    assert PlotConfig.from_dict(cfg.to_section_dict()).to_dict() == flat
    assert json.dumps(PlotConfig.from_dict(json.loads(json.dumps(flat))).to_dict()) == json.dumps(flat)


def test_flat_keys_route_to_their_sections():
    c = PlotConfig().replace(fusion=False, camera_ransac_threshold=0.5, gom_relink=False, outlier_filter="dbscan",
                             object_points=7, with_scale=True)
    assert c.fusion.enabled is False and c.camera.ransac_threshold == 0.5 and c.memory.relink is False
    assert c.outliers.method == "dbscan" and c.grounding.object_points == 7 and c.with_scale is True
    # everything else untouched
    changed = {"fusion", "camera_ransac_threshold", "gom_relink", "outlier_filter", "object_points", "with_scale"}
    base, new = PlotConfig().to_dict(), c.to_dict()
    assert {k for k in base if base[k] != new[k]} == changed


def test_replace_takes_a_whole_section():
    cam = CameraConfig(visibility_threshold=0.0)
    c = PlotConfig().replace(camera=cam)
    assert c.camera is cam and c.to_dict()["visibility_threshold"] == 0.0
    with pytest.raises(ValueError, match="camera"):
        PlotConfig().replace(camera=cam, camera_min_common=3)


def test_yaml_flat_plot_section_and_sections(tmp_path):
    p = tmp_path / "c.yaml"
    p.write_text("plot:\n  window: 10\n  outlier_filter: dbscan\n  prompts: [Car]\n")
    c = PlotConfig.from_yaml(p)
    assert (c.window, c.outliers.method, c.prompts) == (10, "dbscan", ("Car",))
    assert PlotConfig.from_dict(c.to_dict()) == c
    q = tmp_path / "s.yaml"
    q.write_text("window: 10\nprompts: [Car]\noutliers:\n  method: dbscan\nfusion:\n  enabled: false\n"
                 "camera: {ransac_threshold: 0.4}\ntau: 0.3\n")
    s = PlotConfig.from_yaml(q)
    assert s == c.replace(fusion=False, camera_ransac_threshold=0.4, tau=0.3)


def test_updated_layers_a_sectioned_dict_over_a_preset():
    c = preset("no_gom").updated({"memory": {"tau": 0.2}, "window": 5}, source="x.yaml")
    assert c.memory.tau == 0.2 and c.window == 5 and c.memory.relink is False


def test_unknown_key_is_named(tmp_path):
    p = tmp_path / "bad.yaml"
    p.write_text("window: 20\nhungarian_iuo: 0.5\n")
    with pytest.raises(ValueError, match="hungarian_iuo") as e:
        PlotConfig.from_yaml(p)
    assert str(p) in str(e.value)


@pytest.mark.parametrize("data,names", [
    ({"camera": {"tau": 0.3}}, ["camera.tau", "memory.tau"]),  # misplaced: says where it belongs
    ({"camera": {"camera_min_common": 3}}, ["camera.camera_min_common", "camera.min_common"]),  # flat name
    ({"memory": {"window": 3}}, ["memory.window", "top level"]),
    ({"fusion": {"nope": 1}}, ["fusion.nope"]),
    ({"tau": 0.3, "memory": {"tau": 0.2}}, ["memory.tau", "twice"]),
    ({"camera": 3}, ["camera", "mapping"]),
])
def test_misplaced_keys_raise_naming_the_key_and_the_source(data, names):
    with pytest.raises(ValueError) as e:
        PlotConfig.from_dict(data, source="exp.yaml")
    msg = str(e.value)
    assert msg.startswith("exp.yaml: ")
    for n in names:
        assert n in msg, msg


@pytest.mark.parametrize("field,value", [("hungarian_iou", 1.5), ("outlier_filter", "median"),
                                         ("window", 0), ("static_yaw", "guess"), ("extent_low", 99.0),
                                         ("camera_ransac_iterations", 0), ("fusion_ref_candidates", 0)])
def test_bad_values_name_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        PlotConfig.from_dict({field: value}, source="exp.yaml")


def test_bad_size_prior_names_the_class():
    with pytest.raises(ValueError, match="size_priors.Van"):
        PlotConfig.from_dict({"size_priors": {"Van": [1.0, 2.0]}})


def test_sections_are_frozen_and_validated_on_their_own():
    c = PlotConfig()
    with pytest.raises(dataclasses.FrozenInstanceError):
        c.camera.visibility_threshold = 0.1
    with pytest.raises(dataclasses.FrozenInstanceError):
        c.window = 3
    for section in SECTIONS:
        with pytest.raises(dataclasses.FrozenInstanceError):
            setattr(c, section, None)
    with pytest.raises(ValueError, match="camera.visibility_threshold"):
        CameraConfig(visibility_threshold=2.0)
    with pytest.raises(ValueError, match="section 'fusion' must be a FusionConfig"):
        PlotConfig(fusion=False)
    # a section stage reads is the same object the config holds: no copy to drift from
    assert isinstance(c.fusion, FusionConfig) and isinstance(c.boxes, BoxConfig)


def test_one_source_of_defaults():
    """Every flat key names one section field (or a top-level one), and its default is that field's."""
    assert set(FLAT_KEYS) == set(FLAT_ORDER) and len(FLAT_ORDER) == len(set(FLAT_ORDER))
    flat = PlotConfig().to_dict()
    for key, (sec, attr) in FLAT_KEYS.items():
        cls = PlotConfig if sec is None else SECTIONS[sec]
        f = next(f for f in dataclasses.fields(cls) if f.name == attr)
        default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
        assert json.dumps(flat[key]) == json.dumps(default if not isinstance(default, tuple) else list(default))


def test_presets():
    assert preset("default") == PlotConfig()
    assert preset("no_gom").memory.relink is False
    with pytest.raises(ValueError, match="nope"):
        preset("nope")


# ------------------------------------------------------------------------- property: from_dict(to_dict()) == id
_unit = st.floats(0.0, 1.0, allow_nan=False)
_pos = st.floats(1e-3, 1e3, allow_nan=False)
_count = st.integers(1, 10_000)
_size = st.tuples(_pos, _pos, _pos)


@st.composite
def _valid_flat(draw):
    lo, hi = sorted(draw(st.lists(st.floats(0.0, 100.0, allow_nan=False), min_size=2, max_size=2, unique=True)))
    hlo, hhi = sorted(draw(st.lists(st.floats(0.0, 100.0, allow_nan=False), min_size=2, max_size=2, unique=True)))
    return {
        "window": draw(_count), "seed": draw(st.integers(0, 2**31)), "with_scale": draw(st.booleans()),
        "prompts": draw(st.lists(st.sampled_from(["Car", "Pedestrian", "Cyclist", "Van"]), min_size=1, max_size=3)),
        "object_points": draw(_count), "background_query_every": draw(_count),
        "background_points": draw(st.integers(0, 5000)), "background_exclude_boxes": draw(st.booleans()),
        "hungarian_iou": draw(_unit), "tau": draw(_unit), "merge_iou": draw(_unit), "merge_min_fraction": draw(_unit),
        "visibility_threshold": draw(_unit), "background_max_depth": draw(_pos),
        "camera_ransac_threshold": draw(_pos), "camera_ransac_iterations": draw(_count),
        "camera_min_common": draw(_count), "max_missed": draw(_count), "min_track_length": draw(_count),
        "gom_relink": draw(st.booleans()), "gom_class_vote": draw(st.booleans()), "relink_distance": draw(_pos),
        "fusion": draw(st.booleans()), "fusion_ref_candidates": draw(_count), "depth_gate": draw(_pos),
        "object_ransac_threshold": draw(_pos), "object_ransac_iterations": draw(_count),
        "outlier_filter": draw(st.sampled_from(OUTLIER_FILTERS)), "dbscan_eps": draw(_pos),
        "radius_radius": draw(_pos), "moving_displacement": draw(_pos),
        "static_yaw": draw(st.sampled_from(STATIC_YAW_METHODS)), "shape_cue_margin": draw(st.floats(0, 10)),
        "static_shape_cue": draw(st.booleans()), "extent_low": lo, "extent_high": hi, "height_low": hlo,
        "height_high": hhi, "recovered_score_factor": draw(_unit),
        "size_priors": draw(st.dictionaries(st.sampled_from(["Car", "Pedestrian", "Truck"]), _size, max_size=3)),
    }


@settings(max_examples=200, deadline=None)
@given(_valid_flat(), st.randoms(use_true_random=False))
def test_property_from_dict_of_to_dict_is_identity(data, rnd):
    keys = list(data)
    rnd.shuffle(keys)  # the input's key order never matters; the output's is FLAT_ORDER
    cfg = PlotConfig.from_dict({k: data[k] for k in keys})
    flat = cfg.to_dict()
    assert list(flat) == list(FLAT_ORDER)
    assert PlotConfig.from_dict(flat) == cfg
    assert PlotConfig.from_dict(json.loads(json.dumps(flat))) == cfg
    assert PlotConfig.from_dict(cfg.to_section_dict()) == cfg
    for key in data:
        got = flat[key]
        want = data[key]
        if key == "size_priors":
            want = {k: list(v) for k, v in want.items()}
        elif isinstance(want, tuple):
            want = list(want)
        assert got == want, key
