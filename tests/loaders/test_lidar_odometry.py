"""LiDAR references: vehicle clusters above the ground and point-to-plane ICP odometry."""

import numpy as np
import pytest

from plot_train.data.loaders.lidar_odometry import (
    ClusterConfig,
    icp_odometry,
    vehicle_clusters,
    velo_poses_to_camera,
)

from ._fixtures import shared_data


def box_surface(rng, centre, size, n):
    """n points on the surface of an axis-aligned box (Velodyne frame)."""
    p = rng.uniform(-0.5, 0.5, (n, 3))
    axis = rng.integers(0, 3, n)
    p[np.arange(n), axis] = np.sign(p[np.arange(n), axis]) * 0.5
    return centre + p * size


def street(rng):
    """Ground at z = -1.73 (sensor height), two facades, a parked car, a pole."""
    ground = np.c_[rng.uniform(2, 40, 6000), rng.uniform(-10, 10, 6000), np.full(6000, -1.73)]
    left = np.c_[rng.uniform(2, 40, 3000), np.full(3000, 9.0), rng.uniform(-1.73, 4, 3000)]
    right = np.c_[rng.uniform(2, 40, 3000), np.full(3000, -8.0), rng.uniform(-1.73, 4, 3000)]
    car = box_surface(rng, np.array([12.0, 3.0, -1.73 + 0.75]), np.array([4.0, 1.7, 1.5]), 1500)
    pole = np.c_[rng.normal(20, 0.05, 200), rng.normal(-5, 0.05, 200), rng.uniform(-1.7, 3, 200)]
    return np.r_[ground, left, right, car, pole], slice(12000, 13500)


def test_vehicle_clusters_keep_the_car_only():
    pts, car = street(np.random.default_rng(0))
    clusters = vehicle_clusters(pts, ClusterConfig())
    assert len(clusters) == 1
    found = set(clusters[0].tolist())
    # Truth: the car's points higher than ClusterConfig.min_height (0.25 m) above the ground.
    truth = {i for i in range(car.start, car.stop) if pts[i, 2] > -1.73 + 0.25}
    assert len(found & truth) / len(truth) > 0.95 and len(found - truth) < 0.02 * len(truth)


def test_icp_recovers_a_known_motion():
    rng = np.random.default_rng(1)
    scene, _ = street(rng)
    # velo_1 -> velo_0: 0.8 m forward, 3 degrees yaw; scan 1 sees the scene in its own frame.
    a = np.radians(3.0)
    T = np.eye(4)
    T[:3, :3] = [[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]]
    T[:3, 3] = (0.8, 0.1, 0.0)
    scan1 = (scene - T[:3, 3]) @ T[:3, :3]  # inverse transform: points in frame 1
    noise = lambda p: p + rng.normal(0, 0.01, p.shape)  # noqa: E731
    poses, fitness = icp_odometry([noise(scene), noise(scan1)])
    assert np.allclose(poses[1][:3, 3], T[:3, 3], atol=0.03)
    assert np.allclose(poses[1][:3, :3], T[:3, :3], atol=2e-3)
    assert fitness[0] > 0.8
    # Conjugating into a camera frame keeps the motion's size.
    cam = velo_poses_to_camera(poses, np.array([[0, -1, 0, 0], [0, 0, -1, 0], [1, 0, 0, -0.3], [0, 0, 0, 1.0]]))
    assert np.linalg.norm(cam[1][:3, 3]) == pytest.approx(np.linalg.norm(poses[1][:3, 3]), abs=0.02)
    assert cam[1][2, 3] > 0.7  # forward is camera +z


@pytest.mark.realdata
def test_real_clip_reference_moves_forward():
    clip = shared_data() / "kitti_raw_clip"
    if not clip.is_dir():
        pytest.skip(f"shared KITTI raw clip not found at {clip} (set PLOT_TRAIN_SHARED_DATA)")
    from plot_train.data.loaders.kitti_raw import load_kitti_raw
    from plot_train.data.loaders.lidar_odometry import lidar_reference_trajectory
    from plot_train.data.loaders.source import FrameSequence

    seq = load_kitti_raw(clip)[0]
    short = FrameSequence(name=seq.name, records=seq.records[:4], velo_to_cam=seq.velo_to_cam)
    ref = lidar_reference_trajectory(short)
    z = ref["poses"][:, 2, 3]
    # The ego car creeps forward: camera +z grows a little every frame (0.05-0.5 m per 0.1 s).
    assert np.all(np.diff(z) > 0.05) and np.all(np.diff(z) < 0.5)
    assert min(ref["fitness"]) > 0.9 and len(ref["boxes"][0]) >= 3 and min(ref["n_removed"]) > 1000


def test_trajectory_errors_on_known_trajectories():
    from plot_train.data.loaders.lidar_odometry import trajectory_errors

    ref = np.repeat(np.eye(4)[None], 6, axis=0)
    ref[:, 2, 3] = np.arange(6) * 1.0  # 1 m per frame forward
    a = np.radians(10)
    G = np.eye(4)
    G[:3, :3] = [[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]]
    G[:3, 3] = (3.0, -1.0, 2.0)
    moved = G @ ref  # the same trajectory in another world frame: no error after alignment
    e = trajectory_errors(moved, ref)
    assert e["ate_m"] < 1e-9 and e["rte_m"] < 1e-9 and e["rre_deg"] < 1e-6
    longer = ref.copy()
    longer[:, 2, 3] *= 1.1  # 10 % too far each frame: relative error 0.1 m per frame
    assert trajectory_errors(longer, ref)["rte_m"] == pytest.approx(0.1)
