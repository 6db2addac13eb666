"""The windows PLOT labels, as one frozen, picklable task type for ``plot-train label`` and training.

A :class:`WindowTask` names one window of one dataset without holding pixels: its name, its kind
(``sequence``: every frame is labeled; ``keyframe``: a window around one frame, whose labels are
the ones written), the sequence and the window's index in it, the label-file stems and folder it
writes (relative to an output root), and ``source``, how to load it. A task is self-contained: it
loads its window (and, for a later window of a sequence, the previous window's last frame, which
links the two windows' poses) by itself, so it can be labeled in another process or on another
machine without the other windows of the run. ``to_dict`` / ``WindowTask.from_dict`` give it as
plain JSON; ``identity()`` is what names its frames in a label-cache key.

Sources (one per layout):
    SyntheticSpan        frames [start, stop) of a sequence of a synthetic world (``plot-train synth``)
    SequenceSpan         frames [start, stop) of a real sequence (kitti-raw, kitti-tracking, kitti360,
                         video), reopened by name through :class:`SequenceRef`
    KittiObjectKeyframe  the raw window around one KITTI object frame (devkit mapping + raw drive;
                         its span is found when the drive is indexed, at load time)

Window policy (one place): :func:`sequence_spans` cuts a sequence into non-overlapping windows
(:func:`plot_train.data.loaders.windows.window_spans` with a shortest last window of
``min(5, size)`` frames); keyframe windows are :func:`plot_train.data.loaders.windows.keyframe_span`.

Real sequences and KITTI object mappings are indexed once per process (a directory listing and the
calibration, no pixels) and kept in a small per-process table, so the windows of one sequence do
not re-index it; :func:`sequence_tasks` and :func:`kitti_object_source` put the ones the command
already opened there.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from plot_train.data.frames import Frame, Window
from plot_train.data.loaders.windows import keyframe_span, window_spans

KINDS = ("sequence", "keyframe")
WINDOW_MODES = ("sequence", "keyframe")  # the training windows of a keyframe (pseudo: window_mode)
MIN_LAST = 5  # PLOT's shortest kept tracklet: a shorter last window is merged into the one before


def sequence_spans(n: int, size: int) -> list[tuple[int, int]]:
    """[start, stop) positions of the non-overlapping ``size``-frame windows over ``n`` frames."""
    return window_spans(n, size, min_last=min(MIN_LAST, size))


class WindowSource(Protocol):
    """How a task's frames load. ``start`` / ``stop`` are sequence positions (None until loaded)."""

    start: int | None
    stop: int | None

    def window(self, keyframe: int | None) -> Window: ...

    def frame_before_start(self) -> Frame: ...

    def identity(self) -> dict: ...


# ---------------------------------------------------------------------------------- sources
@dataclass(frozen=True)
class SyntheticSpan:
    """Frames [start, stop) of ``sequence`` in the synthetic world at ``root`` (an absolute path).

    ``content`` fingerprints the world's ``world.json`` files (:func:`synthetic_content_fingerprint`),
    so a world rewritten in place names new windows instead of the old world's.
    """

    root: str
    sequence: str
    start: int
    stop: int
    content: str = ""

    def window(self, keyframe: int | None) -> Window:
        """The frames; ``keyframe`` (a frame index inside the span, or None) marks Window.keyframe."""
        from plot_train.data.synthetic.loader import load_synthetic_sequence

        frames, _ = load_synthetic_sequence(self.root, self.sequence, list(range(self.start, self.stop)))
        return Window(self.sequence, frames, keyframe=None if keyframe is None else keyframe - self.start)

    def frame_before_start(self) -> Frame:
        from plot_train.data.synthetic.loader import load_synthetic_sequence

        frames, _ = load_synthetic_sequence(self.root, self.sequence, [self.start - 1])
        return frames[0]

    def identity(self) -> dict:
        return {"layout": "synthetic", **dataclasses.asdict(self)}


