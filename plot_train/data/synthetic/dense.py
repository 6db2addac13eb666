"""The ``dense`` scene: KITTI-like traffic around the ego path (``WorldConfig.scene = "dense"``).

What it places (world frame and road coordinates as in :mod:`plot_train.data.synthetic.world`):
    * rows of parked cars along both kerbs: rows of ``ROW_CARS`` cars, bumper gaps ``BUMPER_GAP``,
      ``ROW_GAP`` m of kerb between rows, a tree pit or planter bounding most rows of aligned bays,
      mostly facing the direction of their side's traffic, some the other way; angled bays on some
      streets; now and then a car double-parked in the outer lane;
    * a junction ahead on most streets: a queue of stopped cars before it in the ego direction
      (and on the oncoming side beyond it), staggered left / right within the lane
      (``QUEUE_STAGGER``), cars and cyclists crossing it; no parking and no facades at its mouth;
    * oncoming platoons (``PLATOON_GAP`` m apart), a leader in the ego lane, traffic in the
      neighbouring lane;
    * pedestrians (mostly alone, some in groups of 2-3, walking or standing) on the sidewalks,
      beside the parked rows on the road (``PED_AT_CAR``: at a car door, loading) or crossing the
      road (``PED_CROSSING``: on the junction's crosswalk when it is near, else mid-block), and
      cyclists along the lane edge, placed where the ego camera sees them at KITTI's distances;
    * street furniture in the parking strips (:data:`PROP_KINDS`): trees in pits and lamp / sign
      posts in the gaps between parked cars and between rows, the partial occluders of real kerbs.
      They are scenery, not objects: ``World.props`` (rendered as background, never labeled), so a
      car behind one loses visible fraction and its occlusion level counts it.

Distances: objects that are not parked are placed relative to where the ego camera is at a
random frame ("seen at distance d ahead at frame t"): pedestrians at a lognormal d with median
``PED_MEDIAN_M`` (KITTI's pedestrians: median depth 14.7 m, median 2D height 88 px at 375 rows;
59 / 24 / 15 % at occlusion level 0 / 1 / 2; tests/synthetic/test_synth_dense.py checks the
resulting figures). Occlusion levels are not placed but measured: visible fraction f of each
object in the instance map (annotate.py; dense rule 0 if f >= 0.9, 1 if f >= 0.65, else 2, f < 0.1
DontCare: config.OCCLUSION_RULES); the constants above are what moves them, chosen by measurement
(docs/bench/synthetic.md, "The dense scene"). Every path is rejected when
its footprint overlaps an earlier one or the ego car at any frame (separating-axis test), so no
two solids interpenetrate. ``WorldConfig.density`` scales every count.
"""

from __future__ import annotations

import numpy as np

from plot_train.data.synthetic.world import (
    LANE_WIDTH,
    Agent,
    Road,
    _car_colour,
    _collides,
    _footprint_corners,
    _grad,
    _sample_dims,
    road_to_world,
)
from plot_train.geometry.rotations import wrap_angle

PED_GROUPS = 4.0  # mean number of pedestrian groups per sequence (Poisson)
PED_CROSSING = 0.15  # chance that a pedestrian group is crossing the road
PED_AT_CAR = 0.5  # chance that a pedestrian group off the crosswalk stands / walks beside a parked row
PED_MEDIAN_M = 5.0  # median distance ahead at which pedestrians are placed (see module docstring)
JUNCTION_CLEAR = 9.0  # m of road on each side of a junction's centre without parking or queue
EGO_SPEED_FACTOR = 0.45  # city traffic: the ego drives at 0.45x the classic profile (0-6.75 m/s)
# street furniture in the parking strip: kind -> (probability, radius range m, height range m); a
# tree's height is its trunk's (crown above), a bush is a planter / hedge piece, a pole a lamp or sign post
PROP_KINDS = {"tree": (0.4, (0.15, 0.35), (2.6, 3.6)), "pole": (0.25, (0.06, 0.15), (3.5, 7.0)),
              "bush": (0.35, (0.35, 0.7), (0.8, 1.3))}
