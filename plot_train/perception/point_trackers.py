"""Learned point trackers: CoTracker3 and AllTracker adapters, chunked to fit long windows.

Both take query points (t, x, y) and return :class:`Tracks` (T, N, 2) pixels + visibility (T, N).
:func:`track_in_chunks` splits the work so a long window fits in memory: query points in groups
of ``max_points``, frames in segments of at most ``max_frames`` that share one frame with their
neighbour. A point is tracked in the segment holding its query frame, then chained: the next
segment (and, backwards, the previous one) is queried at the point's position on the shared
frame. A point that is not visible on a shared frame stays invisible beyond it (conservative:
PLOT reads visibility as "this pixel is the same surface point", and a re-query on an occluder
would break that).

Convention: track coordinates are (x=u, y=v) pixels of the input frames, float32; visibility bool;
at t = queries[i, 0] the track equals the query and is visible (the protocol's rule, enforced here).

CoTracker3 call path per its README / ``cotracker/predictor.py``: ``CoTrackerPredictor(checkpoint=...,
offline=True, window_len=60)``, ``tracks, visibility = model(video (B, T, 3, H, W) float 0-255,
queries=(B, N, 3) (t, x, y), backward_tracking=True)``; no torch.hub, the installed package only.
AllTracker call path per its ``demo.py``: ``Net(16)`` from ``nets.alltracker`` of a clone of the
repository, ``load_state_dict(torch.load(ckpt)["model"])``, ``flows, visconf, _, _ =
model.forward_sliding(rgbs (1, T, 3, H, W) float 0-255, iters=4, sw=None, is_training=False)``:
dense flow from the first frame to every frame and (confidence, visibility) maps; the frames are
resized so the long side is ``image_size`` with sides a multiple of 8, and a point is visible
where confidence * visibility >= 0.6 (``test_dense_on_sparse.py``).
"""

from __future__ import annotations

import inspect
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from plot_train.data.frames import Frame
from plot_train.perception.protocols import Tracks
from plot_train.perception.registry import TRACKERS
from plot_train.perception.weights import (
    BackendUnavailable,
    FromWeights,
    WeightSpec,
    fingerprint,
    require_package,
    resolve_device,
)

COTRACKER_INSTALL = "pip install git+https://github.com/facebookresearch/co-tracker"
ALLTRACKER_INSTALL = ("git clone https://github.com/aharley/alltracker, pip install -r alltracker/requirements.txt, "
                      "and pass the tracker option repo=PATH_TO_CLONE (or put the clone on PYTHONPATH)")

# run(start, end, queries (n, 3) with t relative to start) -> (tracks (end-start, n, 2), visibility (end-start, n))
SegmentRunner = Callable[[int, int, np.ndarray], tuple[np.ndarray, np.ndarray]]


def segments(num_frames: int, max_frames: int | None) -> list[tuple[int, int]]:
    """Frame ranges [start, end) of at most ``max_frames`` frames; consecutive ones share one frame."""
    if num_frames <= 0:
        return []
    if max_frames is None or num_frames <= max_frames:
        return [(0, num_frames)]
    if max_frames < 2:
        raise ValueError(f"max_frames must be >= 2 to chain segments, got {max_frames}")
    out = []
    start = 0
    while True:
        end = min(start + max_frames, num_frames)
        out.append((start, end))
        if end == num_frames:
            return out
        start = end - 1


