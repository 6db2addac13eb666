"""Shared helpers of the detector tests: a tiny model config and a tiny rendered KITTI data set."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

TINY_MODEL = {"d_model": 32, "nheads": 4, "enc_layers": 1, "dec_layers": 2, "dim_feedforward": 64, "dropout": 0.0,
              "num_queries": 8, "group_num": 2,
              "backbone": {"name": "resnet18", "norm": "group_norm", "freeze_stem": False}}

REAL_KITTI = Path(__file__).resolve().parents[3] / "shared" / "data" / "kitti_object_tiny" / "training"
if not REAL_KITTI.is_dir():
    REAL_KITTI = Path("/work/shared/data/kitti_object_tiny/training")

# A 256 x 96 camera with a longer lens than KITTI's (f 300 px), so that cars 6-18 m away stand
# 25-80 px tall: above KITTI's 25 px Moderate / training height limit.
SYN_W, SYN_H = 256, 96
SYN_P2 = np.array([[300.0, 0.0, 127.5, 18.0], [0.0, 300.0, 40.0, 0.0], [0.0, 0.0, 1.0, 0.0]])


def _corners(loc, dims, ry):
    h, w, length = dims
    x = np.array([length, length, -length, -length, length, length, -length, -length]) / 2
    y = np.array([0, 0, 0, 0, -h, -h, -h, -h])
    z = np.array([w, -w, -w, w, w, -w, -w, w]) / 2
    c, s = np.cos(ry), np.sin(ry)
    R = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    return (R @ np.stack([x, y, z])).T + loc


def project(P2, pts):
    homo = np.c_[pts, np.ones(len(pts))] @ P2.T
    return homo[:, :2] / homo[:, 2:3]


def write_synthetic_kitti(root: Path, n_frames: int, seed: int) -> Path:
    """Frames of 2-3 cars rendered as shaded 3D boxes on a ground / sky background, written in the
    KITTI object layout (image_2, calib, label_2, ImageSets/all.txt). Returns the training folder."""
    rng = np.random.default_rng(seed)
    train = root / "training"
    for sub in ("image_2", "calib", "label_2"):
        (train / sub).mkdir(parents=True, exist_ok=True)
    (root / "ImageSets").mkdir(parents=True, exist_ok=True)
    ids = []
    for f in range(n_frames):
        fid = f"{f:06d}"
        ids.append(fid)
        img = np.zeros((SYN_H, SYN_W, 3), np.uint8)
        img[: SYN_H // 2] = (150, 170, 200)
        img[SYN_H // 2:] = (90, 90, 90)
        objs = []
        n = int(rng.integers(2, 4))
        xs = rng.permutation(np.linspace(-7, 7, 5))[:n]
        for i in range(n):
            z = float(rng.uniform(6, 18))
            loc = np.array([xs[i] * z / 25, 1.65, z])
            dims = np.array([1.5, 1.6, 3.9]) * rng.uniform(0.9, 1.1, 3)
            ry = float(rng.uniform(-np.pi, np.pi))
            objs.append((loc, dims, ry))
        objs.sort(key=lambda o: -o[0][2])  # paint far to near
        lines = []
        for loc, dims, ry in objs:
            uv = project(SYN_P2, _corners(loc, dims, ry))
            faces = [[0, 1, 5, 4], [1, 2, 6, 5], [2, 3, 7, 6], [3, 0, 4, 7], [4, 5, 6, 7]]
            colours = [(200, 30, 30), (30, 200, 30), (30, 30, 200), (200, 200, 30), (230, 230, 230)]
            for face, col in zip(faces, colours):
                cv2.fillConvexPoly(img, np.round(uv[face] * 16).astype(np.int32), col, lineType=cv2.LINE_AA, shift=4)
            x1, y1 = np.clip(uv.min(0), 0, [SYN_W - 1, SYN_H - 1])
            x2, y2 = np.clip(uv.max(0), 0, [SYN_W - 1, SYN_H - 1])
            alpha = (ry - np.arctan2(loc[0], loc[2]) + np.pi) % (2 * np.pi) - np.pi
            lines.append(f"Car 0.00 0 {alpha:.4f} {x1:.2f} {y1:.2f} {x2:.2f} {y2:.2f} {dims[0]:.3f} {dims[1]:.3f} "
                         f"{dims[2]:.3f} {loc[0]:.3f} {loc[1]:.3f} {loc[2]:.3f} {ry:.4f}")
        cv2.imwrite(str(train / "image_2" / f"{fid}.png"), cv2.cvtColor(img, cv2.COLOR_RGB2BGR))
        (train / "label_2" / f"{fid}.txt").write_text("\n".join(lines) + "\n")
        P = " ".join(f"{v:.6e}" for v in SYN_P2.reshape(-1))
        eye = "1 0 0 0 1 0 0 0 1"
        tr = "0 -1 0 0 0 0 -1 0 1 0 0 0"
        (train / "calib" / f"{fid}.txt").write_text(
            f"P0: {P}\nP1: {P}\nP2: {P}\nP3: {P}\nR0_rect: {eye}\nTr_velo_to_cam: {tr}\nTr_imu_to_velo: {tr}\n")
    (root / "ImageSets" / "all.txt").write_text("\n".join(ids) + "\n")
    return train


@pytest.fixture(scope="session")
def synthetic_kitti(tmp_path_factory) -> Path:
    return write_synthetic_kitti(tmp_path_factory.mktemp("synkitti"), n_frames=4, seed=3)


@pytest.fixture
def real_kitti() -> Path:
    if not REAL_KITTI.is_dir():
        pytest.skip(f"real KITTI samples not found at {REAL_KITTI}")
    return REAL_KITTI
