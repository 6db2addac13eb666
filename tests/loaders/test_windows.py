"""Window policy: non-overlapping 20-frame windows, short remainders merged, keyframe windows clamped."""

from hypothesis import given
from hypothesis import strategies as st

from plot_train.data.loaders.windows import keyframe_span, window_spans


def test_window_spans_examples():
    # 45 frames, size 20: [0,20) [20,40) and a 5-frame rest, kept (>= min_last 5).
    assert window_spans(45, 20, 5) == [(0, 20), (20, 40), (40, 45)]
    # 43 frames: a 3-frame rest is merged into the previous window.
    assert window_spans(43, 20, 5) == [(0, 20), (20, 43)]
    assert window_spans(7, 20, 5) == [(0, 7)]
    assert window_spans(3, 20, 5) == [(0, 3)]
    assert window_spans(0) == []


@given(st.integers(1, 300), st.integers(1, 40), st.integers(1, 10))
def test_window_spans_cover_without_overlap(n, size, min_last):
    spans = window_spans(n, size, min_last)
    assert spans[0][0] == 0 and spans[-1][1] == n
    for (a, b), (c, _) in zip(spans, spans[1:]):
        assert b == c and b - a == size
    last = spans[-1][1] - spans[-1][0]
    assert last <= size + min_last - 1
    if len(spans) > 1:
        assert last >= min(min_last, size)


def test_keyframe_span_centred_and_clamped():
    assert keyframe_span(100, 50, 5) == (48, 53)
    assert keyframe_span(100, 50, 4) == (49, 53)  # (size-1)//2 = 1 before, 2 after
    assert keyframe_span(100, 0, 5) == (0, 5)  # shifted at the start
    assert keyframe_span(100, 99, 5) == (95, 100)  # shifted at the end
    assert keyframe_span(3, 1, 5) == (0, 3)  # a short drive gives all of it


@given(st.integers(1, 200), st.integers(1, 30), st.data())
def test_keyframe_span_contains_keyframe(n, size, data):
    c = data.draw(st.integers(0, n - 1))
    a, b = keyframe_span(n, c, size)
    assert 0 <= a <= c < b <= n and b - a == min(size, n)


def test_open_sequences_and_window_errors(tmp_path):
    import numpy as np
    import pytest

    from plot_train.data.loaders import FrameRecord, FrameSequence, open_sequences

    with pytest.raises(ValueError, match="unknown layout 'kitti-raww'"):
        open_sequences("kitti-raww", tmp_path)
    with pytest.raises(ValueError, match="keyframe windows"):
        open_sequences("kitti-object", tmp_path)
    seq = FrameSequence("s", [FrameRecord(key=("s", i), image_path=None, K=np.eye(3)) for i in range(3)],
                        load_image=lambda r: np.full((2, 2, 3), r.key[1], np.uint8))
    w = seq.window(1, 3, keyframe=2)
    assert w.frame_ids == [1, 2] and w.keyframe == 1 and int(w.frames[1].image[0, 0, 0]) == 2
    with pytest.raises(IndexError, match="outside sequence"):
        seq.window(2, 5)
    with pytest.raises(KeyError, match="no frame 7"):
        seq.position_of(7)


def test_sequence_spans_is_the_one_policy_of_label_and_training():
    from plot_train.plot.windows import sequence_spans

    assert sequence_spans(45, 20) == [(0, 20), (20, 40), (40, 45)]  # a 5-frame rest is kept
    assert sequence_spans(44, 20) == [(0, 20), (20, 44)]  # a 4-frame rest is merged
    # a window shorter than 5 frames: the shortest kept rest is the window size itself
    assert sequence_spans(7, 3) == [(0, 3), (3, 7)]
    assert sequence_spans(9, 3) == [(0, 3), (3, 6), (6, 9)]