QUEUE_STAGGER = (0.1, 0.45)  # m off the lane centre, alternating sides, of each car in a queue
ONCOMING_MEDIAN_M = 40.0  # median distance ahead at which an oncoming platoon is seen (random frame)
LEADER_GAP = (10.0, 40.0)  # m from the ego camera to the leader in its lane
NEIGHBOUR_GAP = (10.0, 45.0)  # m ahead of or behind the ego camera of the car in the neighbouring lane
PLATOON_GAP = (2.0, 9.0)  # m bumper to bumper in a moving platoon (city speeds)
BUMPER_GAP = (0.6, 2.5)  # m between the bumpers of neighbours in a row of aligned bays
ROW_CARS = (4, 9)  # cars per parked row: integers in [4, 9)
ROW_GAP = (8.0, 36.0)  # m of kerb between parked rows (scaled by 1 / density)
ROW_END_PROP = 0.8  # chance of a tree or planter just before / after a row of aligned bays
PROP_IN_GAP = 0.9  # chance of a prop in a bumper gap wide enough for it (>= 1.0 m)
PROP_SPACING = (4.0, 10.0)  # m between props along a parking strip's empty stretches (between rows)


def dense_road(rng: np.random.Generator, road: Road) -> Road:
    """The road with dense-scene kerbs: parking on most sides (aligned mostly, some angled bays)."""
    styles, widths = [], []
    for _ in range(2):
        st = str(rng.choice(["none", "aligned", "angled"], p=[0.15, 0.7, 0.15]))
        styles.append(st)
        widths.append({"none": 0.0, "aligned": 2.3, "angled": 4.6}[st])
    road.park_style = (styles[0], styles[1])
    road.park_width = (widths[0], widths[1])
    return road


def junction_keep_out(road: Road, s_j: float) -> np.ndarray:
    """(M, 3) keep-out discs (s, o, radius) that clear facades, poles and trees at a junction's mouths."""
    rows = []
    for side in (-1, 1):
        o0 = abs(road.edge(side))
        for o in np.arange(o0, o0 + road.sidewalk + road.setback + 25.0, 4.0):
            rows.append((s_j, side * o, 7.5))
    return np.array(rows, float)


def _path(road: Road, ss, oo, backwards: bool, T: int, yaw_jitter: float = 0.0):
    """World (x, z, ry) of a path given in road coordinates; ``backwards`` turns the object around."""
    ss = np.broadcast_to(np.asarray(ss, float), (T,)).copy()
    oo = np.broadcast_to(np.asarray(oo, float), (T,)).copy()
    x, z, h = road_to_world(road, ss, oo)
    moving = np.ptp(ss) > 0.05 or np.ptp(oo) > 0.05
    lat = np.arctan2(_grad(oo), np.maximum(np.abs(_grad(ss)), 1e-3)) if moving else np.zeros(T)
    ry = h - lat + np.pi if backwards else h + lat
    return x, z, wrap_angle(ry + yaw_jitter)


def _prop(rng, road, s, o, T, kind=None, r_max=np.inf):
    """A street-furniture candidate ("Prop", kind, (height, 2 r, 2 r), x, z, ry) at road (s, o), of
    radius at most ``r_max`` m (a kind too wide for it is replaced by a post)."""
    if kind is None:
        kinds = list(PROP_KINDS)
        kind = str(rng.choice(kinds, p=[PROP_KINDS[k][0] for k in kinds]))
    if PROP_KINDS[kind][1][0] > r_max:
        kind = "pole"
    _, (r0, r1), (h0, h1) = PROP_KINDS[kind]
    r, h = float(rng.uniform(r0, max(r0, min(r1, r_max)))), float(rng.uniform(h0, h1))
    return ("Prop", kind, np.array([h, 2 * r, 2 * r]), *_path(road, s, o, False, T))


