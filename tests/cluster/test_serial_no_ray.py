"""The serial path never imports ray; the Ray flags are refused without ``--engine ray``."""

from __future__ import annotations

import subprocess
import sys

import pytest

from tests.cluster.conftest import label_args


def test_a_serial_label_run_does_not_import_ray(tiny_world, tmp_path):
    code = ("import sys\nfrom plot_train.cli import main\n"
            f"rc = main({label_args(tiny_world, tmp_path / 'out', '--limit', '1')!r})\n"
            "print('RC', rc, 'RAY', 'ray' in sys.modules)\n")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert "RC 0 RAY False" in res.stdout, res.stderr[-2000:]


def test_ray_flags_need_the_ray_engine(tiny_world, tmp_path):
    from plot_train.cli import main

    with pytest.raises(SystemExit, match="--workers apply to --engine ray"):
        main(label_args(tiny_world, tmp_path / "out", "--workers", "2"))
    with pytest.raises(SystemExit, match="workers = 0"):
        main(label_args(tiny_world, tmp_path / "out", "--engine", "ray", "--workers", "0"))