@dataclass(frozen=True)
class SequenceRef:
    """How to reopen one real sequence: ``open_sequences(layout, path, sequences=[name], split=split,
    **options)`` (:func:`plot_train.data.loaders.open_sequences`); ``options`` as sorted (key, value)
    pairs (video: intrinsics, k_file, fps)."""

    layout: str
    path: str
    name: str
    split: str = "training"
    options: tuple[tuple[str, Any], ...] = ()

    def open(self):
        """The FrameSequence (indexed once per process, then kept)."""
        seq = _OPENED.get(self)
        if seq is None:
            from plot_train.data.loaders import open_sequences

            found = open_sequences(self.layout, self.path, sequences=[self.name], split=self.split,
                                   **dict(self.options))
            match = [s for s in found if s.name == self.name or self.layout == "video"]
            if len(match) != 1:
                raise FileNotFoundError(f"{self.path}: --layout {self.layout} has no sequence {self.name!r} "
                                        f"(found {[s.name for s in found]})")
            seq = _OPENED[self] = match[0]
        return seq


@dataclass(frozen=True)
class SequenceSpan:
    """Frames [start, stop) (positions) of the real sequence ``ref``; ``K`` (9 numbers, row-major),
    when given, replaces the loader's intrinsics on every frame (e.g. estimated by a depth model)."""

    ref: SequenceRef
    start: int
    stop: int
    K: tuple[float, ...] | None = None

    def _with_K(self, frames: list[Frame]) -> list[Frame]:
        if self.K is not None:
            for f in frames:
                f.K = np.array(self.K, dtype=np.float64).reshape(3, 3)
        return frames

    def window(self, keyframe: int | None) -> Window:
        w = self.ref.open().window(self.start, self.stop)
        self._with_K(w.frames)
        return w

    def frame_before_start(self) -> Frame:
        return self._with_K([self.ref.open().frame(self.start - 1)])[0]

    def identity(self) -> dict:
        return {"layout": self.ref.layout, "path": self.ref.path, "sequence": self.ref.name,
                "split": self.ref.split, "options": {k: v for k, v in self.ref.options},
                "start": self.start, "stop": self.stop, "K": None if self.K is None else list(self.K)}


@dataclass(frozen=True)
class KittiObjectKeyframe:
    """The ``size``-frame raw window around KITTI object frame ``index`` (devkit mapping in
    ``mapping_dir``, raw drives under ``raw_root``); :class:`KittiObjectAdjacent` finds its span."""

    raw_root: str
    mapping_dir: str
    index: int
    size: int
    start = None  # known once the drive is indexed (the window says where its keyframe is)
    stop = None

    def window(self, keyframe: int | None) -> Window:
        return kitti_object_source(self.raw_root, self.mapping_dir, self.size).window(self.index)

    def frame_before_start(self) -> Frame:
        raise ValueError(f"KITTI object frame {self.index:06d}: a keyframe window links to no previous window")

    def identity(self) -> dict:
        return {"layout": "kitti-object", **dataclasses.asdict(self)}


_SOURCES = {"synthetic": SyntheticSpan, "sequence": SequenceSpan, "kitti-object": KittiObjectKeyframe}
_OPENED: dict[SequenceRef, Any] = {}  # per process: sequences indexed once (module docstring)
_OBJECT_SOURCES: dict[tuple[str, str, int], Any] = {}


def kitti_object_source(raw_root: str | Path, mapping_dir: str | Path, size: int):
    """The process's :class:`plot_train.data.loaders.kitti_object.KittiObjectAdjacent` of these folders."""
    from plot_train.data.loaders.kitti_object import KittiObjectAdjacent

    key = (str(raw_root), str(mapping_dir), int(size))
    if key not in _OBJECT_SOURCES:
        _OBJECT_SOURCES[key] = KittiObjectAdjacent.from_mapping_dir(raw_root=raw_root, mapping_dir=mapping_dir,
                                                                    size=size)
    return _OBJECT_SOURCES[key]


