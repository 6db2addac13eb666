"""``flow``: a point tracker that needs no weights, OpenCV DIS optical flow chained through a window.

How it tracks (the defaults are stated in ``FlowTrackerConfig``):
    * Dense DIS flow (Kroeger et al., ECCV 2016; ``cv2.DISOpticalFlow_create``) between every
      consecutive pair of the window, forward F_t: t -> t+1 and backward B_t: t+1 -> t, each
      computed once per window and reused by every query (PLOT queries the masks of every frame,
      so queries start at any t). The last window's flows are cached, so several ``track`` calls
      on the same window (background points, then object points) compute no flow again.
    * A query (t0, x, y) is chained forward p_{t+1} = p_t + F_t(p_t) for t >= t0 and backward
      p_{t-1} = p_t + B_{t-1}(p_t) for t <= t0, the flow sampled bilinearly at the sub-pixel p_t.
    * Visibility: forward-backward consistency at every step (Sundaram, Brox & Keutzer, ECCV 2010,
      "Dense point trajectories by GPU-accelerated large displacement optical flow", eq. 5): with
      w = F_t(p_t) and w' = B_t(p_t + w), the step is consistent when
      |w + w'|^2 < alpha (|w|^2 + |w'|^2) + beta, alpha = 0.01, beta = 0.5 px^2 by default, i.e.
      a round-trip error under ~0.7 px for slow points, growing with the flow magnitude. The
      backward chain checks with the roles of F and B swapped. A point whose step leaves the
      image (with a ``border_px`` margin) or fails the check is lost; once lost it stays invisible
      for the rest of the chain in that direction (no re-acquisition: a re-found point after an
      occlusion would be a different surface point as often as the same one). Its position is
      still chained through the flow, so ``tracks`` stays finite everywhere.

Convention: pixel coordinates (x = u, y = v) with pixel centres at integer coordinates; images
are converted to 8-bit grey (DIS works on intensity); the tracker is deterministic.
"""

from __future__ import annotations

import hashlib
from collections.abc import Sequence
from dataclasses import asdict, dataclass

import numpy as np

from plot_train.data.frames import Frame
from plot_train.perception.protocols import Tracks
from plot_train.perception.registry import TRACKERS, BuildContext, construct

PRESETS = ("ultrafast", "fast", "medium")


@dataclass(frozen=True)
class FlowTrackerConfig:
    """Settings of the DIS flow tracker.

    preset: DIS preset; "medium" (default) is the most accurate OpenCV preset (~60 ms a 1242 x 375
        pair on one core); "fast" is ~4x faster and a little less accurate (docs/bench/loaders.md).
    fb_alpha, fb_beta: the forward-backward test |w + w'|^2 < fb_alpha (|w|^2 + |w'|^2) + fb_beta
        (beta in px^2), Sundaram et al. 2010.
    border_px: a point closer than this to the image border (or outside) is lost.
    scale: flow computed at this fraction of the resolution (1.0 = full), then rescaled.
    """

    preset: str = "medium"
    fb_alpha: float = 0.01
    fb_beta: float = 0.5
    border_px: float = 0.0
    scale: float = 1.0

    def __post_init__(self) -> None:
        if self.preset not in PRESETS:
            raise ValueError(f"DIS preset must be one of {PRESETS}, got {self.preset!r}")
        if not 0.0 < self.scale <= 1.0:
            raise ValueError(f"scale must be in (0, 1], got {self.scale}")


