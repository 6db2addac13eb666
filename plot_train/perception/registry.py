"""Perception backends by key: one registry per role, filled by the backend classes themselves.

The pattern is detectron2's ``Registry``: a backend class registers itself, in its own module,
under its ``name``, which is its key on the command line (``--depth my-depth``)::

    @DEPTHS.register
    class MyDepth:
        name = "my-depth"                     # the registry key
        help = "one line for --list-backends"
        weights = (WeightSpec("my-depth", "what goes there"),)   # inside --weights DIR; () = none
        needs = ()                            # build context it needs (NEEDS)
        monocular = True                      # depth only: depth from the image alone (video needs it)
        estimates_intrinsics = False          # depth only: estimate(..., estimate_intrinsics=True) gives K

        @classmethod
        def build(cls, options: dict, context: BuildContext) -> MyDepth: ...

So a new backend is one new file: the command-line choices, the ``--weights`` help, the weights
layout (``plot-train label --list-backends``, :func:`describe_backends`) and the checks of
``plot-train label`` (a video needs a monocular depth, a model that estimates K sets the video's
intrinsics, sim backends need the synthetic world) all read these declarations (docs/add_a_backend.md).
A registry finds its backends the first time it is asked for a key: it imports every module of
the ``plot_train.perception`` package, then every module named in the entry-point group
``plot_train.perception`` (a package of your own). Registration imports nothing heavy: a backend
module imports torch / transformers / its model package inside the constructor, never at the top.

``name`` is the key; ``identity()`` (which enters the label-cache key and every sidecar's
provenance) of the backends older than the registry writes their previous name, ``identity_name``
(``sim-depth``, ``flow-dis``, ...), so caches and sidecars made before stay valid.

The default perception (:func:`default_backends`) and the ``--backend`` shorthands
(:func:`shorthand_backends`) live here too; the command-line flags and the config's
``perception:`` section are read by :mod:`plot_train.perception.arguments`.
"""

from __future__ import annotations

import importlib
import importlib.metadata
import inspect
import pkgutil
import re
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

# BackendUnavailable and require_package lived here before weights.py; the label command and the
# adapter tests import them from here
from plot_train.perception.weights import BackendUnavailable, WeightSpec, require_package  # noqa: F401

PARTS = ("segmenter", "depth", "tracker")
ENTRY_POINT_GROUP = "plot_train.perception"
# what a backend can need besides its options (``needs``), and why, for the error naming it
NEEDS: dict[str, str] = {
    "world": "the synthetic world folder written by plot-train synth",
    "sequences": "the loaded KITTI sequences with Velodyne scans and calibration",
    "boxes": "given 2D boxes: the option boxes=PATH (plot-train label --boxes PATH)",
}
_KEY = re.compile(r"^[a-z0-9][a-z0-9-]*$")


@dataclass(frozen=True)
class BuildContext:
    """What a backend's ``build`` may use besides its options.

    ``weights``: the ``--weights`` folder (None: not given); ``device``: ``auto`` | ``cpu`` | ``cuda[:i]``;
    ``world``: the synthetic world folder; ``sequences``: the loaded FrameSequences (LiDAR);
    ``depth``: the depth backend already built (a segmenter may refine its masks with it).
    """

    weights: str | Path | None = None
    device: str = "auto"
    world: str | Path | None = None
    sequences: Any = None
    depth: Any = None


class Registry:
    """Backend classes of one role (``segmenter``, ``depth``, ``tracker``) by key.

    ``register`` is a class decorator (module docstring); registering a second class under a key
    raises naming both. Iterating, ``in``, ``keys()`` and ``get`` see every backend of the package
    (found on first use), in the order they registered.
    """

    def __init__(self, role: str, role_flags: tuple[str, ...] = ()) -> None:
        self.role = role
        self._role_flags = role_flags  # declarations only this role has (depth: monocular, ...)
        self._entries: dict[str, type] = {}

    def register(self, cls: type) -> type:
        """Register ``cls`` under ``cls.name`` after checking its declarations; returns ``cls``."""
        where = f"{cls.__module__}.{cls.__qualname__}"
        key = getattr(cls, "name", None)
        if not isinstance(key, str) or not _KEY.match(key):
            raise TypeError(f"{self.role} backend {where}: name must be a lowercase key such as 'my-depth', "
                            f"got {key!r}")
        missing = [a for a in ("help", "weights", "needs", "build", *self._role_flags) if not hasattr(cls, a)]
        if missing:
            raise TypeError(f"{self.role} backend {where} ('{key}') does not declare {missing} (see "
                            f"plot_train/perception/registry.py)")
        if not all(isinstance(w, WeightSpec) for w in cls.weights):
            raise TypeError(f"{self.role} backend {where}: weights must be a tuple of WeightSpec")
        unknown = sorted(set(cls.needs) - set(NEEDS))
        if unknown:
            raise TypeError(f"{self.role} backend {where}: unknown needs {unknown}; known: {list(NEEDS)}")
        old = self._entries.get(key)
        if old is not None and old is not cls:
            raise ValueError(f"{self.role} backend key '{key}' is registered twice: by "
                             f"{old.__module__}.{old.__qualname__} and by {where}")
        self._entries[key] = cls
        return cls

    def unregister(self, key: str) -> type:
        """Remove and return the class registered under ``key`` (a test's own backend, say)."""
        return self._entries.pop(key)

    def keys(self) -> tuple[str, ...]:
        discover_backends()
        return tuple(self._entries)

    def get(self, key: str) -> type:
        """The backend class registered under ``key``; an unknown key raises ValueError listing the known."""
        discover_backends()
        if key not in self._entries:
            raise ValueError(f"unknown {self.role} backend '{key}'; known: {list(self._entries)}")
        return self._entries[key]

    def build(self, key: str, options: Mapping[str, Any] | None, context: BuildContext) -> Any:
        """``get(key).build(options, context)``, after checking the context holds what it ``needs``."""
        cls = self.get(key)
        for need in cls.needs:
            # world / sequences come with the context; given boxes are an option the backend checks
            if hasattr(context, need) and getattr(context, need) is None:
                raise ValueError(f"perception backend '{key}' needs {need}=... ({NEEDS[need]})")
        return cls.build(dict(options or {}), context)

    def __iter__(self) -> Iterator[str]:
        return iter(self.keys())

    def __contains__(self, key: object) -> bool:
        return key in self.keys()

    def __len__(self) -> int:
        return len(self.keys())

    def __repr__(self) -> str:
        return f"Registry({self.role!r}: {list(self._entries)})"


