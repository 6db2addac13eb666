"""Global Object Memory (PLOT Sec. 3.3): frame-level detections -> consistent object tracks.

One forward pass over the window, then clean-up checks. Each check has a switch in the config's
``memory`` section (flat keys ``gom_*``) for the ablation; the names below are that section's fields.

Forward pass, frame s = 0..T-1:
    1. every candidate entry draws its tracked mask at s: the convex hull of the visible tracked
       points seeded by its three observations nearest in time (grounding.hull_mask_iou);
    2. Hungarian matching (Eq. 2) of entries vs predicted masks at s, IoU >= ``hungarian_iou``;
    3. an unmatched detection opens a new entry only if its score > ``tau``;
    4. an entry unmatched for ``max_missed`` consecutive frames has *left*. With ``relink`` a
       left entry stays a candidate: it is revived when a detection matches its tracked mask (its
       points were tracked through the occlusion) or, failing that, when an unmatched detection's
       3D centre lies within ``relink_distance`` of the entry's predicted world position
       (constant-velocity extrapolation of its last two world centres).
Naive association (``association="naive"``, the paper's contrast to its memory, Tab. 5 bottom):
    step 1 draws only the entries observed at s-1, each from the queries seeded on its mask of
    frame s-1 alone (the previous frame's tracked mask); an entry unmatched at s has ended, at once
    (no ``max_missed``, no relink: a lost object that comes back is a new track). The tracks are
    gap-free, so the pipeline recovers no frame inside them; the preset ``naive_association`` also
    switches off the clean-up below and the projected boxes (``boxes.project_fused``).
Clean-up after the pass:
    * ``merge_duplicates``: (without ``merge_short``, entries spanning fewer than min_track_length
      frames are dropped first: glued together across their gaps they would make a long track of
      few observations, boxed in every frame between them) two entries are one object when the tracked mask of one overlaps
      the predicted masks of the other (IoU >= ``merge_iou``) in at least ``merge_min_fraction``
      of the frames where both can be compared; the later entry is merged into the earlier (a frame
      seen by both keeps the higher-scoring detection).
    * ``discard_incoherent``: an entry whose detections' depth jumps by more than
      ``incoherent_depth_jump`` (relative) in over 30 % of its steps is not one object: discarded.
    * tracklets spanning fewer than min(``min_track_length``, T) frames are dropped.
    * ``class_vote``: class = score-weighted vote over the track (else the first detection's).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from plot_train.perception.protocols import Instances
from plot_train.plot.config import MemoryConfig
from plot_train.plot.grounding import Grounding, hull_mask_iou, hungarian, mask_boxes


@dataclass
class ObjectTrack:
    """One object of the window: ``observations[t]`` = index of its matched predicted mask in frame t."""

    track_id: int
    cls: str
    observations: dict[int, int]
    score: float
    flags: list[str] = field(default_factory=list)

    @property
    def frames(self) -> list[int]:
        return sorted(self.observations)


@dataclass
class MemoryResult:
    """Tracks kept by the memory, plus counts of what each check did (for the log and the ablation)."""

    tracks: list[ObjectTrack]
    stats: dict[str, int]
    log: list[str] = field(default_factory=list)


@dataclass
class _Entry:
    id: int
    obs: dict[int, int] = field(default_factory=dict)
    missed: int = 0
    left: bool = False
    world: dict[int, np.ndarray] = field(default_factory=dict)  # frame -> detection centre in ref frame


def detection_centres(instances: Sequence[Instances], depths: np.ndarray, K: np.ndarray,
                      cam_to_ref: np.ndarray, stride: int = 2) -> list[np.ndarray]:
    """3D centre (median of lifted mask pixels) of every detection, in the reference camera; NaN if no depth."""
    out = []
    for t, inst in enumerate(instances):
        c = np.full((len(inst), 3), np.nan)
        for k in range(len(inst)):
            v, u = np.nonzero(inst.masks[k][::stride, ::stride])
            z = depths[t][v * stride, u * stride]
            good = z > 0
            if good.sum() >= 3:
                xy = np.stack([u[good] * stride, v[good] * stride], 1).astype(float)
                x = (xy[:, 0] - K[0, 2]) * z[good] / K[0, 0]
                y = (xy[:, 1] - K[1, 2]) * z[good] / K[1, 1]
                p = np.median(np.stack([x, y, z[good]], 1), 0)
                c[k] = cam_to_ref[t][:3, :3] @ p + cam_to_ref[t][:3, 3]
        out.append(c)
    return out


def _candidates(entries: list[_Entry], s: int, memory: MemoryConfig) -> list[tuple[_Entry, dict[int, int]]]:
    """The entries that may take a detection at frame s, each with the observations its tracked mask
    is seeded from: the memory's (not left, or left with ``relink``; all observations), or the naive
    tracker's (observed at s-1; that observation alone)."""
    if memory.association == "naive":
        return [(e, {s - 1: e.obs[s - 1]}) for e in entries if (s - 1) in e.obs]
    return [(e, e.obs) for e in entries if (not e.left) or memory.relink]


