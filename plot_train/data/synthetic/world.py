"""Procedural driving worlds from a seed: road, scenery layout, ego camera path and agents.

Convention (world frame, used by everything in this package):
    x right, y down, z forward at the start, metres; the road surface is the plane y = 0.
    Headings are KITTI yaws ``ry`` about +y: an object with yaw ry points its length axis along
    (cos ry, 0, -sin ry); ry = -pi/2 points along +z.
    Road coordinates (s, o): arc length s along the centre line, lateral offset o to the right of
    the driving direction (+o = right). Traffic keeps right: o > 0 lanes run with increasing s.
    Camera poses are ``cam_to_world`` (4, 4): x right, y down, z forward of the camera; the
    camera is level (no pitch or roll), so its yaw about y is the whole rotation, and a KITTI
    box's ry in the camera frame is ``ry_world - camera_yaw``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from plot_train.data.synthetic.config import SIZE_STATS, WorldConfig
from plot_train.geometry.rotations import wrap_angle

LANE_WIDTH = 3.5
KERB_HEIGHT = 0.15


def yaw_matrix(ry: float | np.ndarray) -> np.ndarray:
    """Rotation about +y by ``ry`` (KITTI yaw): (..., 3, 3). R @ (1, 0, 0) = (cos ry, 0, -sin ry)."""
    ry = np.asarray(ry, dtype=np.float64)
    c, s = np.cos(ry), np.sin(ry)
    z, o = np.zeros_like(ry), np.ones_like(ry)
    return np.stack([np.stack([c, z, s], -1), np.stack([z, o, z], -1), np.stack([-s, z, c], -1)], -2)


@dataclass
class Road:
    """Centre line sampled every ``ds`` metres: s (N,), x (N,), z (N,), heading ry (N,).

    ``half_lanes``: driving lanes per direction; ``park_width`` (left, right) strip widths beside
    the outer lanes (0 = no parking); ``sidewalk`` width; ``setback`` facade distance behind it.
    """

    s: np.ndarray
    x: np.ndarray
    z: np.ndarray
    heading: np.ndarray
    half_lanes: int
    park_width: tuple[float, float]
    park_style: tuple[str, str]  # "none" | "aligned" | "angled" for (left, right)
    sidewalk: float
    setback: float

    @property
    def length(self) -> float:
        return float(self.s[-1])

    def edge(self, side: int) -> float:
        """Lateral offset of the kerb on ``side`` (+1 right, -1 left), metres (signed)."""
        park = self.park_width[1] if side > 0 else self.park_width[0]
        return side * (self.half_lanes * LANE_WIDTH + park)

    def frame(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Centre (x, z) and heading at arc lengths ``s`` (clamped to the road): x, z, ry."""
        s = np.clip(np.asarray(s, dtype=np.float64), self.s[0], self.s[-1])
        x = np.interp(s, self.s, self.x)
        z = np.interp(s, self.s, self.z)
        ry = np.interp(s, self.s, np.unwrap(self.heading))
        return x, z, ry