SEGMENTERS = Registry("segmenter")
DEPTHS = Registry("depth", role_flags=("monocular", "estimates_intrinsics"))
TRACKERS = Registry("tracker")
REGISTRIES: dict[str, Registry] = {"segmenter": SEGMENTERS, "depth": DEPTHS, "tracker": TRACKERS}

_discovered = False


def discover_backends() -> None:
    """Import every module of ``plot_train.perception`` and of the entry-point group (once), so
    their backends register. A module that fails to import raises ImportError naming it."""
    global _discovered
    if _discovered:
        return
    _discovered = True  # first, so a backend module that looks a key up while importing does not recurse
    import plot_train.perception as package

    try:
        for module in sorted(m.name for m in pkgutil.iter_modules(package.__path__)):
            name = f"{package.__name__}.{module}"
            _load(name, lambda name=name: importlib.import_module(name))
        for ep in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP):
            _load(f"entry point {ep.name} = {ep.value}", ep.load)
    except ImportError:
        _discovered = False  # the next lookup tries again and raises again, rather than seeing half
        raise


def _load(what: str, load) -> None:
    try:
        load()
    except Exception as exc:
        raise ImportError(f"perception backends: {what} failed to import: {exc}") from exc


def construct(cls: Any, kwargs: dict, backend: str) -> Any:
    """``cls(**kwargs)`` with a clear error naming the backend and its accepted options."""
    try:
        return cls(**kwargs)
    except TypeError as exc:
        try:
            accepted = [p for p in inspect.signature(cls).parameters if p not in ("self", "args", "kwargs")]
        except (TypeError, ValueError):
            accepted = []
        raise ValueError(f"perception backend '{backend}': bad options {sorted(kwargs)}: {exc}; "
                         f"accepted: {accepted}") from exc


@SEGMENTERS.register
class NoSegmenter:
    """``--segmenter none``: no detector; PLOT estimates camera motion and point tracks only."""

    name = "none"
    help = "no detector: camera motion and point tracks only (label files are written empty)"
    weights: tuple[WeightSpec, ...] = ()
    needs: tuple[str, ...] = ()

    @classmethod
    def build(cls, options: dict, context: BuildContext) -> None:
        if options:
            raise ValueError(f"segmenter 'none' takes no options, got {sorted(options)}")
        return None


# --------------------------------------------------------------------------- building
def build_segmenter(name: str, *, weights: str | Path | None = None, device: str = "auto",
                    options: Mapping[str, Any] | None = None, world: str | Path | None = None,
                    sequences: Any = None, depth_backend: Any = None):
    """A Segmenter by key (``SEGMENTERS``); ``none`` gives None. ``options`` go to its constructor;
    ``depth_backend`` is the depth the ``boxes`` segmenter refines its boxes with."""
    ctx = BuildContext(weights=weights, device=device, world=world, sequences=sequences, depth=depth_backend)
    return SEGMENTERS.build(name, options, ctx)


def build_depth(name: str, *, weights: str | Path | None = None, device: str = "auto",
                options: Mapping[str, Any] | None = None, world: str | Path | None = None,
                sequences: Any = None):
    """A DepthEstimator by key (``DEPTHS``). ``lidar`` needs ``sequences`` (loaders' FrameSequences)."""
    return DEPTHS.build(name, options, BuildContext(weights=weights, device=device, world=world, sequences=sequences))


