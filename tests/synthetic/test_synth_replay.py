"""Replay of real KITTI traffic: the written labels keep the real objects' x, z, ry, sizes and ids."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from plot_train.data.synthetic.config import WorldConfig
from plot_train.data.synthetic.loader import load_truth

TRACKING = Path(__file__).resolve().parents[3] / "shared" / "data" / "kitti_tracking" / "training"


@pytest.mark.realdata
@pytest.mark.skipif(not (TRACKING / "label_02" / "0001.txt").is_file(), reason=f"no KITTI tracking labels in {TRACKING}")
def test_replayed_labels_keep_the_real_boxes(tmp_path):
    from plot_train.data.kitti.tracking import read_tracking_labels
    from plot_train.data.synthetic.writer import write_world

    cfg = WorldConfig(width=320, height=96, frames=8, threads=1)
    write_world(tmp_path / "w", sequences=1, seed=0, config=cfg, log=None, replay=(TRACKING, ["0001"]),
                replay_frames=8)
    gt = load_truth(tmp_path / "w", "0001")
    real = read_tracking_labels(TRACKING / "label_02" / "0001.txt")
    matched = 0
    for t in range(8):
        real_t = {tid: o for tid, o in real.get(t, []) if tid >= 0}
        for j, tid in enumerate(gt.track_ids):
            if int(tid) not in real_t:
                assert gt.visible_px[t, j] == 0  # absent where the real track is not labeled
                continue
            o = real_t[int(tid)]
            b = gt.box7[t, j]
            np.testing.assert_allclose(b[[0, 2]], o.location[[0, 2]], atol=1e-6)
            np.testing.assert_allclose(b[3:6], o.dims, atol=1e-9)
            assert abs(np.angle(np.exp(1j * (b[6] - o.ry)))) < 1e-6
            assert abs(b[1] - 1.65) < 1e-9  # on the synthetic road, 1.65 m below the level camera
            matched += 1
    assert matched > 20
