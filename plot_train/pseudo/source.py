"""PLOT labels as a detector label source: frame id -> KITTI objects, made on the fly or cached.

:class:`PlotLabelSource` is what :class:`plot_train.train.kitti_dataset.KittiDetectionDataset`
calls for each training frame (``label_source(frame_id)``); with it, that data set is the pseudo-
labeled data set of the design (samples and targets of PLOT labels). Each frame id maps to the
:class:`plot_train.plot.windows.WindowTask` that labels it. On a cache hit the source reads the
window's entry (:class:`plot_train.plot.label_store.LabelCacheStore`); on a miss it loads the
window, runs the perception backends and the PLOT labeler (:func:`plot_train.plot.sequence.label_task`)
and stores the whole window, so the other keyframes of that window are hits. It is picklable:
perception backends are built lazily, once per process, so it works inside DataLoader workers and
DDP ranks, which all share one cache folder (see :mod:`plot_train.plot.label_cache` for the
locking and torn-entry rules).

With ``labels_dir`` (the output of ``plot-train label``), frames are read from those files
instead (:class:`plot_train.plot.label_store.KittiFolderStore`): pre-labeling and labeling on the
fly give the same data (a test checks it). Either way the objects are label_2 lines (rectified
camera 0, as :mod:`plot_train.plot.label_store` writes them), the frame the trainer projects with P2.

:class:`LabelSource` is the protocol training depends on: any object with ``__call__(frame_id)``
and ``prefetch()`` serves.
"""

from __future__ import annotations

import logging
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

from plot_train.data.kitti.objects import KittiObject
from plot_train.perception.registry import shorthand_perception
from plot_train.plot.label_cache import LabelCache
from plot_train.plot.label_store import LabelCacheStore, body_frame_objects
from plot_train.plot.windows import WINDOW_MODES, WindowTask

log = logging.getLogger(__name__)


@dataclass
class PseudoSettings:
    """The ``pseudo:`` section of a training config.

    ``cache``: the label-cache folder shared by all workers / ranks / shards;
    ``window_mode``: ``sequence`` | ``keyframe`` (see :func:`plot_train.plot.windows.synthetic_keyframe_tasks`);
    ``window``: frames per window (the paper: 20);
    ``plot``: :class:`plot_train.plot.config.PlotConfig` overrides;
    ``perception``: keyword arguments of :func:`plot_train.perception.registry.build_perception`
    (the simulated backends on the synthetic world by default: segmenter and depth ``sim``, the
    real OpenCV flow tracker); ``labels_dir``: read pre-made ``plot-train label`` output instead.
    """

    cache: str | None = None  # None: WORLD/label_cache, beside the data it labels
    window_mode: str = "sequence"
    window: int = 20
    plot: dict = field(default_factory=dict)
    # the flow shorthand, not the registry's default (sim, which `plot-train label` uses): training
    # has always labeled with the real DIS flow tracker, and the sim tracker gives other labels
    perception: dict = field(default_factory=lambda: shorthand_perception("flow", synthetic=True, preset="default"))
    labels_dir: str | None = None

    @staticmethod
    def from_dict(values: dict | None, where: str = "pseudo") -> PseudoSettings:
        import dataclasses

        values = dict(values or {})
        known = {f.name for f in dataclasses.fields(PseudoSettings)}
        unknown = sorted(set(values) - known)
        if unknown:
            raise ValueError(f"unknown key(s) in {where}: {', '.join(unknown)} (known: {', '.join(sorted(known))})")
        s = PseudoSettings(**values)
        if s.window_mode not in WINDOW_MODES:
            raise ValueError(f"{where}.window_mode = {s.window_mode!r}: expected one of {WINDOW_MODES}")
        if int(s.window) < 1:
            raise ValueError(f"{where}.window = {s.window}: must be >= 1")
        return s


@runtime_checkable
class LabelSource(Protocol):
    """What training reads labels through: frame id -> KITTI objects, and label everything up front."""

    def __call__(self, frame_id: str) -> list[KittiObject]: ...

    def prefetch(self, progress: bool = True) -> dict[str, Any]: ...


