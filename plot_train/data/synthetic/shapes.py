"""Triangle meshes of the world's solids, with per-face colour, texture and texture coordinates.

Convention (object frame, KITTI's): origin at the centre of the box's bottom face, x along the
length l, y down (the object spans y in [-h, 0]), z along the width w. Each object's mesh
spans exactly x in [-l/2, l/2], y in [-h, 0], z in [-w/2, w/2], so its KITTI box is tight.
Texture coordinates are metres on the face's dominant plane in the *object* (or world, for the
static scenery) frame, so texture is fixed to the surface and moves with it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# texture ids (rows of the texture atlas, see textures.py)
TEX_ASPHALT, TEX_SIDEWALK, TEX_KERB, TEX_FACADE, TEX_PAINT, TEX_BARK, TEX_FOLIAGE = 0, 1, 2, 3, 4, 5, 6
TEX_METAL, TEX_CARPAINT, TEX_GLASS, TEX_TYRE, TEX_CLOTH, TEX_SKIN, TEX_GRASS = 7, 8, 9, 10, 11, 12, 13
N_TEXTURES = 14


@dataclass
class Mesh:
    """Triangles with per-face attributes. Length rule: len(faces) == len(tex) == len(colour) == len(uv).

    vertices (V, 3) float, faces (F, 3) int, tex (F,) int texture id, colour (F, 3) RGB in [0, 1],
    uv (F, 3, 2) texture coordinates in metres of the three corners of each face.
    """

    vertices: np.ndarray
    faces: np.ndarray
    tex: np.ndarray
    colour: np.ndarray
    uv: np.ndarray

    @staticmethod
    def empty() -> Mesh:
        return Mesh(np.zeros((0, 3)), np.zeros((0, 3), np.int64), np.zeros(0, np.int64), np.zeros((0, 3)),
                    np.zeros((0, 3, 2)))

    def transformed(self, R: np.ndarray, t: np.ndarray) -> Mesh:
        """The mesh with vertices mapped by x -> R x + t (attributes and uv unchanged)."""
        return Mesh(self.vertices @ R.T + t, self.faces, self.tex, self.colour, self.uv)


def concat(meshes: list[Mesh]) -> Mesh:
    """One mesh holding all ``meshes`` (faces re-indexed)."""
    meshes = [m for m in meshes if len(m.faces)]
    if not meshes:
        return Mesh.empty()
    offs = np.cumsum([0] + [len(m.vertices) for m in meshes[:-1]])
    return Mesh(
        np.concatenate([m.vertices for m in meshes]),
        np.concatenate([m.faces + o for m, o in zip(meshes, offs)]),
        np.concatenate([m.tex for m in meshes]),
        np.concatenate([m.colour for m in meshes]),
        np.concatenate([m.uv for m in meshes]),
    )


def _planar_uv(vertices: np.ndarray, faces: np.ndarray, uv_offset=(0.0, 0.0)) -> np.ndarray:
    """Texture coordinates from the face's dominant axis: drop that axis, keep the other two (m)."""
    tri = vertices[faces]  # (F, 3, 3)
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    axis = np.argmax(np.abs(n), axis=1)
    keep = np.array([[1, 2], [0, 2], [0, 1]])[axis]  # (F, 2)
    uv = np.take_along_axis(tri, keep[:, None, :].repeat(3, 1), axis=2)
    return uv + np.asarray(uv_offset)


