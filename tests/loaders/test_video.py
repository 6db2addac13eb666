"""Generic video: a frame folder and a video file, with given, file-read and default intrinsics."""

import cv2
import numpy as np
import pytest

from plot_train.data.loaders import FileFormatError, sequence_windows
from plot_train.data.loaders.video import default_intrinsics, load_video, read_k_file

from ._fixtures import frame_image, image_tag, write_png


def test_folder_natural_order_and_default_intrinsics(tmp_path):
    for i in (1, 2, 10, 11):  # frame10 must come after frame2
        write_png(tmp_path / f"frame{i}.png", frame_image(i, 40, 30))
    seq = load_video(tmp_path)
    assert [image_tag(f.image) for f in seq.frames(range(4))] == [1, 2, 10, 11]
    K = seq.records[0].K
    assert K[0, 0] == pytest.approx(1.2 * 40) and K[1, 1] == pytest.approx(48) and K[0, 2] == pytest.approx(19.5)
    assert seq.meta["intrinsics_source"] == "default-1.2max"
    assert seq.records[3].timestamp == pytest.approx(0.3)
    seq = load_video(tmp_path, intrinsics=(100, 101, 20, 15), fps=25)
    assert np.allclose(seq.records[0].K, [[100, 0, 20], [0, 101, 15], [0, 0, 1]])
    assert seq.records[1].timestamp == pytest.approx(0.04)


def test_video_file_seek_and_windows(tmp_path):
    path = tmp_path / "clip.avi"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10.0, (64, 48))
    if not writer.isOpened():
        pytest.skip("this OpenCV build cannot write MJPG AVI files")
    for i in range(25):
        img = np.full((48, 64, 3), 8 * i + 10, np.uint8)  # grey level encodes the frame index
        writer.write(img)
    writer.release()
    seq = load_video(path, K=np.diag([50.0, 50.0, 1.0]))
    assert len(seq) == 25 and seq.meta["fps"] == pytest.approx(10.0)
    windows = list(sequence_windows(seq, size=20, min_last=5))
    assert [len(w) for w in windows] == [20, 5]
    levels = [int(round(f.image.mean())) for f in windows[1].frames]
    assert np.allclose(levels, [8 * i + 10 for i in range(20, 25)], atol=3)
    assert windows[1].frames[0].key == ("clip", 20)


def test_k_file_formats(tmp_path):
    p = tmp_path / "K.txt"
    p.write_text("700 0 600\n0 710 180\n0 0 1\n")
    assert np.allclose(read_k_file(p), [[700, 0, 600], [0, 710, 180], [0, 0, 1]])
    p.write_text("700 710 600 180\n")
    assert np.allclose(read_k_file(p), [[700, 0, 600], [0, 710, 180], [0, 0, 1]])
    p.write_text("P2: 721 0 609 44 0 721 172 0.2 0 0 1 0.003\n")
    assert np.allclose(read_k_file(p), [[721, 0, 609], [0, 721, 172], [0, 0, 1]])
    p.write_text("1 2 3\n")
    with pytest.raises(FileFormatError, match=r"K.txt.*found 3"):
        read_k_file(p)
    assert np.allclose(default_intrinsics(1242, 375)[0, 0], 1490.4)