def build_tracker(name: str, *, weights: str | Path | None = None, device: str = "auto",
                  options: Mapping[str, Any] | None = None, world: str | Path | None = None,
                  sequences: Any = None):
    """A PointTracker by key (``TRACKERS``). ``flow`` (OpenCV DIS) needs no weights."""
    return TRACKERS.build(name, options, BuildContext(weights=weights, device=device, world=world,
                                                      sequences=sequences))


def build_perception(*, segmenter: str | None = None, depth: str | None = None, tracker: str | None = None,
                     weights: str | Path | None = None, device: str = "auto",
                     segmenter_options: Mapping[str, Any] | None = None,
                     depth_options: Mapping[str, Any] | None = None,
                     tracker_options: Mapping[str, Any] | None = None,
                     world: str | Path | None = None, sequences: Any = None):
    """The Perception bundle PLOT runs, from backend keys; all three must be named (the defaults
    are the callers': :func:`default_backends`, :func:`shorthand_backends`).

    ``weights``: the local weights folder (``describe_backends()``); ``device``: ``auto`` | ``cpu`` |
    ``cuda[:i]``; ``*_options``: keyword arguments of each backend's constructor (e.g.
    ``{"box_threshold": 0.3}``); ``world``: the synthetic world folder (``sim`` backends);
    ``sequences``: the loaded FrameSequences (``lidar`` depth). Backends are built in the order
    depth, segmenter, tracker (the ``boxes`` segmenter uses the depth), so the first unavailable
    one raises :class:`BackendUnavailable` before any model runs.
    """
    from plot_train.perception.protocols import Perception

    names = {"segmenter": segmenter, "depth": depth, "tracker": tracker}
    unnamed = [p for p, n in names.items() if n is None]
    if unnamed:
        raise ValueError(f"perception: no backend named for {unnamed} (given {names}); name all three, e.g. "
                         f"{default_backends(synthetic=world is not None)}")
    ctx = BuildContext(weights=weights, device=device, world=world, sequences=sequences)
    dep = DEPTHS.build(depth, depth_options, ctx)
    # the boxes segmenter refines its boxes with the depth backend, so depth is built first
    seg = SEGMENTERS.build(segmenter, segmenter_options, replace(ctx, depth=dep))
    trk = TRACKERS.build(tracker, tracker_options, ctx)
    return Perception(segmenter=seg, depth=dep, tracker=trk)


# --------------------------------------------------------------------------- defaults and shorthands
SHORTHANDS = ("sim", "flow")


def shorthand_backends(shorthand: str, *, synthetic: bool, has_boxes: bool = False) -> dict[str, str]:
    """The (segmenter, depth, tracker) keys a ``--backend`` shorthand stands for.

    ``sim``: sim segmenter, depth and tracker (a synthetic world only). ``flow``: the OpenCV DIS
    flow tracker, with on a synthetic world the sim segmenter (``boxes`` with given boxes) and sim
    depth, on real data ``boxes`` (with given boxes, else ``none``) and ``lidar`` depth.
    """
    if shorthand == "sim":
        return {"segmenter": "sim", "depth": "sim", "tracker": "sim"}
    if shorthand == "flow":
        if synthetic:
            return {"segmenter": "boxes" if has_boxes else "sim", "depth": "sim", "tracker": "flow"}
        return {"segmenter": "boxes" if has_boxes else "none", "depth": "lidar", "tracker": "flow"}
    raise ValueError(f"unknown perception shorthand {shorthand!r}; known: {list(SHORTHANDS)}")


def default_shorthand(*, synthetic: bool) -> str:
    """The one default perception, as a shorthand: ``sim`` on a synthetic world, ``flow`` on real data."""
    return "sim" if synthetic else "flow"


def default_backends(*, synthetic: bool, has_boxes: bool = False) -> dict[str, str]:
    """The backend keys a run gets where neither flags nor a config name them (``plot-train label``):
    :func:`shorthand_backends` of :func:`default_shorthand`."""
    return shorthand_backends(default_shorthand(synthetic=synthetic), synthetic=synthetic, has_boxes=has_boxes)


def shorthand_perception(shorthand: str, *, synthetic: bool, preset: str | None = None) -> dict[str, Any]:
    """Keyword arguments of :func:`build_perception` for a shorthand; with ``preset``, each ``sim``
    part gets the option ``preset`` (a sim noise preset of plot_train.perception.sim_presets)."""
    out: dict[str, Any] = dict(shorthand_backends(shorthand, synthetic=synthetic))
    if preset is not None:
        for part in PARTS:
            if out[part] == "sim":
                out[f"{part}_options"] = {"preset": preset}
    return out


# --------------------------------------------------------------------------- declarations
def weight_layout() -> list[tuple[str, str, WeightSpec]]:
    """(part, backend key, WeightSpec) of every weight file or folder any backend declares."""
    return [(part, key, spec) for part, reg in REGISTRIES.items() for key in reg for spec in reg.get(key).weights]
