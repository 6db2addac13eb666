"""Seed spread of KITTI AP: mean and standard deviation over runs, element-wise on the AP JSON.

AP JSON is the layout of :meth:`plot_train.eval.ap_result.APResult.to_json` (``plot-train evaluate
--json``): ``{class: {metric: {"R40"|"R11": {iou_label: [easy, mod, hard]}}}}`` in percent, None
where undefined. :func:`seed_summary` gives ``{"mean": AP, "std": AP, "per_seed": [AP, ...]}``
with ``mean`` and ``std`` in that same nested shape.

The standard deviation is the *sample* one (Bessel's n - 1): the seeds tried are a few draws from
the distribution of training outcomes, and the figure is meant to estimate that distribution's
spread, which the population formula (n) underestimates for a handful of seeds (by a factor
sqrt((n - 1) / n): 0.71 at 2 seeds, 0.82 at 3). One seed has no spread to estimate: std is None
there, not 0.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

STD_KIND = "sample (n - 1)"  # written beside every summary in the JSON


def _mean_std(values: Sequence[float | None]) -> tuple[float | None, float | None]:
    """Mean and sample std of one AP value over seeds (None where any seed's value is undefined:
    the undefined values are the same frames and classes for every seed, so none is skipped)."""
    if any(v is None for v in values):
        return None, None
    n = len(values)
    mean = math.fsum(values) / n
    if n < 2:
        return round(mean, 4), None
    var = math.fsum((v - mean) ** 2 for v in values) / (n - 1)
    return round(mean, 4), round(math.sqrt(var), 4)


def _combine(items: Sequence, where: str):
    """(mean, std) trees of the same nested shape as each of ``items`` (dicts of dicts of triples)."""
    first = items[0]
    if isinstance(first, Mapping):
        for i, it in enumerate(items[1:], 1):
            if not isinstance(it, Mapping) or list(it) != list(first):
                got = list(it) if isinstance(it, Mapping) else type(it).__name__
                raise ValueError(f"seed {i}: {where or 'AP JSON'} holds {got}, seed 0 {list(first)}")
        pairs = {k: _combine([it[k] for it in items], f"{where}[{k!r}]") for k in first}
        return {k: p[0] for k, p in pairs.items()}, {k: p[1] for k, p in pairs.items()}
    if isinstance(first, (list, tuple)):
        if any(not isinstance(it, (list, tuple)) or len(it) != len(first) for it in items):
            raise ValueError(f"{where}: seeds hold lists of different lengths")
        cols = [_mean_std([it[j] for it in items]) for j in range(len(first))]
        return [c[0] for c in cols], [c[1] for c in cols]
    raise ValueError(f"{where}: expected an object or a list [easy, mod, hard], got {type(first).__name__}")


def seed_summary(per_seed: Sequence[Mapping]) -> dict:
    """``{"mean": AP, "std": AP, "per_seed": [AP, ...]}`` of the AP JSONs of ``per_seed`` (one per
    seed, in seed order; all of one shape). Values in percent, rounded to 4 decimals like AP JSON;
    std is the sample one (module docstring), None with one seed."""
    if not per_seed:
        raise ValueError("seed_summary: no seeds")
    mean, std = _combine(list(per_seed), "")
    return {"mean": mean, "std": std, "per_seed": [dict(p) for p in per_seed]}


def triple_of(ap_json: Mapping, cls: str, metric: str, iou_label: str, recall: str = "R40") -> list:
    """``ap_json[cls][metric][recall][iou_label]`` ([easy, mod, hard]) with an error naming the key."""
    try:
        return list(ap_json[cls][metric][recall][iou_label])
    except (KeyError, TypeError):
        raise ValueError(f"AP JSON has no [{cls!r}][{metric!r}][{recall!r}][{iou_label!r}]") from None


def mean_std_cells(mean: Sequence[float | None], std: Sequence[float | None] | None) -> list[str]:
    """Table cells ``"55.29 ± 3.10"`` (``"55.29"`` where std is None, ``"-"`` where undefined)."""
    cells = []
    for j, m in enumerate(mean):
        s = None if std is None else std[j]
        cells.append("-" if m is None else f"{m:.2f}" if s is None else f"{m:.2f} ± {s:.2f}")
    return cells
