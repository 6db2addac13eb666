"""Read and write KITTI ``label_2`` files (one :class:`KittiObject` per line).

Format (KITTI object devkit ``readme.txt``), whitespace-separated, one object per line:
    type truncated occluded alpha left top right bottom h w l x y z ry [score]
15 columns for ground truth, a 16th (score) for detections. Frames and units: see
:mod:`plot_train.data.kitti.objects`. Track ids and provenance never go in extra columns; they
go in the sidecar (:mod:`plot_train.data.kitti.sidecar`).

Written precision (chosen to match what KITTI ground truth and MonoDETR write, with more digits
where rounding would hurt): truncated, bbox, dims and location ``%.2f``; occluded ``%d``; alpha
and ry ``%.4f`` (so alpha = ry - atan2(x, z) survives to ~1e-4 rad, not 0.01); score ``%.4f``
(so detections rarely tie in the AP ranking). A write-read round trip reproduces every field to
half a unit of its printed last digit.

Frame: ``location`` is in KITTI's rectified camera 0 frame, which the full ``P2`` projects into
image 2. PLOT reasons in camera 2's own frame (K alone); :func:`to_label_frame` /
:func:`from_label_frame` move objects between the two by the frame's metric P2 offset
(``plot_train.data.frames.Frame.rect_to_cam_offset``).
"""

from __future__ import annotations

import os

import numpy as np

from plot_train.data.atomic import atomic_write_text
from plot_train.data.kitti._parse import KittiFormatError, parse_float, parse_int, read_lines, where
from plot_train.data.kitti.objects import KittiObject

LABEL_FIELDS = ("type", "truncated", "occluded", "alpha", "left", "top", "right", "bottom",
                "h", "w", "l", "x", "y", "z", "ry", "score")
# Printed decimals per field; a round trip holds to 0.5 * 10**-decimals.
DECIMALS = {"truncated": 2, "alpha": 4, "bbox": 2, "dims": 2, "location": 2, "ry": 4, "score": 4}


def parse_label_line(line: str, path="<string>", line_no: int = 1) -> KittiObject:
    """One ``label_2`` line -> :class:`KittiObject`; errors name ``path``, ``line_no`` and the field."""
    tok = line.split()
    if len(tok) not in (15, 16):
        raise KittiFormatError(f"{where(path, line_no)}: expected 15 or 16 fields "
                               f"(type ... ry [score]), got {len(tok)}")
    vals = {name: parse_float(t, path, line_no, name)
            for name, t in zip(LABEL_FIELDS[4:], tok[4:])}  # left .. ry [score]
    return KittiObject(
        type=tok[0],
        truncated=parse_float(tok[1], path, line_no, "truncated"),
        occluded=parse_int(tok[2], path, line_no, "occluded"),
        alpha=parse_float(tok[3], path, line_no, "alpha"),
        bbox=np.array([vals["left"], vals["top"], vals["right"], vals["bottom"]]),
        dims=np.array([vals["h"], vals["w"], vals["l"]]),
        location=np.array([vals["x"], vals["y"], vals["z"]]),
        ry=vals["ry"],
        score=vals.get("score"),
    )


def read_label_file(path: str | os.PathLike) -> list[KittiObject]:
    """All objects of a ``label_2`` file, in file order; blank lines are skipped.

    Raises :class:`KittiFormatError` (a ValueError) naming file, line and field for bad input,
    FileNotFoundError when the file is missing.
    """
    out = []
    for i, line in enumerate(read_lines(path), start=1):
        if line.strip():
            out.append(parse_label_line(line, path, i))
    return out


def format_label_line(obj: KittiObject, index: int = 0) -> str:
    """One ``label_2`` line (no newline) at the precision of the module docstring."""
    if not obj.type or any(ch.isspace() for ch in obj.type):
        raise ValueError(f"object {index}: field 'type' = {obj.type!r} must be one word")
    numbers = {"truncated": obj.truncated, "alpha": obj.alpha, "ry": obj.ry}
    numbers.update(zip(("left", "top", "right", "bottom"), obj.bbox))
    numbers.update(zip(("h", "w", "l"), obj.dims))
    numbers.update(zip(("x", "y", "z"), obj.location))
    if obj.score is not None:
        numbers["score"] = obj.score
    for name, value in numbers.items():
        if not np.isfinite(value):
            raise ValueError(f"object {index} ({obj.type}): field '{name}' = {value} is not finite")
    d = DECIMALS
    parts = [obj.type, f"{obj.truncated:.{d['truncated']}f}", f"{int(obj.occluded):d}",
             f"{obj.alpha:.{d['alpha']}f}"]
    parts += [f"{v:.{d['bbox']}f}" for v in obj.bbox]
    parts += [f"{v:.{d['dims']}f}" for v in obj.dims]
    parts += [f"{v:.{d['location']}f}" for v in obj.location]
    parts.append(f"{obj.ry:.{d['ry']}f}")
    if obj.score is not None:
        parts.append(f"{obj.score:.{d['score']}f}")
    return " ".join(parts)


