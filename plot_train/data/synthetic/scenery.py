"""The static scenery of a world as one mesh: road, lane markings, kerbs, sidewalks, verges,
facades, poles and trees, and the world's street furniture (``World.props``). World frame (see
world.py); texture coordinates in world metres. Scenery is background: instance id 0, no label.
"""

from __future__ import annotations

import numpy as np

from plot_train.data.synthetic import shapes as S
from plot_train.data.synthetic.world import KERB_HEIGHT, LANE_WIDTH, Road, World, road_to_world, yaw_matrix


def _strip(road: Road, s: np.ndarray, o0: float, o1: float, y0: float, y1: float, tex: int, colour) -> S.Mesh:
    """A ribbon along the road between offsets o0 -> o1 at heights y0 -> y1 (a flat or vertical strip)."""
    x0, z0, _ = road_to_world(road, s, np.full_like(s, o0))
    x1, z1, _ = road_to_world(road, s, np.full_like(s, o1))
    n = len(s)
    v = np.concatenate([np.stack([x0, np.full(n, y0), z0], 1), np.stack([x1, np.full(n, y1), z1], 1)])
    i = np.arange(n - 1)
    f = np.concatenate([np.stack([i, i + 1, n + i + 1], 1), np.stack([i, n + i + 1, n + i], 1)])
    m = S.make_mesh(v, f, tex, colour)
    if y0 != y1 and o0 == o1:
        # vertical strip: u along the road (s), v height, so the texture does not stretch on curves
        uv = np.zeros((len(f), 3, 2))
        sv = np.concatenate([s, s])
        yv = v[:, 1]
        uv[..., 0] = sv[f]
        uv[..., 1] = yv[f]
        m.uv = uv
    return m


