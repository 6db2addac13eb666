"""Command-line flags and a config's ``perception:`` section -> keyword arguments of ``build_perception``.

Every choice and help text here is read from the registries (:mod:`plot_train.perception.registry`):
``--segmenter / --depth / --tracker`` choices are the registered keys, ``--weights`` lists every
declared weight place, ``--list-backends`` prints every backend with its declarations and the
``--weights DIR`` layout. Nothing heavy is imported (the backend modules import numpy only), so
``--help`` stays cheap.
"""

from __future__ import annotations

import argparse
from collections.abc import Mapping
from typing import Any

from plot_train.perception.registry import DEPTHS, PARTS, REGISTRIES, SEGMENTERS, TRACKERS, weight_layout


def _declared(cls: type) -> str:
    """The declarations of a backend class other than its help, as one short phrase."""
    bits = []
    if getattr(cls, "monocular", False):
        bits.append("monocular")
    if getattr(cls, "estimates_intrinsics", False):
        bits.append("estimates K")
    bits += [f"needs {n}" for n in cls.needs]
    bits += [f"weights {w.shown()} (or option {w.option}=)" for w in cls.weights]
    return "; ".join(bits)


def describe_backends() -> str:
    """Every registered backend (key, help, declarations) and the ``--weights DIR`` layout, as text."""
    lines = []
    for part, reg in REGISTRIES.items():
        lines.append(f"--{part}:")
        for key in reg:
            cls = reg.get(key)
            extra = _declared(cls)
            lines.append(f"  {key:<14}{cls.help}" + (f" [{extra}]" if extra else ""))
    lines += ["", "--weights DIR (only the files of the backends you choose must exist):", "  DIR/"]
    for part, key, spec in weight_layout():
        lines.append(f"    {spec.shown()[4:]:<18}{spec.what}  -> --{part} {key}")
    return "\n".join(lines)


def weights_help() -> str:
    """The ``--weights`` help line: every declared place inside DIR and the backend using it."""
    places = ", ".join(f"{spec.shown()} ({key})" for _, key, spec in weight_layout())
    return f"local weights folder: {places} (--list-backends shows the layout)"


class _ListBackends(argparse.Action):
    """``--list-backends``: print :func:`describe_backends` and exit (like ``--help``)."""

    def __init__(self, option_strings, dest, **kwargs):
        super().__init__(option_strings, dest, nargs=0, default=argparse.SUPPRESS, **kwargs)

    def __call__(self, parser, namespace, values, option_string=None):
        print(describe_backends())
        parser.exit()


# --------------------------------------------------------------------------- command-line glue
def add_perception_arguments(parser) -> None:
    """Add ``--segmenter --depth --tracker --weights --device --list-backends`` and the repeatable
    ``--segmenter-option / --depth-option / --tracker-option KEY=VALUE`` flags to an argparse
    parser (choices and help from the registries). Read them back with :func:`perception_kwargs`."""
    g = parser.add_argument_group("perception backends (plot-train label --list-backends)")
    g.add_argument("--segmenter", choices=SEGMENTERS.keys(), default=None,
                   help="2D instances; 'none' = camera motion and tracks only (default: set by the command; "
                        "plot-train label: --backend, the config's perception: section, else sim on a "
                        "synthetic world and boxes/none on real data)")
    g.add_argument("--depth", choices=DEPTHS.keys(), default=None,
                   help="metric depth (default: as for --segmenter; sim on a synthetic world, lidar on KITTI)")
    g.add_argument("--tracker", choices=TRACKERS.keys(), default=None,
                   help="point tracker (default: as for --segmenter; flow, which needs no weights, on real data)")
    g.add_argument("--weights", default=None, metavar="DIR", help=weights_help())
    g.add_argument("--device", default=None, help="auto (default) | cpu | cuda[:i]")
    g.add_argument("--list-backends", action=_ListBackends,
                   help="list every perception backend (what it needs, its weights) and the weights layout, and exit")
    for part in PARTS:
        g.add_argument(f"--{part}-option", action="append", default=[], metavar="KEY=VALUE",
                       help=f"a constructor option of the {part} backend (repeatable), e.g. "
                            + {"segmenter": "box_threshold=0.3", "depth": "max_depth=80",
                               "tracker": "repo=~/src/alltracker"}[part])


