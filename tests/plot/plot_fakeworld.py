"""A tiny ray-cast world with exact ground truth for the labeler's unit tests.

Independent of the synthetic-world package: a ground plane, two facades, a far wall and box-shaped
cars / pedestrians moving on straight lines, seen by a camera driving forward (optionally turning).
Perception backends read it by ``frame.key[1]`` (the frame index):
    FakeSegmenter: instance masks of the ground truth, with seeded dropouts and score noise;
    FakeDepth:     the rendered depth (optionally with relative noise);
    FakeTracker:   an oracle tracker: a query is lifted with the rendered depth, moved with its
                   object (or left static), projected, and visible when not occluded.

Convention: KITTI camera (x right, y down, z forward, m); world = camera of frame 0.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from plot_train.data.frames import Frame, Window
from plot_train.data.kitti.objects import KittiObject
from plot_train.perception.protocols import DepthPrediction, Instances, Perception, Tracks

CAR = (1.5, 1.6, 3.9)
PED = (1.75, 0.6, 0.8)
GROUND_Y = 1.65


def rot_y(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


@dataclass
class FakeObject:
    cls: str
    dims: tuple[float, float, float]  # h, w, l
    start: tuple[float, float]  # world (x, z) of the bottom centre at t = 0
    velocity: tuple[float, float] = (0.0, 0.0)  # m per frame in world (x, z)
    ry: float = 0.0  # world yaw (heading along velocity for moving objects)

    def location(self, t: int) -> np.ndarray:
        return np.array([self.start[0] + self.velocity[0] * t, GROUND_Y, self.start[1] + self.velocity[1] * t])


@dataclass
class FakeWorld:
    objects: list[FakeObject]
    T: int = 12
    width: int = 416
    height: int = 128
    f: float = 240.0
    speed: float = 1.0  # m per frame along the camera's heading
    turn: float = 0.0  # rad per frame
    seed: int = 0
    K: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        self.K = np.array([[self.f, 0, self.width / 2], [0, self.f, self.height / 2], [0, 0, 1.0]])
        self.poses = []  # cam_t -> world (= cam_0)
        pos = np.zeros(3)
        yaw = 0.0
        for _ in range(self.T):
            P = np.eye(4)
            P[:3, :3] = rot_y(yaw)
            P[:3, 3] = pos
            self.poses.append(P)
            fwd = rot_y(yaw) @ np.array([0, 0, 1.0])
            pos = pos + self.speed * fwd
            yaw += self.turn
        self.poses = np.array(self.poses)
        self._render = [self._raycast(t) for t in range(self.T)]

    # ------------------------------------------------------------------ rendering
    def _raycast(self, t: int):
        H, W = self.height, self.width
        u, v = np.meshgrid(np.arange(W), np.arange(H))
        d_cam = np.stack([(u - self.K[0, 2]) / self.f, (v - self.K[1, 2]) / self.f, np.ones_like(u, float)], -1)
        d_cam = d_cam.reshape(-1, 3)
        R, o = self.poses[t][:3, :3], self.poses[t][:3, 3]
        d = d_cam @ R.T
        best = np.full(len(d), np.inf)  # ray parameter = camera z (d_cam has z = 1)
        inst = np.full(len(d), -1)
        with np.errstate(divide="ignore", invalid="ignore"):
            for axis, val in ((1, GROUND_Y), (0, -9.0), (0, 9.0), (2, 90.0)):
                s = (val - o[axis]) / d[:, axis]
                s[~np.isfinite(s) | (s <= 0.1)] = np.inf
                best = np.minimum(best, s)
            for i, ob in enumerate(self.objects):
                h, w, length = ob.dims
                Ro = rot_y(ob.ry)
                oo = Ro.T @ (o - ob.location(t))
                do = d @ Ro  # rows: Ro^T d
                lo = np.array([-length / 2, -h, -w / 2])
                hi = np.array([length / 2, 0.0, w / 2])
                t1 = (lo - oo) / do
                t2 = (hi - oo) / do
                tmin = np.nanmax(np.minimum(t1, t2), 1)
                tmax = np.nanmin(np.maximum(t1, t2), 1)
                hit = (tmax >= tmin) & (tmin > 0.1)
                closer = hit & (tmin < best)
                best[closer] = tmin[closer]
                inst[closer] = i
        depth = np.where(np.isfinite(best), best, 0.0).reshape(H, W).astype(np.float32)
        return depth, inst.reshape(H, W)

    def depth(self, t: int) -> np.ndarray:
        return self._render[t][0]

    def instance_map(self, t: int) -> np.ndarray:
        return self._render[t][1]

    # ------------------------------------------------------------------ ground truth
    def gt_objects(self, t: int, min_pixels: int = 20) -> tuple[list[KittiObject], list[int]]:
        """KITTI boxes (camera t) of objects with at least ``min_pixels`` visible pixels, and their ids."""
        from plot_train.geometry.boxes import box2d_from_corners, box_corners, ry_to_alpha

        inv = np.linalg.inv(self.poses[t])
        out, ids = [], []
        im = self.instance_map(t)
        for i, ob in enumerate(self.objects):
            if (im == i).sum() < min_pixels:
                continue
            loc = inv[:3, :3] @ ob.location(t) + inv[:3, 3]
            Rc = self.poses[t][:3, :3]
            Rrel = Rc.T @ rot_y(ob.ry)
            ry = float(np.arctan2(Rrel[0, 2] - Rrel[2, 0], Rrel[0, 0] + Rrel[2, 2]))
            dims = np.array(ob.dims)
            corners = box_corners(loc[None], dims[None], np.array([ry]))
            bbox = box2d_from_corners(corners, self.K, self.width, self.height)[0]
            out.append(KittiObject(ob.cls, 0.0, 0, float(ry_to_alpha(ry, loc[0], loc[2])), bbox, dims, loc, ry))
            ids.append(i)
        return out, ids

    def window(self, start: int = 0, length: int | None = None, sequence: str = "fake") -> Window:
        length = self.T - start if length is None else length
        frames = [Frame(np.full((self.height, self.width, 3), 128, np.uint8), self.K.copy(), (sequence, t),
                        timestamp=0.1 * t) for t in range(start, start + length)]
        return Window(sequence, frames)

    def perception(self, **kw) -> Perception:
        return Perception(FakeSegmenter(self, **{k: v for k, v in kw.items() if k in ("dropout", "seed")}),
                          FakeDepth(self, noise=kw.get("depth_noise", 0.0)),
                          FakeTracker(self, noise=kw.get("track_noise", 0.0)))


class FakeSegmenter:
    name = "fake-seg"

    def __init__(self, world: FakeWorld, dropout: float = 0.0, seed: int = 0, min_pixels: int = 20):
        self.world, self.dropout, self.seed, self.min_pixels = world, dropout, seed, min_pixels

    def segment(self, frame: Frame, prompts) -> Instances:
        t = frame.key[1]
        im = self.world.instance_map(t)
        rng = np.random.default_rng(self.seed * 1000 + t)
        masks, classes, scores, gt = [], [], [], []
        for i, ob in enumerate(self.world.objects):
            m = im == i
            drop = rng.random() < self.dropout
            if m.sum() < self.min_pixels or drop or ob.cls not in prompts:
                continue
            masks.append(m)
            classes.append(ob.cls)
            scores.append(0.6 + 0.35 * rng.random())
            gt.append(i)
        H, W = im.shape
        inst = Instances(np.array(masks, bool).reshape(-1, H, W), classes, np.array(scores, np.float32))
        inst.gt_ids = gt  # test-only: which world object each mask is
        return inst


class FakeDepth:
    name = "fake-depth"

    def __init__(self, world: FakeWorld, noise: float = 0.0):
        self.world, self.noise = world, noise

    def estimate(self, frame: Frame, estimate_intrinsics: bool = False) -> DepthPrediction:
        d = self.world.depth(frame.key[1]).copy()
        if self.noise:
            rng = np.random.default_rng(frame.key[1])
            d = d * (1 + self.noise * rng.standard_normal(d.shape)).astype(np.float32)
        return DepthPrediction(d)


class FakeTracker:
    name = "fake-tracker"

    def __init__(self, world: FakeWorld, noise: float = 0.0):
        self.world, self.noise = world, noise

    def track(self, frames, queries: np.ndarray) -> Tracks:
        w = self.world
        ts = [f.key[1] for f in frames]
        T, N = len(ts), len(queries)
        out = np.zeros((T, N, 2), np.float32)
        vis = np.zeros((T, N), bool)
        rng = np.random.default_rng(1)
        for qt in np.unique(queries[:, 0]).astype(int):
            sel = np.flatnonzero(queries[:, 0] == qt)
            t0 = ts[qt]
            xy = queries[sel, 1:]
            u = np.clip(np.rint(xy[:, 0]).astype(int), 0, w.width - 1)
            v = np.clip(np.rint(xy[:, 1]).astype(int), 0, w.height - 1)
            z = w.depth(t0)[v, u]
            ids = w.instance_map(t0)[v, u]
            pc = np.stack([(xy[:, 0] - w.K[0, 2]) * z / w.f, (xy[:, 1] - w.K[1, 2]) * z / w.f, z], 1)
            pw = pc @ w.poses[t0][:3, :3].T + w.poses[t0][:3, 3]
            for j, s in enumerate(ts):
                q = pw.copy()
                for i, ob in enumerate(w.objects):
                    m = ids == i
                    q[m] += ob.location(s) - ob.location(t0)
                inv = np.linalg.inv(w.poses[s])
                qc = q @ inv[:3, :3].T + inv[:3, 3]
                with np.errstate(divide="ignore", invalid="ignore"):
                    uv = qc[:, :2] / qc[:, 2:3] * w.f + w.K[:2, 2]
                ok = (qc[:, 2] > 0.1) & (uv[:, 0] >= 0) & (uv[:, 0] <= w.width - 1) & (uv[:, 1] >= 0) & \
                    (uv[:, 1] <= w.height - 1) & (z > 0)
                uu = np.clip(np.rint(np.nan_to_num(uv[:, 0])).astype(int), 0, w.width - 1)
                vv = np.clip(np.rint(np.nan_to_num(uv[:, 1])).astype(int), 0, w.height - 1)
                dz = w.depth(s)[vv, uu]
                ok &= np.abs(dz - qc[:, 2]) < 0.05 * qc[:, 2] + 0.3
                if self.noise:
                    uv = uv + self.noise * rng.standard_normal(uv.shape)
                out[j, sel] = np.nan_to_num(uv)
                vis[j, sel] = ok
            vis[qt, sel] = True
            out[qt, sel] = xy
        return Tracks(out, vis, queries.astype(np.float32))


def default_scene(T: int = 12, seed: int = 0, **kw) -> FakeWorld:
    """Parked cars on both sides, one car driving ahead, one oncoming car, a walking pedestrian."""
    objs = [
        FakeObject("Car", CAR, (-4.0, 12.0), ry=-np.pi / 2),  # parked, heading +z (with the camera)
        FakeObject("Car", CAR, (4.2, 18.0), ry=np.pi / 2),
        FakeObject("Car", CAR, (-4.0, 26.0), ry=-np.pi / 2 + 0.1),
        FakeObject("Car", CAR, (1.2, 14.0), velocity=(0.0, 1.6), ry=-np.pi / 2),  # moving ahead along +z
        FakeObject("Car", CAR, (-1.8, 40.0), velocity=(0.0, -1.2), ry=np.pi / 2),  # oncoming
        FakeObject("Pedestrian", PED, (5.5, 10.0), velocity=(-0.05, 0.12), ry=0.0),
    ]
    return FakeWorld(objs, T=T, seed=seed, **kw)


def ring_depth(depth: np.ndarray, K: np.ndarray, ring_deg: float = 1.0, azimuth_deg: float = 0.25) -> np.ndarray:
    """A LiDAR-like sparse map of an exact depth map: one return per ray of rings ``ring_deg`` apart in
    elevation (-12 to +2 deg), ``azimuth_deg`` apart along each ring, at the pixel the ray projects to."""
    H, W = depth.shape
    th, ph = np.meshgrid(np.radians(np.arange(-12, 3, ring_deg)), np.radians(np.arange(-45, 45, azimuth_deg)),
                         indexing="ij")
    d = np.stack([np.cos(th) * np.sin(ph), -np.sin(th), np.cos(th) * np.cos(ph)], -1).reshape(-1, 3)
    u = np.rint(K[0, 2] + K[0, 0] * d[:, 0] / d[:, 2]).astype(int)
    v = np.rint(K[1, 2] + K[1, 1] * d[:, 1] / d[:, 2]).astype(int)
    ok = (u >= 0) & (u < W) & (v >= 0) & (v < H)
    out = np.zeros_like(depth)
    out[v[ok], u[ok]] = depth[v[ok], u[ok]]
    return out
