"""Replay real KITTI traffic in the synthetic world: a tracking sequence's objects and ego-motion.

The objects of ``label_02/NNNN.txt`` (their true sizes, positions, headings, classes and track
ids) are placed frame by frame, and the camera moves along the ego path of ``oxts/NNNN.txt``
(KITTI raw devkit's OXTS -> pose, via :mod:`plot_train.data.loaders.oxts`), so object density,
distances, occlusion and motion follow real driving. The road is laid along the ego path;
facades, poles and trees keep clear of every replayed object.

Convention: the synthetic camera is level (no pitch / roll) and 1.65 m above a flat road, so
each real pose is reduced to its ground position (x, z) and heading; objects keep their real
(x, z, ry) relative to the camera of their frame and stand on the road (y = 1.65 m in the
camera frame). Frames where a track is not labeled are frames where it is absent.
DontCare rows are not replayed.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from plot_train.data.synthetic.config import WorldConfig
from plot_train.data.synthetic.world import (
    LANE_WIDTH,
    Agent,
    Road,
    World,
    _car_colour,
    yaw_matrix,
)
from plot_train.geometry.rotations import wrap_angle


def _level_poses(cam_to_cam0: np.ndarray, height: float) -> tuple[np.ndarray, np.ndarray]:
    """(T, 4, 4) level camera poses in a ground frame (y = 0 road) and their yaws."""
    fwd = cam_to_cam0[:, :3, 2]  # camera z axis in camera-0 coordinates
    yaw = np.arctan2(fwd[:, 0], fwd[:, 2])  # R_y(yaw) @ (0, 0, 1) = (sin yaw, 0, cos yaw)
    T = np.tile(np.eye(4), (len(yaw), 1, 1))
    T[:, :3, :3] = yaw_matrix(yaw)
    T[:, 0, 3] = cam_to_cam0[:, 0, 3]
    T[:, 1, 3] = -height
    T[:, 2, 3] = cam_to_cam0[:, 2, 3]
    return T, yaw


def _road_along(x: np.ndarray, z: np.ndarray, yaw: np.ndarray, offset: float, behind: float, ahead: float) -> Road:
    """A Road whose centre runs ``offset`` m left of the path (x, z), extended straight at both ends."""
    step = np.hypot(np.diff(x), np.diff(z))
    keep = np.concatenate([[True], step > 0.05])
    x, z, yaw = x[keep], z[keep], yaw[keep]
    heading = yaw - np.pi / 2  # camera yaw -> KITTI heading of the path
    d0 = np.array([np.cos(heading[0]), -np.sin(heading[0])])
    d1 = np.array([np.cos(heading[-1]), -np.sin(heading[-1])])
    pre = np.arange(behind, 0, -1.0)[:, None]
    post = np.arange(1.0, ahead + 1.0)[:, None]
    px = np.concatenate([x[0] - pre[:, 0] * d0[0], x, x[-1] + post[:, 0] * d1[0]])
    pz = np.concatenate([z[0] - pre[:, 0] * d0[1], z, z[-1] + post[:, 0] * d1[1]])
    # resample at 1 m of arc length
    s = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(px), np.diff(pz)))])
    grid = np.arange(0.0, s[-1], 1.0)
    gx, gz = np.interp(grid, s, px), np.interp(grid, s, pz)
    h = np.unwrap(np.arctan2(-np.gradient(gz), np.gradient(gx)))  # d = (cos h, -sin h)
    # shift left by ``offset``: right = (-sin h, -cos h)
    cx, cz = gx + offset * np.sin(h), gz + offset * np.cos(h)
    return Road(s=grid, x=cx, z=cz, heading=h, half_lanes=2, park_width=(2.3, 2.3),
                park_style=("aligned", "aligned"), sidewalk=5.0, setback=3.0)


def _road_coords(road: Road, x: np.ndarray, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Nearest-sample road coordinates (s, o) of world points (x, z)."""
    d2 = (x[:, None] - road.x[None]) ** 2 + (z[:, None] - road.z[None]) ** 2
    i = np.argmin(d2, axis=1)
    h = road.heading[i]
    o = (x - road.x[i]) * -np.sin(h) + (z - road.z[i]) * -np.cos(h)
    return road.s[i], o


