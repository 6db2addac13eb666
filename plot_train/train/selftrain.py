"""Self-training rounds: the trained detector's predictions merged back into the PLOT labels.

Round 0 trains on PLOT labels. Each next round predicts on the training keyframes with the
previous round's detector, merges those predictions with the PLOT labels by the rule below, and
trains again, starting from the previous round's weights.

Merge rule (per training keyframe; distances in the BEV plane x-z of the keyframe's camera, metres):

1. **Keep PLOT tracks.** Every PLOT label stays: they are temporally consistent by construction.
2. **Refine sparse boxes.** A PLOT box fitted from a cloud too sparse for its own extents (its
   sidecar flags contain ``size_prior`` or ``size_prior_axis``) takes the size of the most
   confident prediction of the same class within ``match_distance`` with score >= ``refine_score``,
   keeping PLOT's bottom centre and yaw.
3. **Add confident, consistent predictions.** A prediction with score >= ``add_score`` and no
   PLOT label of any class within ``match_distance`` is added only if another keyframe of the same
   PLOT window has a prediction of the same class within ``agree_distance`` of it once both are
   mapped into one camera frame with PLOT's own camera poses (``cam_to_ref``). Moving objects can
   fail that test; that costs recall, never adds a label that only one frame saw.

Frames: PLOT labels and predictions are both in KITTI's label_2 frame (rectified camera 0), so
rules 1-3 compare them as they are; ``cam_to_ref`` is a pose of the image's camera, so a location is
moved into that camera (+ the keyframe's metric P2 offset, ``offsets``) before it is mapped.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from plot_train.data.kitti.objects import KittiObject
from plot_train.plot.flags import BoxFlag
from plot_train.pseudo.source import PlotLabelSource


@dataclass(frozen=True)
class MergeRule:
    """Thresholds of the merge rule (module docstring)."""

    add_score: float = 0.6
    refine_score: float = 0.5
    match_distance: float = 2.0
    agree_distance: float = 1.5


@dataclass
class MergeStats:
    kept: int = 0
    refined: int = 0
    added: int = 0
    rejected_unconfirmed: int = 0


def _xz(o: KittiObject) -> np.ndarray:
    return np.array([o.location[0], o.location[2]])


def _to_ref(o: KittiObject, cam_to_ref: np.ndarray, offset: np.ndarray) -> np.ndarray:
    """BEV (x, z) in the reference camera of a label_2 object: into the image's camera (+ offset, metres), then mapped."""
    p = cam_to_ref[:3, :3] @ (o.location + offset) + cam_to_ref[:3, 3]
    return np.array([p[0], p[2]])


def merge_window(frames: dict[str, tuple[list[KittiObject], list[list[str]], list[KittiObject], np.ndarray]],
                 rule: MergeRule, stats: MergeStats,
                 offsets: dict[str, np.ndarray] | None = None) -> dict[str, list[KittiObject]]:
    """Merge the keyframes of one PLOT window.

    ``frames``: frame id -> (PLOT objects, their flags, predictions, cam_to_ref (4, 4) of that
    keyframe); ``offsets``: frame id -> (3,) metric P2 offset (label_2 frame -> image camera; a frame
    not in it, or None, has none). Returns frame id -> merged objects.
    """
    offsets = offsets or {}
    in_ref = {fid: [(_to_ref(p, T, np.asarray(offsets.get(fid, np.zeros(3)), float)), p) for p in preds]
              for fid, (_, _, preds, T) in frames.items()}
    out = {}
    for fid, (plot_objs, flags, preds, _T) in frames.items():
        merged = []
        for o, f in zip(plot_objs, flags):
            o = dataclasses.replace(o)
            if BoxFlag.uses_size_prior(f):
                cands = [p for p in preds if p.type == o.type and (p.score or 0) >= rule.refine_score
                         and np.linalg.norm(_xz(p) - _xz(o)) < rule.match_distance]
                if cands:
                    best = max(cands, key=lambda p: p.score or 0)
                    o.dims = best.dims.copy()
                    stats.refined += 1
            merged.append(o)
            stats.kept += 1
        for p, (p_ref, _) in zip(preds, in_ref[fid]):
            if (p.score or 0) < rule.add_score:
                continue
            if any(np.linalg.norm(_xz(p) - _xz(o)) < rule.match_distance for o in plot_objs):
                continue
            confirmed = any(q.type == p.type and np.linalg.norm(q_ref - p_ref) < rule.agree_distance
                            for other, items in in_ref.items() if other != fid for q_ref, q in items)
            if confirmed:
                merged.append(dataclasses.replace(p))
                stats.added += 1
            else:
                stats.rejected_unconfirmed += 1
        out[fid] = merged
    return out


