"""Which video window labels each training keyframe, as plain, picklable specs.

A :class:`WindowSpec` names frames (dataset, sequence, [start, stop) frame positions) without
holding pixels, so DataLoader workers and DDP ranks can share specs and build the ``Window`` only
when the cache misses. Two window policies:

- ``sequence`` (default; the paper's KITTI-360 / Waymo protocol): the non-overlapping 20-frame
  window of the keyframe's sequence that contains it (policy of
  :func:`plot_train.data.loaders.windows.window_spans`), so every keyframe of one window shares
  one labeling run and one cache entry;
- ``keyframe`` (the paper's KITTI protocol, "+N adjacent frames"): ``size`` frames centred on the
  keyframe (:func:`plot_train.data.loaders.windows.keyframe_span`).

Layouts: ``synthetic`` (a world written by ``plot-train synth``; keyframes are its object layout,
mapped to sequences by its devkit mapping files) and ``kitti-object`` (KITTI object frames with the
devkit mapping to a KITTI raw tree).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path

from plot_train.data.frames import Window
from plot_train.data.loaders.windows import keyframe_span, window_spans

WINDOW_MODES = ("sequence", "keyframe")


@dataclass(frozen=True)
class WindowSpec:
    """Frames [start, stop) (positions in the sequence) of ``sequence`` in the dataset at ``root``.

    ``keyframe`` is the frame position the spec was made for (None for whole-sequence windows).
    ``content`` fingerprints what is written at ``root`` (for a synthetic world: its ``world.json``
    files, i.e. seed and config), so a world rewritten in place gets new cache keys instead of
    the old world's labels.
    """

    layout: str
    root: str
    sequence: str
    start: int
    stop: int
    keyframe: int | None = None
    content: str = ""

    def identity(self) -> dict:
        """What names the window in a cache key (the keyframe does not: windows are shared)."""
        d = asdict(self)
        d.pop("keyframe")
        return d

    def load(self) -> Window:
        """Decode the window's frames."""
        if self.layout == "synthetic":
            from plot_train.data.synthetic.loader import load_synthetic_sequence

            frames, _ = load_synthetic_sequence(self.root, self.sequence, list(range(self.start, self.stop)))
            return Window(sequence=self.sequence, frames=frames, keyframe=None)
        if self.layout == "kitti-object":
            raise NotImplementedError("kitti-object windows load through KittiObjectWindows.load")
        raise ValueError(f"unknown layout {self.layout!r}")


def synthetic_world_root(object_training_dir: str | Path) -> Path | None:
    """The world folder of a synthetic object layout ``WORLD/object/training`` (None otherwise)."""
    p = Path(object_training_dir).resolve()
    world = p.parent.parent
    if p.name == "training" and p.parent.name == "object" and (world / "sequences").is_dir():
        return world
    return None


def synthetic_content_fingerprint(world: str | Path, sequence: str) -> str:
    """SHA-256 (hex) of the world's and the sequence's ``world.json`` (what made their frames)."""
    import hashlib

    h = hashlib.sha256()
    for p in (Path(world) / "world.json", Path(world) / "sequences" / sequence / "world.json"):
        h.update(p.read_bytes() if p.is_file() else b"")
        h.update(b"\0")
    return h.hexdigest()


def synthetic_keyframe_specs(world: str | Path, frame_ids: list[str], *, mode: str = "sequence",
                             size: int = 20, min_last: int = 5) -> dict[str, WindowSpec]:
    """frame id (object layout, e.g. '000042') -> the WindowSpec that labels it."""
    from plot_train.data.synthetic.loader import load_truth, object_mapping

    if mode not in WINDOW_MODES:
        raise ValueError(f"window mode {mode!r}: expected one of {WINDOW_MODES}")
    world = Path(world).resolve()
    mapping = object_mapping(world)
    lengths: dict[str, int] = {}
    content: dict[str, str] = {}
    out = {}
    for fid in frame_ids:
        index = int(fid)
        if not 0 <= index < len(mapping):
            raise IndexError(f"{world}/object: frame {fid} has no devkit mapping entry (0..{len(mapping) - 1})")
        seq, t = mapping[index]
        if seq not in lengths:
            lengths[seq] = load_truth(world, seq).frames
            content[seq] = synthetic_content_fingerprint(world, seq)
        n = lengths[seq]
        if mode == "sequence":
            # min_last capped at size, as `plot-train label` does, so both cut the same windows
            start, stop = next((a, b) for a, b in window_spans(n, size, min(min_last, size)) if a <= t < b)
        else:
            start, stop = keyframe_span(n, t, size)
        out[fid] = WindowSpec("synthetic", str(world), seq, start, stop, keyframe=t, content=content[seq])
    return out
