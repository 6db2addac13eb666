"""Fixtures for the KITTI I/O tests: the real KITTI samples in ../shared/data (skipped if absent)."""

import os
from pathlib import Path

import pytest

# The samples live beside the repository (../shared/data, see its README); PLOT_TRAIN_SHARED_DATA
# points elsewhere.
SHARED_DATA = Path(os.environ.get("PLOT_TRAIN_SHARED_DATA",
                                  Path(__file__).resolve().parents[2].parent / "shared" / "data"))


def _need(rel: str) -> Path:
    path = SHARED_DATA / rel
    if not path.exists():
        pytest.skip(f"real KITTI sample {path} not present (set PLOT_TRAIN_SHARED_DATA to the "
                    f"folder holding kitti_object_tiny/ and kitti_tracking/)")
    return path


@pytest.fixture
def object_calib_path() -> Path:
    return _need("kitti_object_tiny/training/calib/000000.txt")


@pytest.fixture
def tracking_calib_path() -> Path:
    return _need("kitti_tracking/training/calib/0000.txt")


@pytest.fixture
def object_tiny_root() -> Path:
    return _need("kitti_object_tiny/training")


@pytest.fixture
def tracking_label_path() -> Path:
    return _need("kitti_tracking/training/label_02/0000.txt")


_REAL_FIXTURES = {"object_calib_path", "tracking_calib_path", "object_tiny_root", "tracking_label_path"}


def pytest_collection_modifyitems(config, items):
    # Tests that read ../shared/data carry the project's `realdata` marker (see pyproject.toml).
    for item in items:
        if _REAL_FIXTURES & set(getattr(item, "fixturenames", ())):
            item.add_marker(pytest.mark.realdata)
