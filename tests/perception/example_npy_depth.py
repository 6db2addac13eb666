"""``npy-depth``: metric depth maps computed beforehand, one ``.npy`` per frame (docs/add_a_backend.md).

Layout: ``DIR/<sequence>/<frame index, 6 digits>.npy``, each (H, W) float metres along the camera
z axis at the frame's size; 0, negative or non-finite = invalid. Give DIR with the option
``path=DIR`` (``--depth npy-depth --depth-option path=DIR``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from plot_train.data.frames import Frame
from plot_train.perception.protocols import DepthPrediction
from plot_train.perception.registry import DEPTHS, BuildContext


@DEPTHS.register
class NpyFolderDepth:
    name = "npy-depth"  # the registry key: --depth npy-depth
    help = "depth maps computed beforehand: DIR/<sequence>/<frame:06d>.npy, metres (option path=DIR)"
    weights = ()  # nothing inside --weights DIR
    needs = ()  # no synthetic world, no LiDAR sequences
    monocular = True  # depth from the picture alone, so --layout video accepts it
    estimates_intrinsics = False

    def __init__(self, *, path: str | Path):
        self.folder = Path(path).expanduser()
        if not self.folder.is_dir():
            raise FileNotFoundError(f"depth 'npy-depth': option path={self.folder} is not a folder")

    @classmethod
    def build(cls, options: dict, context: BuildContext) -> NpyFolderDepth:
        return cls(**options)

    def identity(self) -> dict:
        """What decides the depth (enters the label-cache key and the sidecars' provenance)."""
        return {"name": self.name, "folder": str(self.folder.resolve())}

    def estimate(self, frame: Frame, estimate_intrinsics: bool = False) -> DepthPrediction:
        """The frame's saved depth, (H, W) float32 metres, 0 = invalid; K is never estimated."""
        sequence, index = frame.key
        path = self.folder / str(sequence) / f"{int(index):06d}.npy"
        if not path.is_file():
            raise FileNotFoundError(f"depth 'npy-depth': no depth map {path} for frame {frame.key}")
        depth = np.load(path).astype(np.float32)
        if depth.shape != (frame.height, frame.width):
            raise ValueError(f"{path}: depth is {depth.shape}, frame {frame.key} is {(frame.height, frame.width)}")
        return DepthPrediction(depth=np.where(np.isfinite(depth) & (depth > 0), depth, 0.0).astype(np.float32))
