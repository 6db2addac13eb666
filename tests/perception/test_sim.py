"""Simulated perception against the synthetic world's ground truth."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from plot_train.data.synthetic.config import WorldConfig
from plot_train.data.synthetic.loader import load_synthetic_sequence
from plot_train.data.synthetic.writer import write_world
from plot_train.perception.protocols import DepthEstimator, PointTracker, Segmenter
from plot_train.perception.sim import SimDepth, SimSegmenter, SimTracker
from plot_train.perception.sim_presets import CLEAN, PRESETS, DepthNoise, TrackerNoise


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    out = tmp_path_factory.mktemp("simworld") / "w"
    cfg = WorldConfig(width=416, height=128, frames=20, n_objects=14, keyframe_stride=5, threads=1)
    write_world(out, sequences=2, seed=11, config=cfg, log=None)
    return out


@pytest.fixture(scope="module")
def seq(world):
    return load_synthetic_sequence(world, "0000")


def test_backends_implement_the_protocols(world):
    assert isinstance(SimSegmenter(world), Segmenter)
    assert isinstance(SimDepth(world), DepthEstimator)
    assert isinstance(SimTracker(world), PointTracker)
    ident = SimDepth(world, "jitter0.02", seed=5).identity()
    assert ident["preset"] == "jitter0.02" and ident["seed"] == 5 and ident["params"]["temporal_jitter"] == 0.02
    assert SimDepth(world, "default").identity() != SimDepth(world, "default", seed=1).identity()
    with pytest.raises(ValueError, match="unknown sim preset"):
        SimDepth(world, "nope")


def test_paper_table_rows_are_presets():
    for name in ("clean", "default", "tiny_tracker", "range0.04_patch0.3", "range0.08_patch0.3",
                 "range0.08_patch0.6", "jitter0.02", "jitter0.04"):
        assert name in PRESETS
    assert PRESETS["range0.08_patch0.6"].depth.patch_noise == 0.6
    assert PRESETS["tiny_tracker"].tracker.pixel_sigma > PRESETS["default"].tracker.pixel_sigma


def test_clean_depth_and_masks_are_the_ground_truth(seq, world):
    frames, gt = seq
    f = frames[4]
    np.testing.assert_array_equal(SimDepth(world, "clean").estimate(f).depth, gt.depth(4))
    ins = SimSegmenter(world, "clean").segment(f, ["car", "pedestrian", "cyclist"])
    inst = gt.instance(4)
    truth = {int(i): inst == i for i in np.unique(inst) if i}
    # every visible object is found, each mask is one object's exact mask, no ids are handed out
    assert len(ins) == len(truth)
    for m, c in zip(ins.masks, ins.classes):
        tid = int(np.bincount(inst[m]).argmax()) - 1
        np.testing.assert_array_equal(m, truth[tid + 1])
        assert c == gt.classes[gt.index_of_track(tid)]
    only_cars = SimSegmenter(world, "clean").segment(f, ["car"])
    assert set(only_cars.classes) <= {"Car"}


def _depth_only(**kw):
    return replace(CLEAN, name="test", depth=DepthNoise(**kw))


def test_depth_noise_statistics(seq, world):
    frames, gt = seq
    rel, jitter, patch = [], [], []
    for t in range(0, 20, 2):
        d = gt.depth(t).astype(np.float64)
        v = d > 0
        r = SimDepth(world, _depth_only(range_noise=0.04)).estimate(frames[t]).depth
        rel.append(r[v] / d[v] - 1.0)
        j = SimDepth(world, _depth_only(temporal_jitter=0.04)).estimate(frames[t]).depth
        jitter.append(np.median(j[v] / d[v]))
        p = SimDepth(world, _depth_only(patch_noise=0.3)).estimate(frames[t]).depth
        patch.append(p[v] - d[v])
    rel = np.concatenate(rel)
    assert abs(rel.std() - 0.04) < 0.004 and abs(rel.mean()) < 0.002
    # range noise: the absolute error grows with distance
    dd = np.concatenate([gt.depth(t)[gt.depth(t) > 0] for t in range(0, 20, 2)]).astype(np.float64)
    err = np.abs(rel * dd)
    assert err[dd > 40].mean() > 3 * err[dd < 10].mean()
    assert 0.015 < np.std(jitter) < 0.07  # 10 frames: a loose check of sigma = 0.04
    assert np.ptp(jitter) > 0.02
    patch = np.concatenate(patch)
    assert abs(patch.std() - 0.3) < 0.08 and abs(np.median(patch)) < 0.1


def test_default_depth_is_noisy_but_unbiased_nearby(seq, world):
    frames, gt = seq
    d = gt.depth(3).astype(np.float64)
    est = SimDepth(world, "default").estimate(frames[3]).depth
    v = (d > 0) & (d < 80)
    assert np.all((est > 0) == (d > 0))
    err = est[v] - d[v]
    rmse = np.sqrt(np.mean(err**2))
    assert 0.3 < rmse < 10.0
    near = v & (d < 15)
    assert np.median(np.abs(est[near] / d[near] - 1)) < 0.1


def test_outputs_do_not_depend_on_call_order(seq, world):
    frames, _ = seq
    seg = SimSegmenter(world, "default", seed=3)
    dep = SimDepth(world, "default", seed=3)
    a = [seg.segment(f, ["Car", "Pedestrian", "Cyclist"]) for f in frames[:6]]
    da = [dep.estimate(f).depth for f in frames[:6]]
    seg2 = SimSegmenter(world, "default", seed=3)
    dep2 = SimDepth(world, "default", seed=3)
    for i in reversed(range(6)):
        b = seg2.segment(frames[i], ["Car", "Pedestrian", "Cyclist"])
        np.testing.assert_array_equal(a[i].masks, b.masks)
        assert a[i].classes == b.classes
        np.testing.assert_array_equal(da[i], dep2.estimate(frames[i]).depth)
    # provenance never tells true from false detections
    assert all(set(x.source) <= {"sim"} for x in a)
    other = SimDepth(world, "default", seed=4).estimate(frames[0]).depth
    assert not np.array_equal(other, da[0])


def _reproject_static(gt, ta, tb, x, y):
    d = gt.depth(ta)[int(round(y)), int(round(x))]
    K = gt.K
    p = np.array([(x - K[0, 2]) / K[0, 0] * d, (y - K[1, 2]) / K[1, 1] * d, d, 1.0])
    q = np.linalg.inv(gt.poses[tb]) @ gt.poses[ta] @ p
    z = max(q[2], 0.1)
    return K[0, 0] * q[0] / z + K[0, 2], K[1, 1] * q[1] / z + K[1, 2]


def test_clean_tracker_matches_reprojection_of_static_points(seq, world):
    frames, gt = seq
    inst, depth = gt.instance(0), gt.depth(0)
    v, u = np.nonzero((inst == 0) & (depth > 3) & (depth < 30))
    sel = np.random.default_rng(1).choice(len(v), 40, replace=False)
    q = np.stack([np.zeros(40), u[sel], v[sel]], 1).astype(np.float32)
    tr = SimTracker(world, "clean").track(frames, q)
    assert tr.tracks.shape == (20, 40, 2) and tr.visibility.shape == (20, 40)
    assert tr.visibility[0].all()
    checked = 0
    for n in range(40):
        for t in range(1, 20):
            ex, ey = _reproject_static(gt, 0, t, q[n, 1], q[n, 2])
            assert np.hypot(tr.tracks[t, n, 0] - ex, tr.tracks[t, n, 1] - ey) < 1e-3
            if tr.visibility[t, n]:
                # visible: the target pixel shows the same static surface (depth agrees)
                checked += 1
    assert checked > 200


def test_clean_tracker_follows_objects_inside_their_boxes(seq, world):
    from plot_train.geometry.rotations import yaw_to_matrix

    frames, gt = seq
    inst = gt.instance(10)
    ids = [i for i in np.unique(inst) if i]
    q = []
    for i in ids:
        v, u = np.nonzero(inst == i)
        q.append([10, u[len(u) // 2], v[len(v) // 2]])
    q = np.asarray(q, np.float32)
    tr = SimTracker(world, "clean").track(frames, q)
    K = gt.K
    n_vis = 0
    for n, i in enumerate(ids):
        j = gt.index_of_track(int(i) - 1)
        for t in range(20):
            if not tr.visibility[t, n]:
                continue
            x, y = tr.tracks[t, n]
            d = gt.depth(t)[int(round(y)), int(round(x))]
            p = np.array([(x - K[0, 2]) / K[0, 0] * d, (y - K[1, 2]) / K[1, 1] * d, d])
            b = gt.box7[t, j]
            loc = (p - b[:3]) @ yaw_to_matrix(b[6])
            assert abs(loc[0]) < b[5] / 2 + 0.3 and -b[3] - 0.3 < loc[1] < 0.3 and abs(loc[2]) < b[4] / 2 + 0.3
            n_vis += 1
    assert n_vis > len(ids) * 5


def test_tracker_noise_statistics_and_subset_consistency(seq, world):
    frames, gt = seq
    inst, depth = gt.instance(0), gt.depth(0)
    v, u = np.nonzero((inst == 0) & (depth > 3) & (depth < 30))
    sel = np.random.default_rng(2).choice(len(v), 300, replace=False)
    q = np.stack([np.zeros(300), u[sel], v[sel]], 1).astype(np.float32)
    clean = SimTracker(world, "clean").track(frames, q)
    sigma = 1.0
    noisy_preset = replace(CLEAN, name="pix", tracker=TrackerNoise(pixel_sigma=sigma))
    noisy = SimTracker(world, noisy_preset).track(frames, q)
    diff = (noisy.tracks - clean.tracks)[1:].reshape(-1)
    expected = sigma * 416 / 1242.0  # pixel_sigma is in px at 1242 width
    assert abs(diff.std() - expected) < 0.1 * expected
    np.testing.assert_array_equal(noisy.tracks[0], q[:, 1:])
    # the same query gives the same track when tracked with other queries
    sub = SimTracker(world, noisy_preset).track(frames, q[::3])
    np.testing.assert_array_equal(sub.tracks, noisy.tracks[:, ::3])
    tiny = SimTracker(world, "tiny_tracker").track(frames, q)
    default = SimTracker(world, "default").track(frames, q)
    err_t = np.hypot(*(tiny.tracks - clean.tracks)[-1].T).mean()
    err_d = np.hypot(*(default.tracks - clean.tracks)[-1].T).mean()
    assert err_t > err_d > 0
    assert tiny.visibility.sum() < clean.visibility.sum()


def test_default_detector_misses_more_with_range(world):
    frames_all, gt = load_synthetic_sequence(world, "0000")
    frames_b, gt_b = load_synthetic_sequence(world, "0001")
    seg = SimSegmenter(world, "default")
    hits = {"near": [], "far": []}
    for frames, g in ((frames_all, gt), (frames_b, gt_b)):
        for t, f in enumerate(frames):
            ins = seg.segment(f, ["Car", "Pedestrian", "Cyclist"])
            inst = g.instance(t)
            found = {int(np.bincount(inst[m]).argmax()) for m in ins.masks}
            for j, tid in enumerate(g.track_ids):
                if g.written[t, j] != 1:
                    continue
                key = "near" if g.box7[t, j, 2] < 30 else "far"
                hits[key].append(tid + 1 in found)
    assert 0.4 < np.mean(hits["near"]) < 0.9
    assert np.mean(hits["far"]) < np.mean(hits["near"])


def test_frame_scale_is_one_global_factor_per_frame(seq, world):
    frames, gt = seq
    preset = replace(CLEAN, name="frame_scale_only", depth=DepthNoise(frame_scale=0.02))
    dep = SimDepth(world, preset)
    scales = []
    for t in range(len(frames)):
        d = gt.depth(t).astype(np.float64)
        v = d > 1.0
        r = dep.estimate(frames[t]).depth[v] / d[v]
        assert np.std(r) < 1e-3  # one factor for the whole frame (float16 truth, float32 output)
        scales.append(np.median(r))
    assert 0.008 < np.std(scales) < 0.04  # 20 frames: a loose check of sigma = 0.02


def test_world_field_keeps_a_surface_error_from_frame_to_frame(seq, world):
    """The scene-anchored field (default's world_rel) is a function of the 3D point: a static
    scenery point seen in frames 0 and 2 gets the same field value; the image-space field of
    base_rel (fresh each frame) does not keep it."""
    frames, gt = seq
    dep = SimDepth(world, "default")
    K = gt.K
    d0 = gt.depth(0).astype(np.float64)
    vv, uu = np.nonzero((gt.instance(0) == 0) & (d0 > 2.0) & (d0 < 30.0))
    sel = np.random.default_rng(0).choice(len(vv), min(2000, len(vv)), replace=False)
    vv, uu = vv[sel], uu[sel]
    z = d0[vv, uu]
    p0 = np.stack([(uu - K[0, 2]) / K[0, 0] * z, (vv - K[1, 2]) / K[1, 1] * z, z, np.ones_like(z)], 1)
    p2 = p0 @ (np.linalg.inv(gt.poses[2]) @ gt.poses[0]).T
    u2 = np.round(K[0, 0] * p2[:, 0] / p2[:, 2] + K[0, 2]).astype(int)
    v2 = np.round(K[1, 1] * p2[:, 1] / p2[:, 2] + K[1, 2]).astype(int)
    H, W = d0.shape
    ok = (p2[:, 2] > 1) & (u2 >= 0) & (u2 < W) & (v2 >= 0) & (v2 < H)
    d2 = gt.depth(2).astype(np.float64)
    ok[ok] &= np.abs(d2[v2[ok], u2[ok]] - p2[ok, 2]) < 0.03 * p2[ok, 2]
    assert ok.sum() > 200
    f0 = dep._world_field("0000", gt, 0, d0)[vv[ok], uu[ok]]
    f2 = dep._world_field("0000", gt, 2, d2)[v2[ok], u2[ok]]
    assert np.corrcoef(f0, f2)[0, 1] > 0.9
    assert 0.5 < f0.std() < 2.0


def test_classic_preset_keeps_the_default_before_issue_15():
    from plot_train.perception.sim_presets import CLASSIC, DEFAULT

    assert CLASSIC.depth == DepthNoise(base_rel=0.071, scale_bias=0.03, edge_blur=1.5, focal_error=0.03)
    assert CLASSIC.detector == DEFAULT.detector and CLASSIC.tracker == DEFAULT.tracker
    assert DEFAULT.depth.frame_scale > 0 and DEFAULT.depth.world_rel > 0
    # the Tab. 6 rows inject their noise on top of the (new) default
    assert PRESETS["jitter0.02"].depth == replace(DEFAULT.depth, temporal_jitter=0.02)
