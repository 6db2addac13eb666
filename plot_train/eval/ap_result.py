"""KITTI AP as a typed result: values read by (class, metric, IoU threshold, recall sampling).

Values are percent, one (easy, moderate, hard) triple per key, rounded to 4 decimals, None
where undefined (AOS when a detection has no orientation). Metric names: ``"2d"`` (image box),
``"bev"``, ``"3d"``, ``"aos"`` (orientation similarity, rides on the 2D matching); recall
samplings ``"R40"`` and ``"R11"``. The IoU threshold is given as a number (0.3), the label it is
written with in reports ("0.3", or the user's "0.30") is kept for the JSON.

JSON layout (``plot-train evaluate --json``; the "raw" and per-seed entries of ``standalone.json`` and
``selftrain.json``, see :mod:`plot_train.eval.seed_stats`), in this key order::

    {class: {"3d" | "bev" | "bbox" | "aos": {"R40" | "R11": {iou_label: [easy, mod, hard]}}}}

where ``"bbox"`` is the devkit's name of the metric called ``"2d"`` here.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType

METRICS = ("3d", "bev", "2d", "aos")  # the JSON's metric order
RECALLS = ("R40", "R11")
_JSON_KEY = {"3d": "3d", "bev": "bev", "2d": "bbox", "aos": "aos"}
_FROM_JSON_KEY = {v: k for k, v in _JSON_KEY.items()}

Triple = tuple[float | None, float | None, float | None]  # (easy, moderate, hard)


@dataclass(frozen=True)
class APResult:
    """KITTI AP of one evaluation (one range bin), in percent.

    Fields:
        classes: class names, in evaluation order.
        metrics: the metrics held, a subsequence of :data:`METRICS` (same for every class).
        ious: per class, the ((threshold, label), ...) pairs evaluated, in evaluation order.
        values: ``{(class, metric, recall, label): (easy, moderate, hard)}``, every combination
            of the fields above present.
    Read it with :meth:`ap`; :meth:`to_json` / :meth:`from_json` convert to the JSON layout.
    """

    classes: tuple[str, ...]
    metrics: tuple[str, ...]
    ious: Mapping[str, tuple[tuple[float, str], ...]]
    values: Mapping[tuple[str, str, str, str], Triple]

    def __post_init__(self) -> None:
        bad = [m for m in self.metrics if m not in METRICS]
        if bad:
            raise ValueError(f"APResult: unknown metrics {bad}; valid: {METRICS}")
        missing = [(c, m, r, lab) for c in self.classes for m in self.metrics for r in RECALLS
                   for _, lab in self.ious[c] if (c, m, r, lab) not in self.values]
        if missing:
            raise ValueError(f"APResult: no values for {missing[:3]}{' ...' if len(missing) > 3 else ''}")
        object.__setattr__(self, "ious", MappingProxyType(dict(self.ious)))
        object.__setattr__(self, "values", MappingProxyType(dict(self.values)))

    def ap(self, cls: str, metric: str, iou: float, recall: str) -> Triple:
        """(easy, moderate, hard) AP in percent (None where undefined) of ``cls`` for ``metric``
        ('2d', 'bev', '3d', 'aos') at IoU threshold ``iou`` (a number) with ``recall`` ('R40', 'R11')."""
        if cls not in self.classes:
            raise ValueError(f"class {cls!r} was not evaluated; classes: {self.classes}")
        if metric not in METRICS:
            raise ValueError(f"unknown metric {metric!r}; valid: {METRICS}")
        if metric not in self.metrics:
            raise ValueError(f"metric {metric!r} was not evaluated; metrics: {self.metrics}")
        if recall not in RECALLS:
            raise ValueError(f"unknown recall sampling {recall!r}; valid: {RECALLS}")
        return self.values[(cls, metric, recall, self.iou_label(cls, iou))]

    def iou_thresholds(self, cls: str) -> tuple[float, ...]:
        """The IoU thresholds evaluated for ``cls``, in evaluation order."""
        if cls not in self.classes:
            raise ValueError(f"class {cls!r} was not evaluated; classes: {self.classes}")
        return tuple(t for t, _ in self.ious[cls])

    def iou_label(self, cls: str, iou: float) -> str:
        """How the threshold ``iou`` of ``cls`` is written in reports and the JSON."""
        if isinstance(iou, str):  # a label passed where the number belongs: say so, not "not found"
            raise TypeError(f"iou must be a number (e.g. 0.3), got the string {iou!r}")
        for t, lab in self.ious[cls]:
            if math.isclose(t, float(iou), rel_tol=0.0, abs_tol=1e-9):
                return lab
        raise ValueError(f"IoU {iou} was not evaluated for {cls!r}; thresholds: {self.iou_thresholds(cls)}")

    def to_json(self) -> dict:
        """The JSON layout of the module docstring (lists, in this result's order)."""
        out: dict = {}
        for cls in self.classes:
            out[cls] = {_JSON_KEY[m]: {r: {lab: list(self.values[(cls, m, r, lab)]) for _, lab in self.ious[cls]}
                                       for r in RECALLS}
                        for m in self.metrics}
        return out

    @classmethod
    def from_json(cls, data: Mapping, source: str = "AP JSON") -> APResult:
        """Read the JSON layout back (``source``, e.g. the file name, is named in errors).

        Thresholds are the labels read as numbers. Every class must hold the same metrics, and
        each metric both recall samplings with the same labels.
        """
        if not isinstance(data, Mapping):
            raise ValueError(f"{source}: expected an object {{class: {{metric: ...}}}}, got {type(data).__name__}")
        classes, metrics, ious, values = tuple(data), None, {}, {}
        for c in classes:
            entry = data[c]
            if not isinstance(entry, Mapping):
                raise ValueError(f"{source}: [{c!r}] must be an object {{metric: ...}}")
            unknown = [k for k in entry if k not in _FROM_JSON_KEY]
            if unknown:
                raise ValueError(f"{source}: [{c!r}]: unknown metrics {unknown}; valid: {tuple(_FROM_JSON_KEY)}")
            mets = tuple(_FROM_JSON_KEY[k] for k in entry)
            if metrics is not None and mets != metrics:
                raise ValueError(f"{source}: [{c!r}] holds metrics {mets}, the classes before it {metrics}")
            metrics = mets
            labels = None
            for key, by_recall in entry.items():
                labels = _labels_of(by_recall, f"{source}: [{c!r}][{key!r}]", labels)
                for r in RECALLS:
                    for lab in labels:
                        values[(c, _FROM_JSON_KEY[key], r, lab)] = _triple(
                            by_recall[r][lab], f"{source}: [{c!r}][{key!r}][{r!r}][{lab!r}]")
            ious[c] = tuple((_threshold(lab, f"{source}: [{c!r}]"), lab) for lab in labels or ())
        return cls(classes, metrics or (), ious, values)


def _labels_of(by_recall, where: str, expected: tuple[str, ...] | None) -> tuple[str, ...]:
    """The IoU labels of one metric's {"R40": {...}, "R11": {...}} (checked: both, same labels)."""
    if not isinstance(by_recall, Mapping) or sorted(by_recall) != sorted(RECALLS):
        got = list(by_recall) if isinstance(by_recall, Mapping) else type(by_recall).__name__
        raise ValueError(f"{where} must hold exactly {RECALLS}, got {got}")
    labs = tuple(by_recall["R40"])
    if tuple(by_recall["R11"]) != labs:
        raise ValueError(f"{where}: R40 has IoU labels {labs}, R11 {tuple(by_recall['R11'])}")
    if expected is not None and labs != expected:
        raise ValueError(f"{where}: IoU labels {labs} differ from the class's other metrics {expected}")
    return labs


def _triple(vals, where: str) -> Triple:
    if not isinstance(vals, (list, tuple)) or len(vals) != 3:
        raise ValueError(f"{where} must be [easy, moderate, hard], got {vals!r}")
    if any(v is not None and (isinstance(v, bool) or not isinstance(v, (int, float))) for v in vals):
        raise ValueError(f"{where} must hold numbers or null, got {vals!r}")
    return tuple(None if v is None else float(v) for v in vals)


def _threshold(label: str, where: str) -> float:
    try:
        return float(label)
    except ValueError:
        raise ValueError(f"{where}: IoU label {label!r} is not a number") from None
