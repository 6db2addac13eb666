"""LiDAR references for real video: vehicle clusters above the ground, and scan-to-scan ICP odometry.

Two jobs, both on KITTI Velodyne scans (x forward, y left, z up, metres):
    * ``vehicle_clusters``: the ground plane by RANSAC, DBSCAN clusters of the points above it,
      kept when vehicle-sized; ``clusters_to_boxes2d`` projects them into the image as 2D boxes
      (the boxes the real-clip tests feed the ``boxes`` segmenter);
    * ``icp_odometry``: Open3D point-to-plane ICP (``o3d.pipelines.registration.registration_icp``
      with ``TransformationEstimationPointToPlane``, normals estimated on each scan) between
      consecutive scans, chained into poses, optionally with points (e.g. the vehicles) removed:
      the reference trajectory for PLOT's camera motion on the real clip.

Convention: ``poses_velo[t]`` maps Velodyne frame t into Velodyne frame 0 (velo_t -> velo_0);
``velo_poses_to_camera`` conjugates them into camera poses cam_t -> cam_0 with ``velo_to_cam``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class ClusterConfig:
    """Ground removal and vehicle clustering settings (metres).

    ground_dist: RANSAC plane inlier distance; min_height / max_height: a kept point's height above
    the plane; eps, min_points: DBSCAN; a vehicle cluster's oriented extents (PCA in the ground
    plane) lie in [min_length, max_length] x [min_width, max_width], its height in
    [min_top, max_top]. Defaults cover cars to trucks (KITTI Car l 3.9 m, Truck up to ~16 m).
    """

    ground_dist: float = 0.2
    min_height: float = 0.25
    max_height: float = 4.5
    eps: float = 0.7
    min_points: int = 25
    min_length: float = 1.5
    max_length: float = 18.0
    min_width: float = 0.8
    max_width: float = 4.0
    min_top: float = 0.9
    max_top: float = 4.5
    seed: int = 0


def ground_plane(points: np.ndarray, config: ClusterConfig = ClusterConfig()) -> np.ndarray:
    """(4,) plane (a, b, c, d), a x + b y + c z + d = 0 with (a, b, c) unit and c > 0 (upwards).

    RANSAC (Open3D ``segment_plane``) on the points below the sensor (z < 0), seeded.
    """
    import open3d as o3d

    o3d.utility.random.seed(int(config.seed))
    low = points[points[:, 2] < 0.0, :3]
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(low if len(low) > 100 else points[:, :3],
                                                                        np.float64)))
    plane, _ = pcd.segment_plane(distance_threshold=config.ground_dist, ransac_n=3, num_iterations=300)
    plane = np.asarray(plane, np.float64)
    plane /= np.linalg.norm(plane[:3])
    return -plane if plane[2] < 0 else plane


def vehicle_clusters(points: np.ndarray, config: ClusterConfig = ClusterConfig()) -> list[np.ndarray]:
    """Index arrays (into ``points``) of vehicle-sized clusters above the ground (see ClusterConfig)."""
    import open3d as o3d

    pts = np.asarray(points[:, :3], np.float64)
    plane = ground_plane(pts, config)
    height = pts @ plane[:3] + plane[3]
    above = np.flatnonzero((height > config.min_height) & (height < config.max_height))
    if above.size < config.min_points:
        return []
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts[above]))
    labels = np.asarray(pcd.cluster_dbscan(eps=config.eps, min_points=config.min_points, print_progress=False))
    out = []
    # A basis of the ground plane, to measure footprints.
    n = plane[:3]
    e1 = np.cross(n, [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(n, e1)
    for lab in range(labels.max() + 1 if labels.size else 0):
        idx = above[labels == lab]
        if idx.size < config.min_points:
            continue
        flat = np.stack([pts[idx] @ e1, pts[idx] @ e2], axis=1)
        flat = flat - flat.mean(axis=0)
        _, vecs = np.linalg.eigh(np.cov(flat.T))
        proj = flat @ vecs
        ext = np.sort(proj.max(axis=0) - proj.min(axis=0))[::-1]  # (length, width)
        top = height[idx].max()
        if (config.min_length <= ext[0] <= config.max_length and config.min_width <= ext[1] <= config.max_width
                and config.min_top <= top <= config.max_top):
            out.append(idx)
    return out


def clusters_to_boxes2d(points: np.ndarray, clusters: list[np.ndarray], velo_to_cam: np.ndarray, K: np.ndarray,
                        width: int, height: int, min_size_px: float = 8.0) -> tuple[np.ndarray, list[int]]:
    """(M, 4) image boxes (left, top, right, bottom; clipped) of the clusters' projected points,
    and which clusters they came from (clusters behind the camera or too small are left out)."""
    boxes, kept = [], []
    for j, idx in enumerate(clusters):
        p = points[idx, :3] @ velo_to_cam[:3, :3].T + velo_to_cam[:3, 3]
        p = p[p[:, 2] > 0.5]
        if len(p) < 3:
            continue
        uv = p @ np.asarray(K).T
        uv = uv[:, :2] / uv[:, 2:3]
        box = np.array([uv[:, 0].min(), uv[:, 1].min(), uv[:, 0].max(), uv[:, 1].max()])
        box = np.clip(box, [0, 0, 0, 0], [width - 1, height - 1, width - 1, height - 1])
        if box[2] - box[0] >= min_size_px and box[3] - box[1] >= min_size_px:
            boxes.append(box)
            kept.append(j)
    return (np.stack(boxes) if boxes else np.zeros((0, 4))), kept


@dataclass(frozen=True)
class IcpConfig:
    """Point-to-plane ICP settings: voxel size, normal radius, max correspondence distance (m)."""

    voxel: float = 0.2
    normal_radius: float = 0.8
    max_corr: float = 1.0
    iterations: int = 50
    min_range: float = 2.0


def icp_odometry(scans: list[np.ndarray], *, keep: list[np.ndarray] | None = None,
                 config: IcpConfig = IcpConfig()) -> tuple[np.ndarray, list[float]]:
    """Chain point-to-plane ICP between consecutive scans -> (T, 4, 4) poses velo_t -> velo_0.

    ``keep[t]`` (bool per point of scan t) removes points before registration (e.g. the vehicle
    clusters). Scan t+1 is registered onto scan t, initialised with the previous step's motion
    (constant velocity). Returns the poses and each step's ICP fitness (inlier fraction).
    """
    import open3d as o3d

    reg = o3d.pipelines.registration

    def cloud(t: int):
        p = np.asarray(scans[t][:, :3], np.float64)
        m = np.linalg.norm(p[:, :2], axis=1) > config.min_range
        if keep is not None:
            m &= np.asarray(keep[t], bool)
        pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(p[m])).voxel_down_sample(config.voxel)
        pcd.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=config.normal_radius, max_nn=30))
        return pcd

    T = len(scans)
    poses = np.repeat(np.eye(4)[None], T, axis=0)
    fitness: list[float] = []
    prev = cloud(0) if T else None
    step = np.eye(4)
    for t in range(1, T):
        cur = cloud(t)
        res = reg.registration_icp(cur, prev, config.max_corr, step, reg.TransformationEstimationPointToPlane(),
                                   reg.ICPConvergenceCriteria(max_iteration=config.iterations))
        step = np.asarray(res.transformation)  # velo_t -> velo_{t-1}
        poses[t] = poses[t - 1] @ step
        fitness.append(float(res.fitness))
        prev = cur
    return poses, fitness


def velo_poses_to_camera(poses_velo: np.ndarray, velo_to_cam: np.ndarray) -> np.ndarray:
    """velo_t -> velo_0 poses as camera poses cam_t -> cam_0 = velo_to_cam @ P @ cam_to_velo."""
    cam_to_velo = np.linalg.inv(velo_to_cam)
    return np.einsum("ij,tjk,kl->til", velo_to_cam, poses_velo, cam_to_velo)


def lidar_reference_trajectory(sequence, *, remove_vehicles: bool = True, cluster: ClusterConfig = ClusterConfig(),
                               icp: IcpConfig = IcpConfig()) -> dict:
    """ICP reference trajectory of a loader's FrameSequence with scans (e.g. the real KITTI raw clip).

    Returns {"poses": (T, 4, 4) cam_t -> cam_0, "poses_velo": velo_t -> velo_0, "fitness": [...],
    "boxes": [(M_t, 4) 2D boxes of the vehicle clusters per frame], "n_removed": [points per frame]}.
    """
    from plot_train.data.loaders.velodyne import read_velodyne_bin

    if sequence.velo_to_cam is None:
        raise ValueError(f"sequence {sequence.name!r} has no Velodyne calibration")
    scans, keeps, boxes, removed = [], [], [], []
    for rec in sequence.records:
        if rec.lidar_path is None:
            raise FileNotFoundError(f"frame {rec.key} has no Velodyne scan")
        pts = read_velodyne_bin(rec.lidar_path)
        clusters = vehicle_clusters(pts, cluster)
        keep = np.ones(len(pts), bool)
        for idx in clusters:
            keep[idx] = False
        h, w = _image_size(rec)
        b, _ = clusters_to_boxes2d(pts, clusters, sequence.velo_to_cam, rec.K, w, h)
        scans.append(pts)
        keeps.append(keep if remove_vehicles else np.ones(len(pts), bool))
        boxes.append(b)
        removed.append(int((~keep).sum()))
    poses_velo, fitness = icp_odometry(scans, keep=keeps, config=icp)
    return {"poses": velo_poses_to_camera(poses_velo, sequence.velo_to_cam), "poses_velo": poses_velo,
            "fitness": fitness, "boxes": boxes, "n_removed": removed}


def _image_size(rec) -> tuple[int, int]:
    """(height, width) of a record's image."""
    import cv2

    img = cv2.imread(str(rec.image_path), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise FileNotFoundError(f"image not readable: {rec.image_path}")
    return int(img.shape[0]), int(img.shape[1])


def trajectory_errors(poses_est: np.ndarray, poses_ref: np.ndarray) -> dict:
    """Errors of an estimated trajectory against a reference, both (T, 4, 4) cam_t -> cam_0.

    ``ate_m``: RMSE of camera positions after the rigid (SE(3), no scale) Umeyama alignment of the
    estimate onto the reference; ``rte_m`` / ``rre_deg``: mean per-frame relative translation /
    rotation error of consecutive motions (inv(P_t) P_{t+1}), no alignment needed.
    """
    from plot_train.geometry.registration import umeyama

    est, ref = np.asarray(poses_est, np.float64), np.asarray(poses_ref, np.float64)
    if est.shape != ref.shape or est.ndim != 3:
        raise ValueError(f"trajectories must both be (T, 4, 4), got {est.shape} and {ref.shape}")
    reg = umeyama(est[:, :3, 3], ref[:, :3, 3])
    if reg.ok:
        aligned = est[:, :3, 3] @ reg.R.T + reg.t
    else:
        # Umeyama declines (near-)collinear positions, yet a straight drive is the common case: the
        # plain SVD solution (Kabsch) still aligns the line; the roll about it does not matter here.
        a, b = est[:, :3, 3], ref[:, :3, 3]
        ca, cb = a.mean(0), b.mean(0)
        U, _, Vt = np.linalg.svd((b - cb).T @ (a - ca))
        D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt)) or 1.0])
        R = U @ D @ Vt
        aligned = (a - ca) @ R.T + cb
    ate = float(np.sqrt(np.mean(np.sum((aligned - ref[:, :3, 3]) ** 2, axis=1))))
    rte, rre = [], []
    for t in range(len(est) - 1):
        de = np.linalg.inv(est[t]) @ est[t + 1]
        dr = np.linalg.inv(ref[t]) @ ref[t + 1]
        err = np.linalg.inv(dr) @ de
        rte.append(float(np.linalg.norm(err[:3, 3])))
        cos = np.clip((np.trace(err[:3, :3]) - 1.0) / 2.0, -1.0, 1.0)
        rre.append(float(np.degrees(np.arccos(cos))))
    return {"ate_m": ate, "rte_m": float(np.mean(rte)) if rte else 0.0, "rre_deg": float(np.mean(rre)) if rre else 0.0}


def write_lidar_boxes(reference: dict, sequence, out_dir) -> list:
    """Write the per-frame vehicle-cluster boxes of :func:`lidar_reference_trajectory` as KITTI
    ``label_2``-style files (``out_dir/<frame index 10 digits>.txt``, class Car, 3D fields unset),
    the input of ``--segmenter boxes --boxes out_dir``. Returns the written paths."""
    from pathlib import Path

    from plot_train.data.kitti.labels import write_label_file
    from plot_train.data.kitti.objects import KittiObject

    out = Path(out_dir)
    paths = []
    for rec, boxes in zip(sequence.records, reference["boxes"]):
        path = out / f"{rec.key[1]:010d}.txt"
        write_label_file(path, [KittiObject(type="Car", bbox=b, score=1.0) for b in boxes])
        paths.append(path)
    return paths
