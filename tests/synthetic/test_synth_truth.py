"""The synthetic world's ground truth against itself, computed independently of the writer."""

from __future__ import annotations

import numpy as np

from plot_train.data.synthetic.loader import list_sequences, load_truth
from plot_train.geometry.boxes import box2d_from_corners, box_corners
from plot_train.geometry.rotations import yaw_to_matrix


def _backproject(u, v, z, K):
    return np.stack([(u - K[0, 2]) / K[0, 0] * z, (v - K[1, 2]) / K[1, 1] * z, z], -1)


def test_depth_of_instance_pixels_lies_inside_its_box(small_world):
    checked = 0
    for seq in list_sequences(small_world):
        gt = load_truth(small_world, seq)
        for t in range(0, gt.frames, 3):
            depth, inst = gt.depth(t), gt.instance(t)
            for j, tid in enumerate(gt.track_ids):
                v, u = np.nonzero(inst == tid + 1)
                if not len(v):
                    continue
                p = _backproject(u, v, depth[v, u].astype(np.float64), gt.K)
                b = gt.box7[t, j]
                q = (p - b[:3]) @ yaw_to_matrix(b[6])  # object frame: R^T (p - location)
                h, w, length = b[3:6]
                # float16 depth: relative error <= 2^-11; allow 1e-3 * z + 1 cm
                tol = 1e-3 * p[:, 2] + 0.01
                assert np.all(np.abs(q[:, 0]) <= length / 2 + tol), (seq, t, tid)
                assert np.all((q[:, 1] <= tol) & (q[:, 1] >= -h - tol)), (seq, t, tid)
                assert np.all(np.abs(q[:, 2]) <= w / 2 + tol), (seq, t, tid)
                checked += len(v)
    assert checked > 1000


def test_projected_box_contains_the_instance_mask(small_world):
    gt = load_truth(small_world, list_sequences(small_world)[0])
    H, W = gt.depth(0).shape
    n = 0
    for t in range(gt.frames):
        inst = gt.instance(t)
        boxes = box2d_from_corners(box_corners(gt.box7[t, :, :3], gt.box7[t, :, 3:6], gt.box7[t, :, 6]), gt.K, W, H)
        for j, tid in enumerate(gt.track_ids):
            v, u = np.nonzero(inst == tid + 1)
            if not len(v):
                continue
            l, top, r, b = boxes[j]  # noqa: E741
            # a pixel belongs to the object when its centre ray hits it: centre inside the projection
            assert u.min() >= l - 1e-6 and u.max() <= r + 1e-6 and v.min() >= top - 1e-6 and v.max() <= b + 1e-6
            n += 1
    assert n > 20


