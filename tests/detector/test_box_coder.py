"""Encodings: decode(encode(box)) is the identity; heading bins and LID depth bins."""

from __future__ import annotations

import math

import numpy as np
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from monodetr.box_coder import DepthBins, HeadingCoder, decode_boxes, encode_boxes
from monodetr.calib import image_to_rect, project_rect_to_image

# KITTI frame 000000's P2 (translation column included).
P2 = torch.tensor([[707.0493, 0.0, 604.0814, 45.75831], [0.0, 707.0493, 180.5066, -0.3454157],
                   [0.0, 0.0, 1.0, 0.004981016]], dtype=torch.float64)


@settings(max_examples=60, deadline=None)
@given(x=st.floats(-15, 15), y=st.floats(0.5, 2.5), z=st.floats(3, 60), ry=st.floats(-math.pi, math.pi - 1e-6),
       h=st.floats(1, 3), w=st.floats(0.5, 2.5), length=st.floats(0.5, 5))
def test_encode_decode_round_trip(x, y, z, ry, h, w, length):
    loc = torch.tensor([[x, y, z]], dtype=torch.float64)
    dims = torch.tensor([[h, w, length]], dtype=torch.float64)
    c = loc.clone()
    c[0, 1] -= h / 2
    uv, _ = project_rect_to_image(c, P2)
    box2d = torch.cat([uv - 20, uv + 30], 1)
    coder = HeadingCoder(num_bins=12)
    enc = encode_boxes(labels=torch.tensor([1]), location=loc, dims=dims, ry=torch.tensor([ry], dtype=torch.float64),
                       boxes2d_px=box2d, P2=P2, image_size=(375, 1242), heading=coder)
    alpha = coder.decode(enc.heading_bin, enc.heading_res.double())
    dec = decode_boxes(boxes=enc.boxes.double(), depth=enc.depth.double(), dims=enc.dims.double(), alpha=alpha,
                       P2=P2, image_size=(375, 1242))
    torch.testing.assert_close(dec["location"], loc, atol=1e-3, rtol=0)
    d = (dec["ry"][0].item() - ry + math.pi) % (2 * math.pi) - math.pi
    assert abs(d) < 1e-4
    torch.testing.assert_close(dec["boxes2d_px"], box2d, atol=1e-2, rtol=0)


def test_convention_backprojection_keeps_the_translation_column():
    pts = torch.tensor([[2.0, 1.0, 10.0], [-5.0, 0.5, 40.0]], dtype=torch.float64)
    uv, s = project_rect_to_image(pts, P2)
    # by hand: u = (fu x + cu z + tx) / (z + tz)
    u0 = (707.0493 * 2 + 604.0814 * 10 + 45.75831) / (10 + 0.004981016)
    assert abs(uv[0, 0].item() - u0) < 1e-9
    torch.testing.assert_close(image_to_rect(uv, pts[:, 2], P2), pts)


def test_heading_bins_round_trip_and_layout():
    coder = HeadingCoder(num_bins=12)
    a = torch.linspace(-math.pi, math.pi - 1e-3, 101, dtype=torch.float64)
    b, r = coder.encode(a)
    assert b.min() >= 0 and b.max() <= 11 and (r.abs() <= math.pi / 12 + 1e-9).all()
    torch.testing.assert_close(coder.decode(b, r), a)
    # alpha = 0 is the centre of bin 0; alpha = pi/6 the centre of bin 1
    assert coder.encode(torch.tensor([0.0]))[0].item() == 0
    assert coder.encode(torch.tensor([math.pi / 6]))[0].item() == 1


def test_lid_depth_bins():
    bins = DepthBins(num_bins=80, depth_min=1e-3, depth_max=60.0)
    v = bins.values()
    assert v.shape == (81,) and torch.all(v[1:80] > v[:79]) and v[-1] == 60.0
    # each bin value is its bin's lower edge: the midpoint to the next one lies in bin i
    mid = (v[:79].double() + v[1:80].double()) / 2
    assert bins.to_index(mid).tolist() == list(range(79))
    assert bins.to_index(torch.tensor([0.0, 61.0, float("nan")])).tolist() == [80, 80, 80]
    # widths grow linearly: bin i spans bin_size * (i + 1)
    edges = bins.depth_min + bins.bin_size * np.arange(81) * np.arange(1, 82) / 2
    assert abs(edges[-1] - 60.0) < 1e-9