def replay_world(tracking_dir: str | Path, sequence: str, config: WorldConfig | None = None, seed: int = 0,
                 frames: int | None = None) -> World:
    """A World that replays KITTI tracking sequence ``sequence`` from ``tracking_dir`` (training/).

    ``tracking_dir`` holds ``label_02/``, ``oxts/`` and ``calib/``; ``frames`` limits the length
    (default: all frames of the oxts file). Missing files raise FileNotFoundError naming them.
    """
    from plot_train.data.kitti.calib import read_calib_file
    from plot_train.data.kitti.tracking import read_tracking_labels
    from plot_train.data.loaders.oxts import imu_poses_to_camera, oxts_to_imu_poses, read_oxts_lines

    root = Path(tracking_dir)
    paths = {k: root / k / f"{sequence}.txt" for k in ("label_02", "oxts", "calib")}
    for k, p in paths.items():
        if not p.is_file():
            raise FileNotFoundError(f"replay: no {k} file {p}")
    cfg = config or WorldConfig()
    oxts = read_oxts_lines(paths["oxts"])
    T = len(oxts) if frames is None else min(int(frames), len(oxts))
    calib = read_calib_file(paths["calib"])
    R0 = np.eye(4)
    R0[:3, :3] = calib.R0_rect
    velo = np.vstack([calib.Tr_velo_to_cam, [0, 0, 0, 1]])
    imu = np.vstack([calib.Tr_imu_to_velo, [0, 0, 0, 1]])
    cam_poses = imu_poses_to_camera(oxts_to_imu_poses(oxts[:T]), R0 @ velo @ imu)
    c2w, cam_yaw = _level_poses(cam_poses, cfg.camera_height)
    labels = read_tracking_labels(paths["label_02"])

    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0x8E9, int(sequence) if sequence.isdigit() else 0]))
    tracks: dict[int, dict] = {}
    for t in range(T):
        for tid, o in labels.get(t, []):
            if tid < 0 or o.type == "DontCare":
                continue
            rec = tracks.setdefault(tid, {"cls": o.type, "dims": o.dims, "x": np.zeros(T), "z": np.zeros(T),
                                          "ry": np.zeros(T), "present": np.zeros(T, bool)})
            p = c2w[t] @ np.array([o.location[0], 0.0, o.location[2], 0.0]) + np.r_[c2w[t, :3, 3], 0.0]
            rec["x"][t], rec["z"][t] = p[0], p[2]
            rec["ry"][t] = wrap_angle(o.ry + cam_yaw[t])
            rec["present"][t] = True
    agents = []
    for tid in sorted(tracks):
        r = tracks[tid]
        pres = r["present"]
        idx = np.nonzero(pres)[0]
        for k in ("x", "z", "ry"):  # hold the nearest labeled value where absent (truth arrays stay finite)
            r[k] = r[k][idx[np.clip(np.searchsorted(idx, np.arange(T)), 0, len(idx) - 1)]]
        disp = np.hypot(r["x"][idx] - r["x"][idx[0]], r["z"][idx] - r["z"][idx[0]]).max()
        ped = r["cls"] in ("Pedestrian", "Person_sitting")
        kind = ("walking" if disp > 1.0 else "standing") if ped else ("moving" if disp > 1.0 else "parked")
        if r["cls"] == "Cyclist":
            kind = "cycling"
        colour = _car_colour(rng) if not ped and r["cls"] != "Cyclist" else rng.uniform(0.15, 0.85, 3)
        agents.append(Agent(track_id=int(tid), cls=r["cls"], kind=kind, dims=np.asarray(r["dims"], float),
                            x=r["x"], z=r["z"], ry=r["ry"], colour=colour, style=int(rng.integers(3)),
                            present=pres))
    road = _road_along(c2w[:, 0, 3], c2w[:, 2, 3], cam_yaw, LANE_WIDTH / 2, behind=40.0, ahead=160.0)
    keep = []
    for a in agents:
        m = a.present
        s, o = _road_coords(road, a.x[m], a.z[m])
        keep.append(np.stack([s, o, np.full(len(s), 0.5 * float(np.hypot(a.dims[1], a.dims[2])) + 0.5)], 1))
    keep_out = np.concatenate(keep) if keep else np.zeros((0, 3))
    speed = np.r_[np.hypot(np.diff(c2w[:, 0, 3]), np.diff(c2w[:, 2, 3])) * cfg.fps, 0.0]
    if len(speed) > 1:
        speed[-1] = speed[-2]
    cfg = WorldConfig.from_dict({**cfg.to_dict(), "frames": T, "n_objects": len(agents)})
    return World(seed=int(seed), config=cfg, road=road, cam_to_world=c2w, agents=agents,
                 scenery_seed=int(rng.integers(2**31)), ego_speed=speed, keep_out=keep_out)