def test_static_points_reproject_between_frames_within_a_pixel(small_world):
    for seq in list_sequences(small_world):
        gt = load_truth(small_world, seq)
        a, b = 2, 9
        da, db = gt.depth(a).astype(np.float64), gt.depth(b).astype(np.float64)
        ia = gt.instance(a)
        H, W = da.shape
        # background pixels of frame b on smooth surfaces within 40 m
        ib = gt.instance(b)
        v, u = np.nonzero((ib == 0) & (db > 0) & (db < 40))
        rng = np.random.default_rng(0)
        sel = rng.choice(len(v), size=min(400, len(v)), replace=False)
        v, u = v[sel], u[sel]
        Pb = np.c_[_backproject(u, v, db[v, u], gt.K), np.ones(len(u))]
        b_to_a = np.linalg.inv(gt.poses[a]) @ gt.poses[b]
        Pa = Pb @ b_to_a.T
        ua = gt.K[0, 0] * Pa[:, 0] / Pa[:, 2] + gt.K[0, 2]
        va = gt.K[1, 1] * Pa[:, 1] / Pa[:, 2] + gt.K[1, 2]
        inside = (Pa[:, 2] > 0.5) & (ua > 1) & (ua < W - 2) & (va > 1) & (va < H - 2)
        ua, va, za = ua[inside], va[inside], Pa[inside, 2]
        # inverse depth is affine in pixel coordinates on a plane: interpolate it bilinearly
        u0, v0 = np.floor(ua).astype(int), np.floor(va).astype(int)
        fu, fv = ua - u0, va - v0
        corners = [(v0, u0), (v0, u0 + 1), (v0 + 1, u0), (v0 + 1, u0 + 1)]
        inv = [1.0 / np.maximum(da[r, c], 1e-6) for r, c in corners]
        inv_i = inv[0] * (1 - fu) * (1 - fv) + inv[1] * fu * (1 - fv) + inv[2] * (1 - fu) * fv + inv[3] * fu * fv
        zi = 1.0 / inv_i
        background = np.all([(ia[r, c] == 0) & (da[r, c] > 0) for r, c in corners], axis=0)
        ok = background & (np.abs(zi - za) < 0.01 * za)
        assert ok.mean() > 0.7, f"{seq}: only {ok.mean():.2f} of static points are consistent"
        # back to frame b from frame a's depth: within a pixel of where the point came from
        Qa = np.c_[_backproject(ua[ok], va[ok], zi[ok], gt.K), np.ones(ok.sum())]
        Qb = Qa @ np.linalg.inv(b_to_a).T
        ub = gt.K[0, 0] * Qb[:, 0] / Qb[:, 2] + gt.K[0, 2]
        vb = gt.K[1, 1] * Qb[:, 1] / Qb[:, 2] + gt.K[1, 2]
        err = np.hypot(ub - u[inside][ok], vb - v[inside][ok])
        assert np.median(err) < 0.3 and np.percentile(err, 95) < 1.0, (np.median(err), np.percentile(err, 95))
        print(f"{seq}: reprojection error median {np.median(err):.4f} px, p95 {np.percentile(err, 95):.4f} px, n={len(err)}")


def test_occlusion_levels_follow_the_visible_fraction(small_world):
    gt = load_truth(small_world, list_sequences(small_world)[0])
    lab = gt.written == 1
    frac = gt.visible_px[lab] / gt.amodal_px[lab]
    occ = gt.occlusion[lab]
    assert np.all(frac <= 1.0 + 1e-9)
    assert np.all(occ[frac >= 0.8] == 0)
    assert np.all(occ[(frac < 0.8) & (frac >= 0.4)] == 1)
    assert np.all(occ[frac < 0.4] == 2)
    # something in a street scene is occluded
    assert (gt.occlusion[gt.written > 0] > 0).any()


def test_label_policy_dontcare_and_unwritten(small_world):
    gt = load_truth(small_world, list_sequences(small_world)[0])
    H = gt.depth(0).shape[0]
    min_h = 15.0 * H / 375.0
    vis = gt.visible_px > 0
    front = gt.box7[..., 2] >= 0.5
    assert np.all((gt.written > 0) == (vis & front))
    height = gt.bbox[..., 3] - gt.bbox[..., 1]
    far_or_small = (gt.box7[..., 2] > 70.0) | (height < min_h)
    assert np.all((gt.written == 2) == ((gt.written > 0) & far_or_small))
    for t, objs in gt.labels.items():
        for tid, o in objs:
            assert (tid == -1) == (o.type == "DontCare")
            if tid >= 0:
                j = gt.index_of_track(tid)
                np.testing.assert_allclose(o.location, gt.box7[t, j, :3], atol=1e-5)
                np.testing.assert_allclose(o.dims, gt.box7[t, j, 3:6], atol=1e-5)
                assert abs(o.ry - gt.box7[t, j, 6]) < 1e-5
                assert abs(o.alpha - np.arctan2(np.sin(o.ry - np.arctan2(o.location[0], o.location[2])),
                                                np.cos(o.ry - np.arctan2(o.location[0], o.location[2])))) < 1e-5