def _strip_props(rng, road, side, T, s0, s1, s_j):
    """Props every PROP_SPACING m along the parking strip of ``side`` between arc lengths s0 and s1."""
    edge = abs(road.edge(side))
    out = []
    s = s0 + float(rng.uniform(*PROP_SPACING)) / 2
    while s < s1 - 1.0:
        if abs(s - s_j) > JUNCTION_CLEAR:
            out.append(_prop(rng, road, s, side * (edge - rng.uniform(0.5, 1.3)), T))
        s += float(rng.uniform(*PROP_SPACING))
    return out


def _parked_rows(rng, road, side, T, s_lo, s_hi, s_j, density):
    """Candidates (cls, kind, dims, x, z, ry) of the parked cars along ``side``'s kerb and of the
    street furniture in the gaps of their rows and between rows (cls "Prop")."""
    style = road.park_style[0 if side < 0 else 1]
    if style == "none":
        return []
    edge = abs(road.edge(side))
    out = []
    s = s_lo + float(rng.uniform(0.0, 15.0))
    out += _strip_props(rng, road, side, T, s_lo, s, s_j)
    # on the left kerb most cars face the oncoming direction (they parked from that lane)
    usual_back = side < 0
    while s < s_hi:
        n_row = int(rng.integers(*ROW_CARS))
        if style == "aligned" and rng.random() < ROW_END_PROP:  # the tree pit / planter that bounds the bay
            out.append(_prop(rng, road, s - 1.1 - rng.uniform(0.0, 1.0), side * (edge - rng.uniform(0.7, 1.4)), T,
                             str(rng.choice(["tree", "bush"]))))
        for _ in range(n_row):
            dims = _sample_dims(rng, "Car")
            prop_at = None
            if style == "aligned":
                s += dims[2] / 2
                o = side * (edge - 1.15 + rng.uniform(-0.5, 0.3))
                back = usual_back != (rng.random() < 0.15)
                jitter = np.deg2rad(rng.normal(0.0, 4.0))
                gap = rng.uniform(*BUMPER_GAP)
                step = dims[2] / 2 + gap
                if gap >= 1.0 and rng.random() < PROP_IN_GAP:
                    prop_at = s + dims[2] / 2 + gap / 2
            else:
                s += 1.5
                o = side * (edge - 2.3)
                back = rng.random() < 0.5
                jitter = side * np.deg2rad(rng.uniform(35, 60)) * (-1 if back else 1)
                step = rng.uniform(1.2, 2.0)
            if abs(s - s_j) > JUNCTION_CLEAR and s < s_hi and rng.random() < density:
                out.append(("Car", "parked", dims, *_path(road, s, o, back, T, jitter)))
            if prop_at is not None and abs(prop_at - s_j) > JUNCTION_CLEAR:
                # sized to fit the gap with the cars' clearance, so it never pushes the next car out
                out.append(_prop(rng, road, prop_at, side * (edge - rng.uniform(0.6, 1.4)), T,
                                 r_max=(gap - 2 * 0.1 - 2 * 0.05) / 2 - 0.02))
            s += step
        if style == "aligned" and rng.random() < ROW_END_PROP:
            out.append(_prop(rng, road, s - step + dims[2] / 2 + 1.1 + rng.uniform(0.0, 1.0),
                             side * (edge - rng.uniform(0.7, 1.4)), T, str(rng.choice(["tree", "bush"]))))
        s_next = s + float(rng.uniform(*ROW_GAP)) / max(density, 0.2)
        out += _strip_props(rng, road, side, T, s + 1.0, min(s_next, s_hi) - 1.0, s_j)
        s = s_next
    return out


