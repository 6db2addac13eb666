"""Ray-cast renderer (Open3D ``RaycastingScene``, CPU): RGB, metric depth and instance ids.

Convention:
    Pixel (row v, column u) looks along K^-1 (u, v, 1): integer pixel coordinates are pixel
    centres, so projecting a point with K gives the (u, v) of the pixel it lands in.
    ``depth`` is z along the camera axis in metres (the ray direction has z = 1 in the camera
    frame, and Open3D returns the hit distance in units of the direction's length), 0 = sky.
    ``instance`` is uint16: 0 = background and static scenery, track_id + 1 for objects.

Moving objects: a RaycastingScene is static once built, so every frame builds a new one from
the pre-built static arrays plus the objects' meshes posed for that frame (one geometry; the
hit primitive id indexes per-face tables of colour, texture, uv and instance). Building the BVH
costs a few ms per frame next to ~55 ms of ray casting at 1242 x 375 (docs/bench/synthetic.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from plot_train.data.synthetic import shapes as S
from plot_train.data.synthetic.scenery import build_scenery
from plot_train.data.synthetic.textures import TEXEL_SIZE, make_atlas, sample_strip, wrapped_strip
from plot_train.data.synthetic.world import World, yaw_matrix

SUN = np.array([-0.45, -0.8, 0.4]) / np.linalg.norm([-0.45, -0.8, 0.4])  # towards the sun (y down)
AMBIENT = 0.42


@dataclass
class RenderResult:
    """One rendered frame: rgb (H, W, 3) uint8, depth (H, W) float32 m (0 = sky), instance (H, W) uint16."""

    rgb: np.ndarray
    depth: np.ndarray
    instance: np.ndarray


@dataclass
class _Scratch:
    """Work planes of one resolution, reused from frame to frame (never handed out)."""

    rays: np.ndarray  # (N, 6) float32 origin + direction
    miss: np.ndarray  # (N,) bool
    prim: np.ndarray  # (N,) intp, hit face id (n_faces for a miss)
    table: np.ndarray  # (10, N) float32, the face table gathered per pixel
    u: np.ndarray  # (N,) float32
    v: np.ndarray
    tmp: np.ndarray
    fog: np.ndarray

    @classmethod
    def allocate(cls, n: int) -> _Scratch:
        f = lambda: np.empty(n, np.float32)  # noqa: E731
        return cls(np.empty((n, 6), np.float32), np.empty(n, bool), np.empty(n, np.intp),
                   np.empty((10, n), np.float32), f(), f(), f(), f())


def pixel_rays(K: np.ndarray, width: int, height: int) -> np.ndarray:
    """(H * W, 3) float32 camera-frame ray directions K^-1 (u, v, 1), row-major over (v, u)."""
    u, v = np.meshgrid(np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64))
    d = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(u)], -1)
    return d.reshape(-1, 3).astype(np.float32)


class Renderer:
    """Renders the frames of one ``World`` at ``world.config``'s resolution and intrinsics.

    One frame at a time: ``render`` reuses work planes between calls (not thread-safe).
    """

    def __init__(self, world: World, threads: int | None = None):
        import open3d as o3d  # heavy: imported only when rendering

        self._o3d = o3d
        self.world = world
        cfg = world.config
        self.K = cfg.K
        self.width, self.height = cfg.width, cfg.height
        self.threads = cfg.threads if threads is None else threads
        self.dirs = pixel_rays(self.K, self.width, self.height)
        rows = (np.arange(self.height, dtype=np.float32) / self.height)[:, None, None]
        self._sky = np.concatenate([0.55 + 0.25 * rows, 0.7 + 0.15 * rows, 0.95 + 0.0 * rows], 2) * np.ones(
            (1, self.width, 1), np.float32)
        self._fog_colour = np.array([0.7, 0.75, 0.8], np.float32)
        self._sky_planes = [np.ascontiguousarray(self._sky[..., c].reshape(-1)) for c in range(3)]
        self._work = _Scratch.allocate(self.height * self.width)  # fresh multi-MB temporaries per frame cost page faults
        self._dirs_c3 = self.dirs.reshape(-1, 1, 3)  # cv2.transform's (N, 1, 3-channel) view
        self.atlas = make_atlas(world.scenery_seed)
        self._strip = wrapped_strip(self.atlas)
        static = build_scenery(world)
        self.static = static
        self.static_inst = np.zeros(len(static.faces), np.uint16)
        self.object_meshes: list[S.Mesh] = []
        orng = np.random.default_rng(np.random.SeedSequence([world.scenery_seed, 0x0B1]))
        for a in world.agents:
            self.object_meshes.append(S.object_mesh(a.cls, a.dims, a.colour, a.style, uv_offset=orng.uniform(0, 50, 2)))

    # ---------------------------------------------------------------- geometry per frame
    def agent_mesh_world(self, i: int, t: int) -> S.Mesh:
        """Agent ``i``'s mesh at frame ``t`` in the world frame."""
        a = self.world.agents[i]
        return self.object_meshes[i].transformed(yaw_matrix(a.ry[t]), np.array([a.x[t], 0.0, a.z[t]]))

    def frame_mesh(self, t: int) -> tuple[S.Mesh, np.ndarray]:
        """The whole scene at frame ``t`` and its per-face instance ids."""
        meshes = [self.static]
        inst = [self.static_inst]
        for i, a in enumerate(self.world.agents):
            if not a.is_present(t):
                continue
            meshes.append(self.agent_mesh_world(i, t))
            inst.append(np.full(len(self.object_meshes[i].faces), a.track_id + 1, np.uint16))
        return S.concat(meshes), np.concatenate(inst)

    def _face_tables(self, mesh: S.Mesh) -> np.ndarray:
        """(F, 10) float32 per-face table: uv origin, uv edges (texels), albedo RGB, texture id."""
        uv = mesh.uv / TEXEL_SIZE[mesh.tex][:, None, None]
        return np.concatenate([uv[:, 0], uv[:, 1] - uv[:, 0], uv[:, 2] - uv[:, 0], mesh.colour,
                               mesh.tex[:, None].astype(np.float64)], 1).astype(np.float32)

    def _frame_tables(self, t: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Vertices (V, 3), faces (F, 3), per-face instance ids (F,) and tables (F, 10) of frame ``t``.

        The static part's tables are computed once; only the objects' vertices move (their
        texture coordinates are in the object frame and never change).
        """
        if not hasattr(self, "_static_tables"):
            self._static_tables = self._face_tables(self.static)
            self._object_tables = [self._face_tables(m) for m in self.object_meshes]
            self._static_faces = self.static.faces.astype(np.uint32)
            self._static_verts = self.static.vertices.astype(np.float32)
        verts = [self._static_verts]
        faces = [self._static_faces]
        inst = [self.static_inst]
        tables = [self._static_tables]
        off = len(self.static.vertices)
        for i, a in enumerate(self.world.agents):
            if not a.is_present(t):
                continue
            m = self.object_meshes[i]
            R = yaw_matrix(a.ry[t])
            verts.append((m.vertices @ R.T + np.array([a.x[t], 0.0, a.z[t]])).astype(np.float32))
            faces.append((m.faces + off).astype(np.uint32))
            off += len(m.vertices)
            inst.append(np.full(len(m.faces), a.track_id + 1, np.uint16))
            tables.append(self._object_tables[i])
        return np.concatenate(verts), np.concatenate(faces), np.concatenate(inst), np.concatenate(tables)

    def _scene(self, mesh: S.Mesh):
        o3d = self._o3d
        scene = o3d.t.geometry.RaycastingScene(nthreads=self.threads)
        scene.add_triangles(o3d.core.Tensor(mesh.vertices.astype(np.float32)),
                            o3d.core.Tensor(mesh.faces.astype(np.uint32)))
        return scene

    def _cast(self, scene, origin: np.ndarray, dirs_world: np.ndarray) -> dict:
        o3d = self._o3d
        rays = np.empty((len(dirs_world), 6), np.float32)
        rays[:, :3] = origin
        rays[:, 3:] = dirs_world
        out = scene.cast_rays(o3d.core.Tensor(rays), nthreads=self.threads)
        return {k: v.numpy() for k, v in out.items()}

    # ---------------------------------------------------------------- render
    def render(self, t: int) -> RenderResult:
        """RGB, depth and instances of frame ``t``.

        Every step works on whole (H * W) planes: a miss (sky) reads an all-zero extra row
        of the face table, and is painted with the sky at the end. Dense planes cost fewer
        passes than compacting the hits and scattering them back (docs/bench/synthetic.md).
        """
        o3d = self._o3d
        H, W = self.height, self.width
        c2w = self.world.cam_to_world[t]
        R = c2w[:3, :3].astype(np.float32)
        origin = c2w[:3, 3].astype(np.float32)
        verts, faces, inst_face, tab = self._frame_tables(t)
        n_faces = len(faces)
        # flat two-sided Lambert per face: |n . sun| with n turned towards the camera
        tri = verts[faces]
        nrm = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        nrm /= np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-12)
        towards = np.einsum("ij,ij->i", nrm, origin - tri[:, 0]) >= 0
        ndl = np.where(towards, 1.0, -1.0) * (nrm @ SUN.astype(np.float32))
        shade = (AMBIENT + (1 - AMBIENT) * np.clip(ndl, 0.0, 1.0)).astype(np.float32)
        table = np.zeros((10, n_faces + 1), np.float32)  # (10, F + 1): gathered rows come out contiguous
        table[:, :n_faces] = tab.T
        table[6:9, :n_faces] *= shade[None]
        inst_table = np.zeros(n_faces + 1, np.uint16)
        inst_table[:n_faces] = inst_face

        scene = o3d.t.geometry.RaycastingScene(nthreads=self.threads)
        scene.add_triangles(o3d.core.Tensor(verts), o3d.core.Tensor(faces))
        w = self._work
        w.rays[:, 3:] = cv2.transform(self._dirs_c3, R).reshape(-1, 3)
        w.rays[:, :3] = origin
        hit = scene.cast_rays(o3d.core.Tensor.from_numpy(w.rays), nthreads=self.threads)
        depth = hit["t_hit"].numpy()  # a fresh array of this call: finished in place
        np.logical_not(np.isfinite(depth, out=w.miss), out=w.miss)
        np.copyto(depth, np.float32(0.0), where=w.miss)
        # Embree marks a miss with the invalid id 2**32 - 1: clamp it onto the zero row
        prim = np.minimum(hit["primitive_ids"].numpy(), n_faces, out=w.prim)
        instance = np.take(inst_table, prim)

        # texture coordinates by barycentric interpolation (Embree: p = (1-u-v) p0 + u p1 + v p2)
        g = np.take(table, prim, axis=1, out=w.table, mode="clip")  # (10, H * W)
        bary = hit["primitive_uvs"].numpy()
        b1, b2 = bary[:, 0], bary[:, 1]
        u, v, tmp = w.u, w.v, w.tmp
        np.multiply(g[2], b1, out=u)
        u += g[0]
        u += np.multiply(g[4], b2, out=tmp)
        np.multiply(g[3], b1, out=v)
        v += g[1]
        v += np.multiply(g[5], b2, out=tmp)
        lum = sample_strip(self._strip, g[9].reshape(H, W), u.reshape(H, W), v.reshape(H, W)).reshape(-1)
        # gentle aerial perspective so that far facades do not look like near ones
        fog = np.multiply(depth, np.float32(1 / 400.0), out=w.fog)
        np.minimum(fog, np.float32(0.5), out=fog)
        lum *= np.subtract(np.float32(1.0), fog, out=tmp)
        channels = []
        for ch in range(3):
            lit = np.multiply(g[6 + ch], lum, out=u)
            lit += np.multiply(fog, self._fog_colour[ch], out=tmp)
            np.copyto(lit, self._sky_planes[ch], where=w.miss)
            # saturating round to uint8 (values are >= 0, so the "abs" is a no-op)
            channels.append(cv2.convertScaleAbs(lit.reshape(H, W), alpha=255.0))
        return RenderResult(cv2.merge(channels), depth.reshape(H, W), instance.reshape(H, W))

    def amodal_pixels(self, i: int, t: int, box: tuple[int, int, int, int], max_rays: int = 4096) -> float:
        """Pixels agent ``i`` would cover at frame ``t`` with nothing in front (inside the image).

        Casts rays only inside ``box`` = (u0, v0, u1, v1) (exclusive ends; e.g. its projected 3D
        box clipped to the image) against a scene holding that object alone, on a regular grid of
        stride k chosen so that at most ``max_rays`` are cast; each hit counts k * k pixels.
        """
        u0, v0, u1, v1 = box
        if u1 <= u0 or v1 <= v0:
            return 0.0
        area = (u1 - u0) * (v1 - v0)
        k = max(1, int(np.ceil(np.sqrt(area / max_rays))))
        vv, uu = np.mgrid[v0:v1:k, u0:u1:k]
        idx = (vv * self.width + uu).reshape(-1)
        c2w = self.world.cam_to_world[t]
        scene = self._scene(self.agent_mesh_world(i, t))
        hit = self._cast(scene, c2w[:3, 3].astype(np.float32), self.dirs[idx] @ c2w[:3, :3].astype(np.float32).T)
        return float(np.isfinite(hit["t_hit"]).sum() * k * k)