def write_label_file(path: str | os.PathLike, objects: list[KittiObject]) -> None:
    """Write ``objects`` as a ``label_2`` file, atomically (an empty list writes an empty file).

    A 16th score column is written for objects whose ``score`` is not None. Raises ValueError
    naming the object index and field for non-finite numbers or a type with spaces (checked
    before anything is written).
    """
    lines = [format_label_line(o, i) for i, o in enumerate(objects)]
    atomic_write_text(path, "".join(line + "\n" for line in lines))


def objects_to_box7(objects: list[KittiObject]) -> np.ndarray:
    """(N, 7) float64 ``[x, y, z, h, w, l, ry]`` (bottom centre, KITTI dims order) of ``objects``."""
    if not objects:
        return np.zeros((0, 7))
    return np.array([[*o.location, *o.dims, o.ry] for o in objects], dtype=np.float64)


__all__ = ["KittiFormatError", "LABEL_FIELDS", "DECIMALS", "parse_label_line", "read_label_file",
           "format_label_line", "write_label_file", "objects_to_box7"]


def box7_to_objects(box7: np.ndarray, types: list[str], K: np.ndarray | None = None,
                    width: int | None = None, height: int | None = None,
                    scores: np.ndarray | None = None, p2_offset: np.ndarray | None = None,
                    truncated: float = 0.0, occluded: int = 0) -> list[KittiObject]:
    """KittiObjects from box7 rows ``[x, y, z, h, w, l, ry]`` (rectified frame, bottom centre).

    alpha is ry - atan2(x, z) (wrapped). With ``K``, ``width`` and ``height`` the 2D box is the
    clipped projection of the 3D box (:func:`plot_train.geometry.boxes.box2d_from_corners`),
    after adding ``p2_offset`` (metres, camera-2 offset of KITTI, zeros if None) to the corners;
    without them the bbox is zeros. ``types`` has one entry per row, ``scores`` (N,) or None.
    """
    from plot_train.geometry.boxes import box2d_from_corners, box7_corners, ry_to_alpha

    b = np.asarray(box7, dtype=np.float64).reshape(-1, 7)
    if len(types) != len(b):
        raise ValueError(f"types: expected {len(b)} entries like box7, got {len(types)}")
    if scores is not None and len(scores) != len(b):
        raise ValueError(f"scores: expected {len(b)} entries like box7, got {len(scores)}")
    alpha = ry_to_alpha(b[:, 6], b[:, 0], b[:, 2]) if len(b) else np.zeros(0)
    if K is not None and width is not None and height is not None and len(b):
        off = np.zeros(3) if p2_offset is None else np.asarray(p2_offset, dtype=np.float64)
        bbox = box2d_from_corners(box7_corners(b) + off, K, width, height)
    else:
        bbox = np.zeros((len(b), 4))
    return [KittiObject(type=types[i], truncated=truncated, occluded=occluded,
                        alpha=float(np.atleast_1d(alpha)[i]), bbox=bbox[i], dims=b[i, 3:6],
                        location=b[i, 0:3], ry=float(b[i, 6]),
                        score=None if scores is None else float(scores[i]))
            for i in range(len(b))]


__all__.append("box7_to_objects")


# ---------------------------------------------------------------------------------- label frame
def _shifted(objects: list[KittiObject], delta: np.ndarray) -> list[KittiObject]:
    """Copies of ``objects`` with ``location + delta`` (metres) and alpha re-taken from the new origin.

    alpha changes by the change of the viewing ray, atan2(x, z) before minus after, so it keeps
    alpha = ry - atan2(x, z) where it held and any deviation where it did not; ry, dims, the 2D box
    and the rest stay as they are (the camera axes are the same, only the origin moves). A zero
    ``delta`` returns unchanged copies, bit for bit.
    """
    import dataclasses

    from plot_train.geometry.rotations import wrap_angle

    d = np.asarray(delta, dtype=np.float64).reshape(3)
    if not d.any():
        return [dataclasses.replace(o) for o in objects]
    out = []
    for o in objects:
        loc = o.location + d
        ray_change = np.arctan2(o.location[0], o.location[2]) - np.arctan2(loc[0], loc[2])
        out.append(dataclasses.replace(o, location=loc, alpha=float(wrap_angle(o.alpha + ray_change))))
    return out


def to_label_frame(objects: list[KittiObject], offset: np.ndarray) -> list[KittiObject]:
    """Objects in a frame's own camera (PLOT's frame) -> KITTI ``label_2``'s frame, rectified camera 0.

    ``offset`` (3,) metres is the frame's ``Frame.rect_to_cam_offset`` (t = K^-1 P2[:, 3]): locations
    become ``location - t`` (alpha follows, see :func:`_shifted`). Returns new objects.
    """
    return _shifted(objects, -np.asarray(offset, dtype=np.float64))


def from_label_frame(objects: list[KittiObject], offset: np.ndarray) -> list[KittiObject]:
    """The inverse of :func:`to_label_frame`: ``label_2`` objects (rectified camera 0) -> the frame's
    own camera, ``location + t`` with ``offset`` = t (3,) metres. Returns new objects."""
    return _shifted(objects, np.asarray(offset, dtype=np.float64))


__all__ += ["to_label_frame", "from_label_frame"]
