"""Run PLOT variants over the validation sequences and measure them.

One *pass* = one simulated perception preset and one window length: every window's perception
(segmenter, depth, tracker: ``run_perception``) is computed once and each PLOT *variant* (a
PlotConfig, optionally with a transform of the window / perception, e.g. a wrong K or no background
tracks) runs the geometry stages on it (``label_from_perception``). Nothing is kept between
windows, so memory stays at one window's perception.

Metrics (all on every frame of every validation sequence):
    KITTI AP (R40, %), AP_3D / AP_BEV at IoU 0.3 and 0.5, Easy / Moderate / Hard;
    label accuracy (AP2D / AOE / ASE, near / mid / far, static / all; nuScenes-style);
    depth RMSE (m) of the preset on pixels with GT depth in (0, 80] m (as tools/calibrate_sim.py);
    pose ATE (m): RMSE over non-reference frames of the translation error of PLOT's cam_to_ref
        against the true camera-t -> window-reference-camera motion;
    seconds per frame of perception and of the geometry stages (this machine, wall clock).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

DEPTH_RMSE_MAX = 80.0  # m, pixels farther are left out of the depth RMSE (tools/calibrate_sim.py)
# PlotConfig fields that decide the perception run (prompts, and the queries: the grounding section
# and the seed); variants of one pass must agree on them
_PERCEPTION_FIELDS = ("prompts", "grounding", "seed")


@dataclass
class Variant:
    """A PLOT variant: its name, config and an optional transform
    (BenchSequence, Window, WindowPerception) -> (Window, WindowPerception) applied before PLOT."""

    name: str
    config: object  # PlotConfig
    transform: Callable | None = None


@dataclass
class VariantResult:
    name: str
    labels: dict = field(default_factory=dict)  # frame name -> list[KittiObject]
    pose_errors: list = field(default_factory=list)  # m, per non-reference frame
    seconds_geometry: float = 0.0
    frames: int = 0

    @property
    def ate(self) -> float | None:
        e = np.asarray(self.pose_errors, float)
        return float(np.sqrt(np.mean(e**2))) if e.size else None


@dataclass
class PassResult:
    preset: str
    window: int
    variants: dict
    depth_rmse: float | None
    seconds_perception: float
    frames: int


def tile(n: int, size: int) -> list[tuple[int, int]]:
    """Non-overlapping windows [a, b) of ``size`` frames over ``n`` frames; a remainder shorter than
    min(5, size) frames joins the previous window (as the loaders' policy)."""
    spans = [(a, min(a + size, n)) for a in range(0, n, size)]
    if len(spans) > 1 and spans[-1][1] - spans[-1][0] < min(5, size):
        last = spans.pop()
        spans[-1] = (spans[-1][0], last[1])
    return spans


def run_pass(seqs, preset: str, window: int, variants: list[Variant], *, perception_seed: int = 0,
             log=None) -> PassResult:
    """Perception of ``preset`` once per window of ``window`` frames, then every variant on it."""
    from plot_train.data.frames import Window
    from plot_train.perception.sim import sim_perception
    from plot_train.plot.pipeline import label_from_perception, run_perception

    base = variants[0].config
    for v in variants[1:]:
        for f in _PERCEPTION_FIELDS:
            if getattr(v.config, f) != getattr(base, f):
                raise ValueError(f"variant '{v.name}': PlotConfig.{f} differs from '{variants[0].name}'; "
                                 "variants of one pass must share the perception settings")
    results = {v.name: VariantResult(v.name) for v in variants}
    se, n_px, t_perc, n_frames = 0.0, 0, 0.0, 0
    t_start = time.perf_counter()
    for s in seqs:
        perception = sim_perception(s.root, preset, s.noise_seed(perception_seed))
        poses = np.asarray(s.truth.poses, float)  # cam_t -> cam_0 of the sequence
        for a, b in tile(len(s.frames), window):
            win = Window(sequence=s.name, frames=s.frames[a:b], keyframe=None)
            t0 = time.perf_counter()
            wp = run_perception(win, perception, base)
            t_perc += time.perf_counter() - t0
            n_frames += b - a
            for i in range(b - a):
                d = s.truth.depth(a + i).astype(np.float64)
                m = (d > 0) & (d <= DEPTH_RMSE_MAX)
                se += float(np.sum((wp.depths[i].astype(np.float64)[m] - d[m]) ** 2))
                n_px += int(m.sum())
            gt_to_ref = np.linalg.inv(poses[a])[None] @ poses[a:b]
            for v in variants:
                w2, wp2 = v.transform(s, win, wp) if v.transform else (win, wp)
                t0 = time.perf_counter()
                lab = label_from_perception(w2, wp2, v.config)
                r = results[v.name]
                r.seconds_geometry += time.perf_counter() - t0
                r.frames += b - a
                for i in range(b - a):
                    r.labels[s.frame_name(a + i)] = list(lab.objects[i])
                err = np.linalg.norm(lab.cam_to_ref[1:, :3, 3] - gt_to_ref[1:, :3, 3], axis=1)
                r.pose_errors.extend(float(x) for x in err)
        if log:
            log(f"  {preset} / {window} frames: {s.tag}/{s.name} done ({time.perf_counter() - t_start:.0f} s)")
    rmse = float(np.sqrt(se / n_px)) if n_px else None
    return PassResult(preset, window, results, rmse, t_perc, n_frames)


def baseline_labels(seqs, preset: str, config, *, perception_seed: int = 0) -> VariantResult:
    """The single-frame baseline (``single_frame_baseline``) on every frame."""
    from plot_train.perception.sim import sim_perception
    from plot_train.plot.pipeline import single_frame_baseline

    r = VariantResult("single-frame baseline")
    for s in seqs:
        perception = sim_perception(s.root, preset, s.noise_seed(perception_seed))
        for t, f in enumerate(s.frames):
            t0 = time.perf_counter()
            lab = single_frame_baseline(f, perception, config)
            r.seconds_geometry += time.perf_counter() - t0
            r.frames += 1
            r.labels[s.frame_name(t)] = list(lab.objects[0])
    return r


# ---------------------------------------------------------------------------------- transforms
def without_camera_motion(seq, window, wp):
    """No camera-motion compensation: PLOT gets no background tracks, so Eq. 4 has nothing to
    register and every frame keeps the identity pose (the camera is taken as static)."""
    g = dataclasses.replace(wp.grounding, background=np.zeros(0, np.int64))
    return window, dataclasses.replace(wp, grounding=g)


def focal_error(rel: float):
    """A transform handing PLOT K with fx and fy scaled by (1 + rel) (principal point kept)."""

    def apply(seq, window, wp):
        frames = []
        for f in window.frames:
            K = np.asarray(f.K, float).copy()
            K[0, 0] *= 1.0 + rel
            K[1, 1] *= 1.0 + rel
            frames.append(dataclasses.replace(f, K=K))
        return dataclasses.replace(window, frames=frames), wp

    return apply


def estimated_intrinsics(preset: str, perception_seed: int = 0):
    """A transform handing PLOT the simulated depth model's own K estimate of the sequence
    (``SimDepth.estimate(frame, estimate_intrinsics=True).K``: the preset's per-sequence focal error)."""
    from plot_train.perception.sim import SimDepth

    cache: dict = {}

    def apply(seq, window, wp):
        key = str(seq.root)
        if key not in cache:
            dep = SimDepth(seq.root, preset, seq.noise_seed(perception_seed))
            cache[key] = np.asarray(dep.estimate(seq.frames[0], estimate_intrinsics=True).K, float)
        frames = [dataclasses.replace(f, K=cache[key].copy()) for f in window.frames]
        return dataclasses.replace(window, frames=frames), wp

    apply.estimates = cache  # type: ignore[attr-defined]
    return apply


# ---------------------------------------------------------------------------------- metrics
def kitti_ap(gt, labels: dict, names: list[str], height: int, classes) -> dict:
    """KITTI AP JSON (``KittiEvalResult.to_json``) of ``labels`` on the frames ``names``."""
    from plot_train.ablation.bench_set import kitti_scaled
    from plot_train.eval.kitti_ap import KittiEvalConfig, evaluate_kitti
    from plot_train.eval.labelset import LabelSet

    det = LabelSet.from_objects([labels.get(n, []) for n in names], names)
    cfg = KittiEvalConfig(classes=tuple(classes), iou_thresholds=(0.3, 0.5), metrics=("3d", "bev"))
    return evaluate_kitti(kitti_scaled(gt, height), kitti_scaled(det, height), cfg).to_json()


def label_accuracy(gt, gt_moving, labels: dict, names: list[str], classes) -> dict:
    """Label-accuracy JSON (``accuracy_to_json``): {class: {all|static: {all|near|mid|far: {...}}}}."""
    from plot_train.eval.label_accuracy import LabelAccuracyConfig, accuracy_to_json, evaluate_label_accuracy
    from plot_train.eval.labelset import LabelSet

    det = LabelSet.from_objects([labels.get(n, []) for n in names], names)
    table = evaluate_label_accuracy(gt, det, LabelAccuracyConfig(classes=tuple(classes)), gt_moving=gt_moving)
    return accuracy_to_json(table)


def ap_row(js: dict, cls: str = "Car", iou: str = "0.3") -> dict:
    """{"3d": [E, M, H], "bev": [E, M, H]} (R40, %) of one class and IoU from a KITTI AP JSON."""
    from plot_train.eval.ap_result import APResult

    ap = APResult.from_json(js)
    return {"3d": list(ap.ap(cls, "3d", float(iou), "R40")), "bev": list(ap.ap(cls, "bev", float(iou), "R40"))}
