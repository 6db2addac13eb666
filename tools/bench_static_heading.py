"""Static cars' headings: the traffic / ego rule alone vs the shape cue first (``static_shape_cue``).

    OMP_NUM_THREADS=2 .venv/bin/python tools/bench_static_heading.py [--work /tmp/bench_static_heading]
        [--seeds 101 202 303] [--presets clean default]

PCA and the L-shape fit give a static car's axis, not its heading. PLOT's default picks the end
that points along moving traffic on the same axis, else along the ego's travel; with
``static_shape_cue`` the car's own shape decides first where its score passes the margin
(``plot.motion.car_rear_score``). For each world (8 sequences x 42 frames, 621 x 188, 14 objects)
and each simulated-perception preset, every PLOT Car label within 1.5 m (BEV centre) of a true car
is counted by its heading error: within 30 deg, flipped (beyond 150 deg), or other; split by
the truth's motion state and PLOT's. The labels' positions and sizes are the same either way (the
cue only turns a static box by 180 deg), so AP_BEV / AP_3D are unchanged and are not repeated here.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

NEAR_M = 1.5
GOOD_DEG, FLIP_DEG = 30.0, 150.0


def heading_counts(world: Path, perception, config):
    """{(truth motion, PLOT motion): [within 30 deg, flipped, other]} over every window of ``world``,
    and the per-frame truth and PLOT objects (for the KITTI evaluator)."""
    from plot_train.data.synthetic.loader import list_sequences, load_truth, sequence_windows
    from plot_train.geometry.rotations import wrap_angle
    from plot_train.plot.pipeline import label_window

    counts: dict[tuple[str, str], list[int]] = {}
    gts, preds = [], []
    for s in list_sequences(world):
        truth = load_truth(world, s)
        index = {int(tid): k for k, tid in enumerate(truth.track_ids)}
        for w in sequence_windows(world, s, config.window):
            labels = label_window(w, perception, config)
            gts += [[o for _, o in truth.labels.get(t, [])] for t in w.frame_ids]
            preds += labels.objects
            for t, objs, motion in zip(w.frame_ids, labels.objects, labels.motion):
                cars = [(tid, o) for tid, o in truth.labels.get(t, []) if o.type == "Car"]
                for o, state in zip(objs, motion):
                    if o.type != "Car" or not cars:
                        continue
                    d = [np.hypot(*(g.location - o.location)[[0, 2]]) for _, g in cars]
                    k = int(np.argmin(d))
                    if d[k] >= NEAR_M:
                        continue
                    tid, g = cars[k]
                    err = abs(wrap_angle(o.ry - g.ry))
                    kind = "moving" if truth.moving[index[int(tid)]] else "static"
                    slot = 0 if err < np.radians(GOOD_DEG) else 1 if err > np.radians(FLIP_DEG) else 2
                    counts.setdefault((kind, state), [0, 0, 0])[slot] += 1
    return counts, gts, preds


def car_aos(gts, preds) -> tuple[float, float, float]:
    """Car AP_2D and AOS at 2D IoU 0.5, and AP_3D at IoU 0.3, R40, Moderate (%).

    AOS weighs each 2D match by (1 + cos heading error) / 2; AP_3D is blind to a 180 deg turn."""
    from plot_train.eval.kitti_ap import KittiEvalConfig, evaluate_kitti
    from plot_train.eval.labelset import LabelSet

    js = evaluate_kitti(LabelSet.from_objects(gts), LabelSet.from_objects(preds),
                        KittiEvalConfig(classes=("Car",), iou_thresholds=(0.5, 0.3), metrics=("bbox", "3d"))
                        ).to_json()["Car"]
    return js["bbox"]["R40"]["0.5"][1], js["aos"]["R40"]["0.5"][1], js["3d"]["R40"]["0.3"][1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--work", default="/tmp/bench_static_heading")
    ap.add_argument("--seeds", type=int, nargs="+", default=[101, 202, 303])
    ap.add_argument("--presets", nargs="+", default=["clean", "default"])
    args = ap.parse_args()

    from plot_train.cli import main as cli
    from plot_train.perception.registry import build_perception
    from plot_train.plot.config import PlotConfig

    rules = {"traffic / ego rule (default)": PlotConfig(),
             "shape cue, then that rule": PlotConfig().replace(static_shape_cue=True)}
    print("Car labels within 1.5 m of a true car: within 30 deg / flipped (> 150 deg) / other\n")
    print("| world seed | perception | heading rule | static cars, PLOT static | static cars, PLOT moving "
          "| moving cars | Car AP_2D / AOS @0.5 Mod. | Car AP_3D@0.3 Mod. |")
    print("|---|---|---|---|---|---|---|---|")
    totals: dict[str, np.ndarray] = {}
    for seed in args.seeds:
        world = Path(args.work) / f"world_{seed}"
        from plot_train.data.synthetic.writer import world_is_complete
        if not world_is_complete(world):
            cli(["synth", "--out", str(world), "--sequences", "8", "--frames", "42", "--seed", str(seed),
                 "--resolution", "621", "188", "--objects", "14", "--scene", "classic"])
        for preset in args.presets:
            perception = build_perception(segmenter="sim", depth="sim", tracker="sim", world=world,
                                          segmenter_options={"preset": preset}, depth_options={"preset": preset},
                                          tracker_options={"preset": preset})
            for rule, cfg in rules.items():
                c, gts, preds = heading_counts(world, perception, cfg)
                ap2d, aos, ap3d = car_aos(gts, preds)

                def cell(*keys, c=c):
                    v = np.sum([c.get(k, [0, 0, 0]) for k in keys], axis=0)
                    return v, " / ".join(str(int(x)) for x in v)

                ss, ss_txt = cell(("static", "static"))
                _, sm_txt = cell(("static", "moving"))
                _, mv_txt = cell(("moving", "moving"), ("moving", "static"))
                totals[rule] = totals.get(rule, np.zeros(3)) + ss
                print(f"| {seed} | {preset} | {rule} | {ss_txt} | {sm_txt} | {mv_txt} | {ap2d:.2f} / {aos:.2f} | {ap3d:.2f} |")
    print()
    for rule, v in totals.items():
        print(f"{rule}: static cars labeled static, all worlds and presets: {int(v[0])} within 30 deg, "
              f"{int(v[1])} flipped, {int(v[2])} other ({v[1] / max(v.sum(), 1):.1%} flipped)")


if __name__ == "__main__":
    main()