# ---------------------------------------------------------------------------------- the task
@dataclass(frozen=True)
class WindowTask:
    """One window to label (module docstring).

    ``frame_names``: the label-file stems it writes, one per window frame (``sequence``) or the
    keyframe's alone (``keyframe``), in ``label_dir`` (relative to the output root, e.g.
    ``sequences/0000/label_2``); ``seq_index`` orders a sequence's windows (0 for keyframe windows);
    ``keyframe``: the frame index (``Frame.key[1]``) the task was made for, or None (every frame of a
    sequence window; a real KITTI object window, whose keyframe the loaded Window gives).
    """

    name: str
    kind: str
    sequence: str
    frame_names: tuple[str, ...]
    label_dir: str
    source: SyntheticSpan | SequenceSpan | KittiObjectKeyframe
    seq_index: int = 0
    keyframe: int | None = None

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"window {self.name}: kind {self.kind!r}: expected one of {KINDS}")

    @property
    def start(self) -> int | None:
        return self.source.start

    @property
    def stop(self) -> int | None:
        return self.source.stop

    def load(self) -> Window:
        """Decode the window's frames (``Window.keyframe`` marks the keyframe of a keyframe window)."""
        return self.source.window(self.keyframe)

    def links_to_previous(self) -> bool:
        """A later window of a sequence: its poses chain to the previous window's last frame."""
        return self.kind == "sequence" and self.seq_index > 0

    def load_previous_last_frame(self) -> Frame:
        """The previous window's last frame (the frame just before this window starts)."""
        if not self.links_to_previous():
            raise ValueError(f"window {self.name} is the first of its sequence (or a keyframe window)")
        return self.source.frame_before_start()

    def identity(self) -> dict:
        """What names the window's frames in a cache key (not the keyframe: windows are shared)."""
        return self.source.identity()

    def window_key(self) -> str:
        """:meth:`identity` as one hashable string: the keyframe tasks of one shared window have the
        same key (group tasks by window with it)."""
        return json.dumps(self.identity(), sort_keys=True, separators=(",", ":"))

    def to_dict(self) -> dict:
        """Plain JSON-able fields; :meth:`from_dict` rebuilds an equal task."""
        d = dataclasses.asdict(self)
        d["frame_names"] = list(self.frame_names)
        layout = next(k for k, cls in _SOURCES.items() if isinstance(self.source, cls))
        d["source"] = {"layout": layout, **dataclasses.asdict(self.source)}
        return d

    @staticmethod
    def from_dict(d: dict) -> WindowTask:
        src = dict(d["source"])
        layout = src.pop("layout")
        if layout not in _SOURCES:
            raise ValueError(f"window {d.get('name')}: source layout {layout!r}: expected one of {list(_SOURCES)}")
        if layout == "sequence":
            ref = dict(src["ref"])
            ref["options"] = tuple((k, tuple(v) if isinstance(v, list) else v) for k, v in ref["options"])
            src["ref"] = SequenceRef(**ref)
            src["K"] = None if src["K"] is None else tuple(src["K"])
        return WindowTask(**{**d, "frame_names": tuple(d["frame_names"]), "source": _SOURCES[layout](**src)})


# ---------------------------------------------------------------------------------- builders
def synthetic_content_fingerprint(world: str | Path, sequence: str) -> str:
    """SHA-256 (hex) of the world's and the sequence's ``world.json`` (what made their frames)."""
    import hashlib

    h = hashlib.sha256()
    for p in (Path(world) / "world.json", Path(world) / "sequences" / sequence / "world.json"):
        h.update(p.read_bytes() if p.is_file() else b"")
        h.update(b"\0")
    return h.hexdigest()


class _SyntheticWorld:
    """Sequence lengths and content fingerprints of one world, read once per builder call."""

    def __init__(self, world: str | Path) -> None:
        self.root = Path(world).resolve()
        self._n: dict[str, int] = {}
        self._content: dict[str, str] = {}

    def frames(self, seq: str) -> int:
        from plot_train.data.synthetic.loader import load_truth

        if seq not in self._n:
            self._n[seq] = load_truth(self.root, seq).frames
        return self._n[seq]

    def span(self, seq: str, start: int, stop: int) -> SyntheticSpan:
        if seq not in self._content:
            self._content[seq] = synthetic_content_fingerprint(self.root, seq)
        return SyntheticSpan(str(self.root), seq, start, stop, self._content[seq])

    def sequence_task(self, seq: str, wi: int, start: int, stop: int, keyframe: int | None = None) -> WindowTask:
        return WindowTask(f"{seq}_{start:06d}", "sequence", seq, tuple(f"{t:06d}" for t in range(start, stop)),
                          f"sequences/{seq}/label_2", self.span(seq, start, stop), wi, keyframe)


