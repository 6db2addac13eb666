"""Object meshes span exactly their KITTI box; textures stay fixed to surfaces."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from plot_train.data.synthetic import shapes as S


@settings(max_examples=30, deadline=None)
@given(cls=st.sampled_from(["Car", "Pedestrian", "Cyclist"]),
       h=st.floats(1.2, 2.1), w=st.floats(0.4, 2.0), length=st.floats(0.6, 5.0), style=st.integers(0, 5))
def test_convention_object_mesh_extent_is_its_box(cls, h, w, length, style):
    m = S.object_mesh(cls, (h, w, length), (0.5, 0.5, 0.5), style)
    lo, hi = m.vertices.min(0), m.vertices.max(0)
    np.testing.assert_allclose(lo, [-length / 2, -h, -w / 2], atol=1e-9)
    np.testing.assert_allclose(hi, [length / 2, 0.0, w / 2], atol=1e-9)
    assert len(m.faces) == len(m.tex) == len(m.colour) == len(m.uv)
    assert m.faces.max() < len(m.vertices)


def test_texture_coordinates_move_with_the_object():
    m = S.object_mesh("Car", (1.5, 1.6, 3.9), (0.6, 0.1, 0.1))
    R = np.array([[0.0, 0, 1], [0, 1, 0], [-1, 0, 0]])
    moved = m.transformed(R, np.array([3.0, 0.0, 10.0]))
    np.testing.assert_array_equal(moved.uv, m.uv)
    assert not np.allclose(moved.vertices, m.vertices)
