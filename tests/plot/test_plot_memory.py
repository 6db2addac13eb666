"""Global Object Memory: association against the fake world's identities."""

import numpy as np

from plot_train.perception.protocols import Instances
from plot_train.plot.config import MemoryConfig, PlotConfig
from plot_train.plot.memory import detection_centres, run_memory
from plot_train.plot.pipeline import run_perception


class GapSegmenter:
    """The fake segmenter with a detector gap: object ``obj`` is missed in ``frames``."""

    name = "gap-seg"

    def __init__(self, inner, obj, frames, duplicate=None):
        self.inner, self.obj, self.frames, self.duplicate = inner, obj, set(frames), duplicate

    def segment(self, frame, prompts):
        inst = self.inner.segment(frame, prompts)
        keep = [k for k, g in enumerate(inst.gt_ids) if not (g == self.obj and frame.key[1] in self.frames)]
        masks, classes = inst.masks[keep], [inst.classes[k] for k in keep]
        scores, gt = inst.scores[keep], [inst.gt_ids[k] for k in keep]
        if self.duplicate is not None and self.duplicate in gt:  # a second, slightly eroded mask of one object
            k = gt.index(self.duplicate)
            m = masks[k].copy()
            m[np.nonzero(m)[0].min()] = False
            masks, classes = np.concatenate([masks, m[None]]), classes + [classes[k]]
            scores, gt = np.append(scores, 0.55), gt + [self.duplicate]
        out = Instances(masks, classes, scores)
        out.gt_ids = gt
        return out


def _associate(world, segmenter, cfg):
    p = world.perception()
    p.segmenter = segmenter
    win = world.window()
    wp = run_perception(win, p, cfg)
    cam = world.poses  # exact ego-motion: this test is about association alone
    centres = detection_centres(wp.instances, wp.depths, world.K, cam)
    res = run_memory(wp.instances, wp.grounding, centres, cfg.memory)
    return res, wp


def _scores(res, wp):
    """(accuracy, tracks per GT object): accuracy = share of observations in the track of their object's majority."""
    owner = {}
    for tr in res.tracks:
        for t, k in tr.observations.items():
            owner[(t, k)] = tr.track_id
    per_obj = {}
    for t, inst in enumerate(wp.instances):
        for k, g in enumerate(inst.gt_ids):
            if (t, k) in owner:
                per_obj.setdefault(g, []).append(owner[(t, k)])
    correct = total = 0
    n_tracks = {}
    for g, ids in per_obj.items():
        vals, counts = np.unique(ids, return_counts=True)
        correct += counts.max()
        total += len(ids)
        n_tracks[g] = len(vals)
    # no track may hold two objects
    for tr in res.tracks:
        objs = {wp.instances[t].gt_ids[k] for t, k in tr.observations.items()}
        assert len(objs) == 1, f"track {tr.track_id} mixes objects {objs}"
    return correct / max(total, 1), n_tracks


def test_association_with_random_dropouts(scene):
    cfg = PlotConfig()
    p = scene.perception(dropout=0.3, seed=3)
    res, wp = _associate(scene, p.segmenter, cfg)
    acc, n_tracks = _scores(res, wp)
    print("accuracy", acc, "tracks per object", n_tracks, res.stats)
    assert acc >= 0.95
    assert all(n == 1 for n in n_tracks.values())


def test_occlusion_gap_is_relinked_and_fragments_without_relink(scene):
    seg = GapSegmenter(scene.perception().segmenter, obj=1, frames=range(3, 9))  # 6 missed frames > max_missed
    res, wp = _associate(scene, seg, PlotConfig())
    _, n_tracks = _scores(res, wp)
    assert n_tracks[1] == 1 and res.stats["relinked"] >= 1
    off = PlotConfig().replace(gom_relink=False, gom_merge_duplicates=False, min_track_length=3)
    res_off, wp_off = _associate(scene, seg, off)
    _, n_off = _scores(res_off, wp_off)
    assert n_off[1] == 2  # the ablation shows the fragment


def test_duplicate_detections_are_merged(scene):
    seg = GapSegmenter(scene.perception().segmenter, obj=-1, frames=[], duplicate=0)
    res, wp = _associate(scene, seg, PlotConfig().replace(tau=0.5))
    # the duplicate (score 0.55 > tau) opened an entry; the merge check folds it into object 0's
    owners = [tr for tr in res.tracks if any(wp.instances[t].gt_ids[k] == 0 for t, k in tr.observations.items())]
    assert len(owners) == 1 and res.stats["merged"] >= 1


def test_tau_short_tracklets_and_class_vote(scene):
    seg = scene.perception().segmenter

    class Flipper:
        name = "flip"

        def segment(self, frame, prompts):
            inst = seg.segment(frame, prompts)
            # object 0 is called "Pedestrian" in 3 of 12 frames (class flips) and scores at most 0.4
            cls = list(inst.classes)
            for k, g in enumerate(inst.gt_ids):
                if g == 0 and frame.key[1] % 4 == 0:
                    cls[k] = "Pedestrian"
            sc = inst.scores.copy()
            sc[[k for k, g in enumerate(inst.gt_ids) if g == 5]] = 0.4  # the pedestrian is never > tau
            out = Instances(inst.masks, cls, sc)
            out.gt_ids = inst.gt_ids
            return out

    res, wp = _associate(scene, Flipper(), PlotConfig())
    by_obj = {wp.instances[min(tr.observations)].gt_ids[tr.observations[min(tr.observations)]]: tr
              for tr in res.tracks}
    assert by_obj[0].cls == "Car"
    assert 5 not in by_obj and res.stats["low_score_ignored"] > 0
    # a window of 3 frames: tracks are kept if they span all 3 (min(5, T))
    short = run_memory(wp.instances[:3], wp.grounding, [np.full((len(i), 3), np.nan) for i in wp.instances[:3]],
                       MemoryConfig())
    assert short.tracks
