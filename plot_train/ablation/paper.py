"""The paper's numbers of each ablation table (PLOT.tex, ``%% file: tab/...``), copied by hand.

All AP in % (R40), Car. Note what the paper measured: Tab. 4, Tab. 5 (bottom), Tab. A2 and Tab. A5
report a MonoDETR *trained* on PLOT labels (KITTI val; Tab. 5 bottom on KITTI-360), Tab. 6 the
trained detector on a Waymo scene; Tab. 5 (top, "Train x") and ``tab_labelacc`` are raw labels.
Our tables evaluate raw labels only (training a detector per row is out of reach on the bench).
"""

from __future__ import annotations

# tab/tab4_v2: #frames -> (AP_3D@0.3 E/M/H, AP_BEV@0.3 E/M/H, seconds per frame at 10 / 20 objects)
TAB4 = {
    "1": ([51.75, 37.48, 30.63], [57.41, 41.96, 34.00], [0.46, 0.47]),
    "+2": ([62.41, 48.06, 40.31], [67.57, 51.39, 43.35], [0.66, 0.70]),
    "+8": ([77.23, 56.16, 48.43], [80.27, 59.13, 51.29], [1.56, 1.73]),
    "+20": ([80.48, 60.83, 51.49], [83.06, 63.59, 54.15], [2.45, 2.83]),
}

# tab/tab5_gom_standalone, bottom (KITTI-360, trained): GOM off / on; Moderate not reported
TAB5_GOM = {
    "off": ([48.14, None, 40.28], [54.86, None, 46.61]),
    "on": ([54.78, None, 48.75], [60.75, None, 54.58]),
}
# top (KITTI): raw labels ("Train x") vs trained
TAB5_STANDALONE = {
    "raw labels": ([59.82, 51.00, 45.40], [62.41, 54.18, 48.44]),
    "trained": ([80.48, 60.83, 51.49], [83.06, 63.59, 54.15]),
}

# tab/tab6_depth_tracker (Waymo scene, trained): row -> (depth RMSE m, pose ATE m,
#   AP_3D@0.3 Easy/Hard, AP_BEV@0.3 Easy/Hard)
TAB6 = {
    "SE(3)": (3.72, 0.204, [20.89, 14.38], [27.85, 20.20]),
    "SE(3) tiny tracker": (3.72, 0.204, [20.57, 14.17], [27.71, 19.54]),
    "SE(3) range 0.04 patch 0.3": (3.90, 0.205, [20.30, 14.00], [28.80, 19.73]),
    "SE(3) range 0.08 patch 0.3": (4.34, 0.204, [19.48, 13.45], [26.63, 19.35]),
    "SE(3) range 0.08 patch 0.6": (4.38, 0.206, [19.65, 13.39], [26.94, 19.39]),
    "SE(3) jitter 0.02": (3.78, 0.205, [17.50, 11.96], [25.84, 17.43]),
    "SE(3) jitter 0.04": (3.82, 0.204, [14.14, 9.49], [20.29, 14.54]),
    "Sim(3) jitter 0.02": (3.78, 0.204, [17.69, 13.39], [25.96, 19.01]),
    "Sim(3) jitter 0.04": (3.81, 0.204, [14.99, 11.23], [22.55, 16.36]),
}

# tab/atab2_orient (KITTI, trained): camera-motion compensation off / on
ATAB2 = {
    "off": ([77.65, 57.59, 48.27], [80.51, 60.25, 50.81]),
    "on": ([80.48, 60.83, 51.49], [83.06, 63.59, 54.15]),
}

# tab/atab5_intrinsics (KITTI, trained): UniDepth-estimated vs GT intrinsics
ATAB5 = {
    "estimated (UniDepth)": ([70.44, 51.90, 44.12], [76.17, 58.66, 50.49]),
    "GT": ([80.48, 60.83, 51.49], [83.06, 63.59, 54.15]),
}

# tab/tab_labelacc (KITTI val, Car, raw labels): method/type -> AP2D near/mid/far (%),
#   AOE near/mid/far (rad), ASE near/mid/far (1 - IoU)
LABELACC = {
    ("OVM3D-Det", "static"): ([64.43, 49.87, 40.92], [1.245, 1.200, 1.380], [0.338, 0.312, 0.412]),
    ("PLOT", "static"): ([80.40, 73.03, 64.18], [0.716, 0.695, 0.794], [0.149, 0.140, 0.249]),
    ("OVM3D-Det", "all"): ([65.57, 59.68, 48.27], [1.360, 1.127, 1.413], [0.329, 0.297, 0.318]),
    ("PLOT", "all"): ([83.98, 79.40, 71.53], [0.536, 0.621, 0.712], [0.136, 0.131, 0.168]),
}
