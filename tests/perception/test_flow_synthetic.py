"""The DIS flow tracker on a tiny synthetic world, against its exact correspondences."""

import importlib.util
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("plot_train.data.synthetic.writer")

_spec = importlib.util.spec_from_file_location("bench_flow", Path(__file__).resolve().parents[2] / "tools" / "bench_flow.py")
bench_flow = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(bench_flow)


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    from plot_train.data.synthetic.config import WorldConfig
    from plot_train.data.synthetic.writer import write_world

    root = tmp_path_factory.mktemp("flow_world")
    cfg = WorldConfig(width=414, height=125, frames=8, n_objects=8, threads=1)
    write_world(root, sequences=1, seed=1, config=cfg, log=lambda *a: None)
    return root


def test_true_correspondences_are_identity_at_the_query_frame(world):
    from plot_train.data.synthetic.loader import load_truth

    gt = load_truth(world, "0000")
    pts = np.array([[x, y] for x in range(3, 414, 17) for y in range(3, 125, 11)])
    pos, vis, valid, _ = bench_flow.true_correspondences(gt, 2, pts, [2])
    assert np.allclose(pos[0][valid], pts[valid], atol=1e-6) and vis[0][valid].all()


def test_end_point_error_and_visibility_against_truth(world):
    from plot_train.data.synthetic.loader import load_synthetic_sequence
    from plot_train.perception.flow import FlowTracker

    frames, gt = load_synthetic_sequence(world, "0000")
    H, W = frames[0].height, frames[0].width
    xs, ys = np.meshgrid(np.arange(4, W, 8), np.arange(4, H, 8))
    pts = np.c_[xs.ravel(), ys.ravel()]
    T = len(frames)
    pos, vis, valid, ids = bench_flow.true_correspondences(gt, 0, pts, list(range(T)))
    pts, pos, vis = pts[valid], pos[:, valid], vis[:, valid]
    out = FlowTracker().track(frames, np.c_[np.zeros(len(pts)), pts].astype(np.float32))
    err = np.linalg.norm(out.tracks - pos, axis=2)
    assert np.median(err[1][vis[1]]) < 0.5
    assert np.median(err[T - 1][vis[T - 1]]) < 1.5
    pv, tv = out.visibility[1:], vis[1:]
    precision = (pv & tv).sum() / pv.sum()
    recall = (pv & tv).sum() / tv.sum()
    assert precision > 0.9 and recall > 0.75, (precision, recall)