def _tracked_points(g: Grounding, obs: dict[int, int], s: int, last: int = 3) -> np.ndarray:
    """Visible positions at frame s of the queries seeded by the ``last`` observations nearest in time to s.

    Nearest, not latest: a mask seeded when the object was truncated or tiny covers little of it
    at a distant frame.
    """
    frames = sorted((t for t in obs if t != s), key=lambda t: (abs(t - s), t))[:last]
    pts = []
    for t in frames:
        idx = g.object_queries.get((t, obs[t]))
        if idx is None or len(idx) == 0:
            continue
        vis = g.tracks.visibility[s, idx]
        pts.append(g.tracks.tracks[s, idx[vis]])
    return np.concatenate(pts, 0) if pts else np.zeros((0, 2), np.float32)


def run_memory(instances: Sequence[Instances], grounding: Grounding, centres: list[np.ndarray],
               memory: MemoryConfig) -> MemoryResult:
    """Associate detections of a window into object tracks (see module docstring).

    ``centres[t]`` (n_t, 3): each detection's 3D centre in the reference camera (m; NaN without
    depth), from ``detection_centres``.
    """
    boxes = [mask_boxes(inst.masks) for inst in instances]
    entries: list[_Entry] = []
    stats = {"new": 0, "left": 0, "relinked": 0, "merged": 0, "incoherent": 0, "short": 0,
             "low_score_ignored": 0}
    log: list[str] = []
    for s in range(len(instances)):
        _forward_step(s, entries, instances, grounding, centres, boxes, memory, stats)
    if memory.merge_duplicates:
        if not memory.merge_short:  # fragments the length rule drops are not glued into a long track first
            entries = _drop_short(entries, len(instances), memory, stats)
        entries = _merge(entries, instances, grounding, boxes, memory.merge_iou, memory.merge_min_fraction, stats)
    kept = _clean_up(entries, len(instances), memory, stats, log)
    tracks = [_to_track(new_id, e, instances, memory.class_vote) for new_id, e in enumerate(kept)]
    return MemoryResult(tracks, stats, log)


def _forward_step(s: int, entries: list[_Entry], instances: Sequence[Instances], grounding: Grounding,
                  centres: list[np.ndarray], boxes: list[np.ndarray], memory: MemoryConfig,
                  stats: dict[str, int]) -> None:
    """Steps 1-4 of the forward pass at frame s (module docstring); updates ``entries`` and ``stats``."""
    inst = instances[s]
    seeded = _candidates(entries, s, memory)
    cands = [e for e, _ in seeded]
    iou = np.zeros((len(cands), len(inst)))
    for i, (_, seeds) in enumerate(seeded):
        pts = _tracked_points(grounding, seeds, s)
        if len(pts) < max(3, memory.min_tracked_points):
            continue
        for k in range(len(inst)):
            iou[i, k] = hull_mask_iou(pts, inst.masks[k], boxes[s][k])
    pairs = hungarian(iou, memory.hungarian_iou)
    matched_e = {i for i, _ in pairs}
    matched_k = {k for _, k in pairs}
    for i, k in pairs:
        e = cands[i]
        if e.left:
            stats["relinked"] += 1
            e.left = False
        e.obs[s] = k
        e.missed = 0
        if np.isfinite(centres[s][k]).all():
            e.world[s] = centres[s][k]
    unmatched = [k for k in range(len(inst)) if k not in matched_k]
    if memory.relink and unmatched:
        _relink_by_position(s, cands, matched_e, unmatched, centres[s], memory.relink_distance, stats)
    for i, e in enumerate(cands):
        if i in matched_e:
            continue
        e.missed += 1
        ended = memory.association == "naive" or e.missed >= memory.max_missed
        if not e.left and ended:
            e.left = True
            stats["left"] += 1
    for k in unmatched:
        if float(inst.scores[k]) > memory.tau:
            e = _Entry(id=len(entries), obs={s: k})
            if np.isfinite(centres[s][k]).all():
                e.world[s] = centres[s][k]
            entries.append(e)
            stats["new"] += 1
        else:
            stats["low_score_ignored"] += 1