def _double_parked(rng, road, T, s_lo, s_hi):
    """One or two cars stopped in the outer lane beside a parked row (hazard lights on)."""
    out = []
    for _ in range(int(rng.integers(1, 3))):
        side = int(rng.choice([-1, 1]))
        if road.park_style[0 if side < 0 else 1] == "none":
            continue
        dims = _sample_dims(rng, "Car")
        o = side * (road.half_lanes * LANE_WIDTH - 1.1)
        out.append(("Car", "parked", dims, *_path(road, rng.uniform(s_lo, s_hi), o, side < 0, T,
                                                  np.deg2rad(rng.normal(0, 4)))))
    return out


def _queue(rng, road, T, s_front, direction, s_stop, n_max):
    """Cars stopped one behind the other in lanes of ``direction`` (+1 ego, -1 oncoming) from
    ``s_front`` backwards (in their driving sense) until ``s_stop`` or ``n_max`` cars."""
    out = []
    for lane in range(road.half_lanes):
        s = s_front
        o = direction * LANE_WIDTH * (lane + 0.5)
        sign = float(rng.choice([-1.0, 1.0]))
        for _ in range(int(rng.integers(1, n_max + 1))):
            dims = _sample_dims(rng, "Car")
            s -= direction * dims[2] / 2
            if (s - s_stop) * direction < dims[2] / 2:
                break
            # waiting cars stagger within their lane (left / right of the one ahead): the one
            # behind stays partly visible, as in real queues
            sign = -sign
            o_k = o + sign * rng.uniform(*QUEUE_STAGGER)
            out.append(("Car", "queued", dims, *_path(road, s, o_k, direction < 0, T,
                                                      np.deg2rad(rng.normal(0, 2.5)))))
            s -= direction * (dims[2] / 2 + rng.uniform(1.5, 3.5))
    return out


def _crossing(rng, road, t, s_j):
    """Cars and cyclists driving across the junction at ``s_j`` (a side road perpendicular to ours)."""
    out = []
    T = len(t)
    for _ in range(int(rng.integers(1, 4))):
        cls = "Car" if rng.random() < 0.75 else "Cyclist"
        dims = _sample_dims(rng, cls)
        d = int(rng.choice([-1, 1]))  # +1: from left to right (growing o)
        v = rng.uniform(4.0, 10.0) if cls == "Car" else rng.uniform(3.0, 6.0)
        lane = s_j + (-1.75 if d > 0 else 1.75)
        o0 = -d * rng.uniform(0.0, 45.0)
        oo = o0 + d * v * t
        ss = np.full(T, lane)
        x, z, h = road_to_world(road, ss, oo)
        # our road's heading turned by +pi/2 points along +o (to the right): yaw h + d pi / 2
        ry = wrap_angle(h + d * np.pi / 2)
        out.append((cls, "crossing" if cls == "Car" else "cycling", dims, x, z, ry))
    return out


def _seen_at(rng, s_ego, median, sigma, lo, hi):
    """Arc length of a point the ego camera sees ``d`` m ahead at a random frame (lognormal d)."""
    k = int(rng.integers(len(s_ego)))
    d = float(np.clip(median * np.exp(sigma * rng.standard_normal()), lo, hi))
    return float(s_ego[k]) + d, k