def synthetic_sequence_tasks(world: str | Path, size: int) -> list[WindowTask]:
    """The non-overlapping windows of every sequence of a synthetic world (its raw layout)."""
    from plot_train.data.synthetic.loader import list_sequences

    w = _SyntheticWorld(world)
    return [w.sequence_task(s, wi, a, b) for s in list_sequences(w.root)
            for wi, (a, b) in enumerate(sequence_spans(w.frames(s), size))]


def synthetic_keyframe_tasks(world: str | Path, frame_ids: list[str], *, mode: str = "sequence",
                             size: int = 20) -> dict[str, WindowTask]:
    """Object-layout frame id (e.g. '000042') -> the task that labels it, ``keyframe`` set to its frame.

    ``mode`` ``sequence`` (the paper's KITTI-360 / Waymo protocol): the non-overlapping window of the
    keyframe's sequence that holds it, shared by every keyframe in it (the same task as
    :func:`synthetic_sequence_tasks`'); ``keyframe`` (the KITTI protocol, "+N adjacent frames"):
    ``size`` frames around it, labeled to ``training/label_2/<id>.txt`` as the object layout.
    """
    from plot_train.data.synthetic.loader import object_mapping

    if mode not in WINDOW_MODES:
        raise ValueError(f"window mode {mode!r}: expected one of {WINDOW_MODES}")
    w = _SyntheticWorld(world)
    mapping = object_mapping(w.root)
    out = {}
    for fid in frame_ids:
        index = int(fid)
        if not 0 <= index < len(mapping):
            raise IndexError(f"{w.root}/object: frame {fid} has no devkit mapping entry (0..{len(mapping) - 1})")
        seq, t = mapping[index]
        n = w.frames(seq)
        if mode == "sequence":
            wi, (a, b) = next((wi, ab) for wi, ab in enumerate(sequence_spans(n, size)) if ab[0] <= t < ab[1])
            out[fid] = w.sequence_task(seq, wi, a, b, keyframe=t)
        else:
            a, b = keyframe_span(n, t, size)
            out[fid] = WindowTask(f"object_{fid}", "keyframe", seq, (fid,), "training/label_2", w.span(seq, a, b),
                                  keyframe=t)
    return out


def sequence_tasks(seqs: list, refs: list[SequenceRef], size: int) -> list[WindowTask]:
    """The non-overlapping windows of loaded FrameSequences (``refs[i]`` reopens ``seqs[i]``; this
    process keeps ``seqs`` for the tasks' loaders); labels under ``<sequence>/label_2``."""
    tasks = []
    for seq, ref in zip(seqs, refs):
        _OPENED[ref] = seq
        for wi, (a, b) in enumerate(sequence_spans(len(seq), size)):
            ids = seq.frame_ids[a:b]
            tasks.append(WindowTask(f"{seq.name}_{ids[0]:06d}", "sequence", seq.name,
                                    tuple(f"{t:06d}" for t in ids), f"{seq.name}/label_2", SequenceSpan(ref, a, b),
                                    wi))
    return tasks


def kitti_object_tasks(raw_root: str | Path, mapping_dir: str | Path, indices: list[int],
                       size: int) -> list[WindowTask]:
    """One keyframe task per KITTI object frame; labels to ``training/label_2/NNNNNN.txt``."""
    return [WindowTask(f"object_{i:06d}", "keyframe", "object", (f"{i:06d}",), "training/label_2",
                       KittiObjectKeyframe(str(raw_root), str(mapping_dir), int(i), int(size))) for i in indices]


def with_intrinsics(tasks: list[WindowTask], K_by_sequence: dict[str, np.ndarray]) -> list[WindowTask]:
    """The tasks with ``K`` (3 x 3) set on the windows of the named real sequences."""
    out = []
    for t in tasks:
        K = K_by_sequence.get(t.sequence)
        if K is not None and isinstance(t.source, SequenceSpan):
            t = dataclasses.replace(t, source=dataclasses.replace(
                t.source, K=tuple(float(x) for x in np.asarray(K, float).ravel())))
        out.append(t)
    return out