def _relink_by_position(s: int, cands: list[_Entry], matched_e: set[int], unmatched: list[int],
                        centres_s: np.ndarray, relink_distance: float, stats: dict[str, int]) -> None:
    """Left entries vs unmatched detections at frame s by 3D position; updates the arguments in place."""
    left = [e for i, e in enumerate(cands) if e.left and i not in matched_e and e.world]
    for e in left:
        pred = _predict_world(e, s)
        best, best_d = None, relink_distance
        for k in unmatched:
            c = centres_s[k]
            if np.isfinite(c).all() and np.linalg.norm(c - pred) < best_d:
                best, best_d = k, float(np.linalg.norm(c - pred))
        if best is not None:
            e.left, e.missed = False, 0
            e.obs[s] = best
            e.world[s] = centres_s[best]
            unmatched.remove(best)
            matched_e.add(cands.index(e))
            stats["relinked"] += 1


def _drop_short(entries: list[_Entry], T: int, memory: MemoryConfig, stats: dict[str, int]) -> list[_Entry]:
    """The entries spanning at least min(``min_track_length``, T) frames (the others counted as short)."""
    need = min(memory.min_track_length, T)
    kept = [e for e in entries if max(e.obs) - min(e.obs) + 1 >= need]
    stats["short"] += len(entries) - len(kept)
    return kept


def _clean_up(entries: list[_Entry], T: int, memory: MemoryConfig, stats: dict[str, int],
              log: list[str]) -> list[_Entry]:
    """The entries that span min(``min_track_length``, T) frames and, if checked, are coherent."""
    kept: list[_Entry] = []
    for e in _drop_short(entries, T, memory, stats):
        if memory.discard_incoherent and _incoherent(e, memory.incoherent_depth_jump):
            stats["incoherent"] += 1
            log.append(f"memory: entry {e.id} discarded: its detections' depth jumps (not one object)")
            continue
        kept.append(e)
    return kept


def _to_track(track_id: int, e: _Entry, instances: Sequence[Instances], class_vote: bool) -> ObjectTrack:
    """An entry as an ObjectTrack: class by score-weighted vote (or the first detection's), mean score."""
    votes: dict[str, float] = {}
    scores = []
    for t, k in e.obs.items():
        c = instances[t].classes[k]
        sc = float(instances[t].scores[k])
        votes[c] = votes.get(c, 0.0) + max(sc, 1e-3)
        scores.append(sc)
    cls = max(votes, key=votes.get) if class_vote else instances[min(e.obs)].classes[e.obs[min(e.obs)]]
    return ObjectTrack(track_id, cls, dict(sorted(e.obs.items())), float(np.mean(scores)))


def _predict_world(e: _Entry, s: int) -> np.ndarray:
    fr = sorted(e.world)
    last = e.world[fr[-1]]
    if len(fr) < 2:
        return last
    prev = e.world[fr[-2]]
    vel = (last - prev) / max(1, fr[-1] - fr[-2])
    return last + vel * (s - fr[-1])


def _incoherent(e: _Entry, jump: float) -> bool:
    fr = sorted(e.world)
    if len(fr) < 3:
        return False
    z = np.array([e.world[t][2] for t in fr])  # depth along the reference camera's z
    d = np.abs(np.diff(z)) / np.maximum(np.abs(z[:-1]), 1.0)
    return bool((d > jump).mean() > 0.3)


def _merge(entries, instances, g, boxes, merge_iou, min_fraction, stats):
    alive = list(entries)
    changed = True
    while changed:
        changed = False
        for i in range(len(alive)):
            for j in range(i + 1, len(alive)):
                a, b = alive[i], alive[j]
                if _same_object(a, b, instances, g, boxes, merge_iou, min_fraction):
                    for t, k in b.obs.items():
                        if t not in a.obs or instances[t].scores[k] > instances[t].scores[a.obs[t]]:
                            a.obs[t] = k
                            if t in b.world:
                                a.world[t] = b.world[t]
                    a.obs = dict(sorted(a.obs.items()))
                    alive.pop(j)
                    stats["merged"] += 1
                    changed = True
                    break
            if changed:
                break
    return alive


def _same_object(a, b, instances, g, boxes, merge_iou, min_fraction) -> bool:
    hits, total = 0, 0
    for s, kb in b.obs.items():
        if s in a.obs and a.obs[s] == kb:
            hits += 1
            total += 1
            continue
        pts = _tracked_points(g, {t: k for t, k in a.obs.items() if t != s}, s)
        if len(pts) < 3:
            continue
        total += 1
        if hull_mask_iou(pts, instances[s].masks[kb], boxes[s][kb]) >= merge_iou:
            hits += 1
    return total > 0 and hits / total >= min_fraction and hits >= 1