def bilinear_sample(field: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Sample an (H, W, C) float field at (N, 2) sub-pixel (x, y) points, bilinearly -> (N, C).

    Convention: pixel centres at integer coordinates; points outside are clamped to the border
    (such points are marked lost by the caller anyway).
    """
    h, w = field.shape[:2]
    x = np.clip(points[:, 0].astype(np.float64), 0.0, w - 1.0)
    y = np.clip(points[:, 1].astype(np.float64), 0.0, h - 1.0)
    x0 = np.minimum(np.floor(x).astype(np.int64), w - 2 if w > 1 else 0)
    y0 = np.minimum(np.floor(y).astype(np.int64), h - 2 if h > 1 else 0)
    x1 = np.minimum(x0 + 1, w - 1)
    y1 = np.minimum(y0 + 1, h - 1)
    fx = (x - x0)[:, None]
    fy = (y - y0)[:, None]
    top = field[y0, x0] * (1 - fx) + field[y0, x1] * fx
    bottom = field[y1, x0] * (1 - fx) + field[y1, x1] * fx
    return (top * (1 - fy) + bottom * fy).astype(np.float32)


def _grey(image: np.ndarray) -> np.ndarray:
    import cv2

    if image.ndim == 2:
        g = image
    else:
        g = cv2.cvtColor(np.ascontiguousarray(image), cv2.COLOR_RGB2GRAY)
    if g.dtype != np.uint8:
        g = np.clip(g, 0, 255).astype(np.uint8)
    return g


def _window_signature(frames: Sequence[Frame]) -> str:
    """Cheap identity of a window's content: keys, shapes and a subsample of the pixels."""
    h = hashlib.sha1()
    for f in frames:
        h.update(repr((f.key, f.image.shape)).encode())
        h.update(np.ascontiguousarray(f.image[::7, ::7]).tobytes())
    return h.hexdigest()


@TRACKERS.register
class FlowTracker:
    """PointTracker from chained DIS optical flow with a forward-backward visibility test.

    Registry key ``flow``; ``identity()`` holds every setting that changes the tracks, under the
    name ``flow-dis`` (label-cache keys and sidecars made before the registry hold that name).
    ``last_flow_seconds`` is the time the last window's flow computation took (0 when cached).
    """

    name = "flow"
    identity_name = "flow-dis"
    help = "OpenCV DIS optical flow chained through the window, forward-backward checked; no weights"
    weights = ()
    needs = ()

    def __init__(self, config: FlowTrackerConfig | None = None, **overrides):
        cfg = config or FlowTrackerConfig()
        if overrides:
            cfg = FlowTrackerConfig(**{**asdict(cfg), **overrides})
        self.config = cfg
        self._cache_sig: str | None = None
        self._cache_flows: tuple[list[np.ndarray], list[np.ndarray]] | None = None
        self.last_flow_seconds = 0.0

    @classmethod
    def build(cls, options: dict, context: BuildContext) -> FlowTracker:
        """Options: ``preset`` and the other FlowTrackerConfig fields."""
        return construct(cls, options, cls.name)

    def identity(self) -> dict:
        return {"name": self.identity_name, **asdict(self.config)}

    # -- flow fields ------------------------------------------------------------------------
    def _dis(self):
        import cv2

        preset = {
            "ultrafast": cv2.DISOPTICAL_FLOW_PRESET_ULTRAFAST,
            "fast": cv2.DISOPTICAL_FLOW_PRESET_FAST,
            "medium": cv2.DISOPTICAL_FLOW_PRESET_MEDIUM,
        }[self.config.preset]
        return cv2.DISOpticalFlow_create(preset)

    def pair_flow(self, a: np.ndarray, b: np.ndarray, dis=None) -> np.ndarray:
        """(H, W, 2) float32 flow from grey image ``a`` to ``b``: a(x) matches b(x + flow(x))."""
        import cv2

        dis = dis or self._dis()
        s = self.config.scale
        if s == 1.0:
            return dis.calc(a, b, None)
        h, w = a.shape[:2]
        size = (max(8, round(w * s)), max(8, round(h * s)))
        small = dis.calc(cv2.resize(a, size, interpolation=cv2.INTER_AREA),
                         cv2.resize(b, size, interpolation=cv2.INTER_AREA), None)
        flow = cv2.resize(small, (w, h), interpolation=cv2.INTER_LINEAR)
        flow[..., 0] *= w / size[0]
        flow[..., 1] *= h / size[1]
        return flow

    def window_flows(self, frames: Sequence[Frame]) -> tuple[list[np.ndarray], list[np.ndarray]]:
        """Forward flows F_t (t -> t+1) and backward flows B_t (t+1 -> t), t = 0..T-2; cached per window."""
        import time

        sig = _window_signature(frames)
        if self._cache_sig == sig and self._cache_flows is not None:
            self.last_flow_seconds = 0.0
            return self._cache_flows
        start = time.perf_counter()
        greys = [_grey(f.image) for f in frames]
        dis = self._dis()
        fwd = [self.pair_flow(greys[t], greys[t + 1], dis) for t in range(len(greys) - 1)]
        bwd = [self.pair_flow(greys[t + 1], greys[t], dis) for t in range(len(greys) - 1)]
        self.last_flow_seconds = time.perf_counter() - start
        self._cache_sig, self._cache_flows = sig, (fwd, bwd)
        return fwd, bwd

    # -- tracking ---------------------------------------------------------------------------
    def _step(self, pts: np.ndarray, alive: np.ndarray, there: np.ndarray, back: np.ndarray,
              width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
        """One chained step: new positions and which points are still visible."""
        cfg = self.config
        w = bilinear_sample(there, pts)
        new = pts + w
        w_back = bilinear_sample(back, new)
        err2 = np.sum((w + w_back) ** 2, axis=1)
        ok = err2 < cfg.fb_alpha * (np.sum(w**2, axis=1) + np.sum(w_back**2, axis=1)) + cfg.fb_beta
        b = cfg.border_px
        inside = (new[:, 0] >= b) & (new[:, 0] <= width - 1 - b) & (new[:, 1] >= b) & (new[:, 1] <= height - 1 - b)
        return new.astype(np.float32), alive & ok & inside

    def track(self, frames: Sequence[Frame], queries: np.ndarray) -> Tracks:
        """Track (N, 3) queries (t, x, y) through ``frames`` -> Tracks (T, N, 2) and visibility (T, N).

        t must be an integer frame position in 0..T-1; at t the track equals the query and is
        visible (when the query lies inside the image).
        """
        queries = np.asarray(queries, dtype=np.float32).reshape(-1, 3)
        T = len(frames)
        n = len(queries)
        if T == 0:
            raise ValueError("track: empty window")
        t0 = np.rint(queries[:, 0]).astype(np.int64)
        if n and (t0.min() < 0 or t0.max() >= T or not np.allclose(queries[:, 0], t0)):
            raise ValueError(f"track: query times must be integer positions in 0..{T - 1}")
        height, width = frames[0].height, frames[0].width
        tracks = np.zeros((T, n, 2), np.float32)
        vis = np.zeros((T, n), bool)
        if n == 0:
            return Tracks(tracks, vis, queries)
        xy = queries[:, 1:3].copy()
        inside0 = (xy[:, 0] >= 0) & (xy[:, 0] <= width - 1) & (xy[:, 1] >= 0) & (xy[:, 1] <= height - 1)
        tracks[t0, np.arange(n)] = xy
        vis[t0, np.arange(n)] = inside0
        if T == 1:
            return Tracks(tracks, vis, queries)
        fwd, bwd = self.window_flows(frames)
        # Forward sweep: at step t -> t+1, the queries started at or before t move on.
        pos = xy.copy()
        alive = inside0.copy()
        for t in range(T - 1):
            active = t0 <= t
            if not active.any():
                continue
            idx = np.flatnonzero(active)
            new, ok = self._step(pos[idx], alive[idx], fwd[t], bwd[t], width, height)
            pos[idx], alive[idx] = new, ok
            tracks[t + 1, idx] = new
            vis[t + 1, idx] = ok
        # Backward sweep: at step t -> t-1, the queries started at or after t move back.
        pos = xy.copy()
        alive = inside0.copy()
        for t in range(T - 1, 0, -1):
            active = t0 >= t
            if not active.any():
                continue
            idx = np.flatnonzero(active)
            new, ok = self._step(pos[idx], alive[idx], bwd[t - 1], fwd[t - 1], width, height)
            pos[idx], alive[idx] = new, ok
            tracks[t - 1, idx] = new
            vis[t - 1, idx] = ok
        return Tracks(tracks, vis, queries)
