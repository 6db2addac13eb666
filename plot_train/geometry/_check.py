"""One shape check for the public entry points of ``plot_train.geometry``.

A wrong array should fail at the door with its name and both shapes, not three calls deeper
with a broadcasting error (habit borrowed from kornia's ``KORNIA_CHECK_SHAPE``).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def check_shape(name: str, array: np.ndarray, dims: Sequence[int | str]) -> np.ndarray:
    """Raise ``ValueError`` unless ``array`` matches ``dims``; return it as a float64 array.

    ``dims`` holds ints (exact sizes), single letters such as ``"N"`` (any size) and at most one
    leading ``"*"`` (any number of leading dimensions, including none).
    Example: ``check_shape("points", p, ("*", 3))``.
    """
    arr = np.asarray(array, dtype=np.float64)
    dims = list(dims)
    star = bool(dims) and dims[0] == "*"
    fixed = dims[1:] if star else dims
    shape = arr.shape
    ok = len(shape) >= len(fixed) if star else len(shape) == len(fixed)
    if ok:
        tail = shape[len(shape) - len(fixed):] if fixed else ()
        for size, want in zip(tail, fixed):
            if isinstance(want, int) and size != want:
                ok = False
                break
    if not ok:
        want_txt = "(" + ", ".join(str(d) for d in dims) + ")"
        raise ValueError(f"{name}: expected shape {want_txt}, got {tuple(shape)}")
    return arr