def _dashes(road: Road, s_all: np.ndarray, o: float, width: float, dash: float, gap: float, colour) -> list[S.Mesh]:
    out = []
    start = float(s_all[0])
    period = dash + gap
    k0 = int(np.ceil(start / period))
    for k in range(k0, int(s_all[-1] // period)):
        s = np.linspace(k * period, k * period + dash, 3)
        out.append(_strip(road, s, o - width / 2, o + width / 2, -0.01, -0.01, S.TEX_PAINT, colour))
    return out


def build_scenery(world: World) -> S.Mesh:
    """All static geometry of ``world`` (deterministic from ``world.scenery_seed``)."""
    road = world.road
    rng = np.random.default_rng(np.random.SeedSequence([world.scenery_seed, 0x5CE]))
    s = np.arange(0.0, road.length + 1e-9, 2.0)
    if s[-1] < road.length:
        s = np.append(s, road.length)
    parts: list[S.Mesh] = []
    el, er = road.edge(-1), road.edge(1)
    asphalt = np.array([0.33, 0.33, 0.35]) * rng.uniform(0.85, 1.15)
    parts.append(_strip(road, s, el, er, 0.0, 0.0, S.TEX_ASPHALT, asphalt))
    white = (0.92, 0.92, 0.9)
    hl = road.half_lanes * LANE_WIDTH
    parts += _dashes(road, s, 0.0, 0.15, 3.0, 6.0, (0.95, 0.85, 0.3) if rng.random() < 0.3 else white)
    if road.half_lanes > 1:
        for o in (-LANE_WIDTH, LANE_WIDTH):
            parts += _dashes(road, s, o, 0.12, 3.0, 9.0, white)
    for o in (-hl, hl):
        parts.append(_strip(road, s, o - 0.07 * np.sign(o), o + 0.07 * np.sign(o), -0.01, -0.01, S.TEX_PAINT, white))
    side_col = np.array([0.62, 0.6, 0.57]) * rng.uniform(0.9, 1.1)
    grass_col = np.array([0.3, 0.42, 0.2]) * rng.uniform(0.8, 1.2)
    for side, e in ((-1, el), (1, er)):
        sw = e + side * road.sidewalk
        parts.append(_strip(road, s, e, e, 0.0, -KERB_HEIGHT, S.TEX_KERB, (0.7, 0.7, 0.68)))
        parts.append(_strip(road, s, e, sw, -KERB_HEIGHT, -KERB_HEIGHT, S.TEX_SIDEWALK, side_col))
        parts.append(_strip(road, s, sw, sw + side * 60.0, -KERB_HEIGHT, -KERB_HEIGHT, S.TEX_GRASS, grass_col))
        parts += _facades(rng, road, side, sw + side * road.setback, world.keep_out)
        parts += _poles_and_trees(rng, road, side, e, world.keep_out)
    if world.props is not None:
        parts += _props(rng, world.props)
    return S.concat(parts)


def _props(rng: np.random.Generator, props: np.ndarray) -> list[S.Mesh]:
    """Meshes of street furniture rows (x, z, kind, radius, height) standing on the road plane
    (kind: index in dense.PROP_KINDS, 0 tree: trunk and a crown above car height; 1 post; 2 bush)."""
    out = []
    for x, z, kind, r, h in props:
        base = np.array([x, 0.0, z])
        if int(kind) == 0:
            out.append(S.cylinder(base + [0, -h / 2, 0], r, h / 2, axis=1, sides=8, tex=S.TEX_BARK,
                                  colour=np.array([0.35, 0.25, 0.18]) * rng.uniform(0.8, 1.2)))
            c = float(rng.uniform(1.0, 2.0))
            # the crown's lowest point stays above h - 0.1 c >= 2.4 m: over any car or pedestrian
            out.append(S.blob(base + [0, -h - c * 0.8, 0], (c, c * 0.9, c), tex=S.TEX_FOLIAGE,
                              colour=np.array([0.2, 0.45, 0.15]) * rng.uniform(0.7, 1.3)))
        elif int(kind) == 2:
            out.append(S.blob(base + [0, -h / 2, 0], (r, h / 2, r), tex=S.TEX_FOLIAGE,
                              colour=np.array([0.22, 0.4, 0.16]) * rng.uniform(0.7, 1.3)))
        else:
            out.append(S.cylinder(base + [0, -h / 2, 0], r, h / 2, axis=1, sides=6, tex=S.TEX_METAL,
                                  colour=(0.45, 0.47, 0.5)))
            if rng.random() < 0.5:  # a sign plate at 2-2.6 m
                plate = S.prism(-0.35, 0.35, -0.35, 0.35, -0.03, 0.03, tex=S.TEX_PAINT, colour=rng.uniform(0.2, 0.9, 3))
                out.append(plate.transformed(yaw_matrix(rng.uniform(-np.pi, np.pi)), base + [0, -rng.uniform(2.0, 2.6), 0]))
    return out


def _blocked(keep_out, s0: float, s1: float, o0: float, o1: float) -> bool:
    """Whether a keep-out disc (s, o, r) touches the road-coordinate rectangle [s0, s1] x [o0, o1]."""
    if keep_out is None or not len(keep_out):
        return False
    lo, hi = min(o0, o1), max(o0, o1)
    s, o, r = keep_out[:, 0], keep_out[:, 1], keep_out[:, 2]
    return bool(np.any((s + r > s0) & (s - r < s1) & (o + r > lo) & (o - r < hi)))


def _facades(rng: np.random.Generator, road: Road, side: int, o_front: float, keep_out=None) -> list[S.Mesh]:
    """Blocks of buildings with gaps; each block a box whose front follows the road."""
    out = []
    s = float(rng.uniform(0.0, 10.0))
    while s < road.length:
        length = float(rng.uniform(8.0, 30.0))
        depth_draw = rng.random()
        if depth_draw < 0.8 and not _blocked(keep_out, s, s + length, o_front, o_front + side * 12.0):
            ss = np.linspace(s, min(s + length, road.length), max(2, int(length // 3) + 1))
            height = float(rng.uniform(5.0, 18.0))
            depth = float(rng.uniform(6.0, 12.0))
            col = np.array([0.75, 0.55, 0.45]) * rng.uniform(0.6, 1.2, 3)
            col = np.clip(col, 0.1, 1.0)
            o_back = o_front + side * depth
            y_top = -KERB_HEIGHT - height
            parts = [
                _strip(road, ss, o_front, o_front, -KERB_HEIGHT, y_top, S.TEX_FACADE, col),  # front
                _strip(road, ss, o_front, o_back, y_top, y_top, S.TEX_KERB, col * 0.7),  # roof
            ]
            for se in (ss[:1], ss[-1:]):  # end walls
                x0, z0, _ = road_to_world(road, np.repeat(se, 2), np.array([o_front, o_back]))
                v = np.array([[x0[0], -KERB_HEIGHT, z0[0]], [x0[1], -KERB_HEIGHT, z0[1]],
                              [x0[1], y_top, z0[1]], [x0[0], y_top, z0[0]]])
                parts.append(S.make_mesh(v, [[0, 1, 2], [0, 2, 3]], S.TEX_FACADE, col * 0.85))
            out += parts
        s += length + float(rng.uniform(0.0, 12.0) if rng.random() < 0.5 else 0.0)
    return out


def _poles_and_trees(rng: np.random.Generator, road: Road, side: int, edge: float, keep_out=None) -> list[S.Mesh]:
    out = []
    o = edge + side * 0.4
    s = float(rng.uniform(0.0, 15.0))
    while s < road.length:
        x, z, h = road_to_world(road, np.array([s]), np.array([o]))
        base = np.array([x[0], -KERB_HEIGHT, z[0]])
        kind_draw = rng.random()
        if _blocked(keep_out, s - 2.5, s + 2.5, o - 2.5, o + 2.5):
            s += float(rng.uniform(8.0, 30.0))
            continue
        if kind_draw < 0.45:  # pole (street light / sign)
            height = float(rng.uniform(4.0, 8.0))
            out.append(S.cylinder(base + [0, -height / 2, 0], 0.08, height / 2, axis=1, sides=6,
                                  tex=S.TEX_METAL, colour=(0.45, 0.47, 0.5)))
            if rng.random() < 0.4:  # a sign plate
                R = yaw_matrix(h[0] + np.pi / 2)
                plate = S.prism(-0.3, 0.3, -0.3, 0.3, -0.02, 0.02, tex=S.TEX_PAINT, colour=rng.uniform(0.2, 0.9, 3))
                out.append(plate.transformed(R, base + [0, -2.3, 0]))
        else:  # tree: trunk + crown
            trunk_h = float(rng.uniform(2.6, 3.6))
            out.append(S.cylinder(base + [0, -trunk_h / 2, 0], 0.15, trunk_h / 2, axis=1, sides=6,
                                  tex=S.TEX_BARK, colour=(0.35, 0.25, 0.18)))
            r = float(rng.uniform(1.2, 2.4))
            out.append(S.blob(base + [0, -trunk_h - r * 0.8, 0], (r, r * 0.9, r), tex=S.TEX_FOLIAGE,
                              colour=np.array([0.2, 0.45, 0.15]) * rng.uniform(0.7, 1.3)))
        s += float(rng.uniform(8.0, 30.0))
    return out
