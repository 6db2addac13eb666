"""Shape fusion (Eq. 8): coverage of the ground-truth box and the Open3D outlier filters."""

import numpy as np
import pytest

from plot_train.plot.config import OutlierConfig, PlotConfig
from plot_train.plot.fusion import lift_mask, remove_outliers
from plot_train.plot.pipeline import label_window
from tests.plot.plot_fakeworld import rot_y


def box_surface(obj, step=0.15):
    """Sample points on the 5 non-bottom faces of a KITTI box (camera frame)."""
    h, w, length = obj.dims
    xs, ys, zs = np.arange(-length / 2, length / 2 + 1e-9, step), np.arange(-h, 1e-9, step), np.arange(-w / 2, w / 2 + 1e-9, step)
    faces = []
    for x in (-length / 2, length / 2):
        Y, Z = np.meshgrid(ys, zs)
        faces.append(np.column_stack([np.full(Y.size, x), Y.ravel(), Z.ravel()]))
    for z in (-w / 2, w / 2):
        X, Y = np.meshgrid(xs, ys)
        faces.append(np.column_stack([X.ravel(), Y.ravel(), np.full(X.size, z)]))
    X, Z = np.meshgrid(xs, zs)
    faces.append(np.column_stack([X.ravel(), np.full(X.size, -h), Z.ravel()]))
    return np.concatenate(faces) @ rot_y(obj.ry).T + obj.location


def coverage(points, surface, radius=0.2):
    from scipy.spatial import cKDTree

    if len(points) == 0:
        return 0.0
    d, _ = cKDTree(points).query(surface)
    return float((d < radius).mean())


def test_fused_cloud_covers_more_of_its_box_than_any_single_frame(scene):
    lab = label_window(scene.window(), scene.perception(), return_clouds=True)
    rng = np.random.default_rng(0)
    checked = 0
    for tid, (ref, pts) in lab.clouds.items():
        gt, ids = scene.gt_objects(ref)
        k = lab.track_ids[ref].index(tid)
        g = min(range(len(gt)), key=lambda i: np.linalg.norm(gt[i].location - lab.objects[ref][k].location))
        obj_id = ids[g]
        if scene.objects[obj_id].velocity != (0.0, 0.0):
            continue  # parked cars: their GT box in the reference frame is the fusion target
        surface = box_surface(gt[g])
        fused = coverage(pts, surface)
        inv_ref = np.linalg.inv(scene.poses[ref])
        singles = []
        for t in range(scene.T):
            m = scene.instance_map(t) == obj_id
            if m.sum() < 20:
                continue
            p = lift_mask(m, scene.depth(t), scene.K, erode=1, max_points=400, depth_gate=4.0, rng=rng)
            rel = inv_ref @ scene.poses[t]  # camera t -> reference camera (exact)
            singles.append(coverage(p @ rel[:3, :3].T + rel[:3, 3], surface))
        print(f"track {tid}: fused coverage {fused:.2f}, best single frame {max(singles):.2f}")
        assert fused > max(singles)
        checked += 1
    assert checked >= 2


@pytest.mark.parametrize("method", ["statistical", "radius", "dbscan"])
def test_outlier_filters_remove_stray_points(method):
    rng = np.random.default_rng(1)
    inliers = rng.uniform([-2, -1.5, 10], [2, 0, 11.6], (600, 3))
    outliers = rng.uniform([-10, -5, 0], [10, 5, 40], (30, 3))
    kept = remove_outliers(np.concatenate([inliers, outliers]), OutlierConfig(method=method))
    is_in = (np.abs(kept[:, 0]) <= 2) & (kept[:, 2] >= 10) & (kept[:, 2] <= 11.6) & (kept[:, 1] <= 0) & \
        (kept[:, 1] >= -1.5)
    assert is_in.sum() >= 0.9 * 600
    assert (~is_in).sum() <= 5


def test_no_fusion_ablation_runs(scene):
    lab = label_window(scene.window(), scene.perception(), PlotConfig().replace(fusion=False))
    assert sum(len(o) for o in lab.objects) > 0
