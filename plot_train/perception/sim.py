"""Simulated foundation models on the synthetic world: ground truth corrupted by named noise.

``SimSegmenter``, ``SimDepth`` and ``SimTracker`` implement the perception protocols. They look
each frame up by ``frame.key`` (sequence, index) in the world folder given at construction
(:func:`plot_train.data.synthetic.loader.resolve_key`), read the exact truth written there, and
corrupt it by the preset's noise (:mod:`plot_train.perception.sim_presets`). They hand PLOT
no object ids and no poses: masks come unordered (by score), tracks carry no object label.

Randomness: every random draw is a function of (constructor seed, sequence, frame index, ...)
only, never of call order: the same frame gives the same output in any order and process.
If a frame's image is not at the world's resolution (e.g. resized), outputs are given at the
frame's resolution (depth / masks resized, track coordinates scaled).
"""

from __future__ import annotations

import zlib
from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path

import numpy as np

from plot_train.data.frames import Frame
from plot_train.perception.protocols import DepthPrediction, Instances, Tracks
from plot_train.perception.registry import DEPTHS, SEGMENTERS, TRACKERS, BuildContext, construct
from plot_train.perception.sim_presets import SimPreset, get_preset

# streams of independent random numbers (one per use)
_S_DEPTH, _S_SEQ, _S_DET, _S_TRACK, _S_FP, _S_PERTRACK, _S_FRAME_SCALE = 1, 2, 3, 4, 5, 6, 7

PROMPT_SYNONYMS = {
    "car": "Car", "cars": "Car", "vehicle": "Car", "automobile": "Car",
    "pedestrian": "Pedestrian", "pedestrians": "Pedestrian", "person": "Pedestrian", "people": "Pedestrian",
    "cyclist": "Cyclist", "cyclists": "Cyclist", "bicyclist": "Cyclist", "bicycle": "Cyclist", "bike": "Cyclist",
    "van": "Van", "truck": "Truck",
}
_FLIPS = {"Pedestrian": ("Cyclist",), "Cyclist": ("Pedestrian",), "Car": ("Van", "Truck")}


def _seq_hash(name: str) -> int:
    return zlib.crc32(name.encode("utf-8")) & 0x7FFFFFFF


def _rng(seed: int, stream: int, seq: str, *ints: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence([int(seed) & 0xFFFFFFFF, stream, _seq_hash(seq),
                                                          *[int(i) & 0xFFFFFFFF for i in ints]]))