def _pedestrians(rng, road, t, s_ego, s_j):
    """A group of 1-3 pedestrians on a sidewalk, or on the junction's crosswalk."""
    T = len(t)
    out = []
    s_c, k = _seen_at(rng, s_ego, PED_MEDIAN_M, 0.45, 4.0, 60.0)
    n = int(rng.choice([1, 2, 3], p=[0.8, 0.15, 0.05]))
    if rng.random() < PED_CROSSING:
        # crossing the road: on the junction's crosswalk when the junction is near where the camera
        # sees the group, else mid-block (between parked cars), so crossers keep KITTI's distances
        s_x = s_j - JUNCTION_CLEAR + 2.0 if s_j is not None and abs(s_j - JUNCTION_CLEAR - s_c) < 10.0 else s_c
        d = int(rng.choice([-1, 1]))
        v = rng.uniform(0.9, 1.6)
        half = abs(road.edge(1)) + 2.0
        o0 = -d * half + d * rng.uniform(0.0, 2 * half)
        for i in range(n):
            dims = _sample_dims(rng, "Pedestrian")
            ss = np.full(T, s_x + 0.9 * i)
            oo = np.clip(o0 + d * v * (t - t[k]) + rng.uniform(-0.4, 0.4), -half - 3, half + 3)
            x, z, h = road_to_world(road, ss, oo)
            out.append(("Pedestrian", "walking", dims, x, z, wrap_angle(h + d * np.pi / 2)))
        return out
    side = int(rng.choice([-1, 1]))
    edge = abs(road.edge(side))
    at_car = road.park_style[0 if side < 0 else 1] != "none" and rng.random() < PED_AT_CAR
    walking = rng.random() < (0.3 if at_car else 0.7)
    v = rng.uniform(0.8, 1.7) * rng.choice([-1.0, 1.0]) if walking else 0.0
    if at_car:  # on the road beside the parked row (at a car door, loading, walking to a car)
        o_c = edge - road.park_width[0 if side < 0 else 1] - rng.uniform(0.35, 0.8)
        n = min(n, 2)
        v *= 0.5
    else:
        o_c = edge + rng.uniform(0.8, max(0.9, road.sidewalk - 0.6))
    for i in range(n):
        dims = _sample_dims(rng, "Pedestrian")
        ss = s_c + 1.0 * i + v * (t - t[k])
        oo = side * (o_c + rng.uniform(-0.35, 0.35) + (0.6 * (i % 2) if n > 1 else 0.0))
        x, z, ry = _path(road, ss, oo, v < 0, T)
        if not walking:
            ry = wrap_angle(np.full(T, rng.uniform(-np.pi, np.pi)))
        out.append(("Pedestrian", "walking" if walking else "standing", dims, x, z, ry))
    return out


def _cyclist(rng, road, t, s_ego):
    """A cyclist along the outer edge of a lane, seen 8-45 m ahead at a random frame."""
    side = int(rng.choice([-1, 1]))
    s_c, k = _seen_at(rng, s_ego, 20.0, 0.5, 6.0, 50.0)
    v = rng.uniform(3.0, 7.0)
    ss = s_c + side * v * (t - t[k])
    o = side * (road.half_lanes * LANE_WIDTH - 0.7)
    return [("Cyclist", "cycling", _sample_dims(rng, "Cyclist"), *_path(road, ss, o, side < 0, len(t)))]


def _traffic(rng, road, t, s_ego, o_ego):
    """Moving cars: an oncoming platoon, a leader in the ego lane, traffic in the neighbouring lane."""
    T = len(t)
    out = []
    if rng.random() < 0.75:  # oncoming platoon
        lane = int(rng.integers(road.half_lanes))
        v = rng.uniform(5.0, 13.0)
        s_c, k = _seen_at(rng, s_ego, ONCOMING_MEDIAN_M, 0.4, 10.0, 60.0)
        s = 0.0
        for _ in range(int(rng.integers(1, 4))):
            dims = _sample_dims(rng, "Car")
            ss = s_c + s - v * (t - t[k])
            o = -LANE_WIDTH * (lane + 0.5) + rng.uniform(-0.4, 0.4)
            out.append(("Car", "moving", dims, *_path(road, ss, o, True, T)))
            s += dims[2] + rng.uniform(*PLATOON_GAP)
    if rng.random() < 0.5:  # a leader in the ego lane at a slowly varying gap
        dims = _sample_dims(rng, "Car")
        gap = rng.uniform(*LEADER_GAP) + 2.5 * np.sin(t * rng.uniform(0.1, 0.4) + rng.uniform(0, 6))
        out.append(("Car", "moving", dims, *_path(road, s_ego + gap, o_ego, False, T)))
    if road.half_lanes > 1 and rng.random() < 0.8:  # the neighbouring lane, faster or slower than us
        dims = _sample_dims(rng, "Car")
        v_rel = rng.uniform(-3.0, 3.0)
        gap = rng.uniform(*NEIGHBOUR_GAP) * rng.choice([-1.0, 1.0])
        lane_o = LANE_WIDTH * 1.5 if o_ego[0] < LANE_WIDTH else LANE_WIDTH * 0.5
        out.append(("Car", "moving", dims, *_path(road, s_ego + gap + v_rel * t, lane_o, False, T)))
    return out


