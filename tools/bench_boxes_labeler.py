"""PLOT labels from given 2D boxes (the boxes segmenter) vs from true instance masks, on the
synthetic world: the labeler's AP either way (issue 10's "AP with box-derived masks vs true masks").

    OMP_NUM_THREADS=2 .venv/bin/python tools/bench_boxes_labeler.py [--work /tmp/bench_boxes_labeler]

Both runs use the same depth and tracker (simulated, preset ``--depth-preset``, default ``default``)
and the same PLOT config; they differ only in the segmenter:
- true masks: the simulated segmenter with preset ``clean`` (every visible object, exact masks);
- boxes: the boxes segmenter fed the world's ground-truth 2D boxes (the paper's "GT-2D" rows),
  masks refined from the boxes with the frame's depth (``plot_train.perception.boxes``);
- raw boxes: the same boxes with no refinement (each mask = its whole box), as a reference.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np


def write_box_files(world: Path, out: Path) -> Path:
    """Per-frame KITTI label files (class + 2D box, score 1) from each sequence's label_02.txt."""
    from plot_train.data.kitti.labels import write_label_file
    from plot_train.data.synthetic.loader import list_sequences, load_truth

    for s in list_sequences(world):
        truth = load_truth(world, s)
        for t in range(truth.frames):
            objs = [o for _, o in truth.labels.get(t, []) if o.type in ("Car", "Pedestrian", "Cyclist")]
            for o in objs:
                o.score = 1.0
            write_label_file(out / s / f"{t:06d}.txt", objs)
    return out


class WholeBoxSegmenter:
    """Masks = whole boxes (no depth refinement): the raw-box reference."""

    name = "raw-boxes"

    def __init__(self, boxes_segmenter) -> None:
        self.inner = boxes_segmenter

    def identity(self) -> dict:
        return {"name": self.name, "inner": self.inner.identity()}

    def segment(self, frame, prompts):
        inst = self.inner.segment(frame, prompts)
        masks = np.zeros_like(inst.masks)
        for k, (x0, y0, x1, y1) in enumerate(np.asarray(inst.boxes, float)):
            masks[k, int(y0):int(np.ceil(y1)) + 1, int(x0):int(np.ceil(x1)) + 1] = True
        inst.masks = masks
        return inst


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--work", default="/tmp/bench_boxes_labeler")
    ap.add_argument("--seed", type=int, default=1000)
    ap.add_argument("--sequences", type=int, default=3)
    ap.add_argument("--frames", type=int, default=40)
    ap.add_argument("--depth-preset", default="default")
    args = ap.parse_args()

    from plot_train.data.synthetic.loader import list_sequences, load_truth, sequence_windows
    from plot_train.eval.kitti_ap import KittiEvalConfig, evaluate_kitti
    from plot_train.eval.labelset import LabelSet
    from plot_train.perception.protocols import Perception
    from plot_train.perception.registry import build_perception
    from plot_train.plot.config import PlotConfig
    from plot_train.plot.pipeline import label_window

    work = Path(args.work)
    world = work / "world"
    from plot_train.data.synthetic.writer import world_is_complete
    if not world_is_complete(world):
        from plot_train.cli import main as cli

        cli(["synth", "--out", str(world), "--sequences", str(args.sequences), "--frames", str(args.frames),
             "--seed", str(args.seed), "--resolution", "621", "188", "--objects", "14", "--scene", "classic"])
    boxes_dir = write_box_files(world, work / "boxes")
    common = dict(depth="sim", tracker="sim", world=world, depth_options={"preset": args.depth_preset},
                  tracker_options={"preset": args.depth_preset})
    true_masks = build_perception(segmenter="sim", segmenter_options={"preset": "clean"}, **common)
    boxes = build_perception(segmenter="boxes", segmenter_options={"boxes": str(boxes_dir)}, **common)
    raw = Perception(WholeBoxSegmenter(boxes.segmenter), boxes.depth, boxes.tracker)
    cfg = PlotConfig()
    gts, preds = [], {"true masks (sim clean)": [], "boxes, depth-refined masks": [], "boxes, raw box masks": []}
    runs = dict(zip(preds, (true_masks, boxes, raw)))
    for s in list_sequences(world):
        truth = load_truth(world, s)
        for w in sequence_windows(world, s, cfg.window):
            gts += [[o for _, o in truth.labels.get(f, [])] for f in w.frame_ids]
            for name, perception in runs.items():
                preds[name] += label_window(w, perception, cfg).objects
    gt = LabelSet.from_objects(gts)
    ecfg = KittiEvalConfig(classes=("Car", "Pedestrian"), iou_thresholds=(0.5, 0.3))
    print(f"PLOT on {len(gts)} frames of a held-out world (seed {args.seed}, 621x188), depth and tracker sim "
          f"'{args.depth_preset}'; Car, R40, % (Easy / Mod. / Hard)\n")
    print("| segmenter | AP_BEV@0.3 | AP_3D@0.3 | AP_BEV@0.5 | AP_3D@0.5 |")
    print("|---|---|---|---|---|")
    for name, d in preds.items():
        js = evaluate_kitti(gt, LabelSet.from_objects(d), ecfg).to_json()["Car"]

        def f(metric, iou, js=js):
            return " / ".join(f"{v:.1f}" for v in js[metric]["R40"][iou])

        print(f"| {name} | {f('bev', '0.3')} | {f('3d', '0.3')} | {f('bev', '0.5')} | {f('3d', '0.5')} |")


if __name__ == "__main__":
    main()
