"""The ablation tables: each builds its rows on the validation set and renders them in the
paper's layout, every cell ``ours (paper)``.

A table function takes a :class:`Context` and returns ``(markdown, rows, paper)``; ``run_table``
adds the header (what was measured, on what, with which command) and writes OUT/<name>.md and
OUT/<name>.json atomically. The JSON layout (pinned by tests/ablation):

    {"table": name, "paper_source": "tab/...", "quick": bool, "command": str, "date": UTC ISO,
     "seconds": float, "config": {...}, "validation": {"frames": int, "sequences": [...]},
     "rows": [{"name": str, ...metrics...}], "paper": {...}, "notes": [str]}

Row metrics: ``AP_3D@0.3`` / ``AP_BEV@0.3`` / ``AP_3D@0.5`` / ``AP_BEV@0.5``: [Easy, Mod., Hard]
(Car, R40, %), ``pedestrian``: the same for Pedestrian, plus the table's own columns.
"""

from __future__ import annotations

import datetime as _dt
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from plot_train.ablation import paper
from plot_train.ablation.config import AblationConfig

TABLES = {  # name -> paper source file
    "frames": "tab/tab4_v2",
    "gom": "tab/tab5_gom_standalone (bottom)",
    "standalone": "tab/tab5_gom_standalone (top)",
    "noise": "tab/tab6_depth_tracker",
    "camera-motion": "tab/atab2_orient",
    "intrinsics": "tab/atab5_intrinsics",
    "labelacc": "tab/tab_labelacc",
}


@dataclass
class Context:
    """What every table shares: settings, output folder, the world cache and a log."""

    config: AblationConfig
    out: Path
    worlds: Path
    command: str = ""
    log: object = print
    _bench: tuple | None = field(default=None, repr=False)

    def bench(self):
        """(sequences, ground-truth LabelSet, moving flags, frame names) of the validation set."""
        if self._bench is None:
            from plot_train.ablation.bench_set import ground_truth, load_validation_set

            seqs = load_validation_set(self.worlds, self.config.world, log=self.log)
            gt, moving, names = ground_truth(seqs)
            self._bench = (seqs, gt, moving, names)
        return self._bench


# ---------------------------------------------------------------------------------- formatting
def _f(v, nd: int = 2) -> str:
    return "-" if v is None else f"{v:.{nd}f}"


def _pair(ours, theirs, nd: int = 2) -> str:
    return f"{_f(ours, nd)} ({_f(theirs, nd)})"