def _candidates(rng, cfg, road, t, s_ego, o_ego, s_j):
    """Every candidate path of a dense scene, in placement order (the fixed ones first)."""
    T = len(t)
    dens = cfg.density
    s_lo, s_hi = float(s_ego[0]) - 10.0, float(s_ego[-1]) + 75.0
    cands = []
    for side in (1, -1):
        cands += _parked_rows(rng, road, side, T, s_lo, s_hi - 40.0, s_j if s_j is not None else -1e9, dens)
    if s_j is not None:
        cands += _queue(rng, road, T, s_j - JUNCTION_CLEAR, +1, float(s_ego[-1]) + 7.0, int(round(3 * dens)))
        if rng.random() < 0.5:
            cands += _queue(rng, road, T, s_j + JUNCTION_CLEAR, -1, s_j + 40.0, int(round(3 * dens)))
        cands += _crossing(rng, road, t, s_j)
    if rng.random() < 0.6:
        cands += _double_parked(rng, road, T, s_lo + 20.0, s_hi - 20.0)
    cands += _traffic(rng, road, t, s_ego, o_ego)
    for _ in range(int(rng.poisson(PED_GROUPS * dens))):
        cands += _pedestrians(rng, road, t, s_ego, s_j)
    for _ in range(int(rng.poisson(1.2 * dens))):
        cands += _cyclist(rng, road, t, s_ego)
    return cands


def place_dense_agents(rng, cfg, road, s_ego, o_ego, ex, ez, ego_yaw, s_j) -> tuple[list[Agent], np.ndarray]:
    """The agents of a dense scene (module docstring), none overlapping another or the ego car,
    and its street furniture.

    ``s_ego`` / ``o_ego`` (T,) are the ego camera's road coordinates, ``ex, ez, ego_yaw`` its world
    pose; ``s_j`` the junction's arc length (None: no junction). Returns (agents, props): props
    (M, 5) rows (x, z, kind index in PROP_KINDS, radius m, height m), world frame, ground y = 0.
    """
    T = cfg.frames
    t = np.arange(T) / cfg.fps
    occupied = [_footprint_corners(ex - 0.8 * np.cos(ego_yaw), ez + 0.8 * np.sin(ego_yaw), ego_yaw, 4.6, 1.9, 0.5)]
    agents: list[Agent] = []
    props = []
    kinds = list(PROP_KINDS)
    for cls, kind, dims, x, z, ry in _candidates(rng, cfg, road, t, s_ego, o_ego, s_j):
        x, z = np.asarray(x, float), np.asarray(z, float)
        ry = np.broadcast_to(np.asarray(ry, float), (T,)).copy()
        # parked cars keep 0.1 m (their bumper gaps are drawn from 0.6 m), moving ones 0.25 m
        margin = 0.1 if kind == "parked" else {"Car": 0.25, "Prop": 0.05}.get(cls, 0.15)
        fp = _footprint_corners(x, z, ry, dims[2], dims[1], margin)
        if cls == "Prop":
            if not _collides(fp, occupied):
                occupied.append(fp)
                props.append((x[0], z[0], kinds.index(kind), dims[1] / 2, dims[0]))
            continue
        colour = _car_colour(rng) if cls == "Car" else rng.uniform(0.15, 0.85, 3)
        style = int(rng.integers(3))
        if _collides(fp, occupied):
            continue
        occupied.append(fp)
        agents.append(Agent(track_id=len(agents), cls=cls, kind=kind, dims=np.asarray(dims, float), x=x, z=z,
                            ry=ry, colour=colour, style=style))
    return agents, np.array(props, float).reshape(-1, 5)
