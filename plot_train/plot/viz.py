"""Pictures of a labeled window: BEV (fused clouds, boxes, camera path), boxes on a frame, PLY clouds.

Convention: BEV axes are the reference camera's x (right) and z (forward), metres; boxes are
drawn in the reference camera by mapping each frame's box with ``cam_to_ref``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from plot_train.plot import _geom as G


def _colour(i: int) -> tuple[float, float, float]:
    import matplotlib

    return matplotlib.colormaps["tab20"](int(i) % 20)[:3]


def save_bev(path: str | Path, labels, every: int = 1) -> Path:
    """BEV PNG of a WindowLabels: camera path, fused clouds (``labels.clouds``, if any) and boxes of every frame."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from plot_train.data.atomic import atomic_write_bytes

    fig, ax = plt.subplots(figsize=(6, 8), dpi=100)
    cam = labels.cam_to_ref[:, :3, 3]
    ax.plot(cam[:, 0], cam[:, 2], "k.-", lw=1, ms=3, label="camera path")
    for tid, (ref, pts) in (labels.clouds or {}).items():
        if len(pts):
            P = G.transform(labels.cam_to_ref[ref], pts)
            ax.scatter(P[:, 0], P[:, 2], s=0.3, color=_colour(tid), alpha=0.5)
    for t in range(0, len(labels.objects), max(1, every)):
        for o, tid in zip(labels.objects[t], labels.track_ids[t]):
            c = G.box_corners(o.location[None], o.dims[None], np.array([o.ry]))[0][:4]
            c = G.transform(labels.cam_to_ref[t], c)
            xs = list(c[:, 0]) + [c[0, 0]]
            zs = list(c[:, 2]) + [c[0, 2]]
            ax.plot(xs, zs, "-", color=_colour(tid), lw=0.8, alpha=0.7)
    ax.set_xlabel("x (m, reference camera)")
    ax.set_ylabel("z (m)")
    ax.set_aspect("equal")
    ax.set_title(f"{labels.sequence} frames {labels.frame_ids[0] if labels.frame_ids else ''}-"
                 f"{labels.frame_ids[-1] if labels.frame_ids else ''}")
    ax.legend(loc="upper right", fontsize=7)
    import io

    buf = io.BytesIO()
    fig.savefig(buf, format="png", bbox_inches="tight")
    plt.close(fig)
    return atomic_write_bytes(path, buf.getvalue())


def draw_boxes_on_frame(path: str | Path, frame, objects, track_ids=None) -> Path:
    """The frame with each box's 12 projected edges and its track id (OpenCV), written as PNG."""
    import cv2

    from plot_train.data.atomic import atomic_write_bytes

    img = cv2.cvtColor(np.ascontiguousarray(frame.image), cv2.COLOR_RGB2BGR)
    edges = [(0, 1), (1, 2), (2, 3), (3, 0), (4, 5), (5, 6), (6, 7), (7, 4), (0, 4), (1, 5), (2, 6), (3, 7)]
    for i, o in enumerate(objects):
        tid = track_ids[i] if track_ids is not None else i
        col = tuple(int(255 * c) for c in _colour(tid)[::-1])
        c = G.box_corners(o.location[None], o.dims[None], np.array([o.ry]))[0]
        if (c[:, 2] <= 0.1).any():
            continue
        uv, _ = G.project(c, frame.K)
        for a, b in edges:
            cv2.line(img, tuple(int(v) for v in uv[a]), tuple(int(v) for v in uv[b]), col, 1, cv2.LINE_AA)
        cv2.putText(img, f"{o.type[:3]} {tid}", (int(o.bbox[0]), max(10, int(o.bbox[1]) - 2)),
                    cv2.FONT_HERSHEY_SIMPLEX, 0.35, col, 1, cv2.LINE_AA)
    ok, png = cv2.imencode(".png", img)
    return atomic_write_bytes(path, png.tobytes())


def save_clouds_ply(folder: str | Path, name: str, labels) -> list[Path]:
    """Each fused cloud as PLY (Open3D), in its reference camera's frame: ``folder/name_tTTT.ply``."""
    import os
    import tempfile

    import open3d as o3d

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    out = []
    for tid, (_ref, pts) in (labels.clouds or {}).items():
        if len(pts) == 0:
            continue
        pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(pts, float)))
        pc.paint_uniform_color(list(_colour(tid)))
        final = folder / f"{name}_t{tid:03d}.ply"
        fd, tmp = tempfile.mkstemp(suffix=".ply", dir=folder)
        os.close(fd)
        o3d.io.write_point_cloud(tmp, pc)
        os.replace(tmp, final)  # atomic, like plot_train.data.atomic
        out.append(final)
    return out
