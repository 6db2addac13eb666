"""The texture lookup of the renderer against an exact, wrapping bilinear interpolation."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from plot_train.data.synthetic.textures import TILE, make_atlas, sample_strip, wrapped_strip


def exact_bilinear(atlas: np.ndarray, tex: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Reference: float64 bilinear interpolation with each tile periodic in both axes."""
    n = atlas.shape[1]
    u0, v0 = np.floor(u), np.floor(v)
    fu, fv = u - u0, v - v0
    i0, j0 = u0.astype(int) % n, v0.astype(int) % n
    i1, j1 = (i0 + 1) % n, (j0 + 1) % n
    a = atlas.astype(np.float64)
    top = a[tex, j0, i0] * (1 - fu) + a[tex, j0, i1] * fu
    bottom = a[tex, j1, i0] * (1 - fu) + a[tex, j1, i1] * fu
    return top * (1 - fv) + bottom * fv


ATLAS = make_atlas(7)
STRIP = wrapped_strip(ATLAS)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**31 - 1), st.floats(-3000.0, 3000.0))
def test_strip_lookup_matches_exact_wrapping_bilinear(seed, shift):
    rng = np.random.default_rng(seed)
    shape = (7, 33)
    tex = rng.integers(0, ATLAS.shape[0], shape)
    u = (rng.uniform(-2, 2, shape) * TILE + shift).astype(np.float32)
    v = (rng.uniform(-2, 2, shape) * TILE - shift).astype(np.float32)
    # tile seams are where a lookup without the wrapped border would bleed into the next tile
    u[0, :] = TILE - 0.5
    v[1, :] = TILE - 0.25
    want = exact_bilinear(ATLAS, tex, u.astype(np.float64), v.astype(np.float64))
    got = sample_strip(STRIP, tex.astype(np.float32), u.copy(), v.copy())
    # float32 coordinates of up to ~3500 texels carry ~2e-4 texel of rounding; a lookup that
    # bled across a tile seam would be off by up to the atlas range (~1)
    assert got.shape == shape
    np.testing.assert_allclose(got, want, atol=1e-3)
