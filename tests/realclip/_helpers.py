"""What the real-clip tests share: where ../shared/data is, and loading a tools/ script as a module."""

from __future__ import annotations

import importlib.util
import os
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def shared_data() -> Path:
    """../shared/data beside the repository, or $PLOT_TRAIN_SHARED_DATA."""
    env = os.environ.get("PLOT_TRAIN_SHARED_DATA")
    return Path(env) if env else REPO.parent / "shared" / "data"


def load_tool(name: str):
    """tools/<name>.py as the module ``name`` (registered first: dataclasses look their module up)."""
    spec = importlib.util.spec_from_file_location(name, REPO / "tools" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod
