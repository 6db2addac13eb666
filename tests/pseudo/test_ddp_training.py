"""`plot-train train --pseudo plot` as a 2-process CPU DDP run (gloo) over one shared label cache.

Both ranks read PLOT labels through the same cache folder; every window is labeled exactly once
(the per-window lock), and the run leaves a checkpoint.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from plot_train.data.synthetic.config import WorldConfig
from plot_train.data.synthetic.writer import write_world

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def world(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("ddp") / "world"
    cfg = WorldConfig(width=416, height=128, frames=24, n_objects=6, keyframe_stride=2, keyframe_margin=0,
                      val_fraction=0.5, threads=1)
    write_world(out, sequences=2, seed=11, config=cfg, log=None)
    return out


def test_two_process_ddp_training_over_the_shared_cache(world: Path, tmp_path: Path):
    cfg = yaml.safe_load((ROOT / "configs" / "demo.yaml").read_text())
    cfg.pop("world")
    cfg["data"].update(root=str(world / "object" / "training"), batch_size=2, num_workers=0)
    cfg["trainer"].update(max_epochs=1, check_val_every_n_epoch=1, log_every_n_steps=1)
    cfg["pseudo"].update(cache=str(tmp_path / "cache"))
    cfg["pseudo"]["perception"]["tracker"] = "sim"  # the flow tracker is tested elsewhere; keep this fast
    cfg["model"].update(d_model=32, dim_feedforward=64, num_queries=8, group_num=2, dec_layers=1)
    config = tmp_path / "ddp.yaml"
    config.write_text(yaml.safe_dump(cfg))
    out = tmp_path / "run"
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONUNBUFFERED": "1"}
    cmd = [sys.executable, "-m", "plot_train.cli", "train", "--pseudo", "plot", "--config", str(config),
           "--out", str(out), "--accelerator", "cpu", "--devices", "2", "--strategy", "ddp",
           "--limit-train-batches", "2"]
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=600, cwd=ROOT)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert "world_size: 2" in (proc.stdout + proc.stderr) or "Initializing distributed: GLOBAL_RANK: 1" in (
        proc.stdout + proc.stderr)
    assert list((out / "checkpoints").glob("*.ckpt")), "no checkpoint written"
    report = (out / "report.md").read_text()
    assert "plot-train train --pseudo plot" in report and "windows labeled" in report
    entries = [json.loads(p.read_text()) for p in (tmp_path / "cache").rglob("*.json")]
    labeled = re.findall(r"PLOT labeled window (\S+ \d+-\d+) in", proc.stdout + proc.stderr)
    # every training window labeled exactly once across both ranks, and each one cached
    assert labeled and len(labeled) == len(set(labeled)) == len(entries), labeled
