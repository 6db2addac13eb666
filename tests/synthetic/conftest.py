"""A small synthetic world written once per test session (416 x 128, 2 sequences x 24 frames)."""

from __future__ import annotations

import pytest

from plot_train.data.synthetic.config import WorldConfig
from plot_train.data.synthetic.writer import write_world

SMALL = dict(width=416, height=128, frames=24, n_objects=12, keyframe_stride=6, threads=1)


@pytest.fixture(scope="session")
def small_world(tmp_path_factory):
    out = tmp_path_factory.mktemp("synth") / "world"
    write_world(out, sequences=2, seed=7, config=WorldConfig(**SMALL), log=None)
    return out
