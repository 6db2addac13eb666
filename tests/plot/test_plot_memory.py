"""Global Object Memory: association against the fake world's identities."""

import numpy as np
import pytest

from plot_train.perception.protocols import Instances
from plot_train.plot.config import PRESETS, MemoryConfig, PlotConfig, preset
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


# ---------------------------------------------------------------------------------- naive association
def _object_tracks(res, wp, obj):
    """The tracks holding observations of ground-truth object ``obj``, each as its sorted frames."""
    return [sorted(t for t, k in tr.observations.items()) for tr in res.tracks
            if any(wp.instances[t].gt_ids[k] == obj for t, k in tr.observations.items())]


def test_naive_association_gives_a_new_id_after_a_short_occlusion(scene):
    """Object 1 missed in frames 4-5 (fewer than max_missed): the memory keeps its id through the gap,
    the naive tracker (previous frame's tracked mask only) ends the track and opens a new one."""
    seg = GapSegmenter(scene.perception().segmenter, obj=1, frames=[4, 5])
    short = {"min_track_length": 3}  # keep both fragments, so that the split is visible
    res_gom, wp_gom = _associate(scene, seg, PlotConfig().replace(**short))
    assert _object_tracks(res_gom, wp_gom, 1) == [[t for t in range(scene.T) if t not in (4, 5)]]
    naive = PlotConfig().replace(**PRESETS["naive_association"], **short)
    res, wp = _associate(scene, seg, naive)
    assert _object_tracks(res, wp, 1) == [[0, 1, 2, 3], list(range(6, scene.T))]
    _scores(res, wp)  # no track mixes two objects (asserted inside)
    # every naive track is gap-free: an entry unmatched once has ended
    for tr in res.tracks:
        assert tr.frames == list(range(tr.frames[0], tr.frames[-1] + 1))
    # objects detected in every frame keep one id under both rules
    for obj in (0, 2):
        assert len(_object_tracks(res, wp, obj)) == 1 and len(_object_tracks(res_gom, wp_gom, obj)) == 1
    assert res.stats["relinked"] == 0 and res.stats["merged"] == 0


def test_naive_association_follows_every_object_without_gaps(scene):
    """Detections in every frame: frame-to-frame linking through the previous frame's tracked mask
    alone keeps one track per object over the whole window, as the memory does."""
    res, wp = _associate(scene, scene.perception().segmenter, PlotConfig().replace(**PRESETS["naive_association"]))
    _, n_tracks = _scores(res, wp)
    assert n_tracks and all(n == 1 for n in n_tracks.values())
    assert res.stats["new"] == len(res.tracks) + res.stats["short"]


def test_naive_association_config_is_validated():
    with pytest.raises(ValueError, match="gom_relink"):
        PlotConfig().replace(gom_association="naive")  # re-linking needs the memory's lost entries
    with pytest.raises(ValueError, match="gom_association"):
        PlotConfig().replace(gom_association="hungarian")
    cfg = preset("naive_association")
    assert cfg.memory.association == "naive" and not cfg.boxes.project_fused and not cfg.memory.class_vote


def test_naive_association_labels_no_box_where_the_detection_is_missing(scene):
    """Object 1 missed in frames 4-5: the GOM's track spans the gap, so those frames get its (recovered)
    box near the true one; under naive association they get no box of it (nor a projected one),
    while its detected frames still do."""
    from plot_train.plot.pipeline import label_window

    p = scene.perception()
    p.segmenter = GapSegmenter(p.segmenter, obj=1, frames=[4, 5])
    short = {"min_track_length": 3}

    def near_truth(lab, t):
        gt, ids = scene.gt_objects(t)
        truth = np.asarray(gt[ids.index(1)].location)
        return [o for o in lab.objects[t] if np.linalg.norm(np.asarray(o.location)[[0, 2]] - truth[[0, 2]]) < 2.0]

    gom = label_window(scene.window(), p, PlotConfig().replace(**short))
    naive = label_window(scene.window(), p, PlotConfig().replace(**PRESETS["naive_association"], **short))
    for t in (4, 5):
        assert near_truth(gom, t), f"frame {t}: the GOM recovers object 1"
        assert not near_truth(naive, t), f"frame {t}: naive association has no box where the detection is missing"
    for t in (2, 3, 6, 7):
        assert near_truth(naive, t)
    assert "recovered" not in {f for fr in naive.flags for fl in fr for f in fl}
    assert "projected" not in {f for fr in naive.flags for fl in fr for f in fl}