def _right(ry: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit vector to the right of heading ry in (x, z): (dz, -dx) with d = (cos ry, -sin ry)."""
    return -np.sin(ry), -np.cos(ry)


def road_to_world(road: Road, s, o):
    """(s, o) -> (x, z, heading) in the world frame (see module Convention)."""
    x, z, ry = road.frame(s)
    rx, rz = _right(ry)
    o = np.asarray(o, dtype=np.float64)
    return x + o * rx, z + o * rz, ry


@dataclass
class Agent:
    """One object of the world with its exact box at every frame.

    ``track_id`` >= 0 (the instance id in the instance maps is track_id + 1). ``dims`` (h, w, l) m.
    ``x``, ``z``, ``ry`` (T,) are the world bottom-centre position and KITTI yaw per frame.
    ``kind``: parked | moving | standing | walking | cycling. ``colour`` RGB in [0, 1].
    """

    track_id: int
    cls: str
    kind: str
    dims: np.ndarray
    x: np.ndarray
    z: np.ndarray
    ry: np.ndarray
    colour: np.ndarray
    style: int = 0  # shape variant (e.g. car cabin shape)
    present: np.ndarray | None = None  # (T,) bool: in the world at that frame (None = always)

    def is_present(self, t: int) -> bool:
        return self.present is None or bool(self.present[t])

    @property
    def speed(self) -> np.ndarray:
        """(T,) ground speed in m/s (forward difference, last repeated), at 10 Hz frames."""
        d = np.hypot(np.diff(self.x), np.diff(self.z))
        return np.append(d, d[-1] if len(d) else 0.0)

    @property
    def moving(self) -> bool:
        """True when the object is ever displaced by more than 0.1 m over the sequence."""
        return bool(np.hypot(self.x - self.x[0], self.z - self.z[0]).max() > 0.1)


@dataclass
class World:
    """A whole sequence: road, scenery seed, ego path (cam_to_world per frame) and agents."""

    seed: int
    config: WorldConfig
    road: Road
    cam_to_world: np.ndarray  # (T, 4, 4)
    agents: list[Agent]
    scenery_seed: int
    ego_speed: np.ndarray = field(default_factory=lambda: np.zeros(0))
    # (M, 3) road coordinates (s, o, radius) that scenery must keep clear of (replayed traffic)
    keep_out: np.ndarray | None = None
    # (M, 5) street furniture (x, z, kind, radius, height), world frame: scenery, not objects
    # (dense scene: dense.PROP_KINDS; rendered as background, never labeled)
    props: np.ndarray | None = None

    @property
    def frames(self) -> int:
        return int(self.cam_to_world.shape[0])

    def cam_to_cam0(self) -> np.ndarray:
        """(T, 4, 4) poses cam_t -> cam_0 (KITTI odometry convention)."""
        inv0 = np.linalg.inv(self.cam_to_world[0])
        return inv0[None] @ self.cam_to_world


def _make_road(rng: np.random.Generator, length: float, cfg: WorldConfig) -> Road:
    ds = 1.0
    n = int(np.ceil(length / ds)) + 1
    kappa = np.zeros(n)
    if rng.random() >= cfg.straight_probability:
        i = int(rng.integers(20, 60))
        while i < n:
            seg = int(rng.integers(30, 120))
            if rng.random() < 0.6:
                radius = rng.uniform(60.0, 300.0)
                kappa[i : i + seg] = rng.choice([-1.0, 1.0]) / radius
            i += seg + int(rng.integers(10, 60))
    heading = -np.pi / 2 - np.concatenate([[0.0], np.cumsum(kappa[:-1] * ds)])
    dx, dz = np.cos(heading), -np.sin(heading)
    x = np.concatenate([[0.0], np.cumsum(dx[:-1] * ds)])
    z = np.concatenate([[0.0], np.cumsum(dz[:-1] * ds)])
    half_lanes = int(rng.choice([1, 2], p=[0.45, 0.55]))
    styles = []
    widths = []
    for _ in range(2):
        st = str(rng.choice(["none", "aligned", "angled"], p=[0.25, 0.5, 0.25]))
        styles.append(st)
        widths.append({"none": 0.0, "aligned": 2.3, "angled": 4.6}[st])
    return Road(
        s=np.arange(n) * ds, x=x, z=z, heading=heading, half_lanes=half_lanes,
        park_width=(widths[0], widths[1]), park_style=(styles[0], styles[1]),
        sidewalk=float(rng.uniform(2.5, 4.5)), setback=float(rng.uniform(0.0, 3.0)),
    )


def _ego_speed_profile(rng: np.random.Generator, cfg: WorldConfig) -> np.ndarray:
    """(T,) speeds in m/s at each frame: cruise changes, optional full stop, acceleration limits."""
    T, dt = cfg.frames, 1.0 / cfg.fps
    v = float(rng.uniform(0.0, cfg.max_speed))
    targets = np.empty(T)
    t = 0
    stop_at = int(rng.integers(T // 4, max(T // 4 + 1, 3 * T // 4))) if rng.random() < cfg.stop_probability else -1
    target = float(rng.uniform(3.0, cfg.max_speed))
    while t < T:
        dur = int(rng.integers(15, 40))
        if stop_at >= 0 and t <= stop_at < t + dur:
            targets[t:stop_at] = target
            hold = int(rng.integers(10, 30))
            targets[stop_at : stop_at + hold] = 0.0
            t = stop_at + hold
            stop_at = -1
            target = float(rng.uniform(3.0, cfg.max_speed))
            continue
        targets[t : t + dur] = target
        t += dur
        target = float(rng.uniform(2.0, cfg.max_speed))
    speeds = np.empty(T)
    for i in range(T):
        a = np.clip((targets[i] - v) / 1.0, -4.0, 2.5)
        v = float(np.clip(v + a * dt, 0.0, cfg.max_speed))
        speeds[i] = v
    return speeds


def _grad(a: np.ndarray) -> np.ndarray:
    """np.gradient that also takes one-element arrays (gradient 0)."""
    a = np.asarray(a, dtype=np.float64)
    return np.gradient(a) if len(a) > 1 else np.zeros_like(a)


def _smoothstep(t: np.ndarray) -> np.ndarray:
    t = np.clip(t, 0.0, 1.0)
    return t * t * (3 - 2 * t)


def _sample_dims(rng: np.random.Generator, cls: str) -> np.ndarray:
    mean, std = SIZE_STATS[cls]
    d = rng.normal(mean, std)
    return np.clip(d, np.array(mean) - 2.5 * np.array(std), np.array(mean) + 2.5 * np.array(std))


def _car_colour(rng: np.random.Generator) -> np.ndarray:
    palette = np.array([
        [0.75, 0.75, 0.77], [0.15, 0.15, 0.17], [0.9, 0.9, 0.92], [0.6, 0.1, 0.1], [0.1, 0.2, 0.55],
        [0.35, 0.37, 0.4], [0.2, 0.4, 0.25], [0.8, 0.6, 0.2], [0.5, 0.45, 0.4],
    ])
    return np.clip(palette[rng.integers(len(palette))] * rng.uniform(0.85, 1.1), 0, 1)


def generate_world(seed: int, config: WorldConfig | None = None) -> World:
    """Build a world deterministically from ``seed`` (the same seed and config give the same world).

    Agents keep clear of the ego car and of each other (rejection sampling on their footprints at
    every frame), so no two solids interpenetrate and every box is exact.
    """
    cfg = config or WorldConfig()
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0x5EED]))
    speeds = _ego_speed_profile(rng, cfg)
    if cfg.scene == "dense":
        from plot_train.data.synthetic.dense import EGO_SPEED_FACTOR

        speeds = speeds * EGO_SPEED_FACTOR
    dt = 1.0 / cfg.fps
    travel = float(np.sum(speeds) * dt)
    s0 = 40.0
    road = _make_road(rng, s0 + travel + 160.0, cfg)
    dense = cfg.scene == "dense"
    if dense:
        from plot_train.data.synthetic.dense import dense_road

        road = dense_road(rng, road)
    T = cfg.frames
    s_ego = s0 + np.concatenate([[0.0], np.cumsum(speeds[:-1] * dt)])
    lane_centres_same = LANE_WIDTH * (np.arange(road.half_lanes) + 0.5)
    o_ego = np.full(T, lane_centres_same[0])
    if road.half_lanes > 1 and rng.random() < 0.4 and T > 30:
        # a lane change over 3 s: the camera turns a little towards the new lane and back
        t0 = int(rng.integers(5, T - 25))
        ramp = _smoothstep((np.arange(T) - t0) / (3.0 * cfg.fps))
        o_ego = lane_centres_same[0] + ramp * (lane_centres_same[1] - lane_centres_same[0])
    ex, ez, eh = road_to_world(road, s_ego, o_ego)
    # heading of the path itself (road heading + lane-change angle)
    ds_dt = np.maximum(_grad(s_ego), 1e-3)
    lat = np.arctan2(_grad(o_ego), ds_dt)
    # KITTI yaw of the ego car. With d = (cos ry, -sin ry) and right = (-sin ry, -cos ry),
    # d + eps * right is the direction of yaw ry + eps: drifting right adds to the yaw.
    ego_yaw_obj = eh + lat
    cam_yaw = ego_yaw_obj + np.pi / 2  # camera +z axis along the car's length axis
    cam_to_world = np.tile(np.eye(4), (T, 1, 1))
    cam_to_world[:, :3, :3] = yaw_matrix(cam_yaw)
    cam_to_world[:, 0, 3] = ex
    cam_to_world[:, 1, 3] = -cfg.camera_height
    cam_to_world[:, 2, 3] = ez

    keep_out, props = None, None
    if dense:
        from plot_train.data.synthetic.dense import junction_keep_out, place_dense_agents

        s_j = float(s_ego[-1] + rng.uniform(8.0, 35.0)) if rng.random() < 0.7 else None
        agents, props = place_dense_agents(rng, cfg, road, s_ego, o_ego, ex, ez, ego_yaw_obj, s_j)
        keep_out = junction_keep_out(road, s_j) if s_j is not None else None
    else:
        agents = _place_agents(rng, cfg, road, s_ego, o_ego, ex, ez, ego_yaw_obj)
    return World(
        seed=int(seed), config=cfg, road=road, cam_to_world=cam_to_world, agents=agents,
        scenery_seed=int(rng.integers(2**31)), ego_speed=speeds, keep_out=keep_out,
        props=props,
    )


def _footprint_corners(x, z, ry, length, w, margin):
    """(T, 4, 2) BEV corners (x, z) of a footprint l x w (+ margin) at poses (x, z, ry)."""
    hl, hw = length / 2 + margin, w / 2 + margin
    c, s_ = np.cos(ry), np.sin(ry)
    ax = np.stack([c, -s_], -1)  # length axis in (x, z)
    az = np.stack([s_, c], -1)  # width axis (object +z) in (x, z): R_y(ry) (0, 0, 1) = (sin, cos)
    centre = np.stack([x, z], -1)
    signs = np.array([[1, 1], [1, -1], [-1, -1], [-1, 1]], float)
    return centre[:, None] + signs[None, :, :1] * hl * ax[:, None] + signs[None, :, 1:] * hw * az[:, None]


def _overlap(a: np.ndarray, b: np.ndarray) -> bool:
    """Whether two rectangles (T, 4, 2) overlap at any frame (separating axis test)."""
    sep = np.zeros(a.shape[0], bool)
    for poly in (a, b):
        for e in range(2):
            edge = poly[:, e + 1] - poly[:, e]
            axis = np.stack([-edge[:, 1], edge[:, 0]], -1)
            pa = np.einsum("tkc,tc->tk", a, axis)
            pb = np.einsum("tkc,tc->tk", b, axis)
            sep |= (pa.max(1) < pb.min(1)) | (pb.max(1) < pa.min(1))
    return bool((~sep).any())


def _collides(fp: np.ndarray, others: list[np.ndarray]) -> bool:
    return any(_overlap(fp, o) for o in others)


def _parked_path(rng, road, side, T, s_lo, s_hi):
    """(cls, dims, x, z, ry) of a car parked on ``side``'s kerb, or None where that side has no parking."""
    style = road.park_style[0 if side < 0 else 1]
    if style == "none":
        return None
    cls = "Car"
    dims = _sample_dims(rng, cls)
    s = rng.uniform(s_lo, s_hi)
    edge = abs(road.edge(side))
    if style == "aligned":
        o = side * (edge - 1.15)
        rel = 0.0 if rng.random() < 0.85 else np.pi
    else:
        rel = side * np.deg2rad(rng.uniform(35, 60)) + (np.pi if rng.random() < 0.5 else 0.0)
        o = side * (edge - 2.3)
    ss = np.full(T, s)
    oo = np.full(T, o)
    x, z, h = road_to_world(road, ss, oo)
    ry = wrap_angle(h + rel + (np.pi if side < 0 and style == "aligned" and rng.random() < 0.3 else 0.0))
    return cls, dims, x, z, ry


def _moving_path(rng, cfg, road, side, t, s_ego, s_lo, s_hi):
    """(cls, dims, x, z, ry) of a car driving in a lane on ``side`` (some follow the ego car, some change lanes)."""
    T = cfg.frames
    hl = road.half_lanes
    cls = "Car"
    dims = _sample_dims(rng, cls)
    lane = int(rng.integers(hl))
    direction = side
    v = rng.uniform(3.0, 15.0)
    o_lane = side * LANE_WIDTH * (lane + 0.5)
    if direction > 0 and lane == 0 and rng.random() < 0.5:
        # a car ahead in the ego lane that follows at a slowly varying gap
        gap = rng.uniform(12.0, 40.0) + 3.0 * np.sin(t * rng.uniform(0.1, 0.4) + rng.uniform(0, 6))
        ss = s_ego + gap
    else:
        s0 = rng.uniform(s_lo, s_hi) if direction > 0 else rng.uniform(s_lo + 40, s_hi + 80)
        ss = s0 + direction * v * t
    oo = np.full(T, o_lane)
    if hl > 1 and rng.random() < 0.35 and T > 20:
        # lane change ("turning"): the car swerves smoothly into the neighbouring lane
        t0 = int(rng.integers(0, T - 10))
        other = side * LANE_WIDTH * ((1 - lane) + 0.5)
        oo = o_lane + _smoothstep((np.arange(T) - t0) / (2.5 * cfg.fps)) * (other - o_lane)
    x, z, h = road_to_world(road, ss, oo)
    lat = np.arctan2(_grad(oo), np.maximum(np.abs(_grad(ss)), 1e-3))
    ry = wrap_angle(h + lat if direction > 0 else h + np.pi - lat)
    return cls, dims, x, z, ry


def _pedestrian_path(rng, road, side, kind, t, s_lo, s_hi):
    """(cls, dims, x, z, ry) of a pedestrian walking or standing on ``side``'s sidewalk."""
    T = len(t)
    cls = "Pedestrian"
    dims = _sample_dims(rng, cls)
    edge = abs(road.edge(side))
    o = side * (edge + rng.uniform(1.1, max(1.2, road.sidewalk - 0.5)))
    s = rng.uniform(s_lo, s_hi)
    if kind == "walking":
        v = rng.uniform(0.8, 1.8) * rng.choice([-1.0, 1.0])
        ss = s + v * t
        oo = np.full(T, o)
        x, z, h = road_to_world(road, ss, oo)
        ry = wrap_angle(h if v > 0 else h + np.pi)
    else:
        ss, oo = np.full(T, s), np.full(T, o)
        x, z, h = road_to_world(road, ss, oo)
        ry = wrap_angle(np.full(T, rng.uniform(-np.pi, np.pi)))
    return cls, dims, x, z, ry


def _cyclist_path(rng, road, side, t, s_lo, s_hi):
    """(cls, dims, x, z, ry) of a cyclist along the outer edge of a driving lane on ``side``."""
    cls = "Cyclist"
    dims = _sample_dims(rng, cls)
    v = rng.uniform(3.0, 7.0)
    o = side * (road.half_lanes * LANE_WIDTH - 0.7)
    s0 = rng.uniform(s_lo, s_hi)
    ss = s0 + side * v * t
    oo = np.full(len(t), o)
    x, z, h = road_to_world(road, ss, oo)
    ry = wrap_angle(h if side > 0 else h + np.pi)
    return cls, dims, x, z, ry


def _place_agents(rng, cfg, road, s_ego, o_ego, ex, ez, ego_yaw) -> list[Agent]:
    T = cfg.frames
    t = np.arange(T) / cfg.fps
    s_lo, s_hi = float(s_ego[0]) - 15.0, float(s_ego[-1]) + 80.0
    # the ego car's footprint: 4.6 x 1.9 m, centred 0.8 m behind the camera
    occupied = [_footprint_corners(ex - 0.8 * np.cos(ego_yaw), ez + 0.8 * np.sin(ego_yaw), ego_yaw, 4.6, 1.9, 0.5)]
    kinds = ["parked", "moving", "walking", "standing", "cycling"]
    probs = np.array([0.36, 0.28, 0.18, 0.08, 0.10])
    agents: list[Agent] = []
    tries = 0
    while len(agents) < cfg.n_objects and tries < cfg.n_objects * 60:
        tries += 1
        kind = str(rng.choice(kinds, p=probs))
        side = int(rng.choice([-1, 1]))
        if kind == "parked":
            path = _parked_path(rng, road, side, T, s_lo, s_hi)
            if path is None:
                continue
        elif kind == "moving":
            path = _moving_path(rng, cfg, road, side, t, s_ego, s_lo, s_hi)
        elif kind in ("walking", "standing"):
            path = _pedestrian_path(rng, road, side, kind, t, s_lo, s_hi)
        else:  # cycling
            path = _cyclist_path(rng, road, side, t, s_lo, s_hi)
        cls, dims, x, z, ry = path
        ry = np.broadcast_to(np.asarray(ry, dtype=np.float64), (T,)).copy()
        fp = _footprint_corners(np.asarray(x, float), np.asarray(z, float), ry, dims[2], dims[1], 0.25)
        if _collides(fp, occupied):
            continue
        occupied.append(fp)
        colour = _car_colour(rng) if cls == "Car" else rng.uniform(0.15, 0.85, 3)
        agents.append(Agent(
            track_id=len(agents), cls=cls, kind=kind, dims=np.asarray(dims, dtype=np.float64),
            x=np.asarray(x, dtype=np.float64), z=np.asarray(z, dtype=np.float64), ry=ry,
            colour=colour, style=int(rng.integers(3)),
        ))
    return agents
