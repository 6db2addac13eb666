"""The report of a training run: OUT/report.md with the config, the last validation AP, timings,
and OUT/loss_curve.png drawn from Lightning's CSV log."""

from __future__ import annotations

import csv
import math
from pathlib import Path

from plot_train.report import Report, markdown_table


def read_metrics(out_dir: str | Path) -> list[dict[str, str]]:
    """Rows of the newest ``OUT/logs/version_*/metrics.csv`` (CSVLogger), or [] when absent."""
    logs = sorted(Path(out_dir).glob("logs/version_*/metrics.csv"), key=lambda p: p.stat().st_mtime)
    if not logs:
        return []
    with open(logs[-1], newline="") as fh:
        return list(csv.DictReader(fh))


def _series(rows: list[dict[str, str]], key: str) -> tuple[list[float], list[float]]:
    xs, ys = [], []
    for r in rows:
        v = r.get(key, "")
        if v not in ("", None):
            try:
                y = float(v)
            except ValueError:
                continue
            if math.isfinite(y):
                xs.append(float(r.get("step") or len(xs)))
                ys.append(y)
    return xs, ys


def loss_curve(rows: list[dict[str, str]], path: Path) -> Path | None:
    """PNG of train/loss (and val/loss) against the step; None without logged losses."""
    xs, ys = _series(rows, "train/loss")
    if not xs:
        return None
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from plot_train.data.atomic import atomic_write_bytes

    fig, ax = plt.subplots(figsize=(6, 3.2))
    ax.plot(xs, ys, lw=1, label="train/loss")
    vx, vy = _series(rows, "val/loss")
    if vx:
        ax.plot(vx, vy, "o-", lw=1, label="val/loss")
    ax.set_xlabel("step")
    ax.set_ylabel("loss")
    ax.set_yscale("log")
    ax.legend()
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    return atomic_write_bytes(path, buf.getvalue())


def write_train_report(out_dir: str | Path, config: dict, *, pseudo: str, seconds: float,
                       ap: dict[str, float] | None, checkpoint: str | None, label_counts: dict | None = None) -> Path:
    """Write OUT/report.md (and OUT/loss_curve.png) for a finished ``plot-train train`` run."""
    out = Path(out_dir)
    rep = Report(f"plot-train train --pseudo {pseudo}", out, config=config)
    rep.started_seconds_ago(seconds)
    if label_counts:
        rep.add("PLOT labels", markdown_table(list(label_counts), [list(label_counts.values())]))
    if ap:
        rows = []
        for key in sorted(ap):
            if key.endswith("/moderate"):
                metric, cls, iou, _ = key.split("/")
                vals = [ap.get(f"{metric}/{cls}/{iou}/{d}") for d in ("easy", "moderate", "hard")]
                rows.append([cls, metric.replace("_R40", ""), iou, *[("-" if v is None or v != v else f"{v:.2f}") for v in vals]])
        rep.add("Last validation AP (R40, %)", markdown_table(["class", "metric", "IoU", "Easy", "Mod.", "Hard"], rows))
    rep.add("Checkpoint", f"`{checkpoint}`" if checkpoint else "none written")
    curve = loss_curve(read_metrics(out), out / "loss_curve.png")
    if curve is not None:
        rep.add_image("training loss", curve)
    rep.time("training", seconds)
    return rep.write()