def _splitmix(x: np.ndarray) -> np.ndarray:
    """splitmix64 finaliser (Steele et al. 2014) on uint64 arrays: a counter-based hash."""
    with np.errstate(over="ignore"):
        x = x + np.uint64(0x9E3779B97F4A7C15)
        x = (x ^ (x >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
        x = (x ^ (x >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
        return x ^ (x >> np.uint64(31))


def hash_uniform(*keys: np.ndarray | int) -> np.ndarray:
    """Uniform [0, 1) numbers that depend only on the integer ``keys`` (broadcast together)."""
    arrs = np.broadcast_arrays(*[np.asarray(k).astype(np.int64) for k in keys])
    h = np.zeros(arrs[0].shape, np.uint64)
    for a in arrs:
        h = _splitmix(h ^ a.astype(np.uint64))
    return (h >> np.uint64(11)).astype(np.float64) / float(1 << 53)


def hash_normal(*keys) -> np.ndarray:
    """Standard normal numbers from integer keys (Box-Muller on two hashed uniforms)."""
    u1 = hash_uniform(*keys, 0x11)
    u2 = hash_uniform(*keys, 0x22)
    return np.sqrt(-2.0 * np.log1p(-u1)) * np.cos(2 * np.pi * u2)


def _resize(a: np.ndarray, hw: tuple[int, int], nearest: bool = True) -> np.ndarray:
    import cv2

    if a.shape[:2] == hw:
        return a
    interp = cv2.INTER_NEAREST if nearest else cv2.INTER_LINEAR
    return cv2.resize(a, (hw[1], hw[0]), interpolation=interp)


class _SimBase:
    """World folder, preset and seed shared by the three simulated backends (registry key ``sim``
    in each role; options ``preset`` and ``seed``)."""

    name = "sim"
    # identity() (label-cache keys, sidecar provenance) keeps the names from before the registry
    identity_name = "sim"
    weights = ()
    needs = ("world",)

    def __init__(self, world: str | Path, preset: str | SimPreset = "default", seed: int = 0):
        from plot_train.data.synthetic.loader import list_sequences

        self.world = Path(world)
        list_sequences(self.world)  # fails early with a clear message for a wrong folder
        self.preset = get_preset(preset) if isinstance(preset, str) else preset
        self.seed = int(seed)

    def _lookup(self, frame: Frame):
        from plot_train.data.synthetic.loader import load_truth, resolve_key

        seq, t = resolve_key(self.world, frame.key)
        gt = load_truth(self.world, seq)
        if not 0 <= t < gt.frames:
            raise KeyError(f"{self.world}: frame {t} outside sequence {seq} (0..{gt.frames - 1})")
        return seq, t, gt

    def _params(self) -> dict:
        raise NotImplementedError

    @classmethod
    def build(cls, options: dict, context: BuildContext) -> _SimBase:
        return construct(cls, {"world": context.world, **options}, cls.name)

    def identity(self) -> dict:
        """Name, preset and its parameters, seed: what determines this backend's outputs."""
        return {"name": self.identity_name, "preset": self.preset.name, "params": self._params(), "seed": self.seed}


@DEPTHS.register
class SimDepth(_SimBase):
    """Metric depth: GT depth with the preset's depth noise (see sim_presets for the model)."""

    identity_name = "sim-depth"
    help = "simulated depth model: the synthetic world's depth with the preset's noise"
    monocular = False  # it reads the synthetic world's truth, not the image: no video
    estimates_intrinsics = True  # a K with the preset's focal error

    def _params(self) -> dict:
        return asdict(self.preset.depth)

    def estimate(self, frame: Frame, estimate_intrinsics: bool = False) -> DepthPrediction:
        """(H, W) float32 metres, 0 = invalid (sky); with ``estimate_intrinsics`` a K with focal error."""
        import cv2

        seq, t, gt = self._lookup(frame)
        n = self.preset.depth
        d = gt.depth(t).astype(np.float64)
        H, W = d.shape
        valid = d > 0
        scale_px = W / 1242.0
        out = d.copy()
        if n.edge_blur > 0:
            # smear across depth discontinuities: mixes foreground and background at boundaries
            sig = n.edge_blur * scale_px
            fill = np.where(valid, d, 0.0)
            wsum = cv2.GaussianBlur(valid.astype(np.float64), (0, 0), sig)
            blur = cv2.GaussianBlur(fill, (0, 0), sig) / np.maximum(wsum, 1e-6)
            k = max(3, int(2 * round(sig) + 1))
            dmax = cv2.dilate(fill, np.ones((k, k)))
            dmin = -cv2.dilate(-np.where(valid, d, 1e4), np.ones((k, k)))
            edge = valid & ((dmax - dmin) > 0.1 * np.maximum(d, 1.0))
            out = np.where(edge, blur, out)
        rng = _rng(self.seed, _S_DEPTH, seq, t)
        if n.base_rel > 0:
            gh, gw = 5, max(5, int(round(5 * W / H / 1.0)))
            field = cv2.resize(rng.standard_normal((gh, gw)), (W, H), interpolation=cv2.INTER_CUBIC)
            field = field / (field.std() + 1e-9)
            out = out * (1.0 + n.base_rel * (0.35 + out / 30.0) * field)
        if n.world_rel > 0:
            out = out * (1.0 + n.world_rel * (0.35 + out / 30.0) * self._world_field(seq, gt, t, d))
        if n.range_noise > 0:
            out = out * (1.0 + n.range_noise * rng.standard_normal((H, W)))
        if n.patch_noise > 0:
            p = max(2, int(round(n.patch_size * scale_px)))
            gh, gw = -(-H // p), -(-W // p)
            offs = rng.standard_normal((gh, gw)) * n.patch_noise
            out = out + np.kron(offs, np.ones((p, p)))[:H, :W]
        scale = 1.0
        if n.scale_bias > 0:
            scale *= 1.0 + n.scale_bias * _rng(self.seed, _S_SEQ, seq).standard_normal()
        if n.temporal_jitter > 0:
            scale *= 1.0 + n.temporal_jitter * rng.standard_normal()
        if n.frame_scale > 0:  # its own stream: the Tab. 6 jitter rows add to it unchanged
            scale *= 1.0 + n.frame_scale * _rng(self.seed, _S_FRAME_SCALE, seq, t).standard_normal()
        out = np.where(valid, np.maximum(out * scale, 0.05), 0.0).astype(np.float32)
        out = _resize(out, (frame.height, frame.width))
        K_est = None
        if estimate_intrinsics:
            K_est = np.asarray(frame.K, dtype=np.float64).copy()
            if n.focal_error > 0:
                f = 1.0 + n.focal_error * _rng(self.seed, _S_SEQ, seq, 7).standard_normal()
                K_est[0, 0] *= f
                K_est[1, 1] *= f
        return DepthPrediction(depth=out, K=K_est)


    def _world_field(self, seq: str, gt, t: int, d: np.ndarray) -> np.ndarray:
        """(H, W) unit-std smooth field anchored to the scene: a sum of 8 plane waves (wavelengths
        8-40 m, seeded per sequence) over the camera-0 coordinates of each pixel's true 3D point,
        so one surface keeps its error from frame to frame as a monocular model's does."""
        r = _rng(self.seed, _S_SEQ, seq, 13)
        k = r.standard_normal((8, 3))
        k[:, 1] *= 0.3  # flatter along the vertical: errors follow surfaces, not heights
        k *= (2 * np.pi / r.uniform(8.0, 40.0, 8) / np.linalg.norm(k, axis=1))[:, None]
        phase = r.uniform(0, 2 * np.pi, 8)
        H, W = d.shape
        K = gt.K
        u, v = np.meshgrid(np.arange(W, dtype=np.float64), np.arange(H, dtype=np.float64))
        pc = np.stack([(u - K[0, 2]) / K[0, 0] * d, (v - K[1, 2]) / K[1, 1] * d, d], -1)
        P = gt.poses[t]
        pw = pc @ P[:3, :3].T + P[:3, 3]
        return np.sqrt(2.0 / 8.0) * np.cos(pw @ k.T + phase).sum(-1)


@SEGMENTERS.register
class SimSegmenter(_SimBase):
    """Instance masks: GT visible masks with dropouts, boundary noise, false positives, class flips."""

    identity_name = "sim-segmenter"
    help = "simulated detector: the synthetic world's masks with dropouts, false positives, class flips"

    def _params(self) -> dict:
        return asdict(self.preset.detector)

    def segment(self, frame: Frame, prompts: Sequence[str] = ("Car", "Pedestrian", "Cyclist")) -> Instances:
        """Masks (N, H, W) bool, KITTI class names, scores in [0.3, 1]; sorted by score, no ids."""
        import cv2
        from scipy.special import ndtri

        seq, t, gt = self._lookup(frame)
        n = self.preset.detector
        wanted = self._classes(prompts)
        inst = gt.instance(t)
        H, W = inst.shape
        scale_px = W / 1242.0
        area_scale = (W * H) / (1242.0 * 375.0)
        rng = _rng(self.seed, _S_DET, seq, t)
        masks, classes, scores, sources = [], [], [], []
        for j, tid in enumerate(gt.track_ids):
            vis = gt.visible_px[t, j]
            u_j = rng.random(6)  # fixed number of draws per object: independent of other objects
            if vis <= 0:
                continue
            z = float(gt.box7[t, j, 2])
            if vis < n.min_pixels * area_scale:
                continue
            frac = float(vis / max(gt.amodal_px[t, j], vis))
            p = np.clip(n.p_near - n.range_slope * max(z - 10.0, 0.0), n.p_min, n.p_max)
            p *= frac ** n.occlusion_power
            if n.track_spread > 0:
                h = _rng(self.seed, _S_PERTRACK, seq, int(tid)).uniform(1 - n.track_spread, 1 + n.track_spread)
                p = min(p * h, n.p_max)
            if u_j[0] >= p:
                continue
            score = n.score_mean - n.score_range_slope * z + n.score_std * float(ndtri(min(max(u_j[1], 1e-6), 1 - 1e-6)))
            if score < 0.3:
                continue
            cls = str(gt.classes[j])
            if u_j[2] < n.flip_prob:
                cls = _flip(cls, wanted, u_j[3])
            if wanted and cls not in wanted:
                continue
            m = inst == tid + 1
            src = "gt"
            if n.boundary_px > 0:
                m, src = self._boundary(m, n, scale_px, u_j[4], u_j[5], rng)
            if not m.any():
                continue
            masks.append(m)
            classes.append(cls)
            scores.append(float(np.clip(score, 0.3, 0.99)))
            sources.append(src)
        if n.fp_rate > 0:
            self._false_positives(gt, t, seq, inst, wanted, scale_px, masks, classes, scores, sources, cv2)
        out_h, out_w = frame.height, frame.width
        if not masks:
            return Instances.empty(out_h, out_w)
        # by score; ties broken at random so that the order never reveals which object is which
        tie = _rng(self.seed, _S_DET, seq, t, 99).random(len(scores))
        order = np.lexsort((tie, -np.asarray(scores)))
        M = np.stack([masks[i] for i in order])
        if (H, W) != (out_h, out_w):
            M = np.stack([_resize(m.astype(np.uint8), (out_h, out_w)) > 0 for m in M])
        # ``source`` is the same for every mask: saying which masks are false positives or
        # bled would hand PLOT ground truth (the internal reasons stay in ``sources``)
        return Instances(masks=M, classes=[classes[i] for i in order],
                         scores=np.asarray([scores[i] for i in order], np.float32),
                         source=["sim"] * len(order))

    @staticmethod
    def _classes(prompts: Sequence[str]) -> set[str]:
        out = set()
        for p in prompts or ():
            for word in str(p).replace(".", " ").replace(",", " ").split():
                c = PROMPT_SYNONYMS.get(word.lower())
                if c is None and word[:1].isupper():
                    c = word
                if c:
                    out.add(c)
        return out

    @staticmethod
    def _boundary(m: np.ndarray, n, scale_px: float, u_a: float, u_b: float, rng: np.random.Generator):
        import cv2

        # boundary errors of a few px, but never more than 8 % of the object's smaller side
        # (a real segmenter keeps the overlap of small objects above IoU 0.5 most of the time)
        rows, cols = np.nonzero(m.any(1))[0], np.nonzero(m.any(0))[0]
        side = min(rows[-1] - rows[0] + 1, cols[-1] - cols[0] + 1) if len(rows) else 0
        cap = int(0.08 * side)
        r = int(np.clip(round((2 * u_a - 1) * n.boundary_px * scale_px), -cap, cap))
        src = "gt"
        if u_b < n.bleed_prob:
            r = max(1, min(int(round(3 * n.boundary_px * scale_px)), 3 * cap))
            src = "bleed"
        m8 = m.astype(np.uint8)
        if r > 0:
            m8 = cv2.dilate(m8, np.ones((2 * r + 1, 2 * r + 1), np.uint8))
            src = src if src == "bleed" else "dilated"
        elif r < 0 and m.sum() > 4 * (2 * r) ** 2:
            m8 = cv2.erode(m8, np.ones((-2 * r + 1, -2 * r + 1), np.uint8))
            src = "eroded"
        shift = min(int(round(0.5 * n.boundary_px * scale_px)), cap)
        dx, dy = rng.integers(-shift, shift + 1, 2)
        if dx or dy:
            M = np.float32([[1, 0, dx], [0, 1, dy]])
            m8 = cv2.warpAffine(m8, M, (m.shape[1], m.shape[0]), flags=cv2.INTER_NEAREST)
        return m8 > 0, src

    def _false_positives(self, gt, t, seq, inst, wanted, scale_px, masks, classes, scores, sources, cv2):
        n = self.preset.detector
        rng = _rng(self.seed, _S_FP, seq, t)
        k = int(rng.poisson(n.fp_rate))
        H, W = inst.shape
        depth = gt.depth(t)
        choices = sorted(wanted) if wanted else ["Car", "Pedestrian", "Cyclist"]
        K = gt.K
        for _ in range(k):
            cls = choices[int(rng.integers(len(choices)))]
            u, v = int(rng.integers(W)), int(rng.integers(H))
            z = float(depth[v, u])
            if z <= 1.0 or z > 60.0 or inst[v, u] != 0:
                continue
            h_m, w_m = {"Car": (1.5, 3.0), "Pedestrian": (1.7, 0.6), "Cyclist": (1.7, 1.5)}.get(cls, (1.5, 1.5))
            hh = max(2, int(K[1, 1] * h_m / z / 2))
            ww = max(2, int(K[0, 0] * w_m / z / 2))
            m = np.zeros((H, W), np.uint8)
            cv2.ellipse(m, (u, v), (ww, hh), 0, 0, 360, 1, -1)
            mb = (m > 0) & (inst == 0)
            if mb.sum() < n.min_pixels * (W * H) / (1242.0 * 375.0):
                continue
            masks.append(mb)
            classes.append(cls)
            scores.append(float(rng.uniform(0.3, 0.6)))
            sources.append("false_positive")


def _flip(cls: str, wanted: set[str], u: float) -> str:
    options = [c for c in _FLIPS.get(cls, ()) if not wanted or c in wanted]
    if not options:
        return cls
    return options[int(u * len(options)) % len(options)]


@TRACKERS.register
class SimTracker(_SimBase):
    """Point tracks from exact correspondences (GT depth, instances, object boxes, camera poses).

    For a query (t, x, y): the pixel's GT depth lifts it to 3D in camera t; a point on object k
    (instance id at the pixel) moves with k's box, a background point is static in the world
    (camera poses); it is projected into every frame of the window; visible when in the image,
    in front of the camera and not occluded (GT depth at the target pixel within 3 % + 0.15 m,
    and for object points the same instance there). Sky points (depth 0) are at infinity (they
    move with the camera rotation only). Then the preset's tracker noise is applied.
    """

    identity_name = "sim-tracker"
    help = "simulated point tracker: exact synthetic correspondences with the preset's noise"

    def _params(self) -> dict:
        return asdict(self.preset.tracker)

    def track(self, frames: Sequence[Frame], queries: np.ndarray) -> Tracks:
        """Tracks (T, N, 2) float32 (x, y) and visibility (T, N) for queries (N, 3) (t, x, y)."""
        from plot_train.geometry.rotations import yaw_to_matrix

        T = len(frames)
        q = np.asarray(queries, dtype=np.float64).reshape(-1, 3)
        N = len(q)
        vis = np.zeros((T, N), bool)
        if T == 0 or N == 0:
            return Tracks(np.zeros((T, N, 2), np.float32), vis, q.astype(np.float32))
        looked = [self._lookup(f) for f in frames]
        seq = looked[0][0]
        gt = looked[0][2]
        if any(s != seq for s, _, _ in looked):
            raise ValueError("SimTracker: the frames of a window must come from one sequence")
        idx = np.array([t for _, t, _ in looked])
        Hg, Wg = gt.depth(int(idx[0])).shape
        sx = np.array([Wg / f.width for f in frames])
        sy = np.array([Hg / f.height for f in frames])
        K = gt.K
        qt = np.clip(q[:, 0].round().astype(np.int64), 0, T - 1)
        X = np.zeros((T, N))
        Y = np.zeros((T, N))
        for a in np.unique(qt):
            sel = np.nonzero(qt == a)[0]
            ta = int(idx[a])
            x = q[sel, 1] * sx[a]
            y = q[sel, 2] * sy[a]
            ui = np.clip(np.round(x).astype(np.int64), 0, Wg - 1)
            vi = np.clip(np.round(y).astype(np.int64), 0, Hg - 1)
            d = gt.depth(ta)[vi, ui].astype(np.float64)
            ins = gt.instance(ta)[vi, ui]
            ray = np.stack([(x - K[0, 2]) / K[0, 0], (y - K[1, 2]) / K[1, 1], np.ones_like(x)], 1)
            sky = d <= 0
            p_a = ray * np.where(sky, 1.0, d)[:, None]
            for b in range(T):
                tb = int(idx[b])
                if b == a:
                    X[a, sel], Y[a, sel] = q[sel, 1], q[sel, 2]
                    vis[a, sel] = True
                    continue
                rel = np.linalg.inv(gt.poses[tb]) @ gt.poses[ta]  # cam_a -> cam_b
                p_b = p_a @ rel[:3, :3].T + np.where(sky, 0.0, 1.0)[:, None] * rel[:3, 3]
                obj = np.nonzero(ins > 0)[0]
                for k in np.unique(ins[obj]):
                    m = obj[ins[obj] == k]
                    j = gt.index_of_track(int(k) - 1)
                    ba, bb = gt.box7[ta, j], gt.box7[tb, j]
                    local = (p_a[m] - ba[:3]) @ yaw_to_matrix(ba[6])  # R^T (p - loc), row vectors
                    p_b[m] = local @ yaw_to_matrix(bb[6]).T + bb[:3]
                z = p_b[:, 2]
                front = z > 0.1
                zc = np.maximum(z, 0.1)  # behind the camera: a finite (far off-image) position, not visible
                u = K[0, 0] * p_b[:, 0] / zc + K[0, 2]
                v = K[1, 1] * p_b[:, 1] / zc + K[1, 2]
                inside = front & (u >= -0.5) & (u < Wg - 0.5) & (v >= -0.5) & (v < Hg - 0.5)
                uu = np.clip(np.round(u).astype(np.int64), 0, Wg - 1)
                vv = np.clip(np.round(v).astype(np.int64), 0, Hg - 1)
                db = gt.depth(tb)[vv, uu]
                ib = gt.instance(tb)[vv, uu]
                ok = np.where(sky, db <= 0, np.abs(db - z) < 0.03 * np.abs(z) + 0.15)
                ok &= np.where(ins > 0, ib == ins, ib == 0)
                vis[b, sel] = inside & ok
                X[b, sel] = u / sx[b]
                Y[b, sel] = v / sy[b]
        X, Y, vis = self._noise(seq, idx, q, qt, X, Y, vis, Wg)
        out = np.stack([X, Y], -1).astype(np.float32)
        return Tracks(out, vis, q.astype(np.float32))

    def _noise(self, seq, idx, q, qt, X, Y, vis, Wg):
        n = self.preset.tracker
        T, N = X.shape
        if n == type(n)():
            return X, Y, vis
        scale = Wg / 1242.0
        sh = _seq_hash(seq)
        # per-query keys: (seed, sequence, absolute query frame, query position at 1/8 px)
        qa = idx[qt]
        kx = np.round(q[:, 1] * 8).astype(np.int64)
        ky = np.round(q[:, 2] * 8).astype(np.int64)
        tb = idx[:, None]
        base = (self.seed, sh, qa[None], kx[None], ky[None], tb)
        step = np.stack([hash_normal(*base, 1), hash_normal(*base, 2)], -1) * n.drift_sigma * scale
        iid = np.stack([hash_normal(*base, 3), hash_normal(*base, 4)], -1) * n.pixel_sigma * scale
        u_lose = hash_uniform(*base, 5)
        u_flip = hash_uniform(*base, 6)
        # random walk away from the query frame: forward off[b] = sum_{a<k<=b} step[k], backward
        # off[b] = sum_{b<=k<a} step[k]; a track lost at an occluded frame stays lost further out
        t_idx = np.arange(T)[:, None]
        fwd = t_idx > qt[None]
        bwd = t_idx < qt[None]
        C = np.cumsum(step * fwd[..., None], axis=0)
        Cb = np.cumsum((step * bwd[..., None])[::-1], axis=0)[::-1]
        off = np.where(fwd[..., None], C, 0.0) + np.where(bwd[..., None], Cb, 0.0)
        event = ~vis & (u_lose < n.lose_prob)
        lost = (np.cumsum(event & fwd, axis=0) > 0) & fwd
        lost |= (np.cumsum((event & bwd)[::-1], axis=0)[::-1] > 0) & bwd
        is_query = np.zeros((T, N), bool)
        is_query[qt, np.arange(N)] = True
        X = np.where(is_query, X, X + off[..., 0] + iid[..., 0])
        Y = np.where(is_query, Y, Y + off[..., 1] + iid[..., 1])
        flip = np.where(vis, u_flip < n.false_occluded, u_flip < n.false_visible)
        vis = np.where(flip, ~vis, vis) & ~lost
        vis[is_query] = True
        return X, Y, vis


def sim_perception(world: str | Path, preset: str = "default", seed: int = 0):
    """The Perception bundle of the three simulated backends with one preset and seed."""
    from plot_train.perception.protocols import Perception

    return Perception(segmenter=SimSegmenter(world, preset, seed), depth=SimDepth(world, preset, seed),
                      tracker=SimTracker(world, preset, seed))
