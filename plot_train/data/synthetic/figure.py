"""A picture of one synthetic frame: RGB with its boxes, depth, instances and a bird's-eye view.

    .venv/bin/python -m plot_train.data.synthetic.figure WORLD_DIR [--sequence 0000] [--frame 10]
        [--out docs/images/synthetic_frame.png]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np


def frame_figure(world: str | Path, sequence: str, frame: int, out: str | Path) -> Path:
    """Write a 2 x 2 PNG (matplotlib, Agg) of frame ``frame`` of ``sequence``; returns the path.

    ``frame`` < 0 picks the frame with the most labeled objects.
    Panels: image with the projected 3D boxes of the labeled objects (DontCare in grey), metric
    depth (sky black), instance ids, and the BEV (x right, z forward, metres) with the boxes,
    coloured by class, and the camera's field of view.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from plot_train.data.atomic import atomic_write_bytes
    from plot_train.data.synthetic.loader import load_truth

    gt = load_truth(world, sequence)
    if frame < 0:  # the frame with the most labeled objects
        frame = int(np.argmax((gt.written == 1).sum(1)))
    fig, axes = plt.subplots(2, 2, figsize=(14, 5.6), gridspec_kw={"width_ratios": [1, 1]})
    _image_panel(axes[0, 0], gt, sequence, frame)
    _depth_panel(fig, axes[1, 0], gt.depth(frame))
    _instance_panel(axes[0, 1], gt.instance(frame))
    _bev_panel(axes[1, 1], gt, frame)
    for a in axes.flat[:3]:
        a.set_xticks([])
        a.set_yticks([])
    fig.tight_layout()
    import io

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    return atomic_write_bytes(out, buf.getvalue())


CLASS_COLOURS = {"Car": "#ff4040", "Pedestrian": "#40c0ff", "Cyclist": "#ffd040"}


def _image_panel(ax, gt, sequence: str, frame: int) -> None:
    """The image with the labeled objects' projected 3D boxes and the DontCare 2D boxes (dashed)."""
    import matplotlib.pyplot as plt

    from plot_train.geometry.boxes import BOX_EDGES, box_corners

    img = gt.image(frame)
    H, W = img.shape[:2]
    K = gt.K
    ax.imshow(img)
    labeled = np.nonzero(gt.written[frame] == 1)[0]
    for j in labeled:
        b = gt.box7[frame, j]
        c = box_corners(b[None, :3], b[None, 3:6], b[None, 6])[0]
        if np.any(c[:, 2] < 0.2):
            continue
        uv = c @ K.T
        uv = uv[:, :2] / uv[:, 2:3]
        for e0, e1 in BOX_EDGES:
            ax.plot(uv[[e0, e1], 0], uv[[e0, e1], 1], color=CLASS_COLOURS.get(str(gt.classes[j]), "w"), lw=1.0)
    for j in np.nonzero(gt.written[frame] == 2)[0]:
        l, t, r, bt = gt.bbox[frame, j]  # noqa: E741
        ax.add_patch(plt.Rectangle((l, t), r - l, bt - t, fill=False, ec="0.7", lw=0.8, ls="--"))
    ax.set_xlim(0, W - 1)
    ax.set_ylim(H - 1, 0)
    ax.set_title(f"sequence {sequence} frame {frame}: image and 3D boxes (DontCare dashed)")


def _depth_panel(fig, ax, depth: np.ndarray) -> None:
    shown = np.where(depth > 0, depth, np.nan)
    im = ax.imshow(shown, cmap="turbo", vmin=0, vmax=min(80.0, np.nanmax(shown) if np.isfinite(shown).any() else 80))
    ax.set_facecolor("black")
    fig.colorbar(im, ax=ax, fraction=0.025, pad=0.01, label="depth z (m)")
    ax.set_title("metric depth (z along the camera axis; sky = invalid)")


def _instance_panel(ax, inst: np.ndarray) -> None:
    rng = np.random.default_rng(0)
    palette = rng.uniform(0.25, 1.0, (int(inst.max()) + 1, 3))
    palette[0] = 0.0
    ax.imshow(palette[inst])
    ax.set_title("instances (0 = background / scenery)")


def _bev_panel(ax, gt, frame: int) -> None:
    """BEV (x right, z forward, metres) of every object, the camera's field of view dashed in grey."""
    from plot_train.geometry.boxes import bev_corners

    W = gt.depth(frame).shape[1]
    zmax = 70.0
    fov = np.arctan2(W / 2, gt.K[0, 0])
    ax.plot([0, -zmax * np.tan(fov)], [0, zmax], color="0.6", lw=0.8)
    ax.plot([0, zmax * np.tan(fov)], [0, zmax], color="0.6", lw=0.8)
    for j in range(len(gt.track_ids)):
        b = gt.box7[frame, j]
        if not (-5 < b[2] < zmax + 10 and abs(b[0]) < 40):
            continue
        bev = bev_corners(b[None, :3], b[None, 3:6], b[None, 6])[0]
        closed = np.vstack([bev, bev[:1]])
        style = "-" if gt.written[frame, j] == 1 else ":"
        ax.plot(closed[:, 0], closed[:, 1], style, color=CLASS_COLOURS.get(str(gt.classes[j]), "k"), lw=1.2)
        if gt.moving[j]:
            ax.plot(b[0], b[2], ".", color="k", ms=3)
    ax.plot(0, 0, "k^", ms=8)
    ax.set_aspect("equal")
    ax.set_xlim(-25, 25)
    ax.set_ylim(-3, zmax)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("z (m)")
    ax.set_title("BEV: labeled (solid), not labeled / DontCare (dotted), moving (dot)")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description="picture of one synthetic frame")
    p.add_argument("world", type=Path)
    p.add_argument("--sequence", default="0000")
    p.add_argument("--frame", type=int, default=-1, help="frame index; -1 = the one with most labels")
    p.add_argument("--out", type=Path, default=Path("docs/images/synthetic_frame.png"))
    a = p.parse_args(argv)
    print(frame_figure(a.world, a.sequence, a.frame, a.out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