def track_in_chunks(num_frames: int, queries: np.ndarray, run: SegmentRunner, *,
                    max_frames: int | None = None, max_points: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Tracks (T, N, 2) float32 and visibility (T, N) bool of ``queries`` (N, 3) (t, x, y), computed by
    ``run`` on point groups and frame segments (see the module docstring for the chaining rule)."""
    q = np.asarray(queries, np.float64).reshape(-1, 3)
    N, T = len(q), int(num_frames)
    tracks = np.zeros((T, N, 2), np.float32)
    vis = np.zeros((T, N), bool)
    filled = np.zeros((T, N), bool)
    if N == 0 or T == 0:
        return tracks, vis
    segs = segments(T, max_frames)
    t_q = q[:, 0].round().astype(int)
    home = np.array([next(k for k, (s, e) in enumerate(segs) if s <= t < e) for t in t_q])
    step = N if max_points is None else max(1, int(max_points))

    for k, (s, e) in enumerate(segs):
        idx_k = np.flatnonzero(home == k)
        for c in range(0, len(idx_k), step):
            idx = idx_k[c:c + step]
            local = q[idx].copy()
            local[:, 0] = t_q[idx] - s
            tr, vi = run(s, e, local)
            tracks[s:e, idx], vis[s:e, idx], filled[s:e, idx] = tr, vi, True
            # forward chain through later segments, queried on the shared first frame
            alive = idx
            for s2, e2 in segs[k + 1:]:
                alive = alive[vis[s2, alive]]
                if len(alive) == 0:
                    break
                qq = np.concatenate([np.zeros((len(alive), 1)), tracks[s2, alive].astype(np.float64)], axis=1)
                tr, vi = run(s2, e2, qq)
                tracks[s2 + 1:e2, alive], vis[s2 + 1:e2, alive] = tr[1:], vi[1:]
                filled[s2 + 1:e2, alive] = True
            # backward chain through earlier segments, queried on the shared last frame
            alive = idx
            for s2, e2 in reversed(segs[:k]):
                alive = alive[vis[e2 - 1, alive]]
                if len(alive) == 0:
                    break
                qq = np.concatenate([np.full((len(alive), 1), e2 - 1 - s2),
                                     tracks[e2 - 1, alive].astype(np.float64)], axis=1)
                tr, vi = run(s2, e2, qq)
                tracks[s2:e2 - 1, alive], vis[s2:e2 - 1, alive] = tr[:-1], vi[:-1]
                filled[s2:e2 - 1, alive] = True
    # points lost at a segment boundary keep their last position, invisible (never NaN)
    for t in range(1, T):
        lost = ~filled[t] & (t_q < t)
        tracks[t, lost] = tracks[t - 1, lost]
    for t in range(T - 2, -1, -1):
        lost = ~filled[t] & (t_q > t)
        tracks[t, lost] = tracks[t + 1, lost]
    tracks[t_q, np.arange(N)] = q[:, 1:].astype(np.float32)
    vis[t_q, np.arange(N)] = True
    return tracks, vis


def check_queries(frames: Sequence[Frame], queries: np.ndarray, backend: str) -> tuple[np.ndarray, np.ndarray]:
    """Stack the frames (T, H, W, 3) uint8 and validate queries (N, 3) (t, x, y)."""
    if len(frames) == 0:
        raise ValueError(f"{backend}: no frames")
    shapes = {np.asarray(f.image).shape for f in frames}
    if len(shapes) != 1:
        raise ValueError(f"{backend}: frames differ in size {sorted(shapes)}")
    video = np.stack([np.asarray(f.image) for f in frames])
    if video.ndim != 4 or video.shape[3] != 3 or video.dtype != np.uint8:
        raise ValueError(f"{backend}: frames must be (H, W, 3) uint8 RGB, got {video.shape[1:]} {video.dtype}")
    q = np.asarray(queries, np.float64)
    if q.size == 0:
        return video, np.zeros((0, 3))
    if q.ndim != 2 or q.shape[1] != 3 or not np.isfinite(q).all():
        raise ValueError(f"{backend}: queries must be a finite (N, 3) array of (t, x, y), got {q.shape}")
    t = q[:, 0].round()
    if t.min() < 0 or t.max() >= len(frames):
        raise ValueError(f"{backend}: query frame indices must lie in [0, {len(frames) - 1}], "
                         f"got [{t.min():.0f}, {t.max():.0f}]")
    return video, q


@TRACKERS.register
class CoTracker3(FromWeights):
    """PointTracker: CoTracker3 offline (``cotracker.predictor.CoTrackerPredictor``), local checkpoint.

    ``max_frames`` / ``max_points`` chunk the work (None: the whole window / all points at once);
    ``backward_tracking`` tracks points queried after frame 0 back in time too.
    """

    name = "cotracker"
    help = "CoTracker3 offline point tracker"
    weights = (WeightSpec("cotracker3.pth", "CoTracker3 offline checkpoint (facebook/cotracker3 scaled_offline.pth, "
                                            "renamed)"),)
    needs = ()

    def __init__(self, *, checkpoint: str | Path, device: str = "auto", offline: bool = True,
                 window_len: int = 60, max_frames: int | None = None, max_points: int | None = 2048,
                 backward_tracking: bool = True):
        predictor = require_package("cotracker.predictor", self.name, COTRACKER_INSTALL)
        self.checkpoint = Path(checkpoint)
        if not self.checkpoint.is_file():
            raise BackendUnavailable(f"cotracker: checkpoint not found at {self.checkpoint} "
                                     f"(put CoTracker3's scaled_offline.pth there, layout DIR/cotracker3.pth)")
        self.device = resolve_device(device)
        self.max_frames, self.max_points = max_frames, max_points
        self.backward_tracking = bool(backward_tracking)
        self.window_len, self.offline = int(window_len), bool(offline)
        cls = predictor.CoTrackerPredictor
        params = inspect.signature(cls).parameters
        kw: dict[str, Any] = {"checkpoint": str(self.checkpoint)}
        # CoTracker3's predictor takes offline/window_len; CoTracker2's only window_len
        if "offline" in params:
            kw["offline"] = self.offline
        if "window_len" in params:
            kw["window_len"] = self.window_len
        if "v2" in params:
            kw["v2"] = False
        self.model = cls(**kw).to(self.device).eval()

    @classmethod
    def from_weights(cls, weights: str | Path | None, *, path: str | Path | None = None, **kwargs: Any) -> CoTracker3:
        require_package("cotracker.predictor", cls.name, COTRACKER_INSTALL)
        return cls(checkpoint=cls.weights[0].locate(weights, path, backend=cls.name), **kwargs)

    def identity(self) -> dict:
        return {"name": self.name, "checkpoint": fingerprint(self.checkpoint), "window_len": self.window_len,
                "max_frames": self.max_frames, "backward_tracking": self.backward_tracking}

    def _run(self, video: np.ndarray) -> SegmentRunner:
        import torch

        def run(start: int, end: int, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            v = torch.from_numpy(video[start:end]).permute(0, 3, 1, 2)[None].float().to(self.device)
            qq = torch.from_numpy(q).float()[None].to(self.device)
            with torch.no_grad():
                tr, vi = self.model(v, queries=qq, backward_tracking=self.backward_tracking)
            vi = vi[0].cpu()
            # the predictor thresholds visibility at 0.9 itself; a float map gets the same rule
            vis = vi.numpy().astype(bool) if vi.dtype == torch.bool else (vi.float().numpy() > 0.9)
            return tr[0].float().cpu().numpy().reshape(end - start, len(q), 2), vis.reshape(end - start, len(q))

        return run

    def track(self, frames: Sequence[Frame], queries: np.ndarray) -> Tracks:
        """Tracks of ``queries`` (N, 3) (t, x, y) through ``frames`` (see module docstring)."""
        video, q = check_queries(frames, queries, self.name)
        tracks, vis = track_in_chunks(len(video), q, self._run(video), max_frames=self.max_frames,
                                      max_points=self.max_points)
        return Tracks(tracks=tracks, visibility=vis, queries=q.astype(np.float32))


@TRACKERS.register
class AllTracker(FromWeights):
    """PointTracker: AllTracker (dense long-range flow, ``nets.alltracker.Net``), local checkpoint.

    ``repo``: a clone of github.com/aharley/alltracker (added to ``sys.path``); ``image_size``: the
    long side the frames are resized to; ``visibility_threshold``: on confidence * visibility.
    One dense pass runs per distinct query frame (forward from it, and backward when it is > 0).
    """

    name = "alltracker"
    help = "AllTracker dense long-range point tracker (needs a clone of its repository: option repo=)"
    weights = (WeightSpec("alltracker.pth", "AllTracker checkpoint (aharley/alltracker alltracker.pth)"),)
    needs = ()

    def __init__(self, *, checkpoint: str | Path, repo: str | Path | None = None, device: str = "auto",
                 window_len: int = 16, iters: int = 4, image_size: int = 1024, visibility_threshold: float = 0.6,
                 tiny: bool = False, max_frames: int | None = None):
        if repo is not None:
            repo = str(Path(repo).expanduser().resolve())
            if not (Path(repo) / "nets" / "alltracker.py").exists():
                raise BackendUnavailable(f"alltracker: {repo} is not a clone of aharley/alltracker "
                                         f"(no nets/alltracker.py). {ALLTRACKER_INSTALL}")
            if repo not in sys.path:
                sys.path.insert(0, repo)
        nets = require_package("nets.alltracker", self.name, ALLTRACKER_INSTALL)
        if not hasattr(nets, "Net"):
            raise BackendUnavailable(f"alltracker: the module nets.alltracker at {getattr(nets, '__file__', '?')} "
                                     f"has no Net; {ALLTRACKER_INSTALL}")
        self.checkpoint = Path(checkpoint)
        if not self.checkpoint.is_file():
            raise BackendUnavailable(f"alltracker: checkpoint not found at {self.checkpoint} "
                                     f"(put alltracker.pth there, layout DIR/alltracker.pth)")
        import torch

        self.device = resolve_device(device)
        self.window_len, self.iters, self.image_size = int(window_len), int(iters), int(image_size)
        self.visibility_threshold = float(visibility_threshold)
        self.max_frames = max_frames
        self.tiny = bool(tiny)
        model = nets.Net(self.window_len, use_basicencoder=True, no_split=True) if tiny else nets.Net(self.window_len)
        try:  # tensors, dicts and numbers only: a checkpoint cannot run code when loaded
            state = torch.load(str(self.checkpoint), map_location="cpu", weights_only=True)
        except Exception as exc:  # noqa: BLE001 - torch raises several kinds for a bad file
            raise BackendUnavailable(f"alltracker: cannot read the checkpoint {self.checkpoint} as plain "
                                     f"tensors (torch.load weights_only=True): {exc}") from exc
        state = state.get("model", state) if isinstance(state, dict) else state
        model.load_state_dict(state, strict=True)
        for p in model.parameters():
            p.requires_grad_(False)
        self.model = model.to(self.device).eval()

    @classmethod
    def from_weights(cls, weights: str | Path | None, *, path: str | Path | None = None, **kwargs: Any) -> AllTracker:
        return cls(checkpoint=cls.weights[0].locate(weights, path, backend=cls.name), **kwargs)

    def identity(self) -> dict:
        return {"name": self.name, "checkpoint": fingerprint(self.checkpoint), "tiny": self.tiny, "iters": self.iters,
                "image_size": self.image_size, "visibility_threshold": self.visibility_threshold}

    def model_size(self, height: int, width: int) -> tuple[int, int]:
        """(H', W'): long side ``image_size``, both sides multiples of 8 (AllTracker's demo rule)."""
        s = min(self.image_size / height, self.image_size / width)
        return max(8, int(height * s) // 8 * 8), max(8, int(width * s) // 8 * 8)

    def _dense(self, rgbs):
        """Flow (T, 2, H', W') from frame 0 of ``rgbs`` (1, T, 3, H', W') and visibility (T, H', W')."""
        import torch

        with torch.no_grad():
            flows, visconf = self.model.forward_sliding(rgbs, iters=self.iters, sw=None, is_training=False)[:2]
        flows, visconf = flows[0].float(), visconf[0].float()
        return flows, visconf[:, 0] * visconf[:, 1]

    def _run(self, video: np.ndarray) -> SegmentRunner:
        import cv2
        import torch

        H, W = video.shape[1:3]
        H2, W2 = self.model_size(H, W)
        small = np.stack([cv2.resize(im, (W2, H2), interpolation=cv2.INTER_LINEAR) for im in video])
        rgbs_all = torch.from_numpy(small).permute(0, 3, 1, 2).float()[None]  # (1, T, 3, H', W')
        sx, sy = W2 / W, H2 / H

        def run(start: int, end: int, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            n, Tn = len(q), end - start
            out = np.zeros((Tn, n, 2), np.float32)
            vis = np.zeros((Tn, n), bool)
            # pixel-centre scaling into the model's resolution
            xy = np.stack([(q[:, 1] + 0.5) * sx - 0.5, (q[:, 2] + 0.5) * sy - 0.5], axis=1)
            rgbs = rgbs_all[:, start:end].to(self.device)
            for tq in np.unique(q[:, 0].astype(int)):
                sel = np.flatnonzero(q[:, 0].astype(int) == tq)
                pts = torch.from_numpy(xy[sel]).float()
                if tq < Tn - 1:
                    flow, vc = self._dense(rgbs[:, tq:])
                    pos, v = _sample(flow, vc, pts)
                    out[tq:, sel], vis[tq:, sel] = pos, v >= self.visibility_threshold
                if tq > 0:
                    flow, vc = self._dense(rgbs[:, : tq + 1].flip(1))
                    pos, v = _sample(flow, vc, pts)
                    out[:tq, sel] = pos[::-1][:-1]
                    vis[:tq, sel] = (v[::-1] >= self.visibility_threshold)[:-1]
                out[tq, sel], vis[tq, sel] = xy[sel], True
            # back to the input frames' pixels
            out[..., 0] = (out[..., 0] + 0.5) / sx - 0.5
            out[..., 1] = (out[..., 1] + 0.5) / sy - 0.5
            return out, vis

        return run

    def track(self, frames: Sequence[Frame], queries: np.ndarray) -> Tracks:
        """Tracks of ``queries`` (N, 3) (t, x, y) through ``frames`` (see module docstring)."""
        video, q = check_queries(frames, queries, self.name)
        tracks, vis = track_in_chunks(len(video), q, self._run(video), max_frames=self.max_frames)
        return Tracks(tracks=tracks, visibility=vis, queries=q.astype(np.float32))


def _sample(flow, visconf, pts) -> tuple[np.ndarray, np.ndarray]:
    """Bilinear samples at ``pts`` (n, 2) (x, y): positions pts + flow (T, n, 2) and visibility (T, n)."""
    import torch
    import torch.nn.functional as F

    T, _, H, W = flow.shape
    flow, visconf, pts = flow.cpu(), visconf.cpu(), pts.cpu()
    grid = torch.stack([2 * pts[:, 0] / max(W - 1, 1) - 1, 2 * pts[:, 1] / max(H - 1, 1) - 1], dim=-1)
    grid = grid[None, None].expand(T, 1, -1, 2)  # align_corners=True: -1 / +1 are the corner pixel centres
    f = F.grid_sample(flow, grid, mode="bilinear", align_corners=True, padding_mode="border")[:, :, 0]  # (T, 2, n)
    v = F.grid_sample(visconf[:, None], grid, mode="bilinear", align_corners=True, padding_mode="border")[:, 0, 0]
    pos = pts[None] + f.permute(0, 2, 1)
    return pos.numpy().astype(np.float32), v.numpy()
