"""The dense scene (issue 15): its traffic, its occlusion rule, and its realism against KITTI's labels."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from plot_train.data.synthetic.config import OCCLUSION_RULES, WorldConfig
from plot_train.data.synthetic.world import generate_world

KITTI_LABELS = Path(__file__).resolve().parents[3] / "shared" / "data" / "kitti_object_labels" / "label_2.tar.gz"


def _road_coords(world, a):
    from plot_train.data.synthetic.replay import _road_coords

    return _road_coords(world.road, a.x, a.z)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_dense_world_has_kitti_like_traffic_and_no_overlaps(seed):
    from plot_train.data.synthetic.world import _footprint_corners, _overlap

    w = generate_world(seed, WorldConfig(frames=60, scene="dense"))
    kinds = {a.kind for a in w.agents}
    assert {"parked", "walking"} <= kinds or {"parked", "standing"} <= kinds
    parked = [a for a in w.agents if a.kind == "parked"]
    assert len(parked) >= 3 and not any(a.moving for a in parked)
    assert all(a.moving for a in w.agents if a.kind in ("moving", "crossing", "walking", "cycling"))
    # every object keeps clear of every other at every frame (exact boxes, no interpenetration)
    fps = [_footprint_corners(a.x, a.z, a.ry, a.dims[2], a.dims[1], 0.0) for a in w.agents]
    for i in range(len(fps)):
        for j in range(i):
            assert not _overlap(fps[i], fps[j])


def test_street_furniture_is_unlabeled_background_that_hides_cars_behind_it():
    """Props (trees, posts, bushes in the parking strips) keep clear of every object, render as
    background (instance 0) and take pixels from the cars behind them, so occlusion levels count them."""
    from dataclasses import replace

    from plot_train.data.synthetic.annotate import annotate_frame
    from plot_train.data.synthetic.render import Renderer
    from plot_train.data.synthetic.world import _footprint_corners, _overlap

    w = generate_world(0, WorldConfig(width=416, height=128, frames=30, scene="dense", threads=1))
    assert w.props is not None and len(w.props) >= 10 and set(np.unique(w.props[:, 2])) <= {0.0, 1.0, 2.0}
    for x, z, _, r, _ in w.props:
        fp = _footprint_corners(np.full(w.frames, x), np.full(w.frames, z), np.zeros(w.frames), 2 * r, 2 * r, 0.0)
        for a in w.agents:
            assert not _overlap(fp, _footprint_corners(a.x, a.z, a.ry, a.dims[2], a.dims[1], 0.0))
    bare = replace(w, props=None)
    with_props, without = Renderer(w, threads=1), Renderer(bare, threads=1)
    lost = 0.0
    for t in (0, 15, 29):
        a, b = with_props.render(t), without.render(t)
        assert a.instance.max() <= len(w.agents)  # nothing new in the instance map: props are id 0
        assert np.all((a.instance == b.instance) | (a.instance == 0))  # they only hide, never add
        ta, tb = annotate_frame(w, with_props, t, a), annotate_frame(bare, without, t, b)
        cars = np.array([ag.cls == "Car" for ag in w.agents])
        assert np.all(ta.visible_px <= tb.visible_px) and np.allclose(ta.amodal_px[cars], tb.amodal_px[cars])
        lost += float((tb.visible_px - ta.visible_px)[cars].sum())
    assert lost > 0


def test_dense_parked_rows_line_both_kerbs_in_both_directions():
    sides, facing = set(), set()
    for seed in range(6):
        w = generate_world(seed, WorldConfig(frames=60, scene="dense"))
        for a in w.agents:
            if a.kind != "parked":
                continue
            s, o = _road_coords(w, a)
            _, _, h = w.road.frame(s[:1])
            sides.add(int(np.sign(o[0])))
            facing.add(bool(np.cos(a.ry[0] - h[0]) > 0))  # along the road's direction or against it
    assert sides == {-1, 1} and facing == {True, False}


def test_dense_scene_has_queues_crossings_and_pedestrians_close_by():
    seen, ped_ahead = set(), []
    for seed in range(6):
        w = generate_world(seed, WorldConfig(frames=60, scene="dense"))
        seen |= {a.kind for a in w.agents}
        cam = w.cam_to_world
        for a in w.agents:
            if a.cls != "Pedestrian":
                continue
            p = np.einsum("tij,tj->ti", np.linalg.inv(cam), np.stack([a.x, np.zeros_like(a.x), a.z,
                                                                     np.ones_like(a.x)], 1))
            in_view = (p[:, 2] > 1.0) & (np.abs(p[:, 0]) < 0.85 * p[:, 2])  # KITTI's horizontal field of view
            ped_ahead.extend(p[in_view, 2])
    assert {"queued", "crossing", "moving", "walking", "standing", "cycling"} <= seen
    # KITTI's pedestrians: median depth 14.7 m; ours are placed where the camera sees them nearby
    # (occlusion and the 70 m DontCare limit bring the labeled ones' median to 15-20 m)
    assert 8.0 < np.median(ped_ahead) < 30.0


def test_classic_scene_is_unchanged_by_the_dense_option():
    a = generate_world(3, WorldConfig(frames=30, n_objects=10))
    b = generate_world(3, WorldConfig(frames=30, n_objects=10, scene="classic"))
    assert len(a.agents) == 10 and a.keep_out is None
    np.testing.assert_array_equal(a.cam_to_world, b.cam_to_world)
    assert WorldConfig().occlusion_thresholds == (0.8, 0.4) and WorldConfig().dontcare_min_visible == 0.0
    assert WorldConfig(scene="dense").occlusion_thresholds == OCCLUSION_RULES["dense"][0]
    with pytest.raises(ValueError, match="scene"):
        WorldConfig(scene="busy")


def test_dense_occlusion_levels_follow_the_visible_fraction_rule(tmp_path):
    from plot_train.data.synthetic.loader import load_truth
    from plot_train.data.synthetic.writer import write_world

    cfg = WorldConfig(width=416, height=128, frames=12, scene="dense", threads=1)
    write_world(tmp_path / "w", sequences=1, seed=4, config=cfg, log=None)
    gt = load_truth(tmp_path / "w", "0000")
    (t0, t1), f_min = OCCLUSION_RULES["dense"]
    lab = gt.written == 1
    f = gt.visible_px / np.maximum(gt.amodal_px, 1e-9)
    assert lab.sum() > 20
    want = np.where(f >= t0, 0, np.where(f >= t1, 1, 2))
    np.testing.assert_array_equal(gt.occlusion[lab], want[lab])
    assert (f[lab] >= f_min).all()
    hidden = (gt.visible_px > 0) & (f < f_min)
    assert (gt.written[hidden] == 2).all()  # almost wholly hidden: DontCare, as no annotator draws it
    assert set(np.unique(gt.occlusion[lab])) >= {0, 2}


def test_realism_figures_of_labels():
    from plot_train.data.kitti.objects import KittiObject
    from plot_train.data.synthetic.realism import realism

    def obj(cls, occ, z, h):
        return KittiObject(cls, 0.0, occ, 0.0, np.array([0.0, 10.0, 5.0, 10.0 + h]), (1.5, 1.6, 3.9), (0.0, 1.6, z), 0.0)

    frames = [[obj("Car", 0, 10.0, 30), obj("Car", 1, 20.0, 20), obj("Pedestrian", 0, 8.0, 40)],
              [obj("Car", 2, 30.0, 10), obj("DontCare", -1, -1000.0, 5)]]
    r = realism(frames, rows=187.5)  # half KITTI's rows: 2D heights double
    assert r["car_occlusion"][:3] == pytest.approx([100 / 3] * 3) and r["car_occlusion"][3] == 0.0
    assert r["objects"] == 2.0 and r["car_depth"] == 20.0 and r["ped_height"] == 80.0


def _default_world_realism(tmp_path):
    from plot_train.cli import main
    from plot_train.data.synthetic.realism import (
        kitti_label_frames,
        realism,
        within_targets,
        world_sequence_frames,
    )

    assert main(["synth", "--out", str(tmp_path / "w"), "--seed", "0"]) == 0
    ours = realism(*world_sequence_frames(tmp_path / "w"))
    kitti = realism(kitti_label_frames(KITTI_LABELS))
    return within_targets(ours, kitti), ours, kitti


@pytest.mark.slow
@pytest.mark.realdata
@pytest.mark.skipif(not KITTI_LABELS.is_file(), reason=f"no KITTI object labels at {KITTI_LABELS}")
def test_default_synth_world_meets_kitti_realism(tmp_path):
    """Issue 15's figures on a 4-sequence world of ``plot-train synth`` defaults (1242 x 375, 60
    frames, seed 0), every frame: car occlusion shares within 10 points of KITTI's, 4-9 objects per
    frame, car depth median 20-30 m, pedestrian 2D height median within 30 % (docs/bench/synthetic.md)."""
    ok, ours, kitti = _default_world_realism(tmp_path)
    assert all(ok.values()), (ok, ours, kitti)


def _small_world_realism(scene: str, seed: int = 0) -> dict:
    """Realism figures of a small world: the 4 sequences of ``plot-train synth`` defaults (60
    frames each) at 416 x 128, every 6th frame (40 frames), without writing it."""
    from plot_train.data.synthetic.realism import realism, rendered_frames
    from plot_train.data.synthetic.writer import sequence_seed

    cfg = WorldConfig(width=416, height=128, frames=60, scene=scene, n_objects=14, threads=1)
    frames = []
    for i in range(4):
        frames += rendered_frames(generate_world(sequence_seed(seed, i), cfg), stride=6)
    return realism(frames, cfg.height)


@pytest.mark.realdata
@pytest.mark.skipif(not KITTI_LABELS.is_file(), reason=f"no KITTI object labels at {KITTI_LABELS}")
def test_small_default_world_is_kitti_like_and_a_classic_one_is_not():
    """The fast check of issue 15's figures: a small dense world lands near KITTI's (tolerance a
    little wider than the issue's for its 40 frames: occlusion 12 points, car depth 18-30 m), while
    the classic world of the same size fails the occlusion shares (75 / 19 / 6 %, 95 / 5 / 0 % on
    its bench), so the check can fail."""
    from plot_train.data.synthetic.realism import kitti_label_frames, realism

    kitti = realism(kitti_label_frames(KITTI_LABELS))
    ours = _small_world_realism("dense")

    def occlusion_ok(r):
        return all(abs(r["car_occlusion"][k] - kitti["car_occlusion"][k]) <= 12.0 for k in range(3))

    assert ours["frames"] == 40 and ours["cars"] > 150 and ours["pedestrians"] > 20
    assert occlusion_ok(ours), (ours, kitti)
    assert 4.0 <= ours["objects"] <= 9.0 and 18.0 <= ours["car_depth"] <= 30.0, ours
    assert abs(ours["ped_height"] / kitti["ped_height"] - 1.0) <= 0.30, (ours, kitti)
    classic = _small_world_realism("classic")
    assert not occlusion_ok(classic), classic