def make_mesh(vertices, faces, tex: int, colour, uv_offset=(0.0, 0.0)) -> Mesh:
    vertices = np.asarray(vertices, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    F = len(faces)
    return Mesh(vertices, faces, np.full(F, tex, np.int64), np.tile(np.asarray(colour, float), (F, 1)),
                _planar_uv(vertices, faces, uv_offset))


# Unit cube corner order used by ``prism``: index = 4*i + 2*j + k for x=i, y=j, z=k (0 = min, 1 = max).
_CUBE_FACES = np.array([
    [0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5],  # x = min, x = max
    [0, 4, 5], [0, 5, 1], [2, 3, 7], [2, 7, 6],  # y = min (top, y down), y = max (bottom)
    [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3],  # z = min, z = max
])


def prism(x0, x1, y0, y1, z0, z1, top_x=(0.0, 0.0), top_z=(0.0, 0.0), tex=TEX_METAL, colour=(0.5, 0.5, 0.5),
          uv_offset=(0.0, 0.0)) -> Mesh:
    """An axis-aligned box [x0, x1] x [y0, y1] x [z0, z1]; its top face (y = y0, y down) is inset by
    ``top_x`` = (from x0, from x1) and ``top_z`` metres, making a frustum (car cabins, torsos)."""
    v = []
    for i in (0, 1):
        for j in (0, 1):
            for k in (0, 1):
                x = (x0 + top_x[0]) if (i == 0 and j == 0) else (x1 - top_x[1]) if (i == 1 and j == 0) else (x0 if i == 0 else x1)
                z = (z0 + top_z[0]) if (k == 0 and j == 0) else (z1 - top_z[1]) if (k == 1 and j == 0) else (z0 if k == 0 else z1)
                v.append([x, y0 if j == 0 else y1, z])
    return make_mesh(v, _CUBE_FACES, tex, colour, uv_offset)


def cylinder(centre, radius, half_length, axis: int, sides: int = 8, tex=TEX_TYRE, colour=(0.1, 0.1, 0.1),
             uv_offset=(0.0, 0.0)) -> Mesh:
    """A closed ``sides``-gon prism around ``axis`` (0 = x, 1 = y, 2 = z) through ``centre``.

    The polygon is circumscribed-free: its vertices lie on the circle, so the extent along the
    two other axes is exactly +/- radius when ``sides`` is a multiple of 4.
    """
    a = np.arange(sides) * 2 * np.pi / sides
    ring = np.stack([np.cos(a), np.sin(a)], 1) * radius
    others = [i for i in range(3) if i != axis]
    v = np.zeros((2 * sides + 2, 3))
    for h, sgn in enumerate((-1.0, 1.0)):
        v[h * sides:(h + 1) * sides, axis] = sgn * half_length
        v[h * sides:(h + 1) * sides, others[0]] = ring[:, 0]
        v[h * sides:(h + 1) * sides, others[1]] = ring[:, 1]
    v[2 * sides, axis] = -half_length
    v[2 * sides + 1, axis] = half_length
    v += np.asarray(centre, float)
    f = []
    for i in range(sides):
        j = (i + 1) % sides
        f += [[i, j, sides + j], [i, sides + j, sides + i], [2 * sides, j, i], [2 * sides + 1, sides + i, sides + j]]
    return make_mesh(v, f, tex, colour, uv_offset)


def blob(centre, radii, tex=TEX_SKIN, colour=(0.8, 0.6, 0.5), uv_offset=(0.0, 0.0)) -> Mesh:
    """An octahedron-based ellipsoid-ish solid (26 vertices) with exact extents centre +/- radii."""
    g = np.stack(np.meshgrid([-1.0, 0.0, 1.0], [-1.0, 0.0, 1.0], [-1.0, 0.0, 1.0], indexing="ij"), -1).reshape(-1, 3)
    g = g[np.abs(g).sum(1) > 0]
    pts = g / np.linalg.norm(g, axis=1, keepdims=True)  # includes the six axis points: exact extents
    # faces by convex hull (26 points on the sphere): scipy is a project dependency
    from scipy.spatial import ConvexHull

    hull = ConvexHull(pts)
    f = hull.simplices.copy()
    v = pts * np.asarray(radii, float) + np.asarray(centre, float)
    return make_mesh(v, f, tex, colour, uv_offset)


# ------------------------------------------------------------------ object shapes (object frame)


def car_mesh(dims, colour, style: int = 0, uv_offset=(0.0, 0.0)) -> Mesh:
    """Body + tapered cabin + four wheels; extent exactly l x h x w (see module Convention)."""
    h, w, l = (float(d) for d in dims)  # noqa: E741 (KITTI names)
    wheel_r = min(0.33, 0.24 * h, 0.15 * l)
    body_bottom = -wheel_r * 0.9
    body_top = -0.55 * h
    colour = np.asarray(colour, float)
    parts = [prism(-l / 2, l / 2, body_top, body_bottom, -w / 2, w / 2, top_x=(0.05 * l, 0.02 * l),
                   tex=TEX_CARPAINT, colour=colour, uv_offset=uv_offset)]
    cab_len = (0.5, 0.58, 0.66)[style % 3] * l
    cab_back = -l / 2 + (0.18, 0.12, 0.08)[style % 3] * l
    parts.append(prism(cab_back, cab_back + cab_len, -h, body_top, -0.46 * w, 0.46 * w,
                       top_x=(0.12 * cab_len, 0.22 * cab_len), top_z=(0.06 * w, 0.06 * w),
                       tex=TEX_GLASS, colour=colour * 0.35 + 0.12, uv_offset=uv_offset))
    # wheels: their bottoms touch y = 0, their outer faces lie inside the body width
    for sx in (-1, 1):
        for sz in (-1, 1):
            cx = sx * (l / 2 - 0.2 * l)
            cz = sz * (w / 2 - 0.12)
            parts.append(cylinder((cx, -wheel_r, cz), wheel_r, 0.11, axis=2, sides=8, tex=TEX_TYRE,
                                  colour=(0.08, 0.08, 0.09), uv_offset=uv_offset))
    return concat(parts)


def pedestrian_mesh(dims, colour, style: int = 0, uv_offset=(0.0, 0.0)) -> Mesh:
    """Two legs (in stride along x), torso, arms and head; extent exactly l x h x w."""
    h, w, l = (float(d) for d in dims)  # noqa: E741 (KITTI names)
    colour = np.asarray(colour, float)
    head_r = 0.11 * h / 1.76
    hip = -0.47 * h
    shoulder = -0.82 * h
    legs = colour[::-1] * 0.6 + 0.1
    parts = [
        # legs: front and back foot reach x = +/- l/2 (the stride sets the box length)
        prism(-l / 2, -l / 2 + 0.22 * l, hip, 0.0, -0.2 * w, 0.05 * w, top_x=(0.3 * l, -0.1 * l), tex=TEX_CLOTH,
              colour=legs, uv_offset=uv_offset),
        prism(l / 2 - 0.22 * l, l / 2, hip, 0.0, -0.05 * w, 0.2 * w, top_x=(-0.1 * l, 0.3 * l), tex=TEX_CLOTH,
              colour=legs, uv_offset=uv_offset),
        prism(-0.2 * l, 0.2 * l, shoulder, hip + 0.02 * h, -0.3 * w, 0.3 * w, tex=TEX_CLOTH, colour=colour,
              uv_offset=uv_offset),
        # arms span the full width
        prism(-0.12 * l, 0.12 * l, shoulder, -0.5 * h, -w / 2, -0.3 * w, tex=TEX_CLOTH, colour=colour * 0.9,
              uv_offset=uv_offset),
        prism(-0.12 * l, 0.12 * l, shoulder, -0.5 * h, 0.3 * w, w / 2, tex=TEX_CLOTH, colour=colour * 0.9,
              uv_offset=uv_offset),
        blob((0.0, -h + head_r, 0.0), (head_r * 0.9, head_r, head_r * 0.85), tex=TEX_SKIN,
             colour=(0.85, 0.65, 0.52), uv_offset=uv_offset),
        prism(-0.05 * l, 0.05 * l, shoulder - 0.06 * h, shoulder, -0.05 * w, 0.05 * w, tex=TEX_SKIN,
              colour=(0.85, 0.65, 0.52), uv_offset=uv_offset),
    ]
    return concat(parts)


def cyclist_mesh(dims, colour, style: int = 0, uv_offset=(0.0, 0.0)) -> Mesh:
    """Bicycle (two wheels, frame, handlebar) + rider (legs, torso, head); extent exactly l x h x w."""
    h, w, l = (float(d) for d in dims)  # noqa: E741 (KITTI names)
    colour = np.asarray(colour, float)
    wheel_r = min(0.34, l / 4.4)
    head_r = 0.1 * h / 1.74
    frame_col = np.array([0.7, 0.1, 0.1]) if style % 2 else np.array([0.1, 0.1, 0.6])
    parts = [
        cylinder((-l / 2 + wheel_r, -wheel_r, 0.0), wheel_r, 0.02, axis=2, sides=12, tex=TEX_TYRE,
                 colour=(0.08, 0.08, 0.08), uv_offset=uv_offset),
        cylinder((l / 2 - wheel_r, -wheel_r, 0.0), wheel_r, 0.02, axis=2, sides=12, tex=TEX_TYRE,
                 colour=(0.08, 0.08, 0.08), uv_offset=uv_offset),
        prism(-l / 2 + wheel_r, l / 2 - wheel_r, -wheel_r - 0.35, -wheel_r - 0.25, -0.03, 0.03, tex=TEX_METAL,
              colour=frame_col, uv_offset=uv_offset),
        # handlebar spans the full width
        prism(l / 2 - wheel_r - 0.06, l / 2 - wheel_r + 0.02, -0.62 * h, -0.58 * h, -w / 2, w / 2, tex=TEX_METAL,
              colour=(0.2, 0.2, 0.2), uv_offset=uv_offset),
        prism(l / 2 - wheel_r - 0.06, l / 2 - wheel_r, -0.58 * h, -wheel_r, -0.03, 0.03, tex=TEX_METAL,
              colour=frame_col, uv_offset=uv_offset),
        # rider
        prism(-0.2 * l, 0.05 * l, -0.6 * h, -0.25 * h, -0.16 * w, 0.16 * w, tex=TEX_CLOTH,
              colour=colour[::-1] * 0.6 + 0.1, uv_offset=uv_offset),
        prism(-0.18 * l, 0.12 * l, -0.9 * h, -0.58 * h, -0.25 * w, 0.25 * w, top_x=(0.1 * l, -0.05 * l),
              tex=TEX_CLOTH, colour=colour, uv_offset=uv_offset),
        blob((-0.0 * l, -h + head_r, 0.0), (head_r * 0.9, head_r, head_r * 0.85), tex=TEX_SKIN,
             colour=(0.85, 0.65, 0.52), uv_offset=uv_offset),
    ]
    return concat(parts)


def object_mesh(cls: str, dims, colour, style: int = 0, uv_offset=(0.0, 0.0)) -> Mesh:
    """The mesh of an object of class ``cls`` in its object frame (exact KITTI extent)."""
    # KITTI's other classes borrow the nearest shape (their boxes stay exact)
    maker = {"Car": car_mesh, "Van": car_mesh, "Truck": car_mesh, "Tram": car_mesh, "Misc": car_mesh,
             "Pedestrian": pedestrian_mesh, "Person_sitting": pedestrian_mesh, "Person": pedestrian_mesh,
             "Cyclist": cyclist_mesh}.get(cls)
    if maker is None:
        raise ValueError(f"no synthetic shape for class {cls!r}")
    return maker(dims, colour, style, uv_offset)
