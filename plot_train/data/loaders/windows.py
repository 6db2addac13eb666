"""Window builders: PLOT's non-overlapping sequence windows and keyframe-centred windows.

Policy (stated once, used by every loader):
    * Sequence windows are ``size`` frames (PLOT appendix: 20), non-overlapping, from the first
      frame. The remainder at the end is kept as its own shorter window when it holds at least
      ``min_last`` frames; shorter remainders are merged into the previous window (which then
      has up to size + min_last - 1 frames). The default ``min_last = 5`` is PLOT's shortest
      kept tracklet: a window with fewer frames could not produce any label. A sequence shorter
      than ``size`` is one window.
    * Keyframe windows hold ``size`` frames around the keyframe: (size - 1) // 2 before it and
      size // 2 after it. At a sequence end the window is shifted to stay inside the sequence
      (still ``size`` frames when the sequence has that many; the keyframe is then off-centre and
      ``Window.keyframe`` says where it is). A sequence shorter than ``size`` gives all its frames.
"""

from __future__ import annotations

from collections.abc import Iterator

from plot_train.data.frames import Window
from plot_train.data.loaders.source import FrameSequence


def window_spans(n: int, size: int = 20, min_last: int = 5) -> list[tuple[int, int]]:
    """[start, stop) position spans of the non-overlapping windows over ``n`` frames (policy above)."""
    if size < 1 or min_last < 1:
        raise ValueError(f"size and min_last must be >= 1 (got size={size}, min_last={min_last})")
    if n <= 0:
        return []
    spans = [(s, min(s + size, n)) for s in range(0, n, size)]
    if len(spans) > 1 and spans[-1][1] - spans[-1][0] < min_last:
        last = spans.pop()
        spans[-1] = (spans[-1][0], last[1])
    return spans


def keyframe_span(n: int, center: int, size: int) -> tuple[int, int]:
    """[start, stop) of the ``size``-frame window around position ``center`` in ``n`` frames."""
    if not 0 <= center < n:
        raise IndexError(f"keyframe position {center} outside 0..{n - 1}")
    if size < 1:
        raise ValueError(f"size must be >= 1 (got {size})")
    size = min(size, n)
    start = center - (size - 1) // 2
    start = max(0, min(start, n - size))
    return start, start + size


def sequence_windows(seq: FrameSequence, size: int = 20, min_last: int = 5) -> Iterator[Window]:
    """Yield the sequence's non-overlapping windows (decoded one at a time; policy above)."""
    for start, stop in window_spans(len(seq), size, min_last):
        yield seq.window(start, stop)


def keyframe_window(seq: FrameSequence, center: int, size: int) -> Window:
    """The Window of ``size`` frames around position ``center``; ``Window.keyframe`` marks it."""
    start, stop = keyframe_span(len(seq), center, size)
    return seq.window(start, stop, keyframe=center)