def merge_predictions(source: PlotLabelSource, predictions: dict[str, list[KittiObject]],
                      rule: MergeRule = MergeRule(), offsets: dict[str, np.ndarray] | None = None
                      ) -> tuple[dict[str, list[KittiObject]], MergeStats]:
    """Merged labels of every training keyframe of ``source`` (module docstring), and counts.
    ``offsets``: frame id -> metric P2 offset (:func:`calib_offsets`; None: none)."""
    from plot_train.plot.label_store import body_frame_objects

    by_window: dict[str, list[str]] = {}
    for fid, spec in source.specs.items():
        by_window.setdefault(spec.window_key(), []).append(fid)
    stats = MergeStats()
    merged: dict[str, list[KittiObject]] = {}
    for fids in by_window.values():
        spec = source.specs[fids[0]]
        body, _ = source.window_body(spec)
        frames = {}
        for fid in fids:
            t = source.specs[fid].keyframe
            pos = [int(f["frame"]) for f in body["frames"]].index(int(t))
            entry = body["frames"][pos]
            T = np.asarray(body["cam_to_ref"][pos], float)
            frames[fid] = (body_frame_objects(body, t), entry["flags"], predictions.get(fid, []), T)
        merged.update(merge_window(frames, rule, stats, offsets))
    return merged, stats


def calib_offsets(root: str | Path, ids: list[str]) -> dict[str, np.ndarray]:
    """Frame id -> t = K^-1 P2[:, 3] (metres) from ``root/calib/<id>.txt`` of a KITTI object folder."""
    from plot_train.data.kitti.calib import read_calib_file

    return {fid: read_calib_file(Path(root) / "calib" / f"{fid}.txt").p2_offset for fid in ids}


def dict_source(labels: dict[str, list[KittiObject]]):
    """A label source (frame id -> objects) over a dict; picklable for DataLoader workers."""
    return _DictSource(labels)


class _DictSource:
    def __init__(self, labels: dict[str, list[KittiObject]]) -> None:
        self.labels = labels

    def __call__(self, frame_id: str) -> list[KittiObject]:
        return list(self.labels.get(frame_id, []))


def run_selftrain(cfg, out: Path, rounds: int, *, rule: MergeRule = MergeRule(), round_epochs: int | None = None,
                  progress: bool | None = None, seeds: int = 1, json_path: str | Path | None = None) -> dict:
    """R rounds (module docstring) for each of ``seeds`` seeds (:mod:`plot_train.train.seeds`).

    Seeds and rounds: **each seed runs its own chain** (OUT/seed_<s>/round_<r>; the standalone
    comparison is round 0, in the same folders): its round 0
    trains on the PLOT labels, its round r on the PLOT labels merged with *its own* round r - 1
    detector's predictions. A round's merged labels therefore differ between seeds, and their
    label AP is a mean ± std over seeds too (round 0's is the PLOT labels' for every seed, std 0);
    one chain seeded once would hide how much of a round's gain is the luck of the detector that
    made its labels. Finished rounds are read from disk (resume). Writes OUT/selftrain.{md,json}
    (:func:`plot_train.train.experiment.seed_json` layout; also to ``json_path``); returns the
    table and the numbers. ``progress``: bars (None: on a terminal only)."""
    from plot_train.data.atomic import atomic_write_json, atomic_write_text
    from plot_train.eval.kitti_ap import evaluate_frames
    from plot_train.eval.seed_stats import seed_summary
    from plot_train.report import Report
    from plot_train.train.experiment import JSON_NOTES, label_split, seed_json
    from plot_train.train.seeds import ValFrames, seed_values
    from plot_train.train.standalone import read_ground_truth

    out = Path(out)
    report = Report(f"plot-train selftrain ({rounds} rounds, {seeds} seed{'s' * (seeds > 1)})", out,
                    config=cfg.to_dict())
    train_source, _ = label_split(cfg, cfg.data.train_split, progress=progress)
    val_source, _ = label_split(cfg, cfg.data.val_split, progress=progress)
    classes = tuple(c for c in cfg.data.classes if c in ("Car", "Pedestrian", "Cyclist"))
    ious = tuple(float(v) for v in cfg.eval.iou_thresholds)
    val_ids = sorted(val_source.specs)
    val = ValFrames(val_ids, read_ground_truth(cfg.data.root, val_ids), classes, ious)
    train_ids = sorted(train_source.specs)
    train = ValFrames(train_ids, read_ground_truth(cfg.data.root, train_ids), classes, ious)
    chains = [_chain(cfg, s, out, rounds, train_source, train, val, rule, round_epochs, progress)
              for s in seed_values(cfg.seed, seeds)]
    numbers = []
    for r in range(rounds):
        steps = [chain[r] for chain in chains]
        numbers.append({"round": r, "labels": seed_summary([st["labels"] for st in steps]),
                        "trained": seed_summary([st["val"] for st in steps]),
                        "merge": [st["merge"] for st in steps], "checkpoints": [st["checkpoint"] for st in steps]})
    raw = evaluate_frames(val.ground_truth, {f: val_source(f) for f in val_ids}, classes, ious).to_json()
    js = seed_json(raw, numbers, seed_values(cfg.seed, seeds), chains="per_seed", rule=dataclasses.asdict(rule),
                   notes={**JSON_NOTES, "chains": "each seed runs its own chain of rounds: round r's labels "
                          "merge that seed's round r - 1 predictions (mean / std over seeds)"},
                   val_frames=len(val_ids), train_frames=len(train_ids))
    table = selftrain_table(js, classes[0], ious[-1])
    atomic_write_text(out / "selftrain.md", f"{table}\n")
    atomic_write_json(out / "selftrain.json", js)
    if json_path is not None:
        atomic_write_json(json_path, js)
    report.add(f"Label and validation AP per round ({classes[0]}, R40, %; mean ± sample std over seeds {js['seeds']})",
               table)
    report.add("Merge rule", "\n".join(ln.strip() for ln in (__doc__ or "").split("Merge rule", 1)[1].splitlines()))
    report.write()
    return {"table": table, "rounds": numbers, "numbers": js}