def perception_kwargs(args, config: Mapping[str, Any] | None = None, source: str = "config",
                      defaults: Mapping[str, str] | None = None) -> dict[str, Any]:
    """Keyword arguments of ``registry.build_perception`` from parsed flags (see
    :func:`add_perception_arguments`) over a config's ``perception:`` section over ``defaults``
    (backend keys per part, e.g. ``registry.default_backends(...)``); a part none of them names
    raises ValueError. Options merge key by key, flags winning."""
    cfg = perception_settings(config, source=source) if config else {}
    out: dict[str, Any] = {}
    for part in PARTS:
        out[part] = _first_given(getattr(args, part, None), cfg.get(part), (defaults or {}).get(part))
        if out[part] is None:
            raise ValueError(f"no {part} backend named: pass --{part} (one of {list(REGISTRIES[part])}) or set "
                             f"perception.{part} in {source}")
    out["weights"] = _first_given(getattr(args, "weights", None), cfg.get("weights"))
    out["device"] = _first_given(getattr(args, "device", None), cfg.get("device"), "auto")
    for part in PARTS:
        flags = parse_options(getattr(args, f"{part}_option", None), flag=f"--{part}-option")
        # options of the config belong to the config's backend; a different backend on the command line drops them
        from_cfg = cfg.get(f"{part}_options", {}) if cfg.get(part, out[part]) == out[part] else {}
        out[f"{part}_options"] = {**from_cfg, **flags}
    return out


def _first_given(*values: Any) -> Any:
    return next((v for v in values if v is not None), None)


def parse_options(items: list[str] | None, flag: str = "--option") -> dict[str, Any]:
    """``["box_threshold=0.35", "prompt=car. person."]`` -> dict; values parsed as YAML scalars
    (numbers, booleans, null), anything else kept as a string. For CLI ``KEY=VALUE`` flags."""
    import yaml

    out: dict[str, Any] = {}
    for item in items or []:
        if "=" not in item:
            raise ValueError(f"{flag} {item!r}: expected KEY=VALUE")
        key, value = item.split("=", 1)
        key = key.strip().replace("-", "_")
        if not key:
            raise ValueError(f"{flag} {item!r}: empty key")
        try:
            parsed = yaml.safe_load(value)
        except yaml.YAMLError:
            parsed = value
        # only scalars are parsed; a value that YAML reads as a list or mapping stays text
        out[key] = parsed if parsed is None or isinstance(parsed, (str, int, float, bool)) else value
    return out


PERCEPTION_KEYS = ("segmenter", "depth", "tracker", "weights", "device", "segmenter_options", "depth_options",
                   "tracker_options")


def perception_settings(data: Mapping[str, Any] | None, source: str = "config") -> dict[str, Any]:
    """The ``perception:`` section of a label config (e.g. configs/kitti_plot.yaml) as keyword
    arguments of ``registry.build_perception``; a whole config with that section is accepted too.

    Unknown keys, unknown backend names and non-mapping ``*_options`` raise ValueError naming the
    key and ``source``. Command-line flags override what this returns (the caller merges).
    """
    data = dict(data or {})
    if "perception" in data and isinstance(data["perception"], Mapping):
        data = dict(data["perception"])
    unknown = sorted(set(data) - set(PERCEPTION_KEYS))
    if unknown:
        raise ValueError(f"{source}: unknown perception key(s) {unknown}; known: {list(PERCEPTION_KEYS)}")
    for key, reg in REGISTRIES.items():
        if key in data and data[key] not in reg:
            raise ValueError(f"{source}: perception.{key} = {data[key]!r}; known: {list(reg)}")
    for key in ("segmenter_options", "depth_options", "tracker_options"):
        if key in data:
            if data[key] is None:
                data[key] = {}
            if not isinstance(data[key], Mapping):
                raise ValueError(f"{source}: perception.{key} must be a mapping of option: value")
            data[key] = dict(data[key])
    return data
