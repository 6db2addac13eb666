"""Write the LiDAR references of a KITTI raw drive: ICP trajectories and vehicle-cluster boxes.

    .venv/bin/python tools/lidar_reference.py ../shared/data/kitti_raw_clip --out runs/lidar_ref

Writes ``poses_icp_vehicles_removed.txt`` and ``poses_icp_all_points.txt`` (KITTI odometry rows,
cam_t -> cam_0 of camera 2) and ``boxes/NNNNNNNNNN.txt`` (label_2-style 2D boxes of the vehicle
clusters, for ``plot-train label --segmenter boxes --boxes OUT/boxes``), and prints a markdown
table of both ICP trajectories against each other (plot_train.data.loaders.lidar_odometry).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("drive", help="a KITTI raw DATE folder, tree or drive folder")
    ap.add_argument("--out", required=True)
    args = ap.parse_args()
    import numpy as np

    from plot_train.data.kitti.poses import write_poses
    from plot_train.data.loaders.kitti_raw import load_kitti_raw
    from plot_train.data.loaders.lidar_odometry import (
        lidar_reference_trajectory,
        trajectory_errors,
        write_lidar_boxes,
    )

    seq = load_kitti_raw(args.drive)[0]
    out = Path(args.out)
    t0 = time.perf_counter()
    ref = lidar_reference_trajectory(seq, remove_vehicles=True)
    t1 = time.perf_counter()
    everything = lidar_reference_trajectory(seq, remove_vehicles=False)
    t2 = time.perf_counter()
    write_poses(out / "poses_icp_vehicles_removed.txt", ref["poses"])
    write_poses(out / "poses_icp_all_points.txt", everything["poses"])
    write_lidar_boxes(ref, seq, out / "boxes")
    err = trajectory_errors(everything["poses"], ref["poses"])
    print(f"\nLiDAR point-to-plane ICP on {seq.name} ({len(seq)} frames)\n")
    print("| ICP on | forward travel (m) | ATE vs vehicles-removed (m) | RTE (m/frame) | RRE (deg/frame) "
          "| mean fitness | s/frame |")
    print("|---|---|---|---|---|---|---|")
    print(f"| vehicles removed | {ref['poses'][-1][2, 3]:.2f} | 0 | 0 | 0 | {np.mean(ref['fitness']):.3f} | "
          f"{(t1 - t0) / len(seq):.2f} |")
    print(f"| all points | {everything['poses'][-1][2, 3]:.2f} | {err['ate_m']:.3f} | {err['rte_m']:.3f} | "
          f"{err['rre_deg']:.3f} | {np.mean(everything['fitness']):.3f} | {(t2 - t1) / len(seq):.2f} |")
    print(f"\nvehicle clusters per frame: median {np.median([len(b) for b in ref['boxes']]):.0f}; "
          f"points removed per frame: median {np.median(ref['n_removed']):.0f}; wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