def _chain(cfg, seed: int, out: Path, rounds: int, train_source, train, val, rule: MergeRule,
           round_epochs: int | None, progress: bool | None) -> list[dict]:
    """One seed's rounds; each step ``{"labels": AP of its training labels on the training
    keyframes, "val": the detector's AP, "merge": counts, "checkpoint"}``."""
    from plot_train.eval.kitti_ap import evaluate_frames
    from plot_train.train import runner
    from plot_train.train.config import replace
    from plot_train.train.seeds import round_dir, round_key, train_scored

    scfg = dataclasses.replace(cfg, seed=seed)
    steps, ckpt, parent = [], None, None
    for r in range(rounds):
        rcfg = scfg if (r == 0 or round_epochs is None) else replace(scfg, "trainer", max_epochs=round_epochs)
        key = round_key(r, rcfg.to_dict(), dataclasses.asdict(rule), parent)
        if r == 0:
            labels = train_source
            stats = MergeStats(kept=sum(len(train_source(f)) for f in train.ids))
        else:
            preds = runner.predict(runner.load_module(ckpt), scfg, train.ids)
            merged, stats = merge_predictions(train_source, preds, rule, calib_offsets(cfg.data.root, train.ids))
            labels = dict_source(merged)
        labels_ap = evaluate_frames(train.ground_truth, {f: labels(f) for f in train.ids}, train.classes,
                                    train.ious).to_json()
        res = train_scored(rcfg, round_dir(out, seed, r), key, labels=labels, val=val, init_from=ckpt,
                           progress=progress, need_checkpoint=r + 1 < rounds)
        ckpt, parent = res["checkpoint"], key
        if r + 1 < rounds and (ckpt is None or not Path(ckpt).is_file()):
            raise ValueError(f"{round_dir(out, seed, r)}: no last checkpoint ({ckpt}) for round {r + 1} to start from")
        steps.append({"labels": labels_ap, "val": res["val"], "merge": dataclasses.asdict(stats), "checkpoint": ckpt})
    return steps


def selftrain_table(js: dict, cls: str, iou: float) -> str:
    """Round | labels AP_3D@iou E/M/H (training keyframes) | detector AP_3D@iou E/M/H and AP_BEV@iou
    E/M/H (validation), each ``mean ± std`` over seeds, with the raw labels' validation AP first."""
    from plot_train.eval.ap_result import APResult
    from plot_train.eval.seed_stats import mean_std_cells
    from plot_train.report import markdown_table

    def cells(summary: dict | None, metric: str) -> list[str]:
        if summary is None:
            return ["", "", ""]
        if "mean" not in summary:  # a plain AP JSON (one evaluation)
            return mean_std_cells(APResult.from_json(summary).ap(cls, metric, iou, "R40"), None)
        std = None if summary["std"] is None else APResult.from_json(summary["std"]).ap(cls, metric, iou, "R40")
        return mean_std_cells(APResult.from_json(summary["mean"]).ap(cls, metric, iou, "R40"), std)

    d = ("E", "M", "H")
    head = ["round", *[f"labels AP_3D@{iou} {x}" for x in d], *[f"detector AP_3D@{iou} {x}" for x in d],
            *[f"detector AP_BEV@{iou} {x}" for x in d]]
    rows = [["raw PLOT labels (val frames, as a detector)", "", "", "", *cells(js["raw"], "3d"),
             *cells(js["raw"], "bev")]]
    for rd in js["rounds"]:
        rows.append([rd["round"], *cells(rd["labels"], "3d"), *cells(rd["trained"], "3d"), *cells(rd["trained"], "bev")])
    return markdown_table(head, rows)