def _md(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def _ap_cells(row: dict, p3d, pbev, diffs=(0, 1, 2)) -> list[str]:
    p3d = p3d or [None] * 3
    pbev = pbev or [None] * 3
    return [_pair(row["AP_3D@0.3"][i], p3d[i]) for i in diffs] + [_pair(row["AP_BEV@0.3"][i], pbev[i]) for i in diffs]


AP_HEADER = ["AP_3D@0.3 Easy", "Mod.", "Hard", "AP_BEV@0.3 Easy", "Mod.", "Hard"]


def _metrics(ctx: Context, vr, extra: dict | None = None, with_accuracy: bool = False) -> dict:
    from plot_train.ablation.runner import ap_row, kitti_ap, label_accuracy
    from plot_train.eval.ap_result import APResult

    seqs, gt, moving, names = ctx.bench()
    cfg = ctx.config
    js = kitti_ap(gt, vr.labels, names, cfg.world.height, cfg.classes)
    ap = APResult.from_json(js)
    row = {"name": vr.name}
    for iou in ("0.3", "0.5"):
        r = ap_row(js, "Car", iou)
        row[f"AP_3D@{iou}"], row[f"AP_BEV@{iou}"] = r["3d"], r["bev"]
    if "Pedestrian" in ap.classes:
        row["pedestrian"] = {f"AP_{m.upper() if m == '3d' else 'BEV'}@{iou}": list(ap.ap("Pedestrian", m, iou, "R40"))
                             for m in ("3d", "bev") for iou in (0.3, 0.5)}
    row["labels"] = int(sum(len(v) for v in vr.labels.values()))
    row["frames"] = vr.frames
    row["seconds_geometry_per_frame"] = vr.seconds_geometry / max(vr.frames, 1)
    row["pose_ate"] = vr.ate
    if with_accuracy:
        acc = label_accuracy(gt, moving, vr.labels, names, ("Car",))["Car"]
        row["label_accuracy"] = acc
    row.update(extra or {})
    return row


# ---------------------------------------------------------------------------------- tables
def table_frames(ctx: Context):
    """Tab. 4: window length 1 / +2 / +8 / +20 frames; seconds per frame at 10 / 20 objects."""
    from plot_train.ablation.bench_set import load_bench
    from plot_train.ablation.runner import Variant, run_pass
    from plot_train.plot.config import PlotConfig

    cfg = ctx.config
    seqs, *_ = ctx.bench()
    tim = cfg.timing
    timing_seqs = {n: load_bench(ctx.worlds, [tim.seed], 1, frames=tim.frames, width=cfg.world.width,
                                 height=cfg.world.height, n_objects=n, log=ctx.log) for n in tim.objects}
    rows, md_rows = [], []
    for W in cfg.frames_windows:
        label = "1" if W == 1 else f"+{W - 1}"
        pc = PlotConfig(window=W, seed=cfg.perception_seed)
        res = run_pass(seqs, cfg.preset, W, [Variant(label, pc)], perception_seed=cfg.perception_seed, log=ctx.log)
        row = _metrics(ctx, res.variants[label], {"window": W})
        row["seconds_perception_per_frame"] = res.seconds_perception / max(res.frames, 1)
        timing = {}
        for n, tseqs in timing_seqs.items():
            tr = run_pass(tseqs, cfg.preset, W, [Variant(label, pc)], perception_seed=cfg.perception_seed)
            vr = tr.variants[label]
            timing[str(n)] = {"total": (tr.seconds_perception + vr.seconds_geometry) / max(tr.frames, 1),
                              "geometry": vr.seconds_geometry / max(tr.frames, 1),
                              "perception": tr.seconds_perception / max(tr.frames, 1),
                              "objects_labeled_per_frame": sum(len(v) for v in vr.labels.values()) / max(tr.frames, 1)}
        row["seconds_per_frame"] = timing
        rows.append(row)
        p3d, pbev, ptime = paper.TAB4.get(label, (None, None, [None, None]))
        times = " / ".join(_f(timing[str(n)]["total"]) for n in tim.objects)
        ptimes = " / ".join(_f(t) for t in ptime[: len(tim.objects)])
        md_rows.append([label] + _ap_cells(row, p3d, pbev) + [f"{times} ({ptimes})"])
    header = ["#Fr."] + AP_HEADER + [f"Time s/frame ({'/'.join(map(str, tim.objects))} obj.)"]
    notes = [f"Time: wall-clock seconds per frame of the whole labeler (simulated perception + PLOT geometry) on "
             f"one {tim.frames}-frame sequence per object count, this machine (2 shared CPU cores); the paper's "
             "includes its foundation models on a GPU. Geometry alone is in the JSON (seconds_per_frame.*.geometry)."]
    return _md(header, md_rows), rows, {k: {"AP_3D@0.3": v[0], "AP_BEV@0.3": v[1], "seconds": v[2]}
                                        for k, v in paper.TAB4.items()}, notes


# Tab. 5 (bottom) rows: (row name, JSON "gom" value, PlotConfig preset, paper row of TAB5_GOM or None).
# The paper's "no GOM" is naive tracking-based association (PLOT.tex, Sec. "Global Object Memory"), so
# its numbers sit beside our naive row; "extras off" has no paper counterpart.
GOM_ROWS = [
    ("naive association", "naive", "naive_association", "off"),
    ("extras off", "extras off", "no_gom", None),
    ("full GOM", "full", "default", "on"),
]


def table_gom(ctx: Context):
    """Tab. 5 (bottom): naive association / the memory without its extras (``no_gom``) / the full GOM."""
    from plot_train.ablation.runner import Variant, run_pass
    from plot_train.plot.config import PRESETS, PlotConfig

    cfg = ctx.config
    seqs, *_ = ctx.bench()
    base = PlotConfig(window=cfg.window, seed=cfg.perception_seed)
    variants = [Variant(name, base.replace(**PRESETS[preset])) for name, _, preset, _ in GOM_ROWS]
    res = run_pass(seqs, cfg.preset, cfg.window, variants, perception_seed=cfg.perception_seed, log=ctx.log)
    rows, md_rows = [], []
    for name, key, preset, paper_key in GOM_ROWS:
        row = _metrics(ctx, res.variants[name], {"gom": key, "plot_preset": preset})
        rows.append(row)
        p3d, pbev = paper.TAB5_GOM[paper_key] if paper_key else (None, None)
        md_rows.append([name] + _ap_cells(row, p3d, pbev))
    notes = ["naive association = PlotConfig preset naive_association: detections linked frame to frame through "
             "the previous frame's tracked mask alone (an entry unmatched once has ended: no memory of lost "
             "tracks, no re-linking), no class vote, no duplicate merge, no incoherence discard, no recovered or "
             "projected boxes where the detection is missing; the paper's 'no GOM' row (naive tracking-based "
             "association) is shown beside it.",
             "extras off = preset no_gom: the memory's forward pass (entries kept for max_missed frames, tracked "
             "masks from the 3 nearest observations, recovered and projected boxes) with the class vote, "
             "duplicate merge, re-linking and incoherence discard switched off. full GOM = the default PlotConfig.",
             "Paper: KITTI-360, detector trained on the labels, Moderate not reported."]
    paper_rows = {name: {"AP_3D@0.3": paper.TAB5_GOM[k][0], "AP_BEV@0.3": paper.TAB5_GOM[k][1]}
                  for name, _, _, k in GOM_ROWS if k}
    return _md(["GOM"] + AP_HEADER, md_rows), rows, paper_rows, notes


# Tab. 6 rows: (row name, sim preset, registrations): "SE(3)"; "Sim(3)" camera and objects
# (PlotConfig.with_scale; the objects take the camera's per-frame scale, fusion.object_scale "camera");
# "Sim(3) camera" / "Sim(3) objects": one of the two (camera.with_scale / fusion.with_scale; the objects
# alone fit their own scale), to tell which one moves the AP (issue 15); "Sim(3) own scale": both, each
# object fitting its own scale (the Sim(3) of before issue 15)
ALIGNMENTS = {"SE(3)": {}, "Sim(3)": {"with_scale": True}, "Sim(3) camera": {"camera_with_scale": True},
              "Sim(3) objects": {"object_with_scale": True},
              "Sim(3) own scale": {"with_scale": True, "object_scale": "own"}}
NOISE_ROWS = [
    ("SE(3)", "default", "SE(3)"),
    ("SE(3) tiny tracker", "tiny_tracker", "SE(3)"),
    ("SE(3) range 0.04 patch 0.3", "range0.04_patch0.3", "SE(3)"),
    ("SE(3) range 0.08 patch 0.3", "range0.08_patch0.3", "SE(3)"),
    ("SE(3) range 0.08 patch 0.6", "range0.08_patch0.6", "SE(3)"),
    ("SE(3) jitter 0.02", "jitter0.02", "SE(3)"),
    ("SE(3) jitter 0.04", "jitter0.04", "SE(3)"),
    ("Sim(3) jitter 0.02", "jitter0.02", "Sim(3)"),
    ("Sim(3) jitter 0.04", "jitter0.04", "Sim(3)"),
    ("Sim(3) camera only jitter 0.02", "jitter0.02", "Sim(3) camera"),
    ("Sim(3) objects only jitter 0.02", "jitter0.02", "Sim(3) objects"),
    ("Sim(3) objects' own scale jitter 0.02", "jitter0.02", "Sim(3) own scale"),
    ("Sim(3) camera only jitter 0.04", "jitter0.04", "Sim(3) camera"),
    ("Sim(3) objects only jitter 0.04", "jitter0.04", "Sim(3) objects"),
]
_NO_PAPER = (None, None, [None, None], [None, None])


def table_noise(ctx: Context):
    """Tab. 6: depth range / patch noise, temporal jitter, the tiny tracker; SE(3) vs Sim(3)."""
    from plot_train.ablation.runner import Variant, run_pass
    from plot_train.plot.config import PlotConfig

    cfg = ctx.config
    seqs, *_ = ctx.bench()
    by_preset: dict[str, list] = {}
    for name, preset, alignment in NOISE_ROWS:
        by_preset.setdefault(preset, []).append((name, alignment))
    results = {}
    base_pc = PlotConfig(window=cfg.window, seed=cfg.perception_seed)
    for preset, items in by_preset.items():
        variants = [Variant(n, base_pc.replace(**ALIGNMENTS[a])) for n, a in items]
        res = run_pass(seqs, preset, cfg.window, variants, perception_seed=cfg.perception_seed, log=ctx.log)
        for n, _ in items:
            results[n] = (res, res.variants[n])
    rows, md_rows = [], []
    base = None
    for name, preset, alignment in NOISE_ROWS:
        res, vr = results[name]
        row = _metrics(ctx, vr, {"preset": preset, "alignment": alignment, "depth_rmse": res.depth_rmse})
        rows.append(row)
        base = base or row
        p_rmse, p_ate, p3d, pbev = paper.TAB6.get(name, _NO_PAPER)

        cells = [_pair(row["depth_rmse"], p_rmse), _pair(row["pose_ate"], p_ate, 3)]
        for key, pv in (("AP_3D@0.3", p3d), ("AP_BEV@0.3", pbev)):
            for j, i in enumerate((0, 2)):
                cells.append(_pair(row[key][i], pv[j]) + _delta(row[key][i], base[key][i], row is base))
        md_rows.append([name] + cells)
    header = ["Row", "Depth RMSE m", "Pose ATE m", "AP_3D@0.3 Easy", "Hard", "AP_BEV@0.3 Easy", "Hard"]
    notes = ["Rows are the sim presets of plot_train/perception/sim_presets.py (the default models plus the "
             "row's injected noise). [±x]: change from our SE(3) row. Sim(3): camera and object registrations "
             "(PlotConfig with_scale; the objects take the camera's per-frame scale, object_scale camera); camera "
             "only / objects only: camera_with_scale / object_with_scale (the objects fit their own scale); objects' "
             "own scale: with_scale and object_scale own, the Sim(3) before issue 15 (no paper rows). Depth RMSE on pixels with GT depth in "
             "(0, 80] m; pose ATE: RMSE of PLOT's per-frame camera translation (window reference frame) vs truth. "
             "Paper: one Waymo scene, detector trained on the labels."]
    return _md(header, md_rows), rows, {k: {"depth_rmse": v[0], "pose_ate": v[1], "AP_3D@0.3 E/H": v[2],
                                            "AP_BEV@0.3 E/H": v[3]} for k, v in paper.TAB6.items()}, notes


def _delta(v, b, same: bool) -> str:
    return "" if v is None or b is None or same else f" [{v - b:+.2f}]"


def _aoe(row: dict, motion: str = "all", b: str = "all"):
    return row["label_accuracy"][motion][b]["AOE"]


def table_camera_motion(ctx: Context):
    """Tab. A2: orientation with and without camera-motion compensation."""
    from plot_train.ablation.runner import Variant, run_pass, without_camera_motion
    from plot_train.plot.config import PlotConfig

    cfg = ctx.config
    seqs, *_ = ctx.bench()
    pc = PlotConfig(window=cfg.window, seed=cfg.perception_seed)
    res = run_pass(seqs, cfg.preset, cfg.window, [Variant("with", pc), Variant("without", pc, without_camera_motion)],
                   perception_seed=cfg.perception_seed, log=ctx.log)
    rows, md_rows = [], []
    for key, name in (("off", "without"), ("on", "with")):
        row = _metrics(ctx, res.variants[name], {"camera_motion": key == "on"}, with_accuracy=True)
        rows.append(row)
        p3d, pbev = paper.ATAB2[key]
        md_rows.append(["yes" if key == "on" else "no"] + _ap_cells(row, p3d, pbev)
                       + [_f(_aoe(row), 3), _f(_aoe(row, "static"), 3), _f(row["pose_ate"], 3)])
    header = ["Cam. motion"] + AP_HEADER + ["AOE all rad", "AOE static rad", "Pose ATE m"]
    notes = ["Without compensation PLOT gets no background tracks (runner.without_camera_motion), so every "
             "frame keeps the identity pose: ego-motion is read as object motion (static objects look moving, "
             "headings follow the ego). PlotConfig has no switch for this; the transform acts on PLOT's input. "
             "AOE columns: label accuracy (Car, all distances), no paper counterpart. "
             "Paper: KITTI, detector trained on the labels."]
    return _md(header, md_rows), rows, {k: {"AP_3D@0.3": v[0], "AP_BEV@0.3": v[1]} for k, v in paper.ATAB2.items()}, notes


def table_intrinsics(ctx: Context):
    """Tab. A5: exact vs wrong intrinsics (focal length errors), plus the sim depth model's estimate."""
    from plot_train.ablation.runner import Variant, estimated_intrinsics, focal_error, run_pass
    from plot_train.perception.sim_presets import get_preset
    from plot_train.plot.config import PlotConfig

    cfg = ctx.config
    seqs, *_ = ctx.bench()
    pc = PlotConfig(window=cfg.window, seed=cfg.perception_seed)
    est = estimated_intrinsics(cfg.preset, cfg.perception_seed)
    variants = [Variant(f"focal {e:+.0%}", pc, focal_error(e) if e else None) for e in cfg.focal_errors]
    variants.append(Variant("sim depth model's estimate", pc, est))
    res = run_pass(seqs, cfg.preset, cfg.window, variants, perception_seed=cfg.perception_seed, log=ctx.log)
    rows, md_rows = [], []
    for v in variants:
        row = _metrics(ctx, res.variants[v.name])
        if v.transform is est:
            row["focal_errors"] = {k: float(K[0, 0] / s.truth.K[0, 0] - 1.0)
                                   for k, K in est.estimates.items() for s in seqs if str(s.root) == k}
        rows.append(row)
        p = paper.ATAB5["GT"] if v.name == "focal +0%" else (None, None)
        md_rows.append([v.name] + _ap_cells(row, *p))
    md_rows.append(["paper: UniDepth estimate"] + _ap_cells({"AP_3D@0.3": [None] * 3, "AP_BEV@0.3": [None] * 3},
                                                             *paper.ATAB5["estimated (UniDepth)"]))
    notes = ["Focal errors: fx and fy handed to PLOT are scaled by (1 + e); depth, masks and tracks are unchanged "
             "(the depth model's metric depth is not re-derived from the wrong K). The estimate row hands PLOT "
             f"SimDepth's per-sequence K estimate (preset {cfg.preset}, focal_error std "
             f"{get_preset(cfg.preset).depth.focal_error:.0%}; per-world errors in the JSON). Paper: KITTI, "
             "detector trained on the labels; its GT row is our +0 % row."]
    return _md(["Intrinsics"] + AP_HEADER, md_rows), rows, {k: {"AP_3D@0.3": v[0], "AP_BEV@0.3": v[1]}
                                                            for k, v in paper.ATAB5.items()}, notes


def table_labelacc(ctx: Context):
    """Label accuracy without training: PLOT vs the single-frame baseline (AP2D / AOE / ASE)."""
    from plot_train.ablation.runner import Variant, baseline_labels, run_pass
    from plot_train.plot.config import PlotConfig

    cfg = ctx.config
    seqs, *_ = ctx.bench()
    pc = PlotConfig(window=cfg.window, seed=cfg.perception_seed)
    res = run_pass(seqs, cfg.preset, cfg.window, [Variant("PLOT", pc)], perception_seed=cfg.perception_seed,
                   log=ctx.log)
    base = baseline_labels(seqs, cfg.preset, pc, perception_seed=cfg.perception_seed)
    rows, md_rows = [], []
    by = {"single-frame baseline": _metrics(ctx, base, with_accuracy=True),
          "PLOT": _metrics(ctx, res.variants["PLOT"], with_accuracy=True)}
    rows = list(by.values())
    for motion in ("static", "all"):
        for name, paper_name in (("single-frame baseline", "OVM3D-Det"), ("PLOT", "PLOT")):
            acc = by[name]["label_accuracy"][motion]
            pap, paoe, pase = paper.LABELACC[(paper_name, motion)]
            bins = ("near", "mid", "far")
            md_rows.append([name, motion]
                           + [_pair(acc[b]["AP2D"], pap[i]) for i, b in enumerate(bins)]
                           + [_pair(acc[b]["AOE"], paoe[i], 3) for i, b in enumerate(bins)]
                           + [_pair(acc[b]["ASE"], pase[i], 3) for i, b in enumerate(bins)])
    header = ["Method", "Type", "AP2D % Near", "Mid.", "Far", "AOE rad Near", "Mid.", "Far",
              "ASE Near", "Mid.", "Far"]
    notes = ["Car, every frame of the validation sequences; bins near 0-20 / mid 20-40 / far 40+ m "
             "(plot_train.eval.label_accuracy defaults); static: GT agents the world marks moving are removed "
             "(and labels nearest to them). The paper's single-frame reference is OVM3D-Det (PCA boxes on one "
             "frame's pseudo-LiDAR, with LLM size priors); ours is plot.pipeline.single_frame_baseline on the "
             "same simulated perception as PLOT."]
    return _md(header, md_rows), rows, {f"{m}/{t}": {"AP2D": v[0], "AOE": v[1], "ASE": v[2]}
                                        for (m, t), v in paper.LABELACC.items()}, notes


def table_standalone(ctx: Context):
    """Tab. 5 (top): raw PLOT labels vs the detector trained on them, through the lead's
    ``plot_train.train.experiment.run_standalone`` on a world of its own (it needs train / val
    sequences in the KITTI object layout: ``standalone`` settings of the config)."""
    from plot_train.ablation.bench_set import ensure_world
    from plot_train.eval.ap_result import APResult
    from plot_train.train.config import load_config, replace
    from plot_train.train.experiment import run_standalone

    cfg = ctx.config
    st = cfg.standalone
    root = ensure_world(ctx.worlds, st.seed, st.sequences, frames=st.frames, width=cfg.world.width,
                        height=cfg.world.height, n_objects=cfg.world.n_objects, log=ctx.log)
    tcfg = load_config(Path(st.config) if Path(st.config).is_absolute() else
                       Path(__file__).resolve().parents[2] / st.config)
    tcfg = replace(tcfg, "data", root=str(root / "object" / "training"), num_workers=0)
    tcfg = replace(tcfg, "trainer", max_epochs=st.max_epochs)
    tcfg = replace(tcfg, "pseudo", cache=str(ctx.out / "standalone_run" / "label_cache"), window=cfg.window)
    res = run_standalone(tcfg, ctx.out / "standalone_run", classes=("Car",))
    nums = res["numbers"]
    rows, md_rows = [], []
    for key, name, trained in (("raw", "raw PLOT labels", False), ("trained", "detector trained on them", True)):
        full = APResult.from_json(nums[f"{key}_full"], f"run_standalone numbers[{key + '_full'!r}]")
        has_05 = 0.5 in full.iou_thresholds("Car")
        row = {"name": name, "trained": trained, "AP_3D@0.3": list(full.ap("Car", "3d", 0.3, "R40")),
               "AP_BEV@0.3": list(full.ap("Car", "bev", 0.3, "R40")),
               "AP_3D@0.5": list(full.ap("Car", "3d", 0.5, "R40")) if has_05 else None,
               "AP_BEV@0.5": list(full.ap("Car", "bev", 0.5, "R40")) if has_05 else None,
               "val_frames": nums["val_frames"]}
        rows.append(row)
        p3d, pbev = paper.TAB5_STANDALONE["trained" if trained else "raw labels"]
        md_rows.append(["yes" if trained else "no", "yes"] + _ap_cells(row, p3d, pbev))
    notes = [f"Own world: seed {st.seed}, {st.sequences} sequences of {st.frames} frames (KITTI object layout: "
             f"keyframes every 10 frames, val = whole sequences), {nums['val_frames']} validation keyframes; "
             f"detector {st.config}, {st.max_epochs} epochs on this CPU; plot_train.train.experiment.run_standalone "
             f"(report in {ctx.out / 'standalone_run'}). Paper: KITTI val, MonoDETR trained for 195 epochs."]
    return _md(["Train", "GOM"] + AP_HEADER, md_rows), rows, {k: {"AP_3D@0.3": v[0], "AP_BEV@0.3": v[1]}
                                                               for k, v in paper.TAB5_STANDALONE.items()}, notes


BUILDERS = {
    "frames": table_frames,
    "gom": table_gom,
    "standalone": table_standalone,
    "noise": table_noise,
    "camera-motion": table_camera_motion,
    "intrinsics": table_intrinsics,
    "labelacc": table_labelacc,
}


def run_table(name: str, ctx: Context) -> dict:
    """Build table ``name``, write OUT/<name>.md and OUT/<name>.json; return the JSON dict."""
    from plot_train.data.atomic import atomic_write_json, atomic_write_text

    if name not in BUILDERS:
        raise ValueError(f"unknown table {name!r}; known: {sorted(BUILDERS)}")
    t0 = time.perf_counter()
    md, rows, paper_rows, notes = BUILDERS[name](ctx)
    seconds = time.perf_counter() - t0
    w = ctx.config.world
    date = _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    quick = " (QUICK settings)" if ctx.config.quick else ""
    if name == "standalone":
        validation = {"frames": rows[0].get("val_frames"), "sequences": [], "gt_car_labels": None}
        what = (f"Cells: ours (paper). Ours: Car, KITTI AP R40 %, on the validation keyframes of the standalone "
                f"world (see the note){quick}.")
    else:
        seqs, gt, moving, names = ctx.bench()
        validation = {"frames": len(names), "sequences": [f"{s.tag}/{s.name}" for s in seqs],
                      "gt_car_labels": int((gt.type_lower == "car").sum())}
        preset = ctx.config.preset if name != "noise" else "per row"
        what = (f"Cells: ours (paper). Ours: raw PLOT labels, Car, KITTI AP R40 %, on {len(names)} frames of "
                f"{len(seqs)} synthetic sequences ({w.describe()}, sim perception preset {preset}), windows of "
                f"{ctx.config.window} frames"
                f"{quick}.")
    head = [f"## {name} ({TABLES[name]})", "", what, "", f"Command: `{ctx.command}` ({date}, {seconds:.0f} s)", ""]
    text = "\n".join(head) + "\n" + md + "\n\n" + "\n".join(f"- {n}" for n in notes) + "\n"
    doc = {"table": name, "paper_source": TABLES[name], "quick": ctx.config.quick, "command": ctx.command,
           "date": date, "seconds": round(seconds, 2), "config": ctx.config.to_dict(),
           "validation": validation,
           "rows": rows, "paper": paper_rows, "notes": notes}
    ctx.out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(ctx.out / f"{name}.md", text)
    atomic_write_json(ctx.out / f"{name}.json", doc)
    return doc


def command_line() -> str:
    return " ".join(["plot-train ablate"] + sys.argv[2:]) if len(sys.argv) > 1 and sys.argv[1] == "ablate" \
        else " ".join(sys.argv)