class PlotLabelSource:
    """Callable ``frame_id -> list[KittiObject]`` over PLOT labels of the frame's window.

    ``specs`` maps each frame id to the :class:`WindowTask` that labels it (its ``keyframe`` is the
    frame); ``plot_config`` is a plain dict of PlotConfig values; ``perception`` the keyword arguments
    of ``build_perception``.
    """

    def __init__(self, *, specs: dict[str, WindowTask], cache_dir: str | os.PathLike, plot_config: dict,
                 perception: dict, labels_dir: str | os.PathLike | None = None) -> None:
        from plot_train.plot.config import PlotConfig

        self.specs = dict(specs)
        self.cache_dir = str(cache_dir)
        self.plot_config = PlotConfig.from_dict(plot_config, source="pseudo.plot").to_dict()
        self.perception_kwargs = dict(perception)
        self.labels_dir = None if labels_dir is None else str(labels_dir)
        self._perception = None
        self._cache: LabelCache | None = None
        self.seconds_labeling = 0.0

    def __getstate__(self) -> dict:
        state = dict(self.__dict__)
        state["_perception"] = None  # backends (and open files / models) are rebuilt per process
        state["_cache"] = None
        return state

    @property
    def cache(self) -> LabelCache:
        if self._cache is None:
            self._cache = LabelCache(self.cache_dir)
        return self._cache

    def perception(self):
        if self._perception is None:
            from plot_train.perception.registry import build_perception

            kwargs = dict(self.perception_kwargs)
            roots = {s.source.root for s in self.specs.values() if s.identity()["layout"] == "synthetic"}
            if roots and "world" not in kwargs:
                if len(roots) > 1:
                    raise ValueError(f"one label source spans several synthetic worlds: {sorted(roots)}")
                kwargs["world"] = roots.pop()
            self._perception = build_perception(**kwargs)
        return self._perception

    def backends_identity(self) -> dict:
        return self.perception().identity()

    def store(self) -> LabelCacheStore:
        """The label-cache store of this source's config and backends."""
        return LabelCacheStore(self.cache, self.plot_config, self.backends_identity())

    def key_of(self, spec: WindowTask) -> str:
        return self.store().key(spec)

    def window_body(self, spec: WindowTask) -> tuple[dict, bool]:
        """The cache body of ``spec``'s window (labeled now on a miss) and whether it was a hit."""

        def label():
            from plot_train.plot.config import PlotConfig
            from plot_train.plot.sequence import label_task

            t0 = time.perf_counter()
            labeled = label_task(spec, self.perception(), PlotConfig.from_dict(self.plot_config), with_link=False)
            seconds = time.perf_counter() - t0
            self.seconds_labeling += seconds
            log.info("PLOT labeled window %s %d-%d in %.1f s (pid %d)", spec.sequence, spec.start, spec.stop - 1,
                     seconds, os.getpid())
            return labeled

        return self.store().get_or_label(spec, label)

    def __call__(self, frame_id: str) -> list[KittiObject]:
        spec = self.specs.get(frame_id)
        if spec is None:
            raise KeyError(f"frame {frame_id} has no PLOT window (not in the training split?)")
        if self.labels_dir is not None:
            from plot_train.pseudo.prelabeled import read_prelabeled

            return read_prelabeled(self.labels_dir, frame_id, spec)
        body, _ = self.window_body(spec)
        return body_frame_objects(body, spec.keyframe, where=str(self.cache.path(self.key_of(spec))))

    def prefetch(self, progress: bool = True) -> dict[str, Any]:
        """Label every window of ``specs`` now (each once); returns counts for a summary table."""
        unique: dict[str, WindowTask] = {}
        for s in self.specs.values():
            unique.setdefault(s.window_key(), s)
        hits = misses = 0
        t0 = time.perf_counter()
        items = list(unique.values())
        if self.labels_dir is not None:
            # pre-made labels: nothing to label; check every frame's file is there (fails naming it)
            from plot_train.pseudo.prelabeled import read_prelabeled

            for fid, spec in self.specs.items():
                read_prelabeled(self.labels_dir, fid, spec)
            return {"windows": len(items), "cache hits": 0, "labeled now": 0,
                    "seconds": round(time.perf_counter() - t0, 1)}
        bar = None
        if progress:
            from tqdm import tqdm

            bar = tqdm(items, desc="PLOT labeling", unit="window")
        for spec in bar if bar is not None else items:
            _, hit = self.window_body(spec)
            hits += int(hit)
            misses += int(not hit)
        return {"windows": len(items), "cache hits": hits, "labeled now": misses,
                "seconds": round(time.perf_counter() - t0, 1)}


def build_label_source(cfg, data_root: str | os.PathLike, split: str, pseudo=None) -> PlotLabelSource:
    """The PLOT label source for the training split of the KITTI object folder ``data_root``.

    ``cfg`` is the training config (its ``pseudo`` section is read when ``pseudo`` is None).
    """
    from plot_train.data.kitti.splits import read_split
    from plot_train.plot.windows import synthetic_keyframe_tasks

    if pseudo is None:
        pseudo = getattr(cfg, "pseudo", None)
        pseudo = pseudo.to_dict() if hasattr(pseudo, "to_dict") else pseudo  # the typed train section
    settings = PseudoSettings.from_dict(pseudo)
    root = Path(data_root)
    ids = read_split(root, split)
    world = synthetic_world_root(root)
    if world is None:
        raise ValueError(
            f"{root}: --pseudo plot labels the synthetic world's object layout (WORLD/object/training); "
            "for KITTI, label the raw drives with `plot-train label --layout kitti-object` and train with --pseudo DIR")
    specs = synthetic_keyframe_tasks(world, ids, mode=settings.window_mode, size=settings.window)
    log.info("PLOT label source: %d frames in %d windows, cache %s", len(ids),
             len({s.window_key() for s in specs.values()}), settings.cache or world / "label_cache")
    cache = settings.cache if settings.cache is not None else str(world / "label_cache")
    return PlotLabelSource(specs=specs, cache_dir=cache, plot_config=settings.plot,
                           perception=settings.perception, labels_dir=settings.labels_dir)


def synthetic_world_root(object_training_dir: str | Path) -> Path | None:
    """The world folder of a synthetic object layout ``WORLD/object/training`` (None otherwise)."""
    p = Path(object_training_dir).resolve()
    world = p.parent.parent
    if p.name == "training" and p.parent.name == "object" and (world / "sequences").is_dir():
        return world
    return None
