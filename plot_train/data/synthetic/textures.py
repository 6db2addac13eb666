"""Procedural textures: a periodic luminance atlas, one square tile per surface kind.

Dense optical flow (OpenCV DIS) needs texture at every scale it looks at, so each tile is
band-limited multi-octave noise (random phases, 1/f amplitude, periodic by construction
through the FFT) times a kind-specific pattern (bricks, paving slabs, tread). Values are
multipliers around 1 of the face's base colour.
"""

from __future__ import annotations

import cv2
import numpy as np

from plot_train.data.synthetic import shapes as S

TILE = 256  # texels per tile side (power of two: wrap-around by bit mask)

# metres per texel for each texture id (sets how fine the pattern is on the surface)
TEXEL_SIZE = np.array([
    0.03,  # asphalt
    0.03,  # sidewalk
    0.02,  # kerb
    0.04,  # facade
    0.02,  # paint
    0.01,  # bark
    0.03,  # foliage
    0.01,  # metal
    0.012,  # car paint
    0.012,  # glass
    0.006,  # tyre
    0.006,  # cloth
    0.004,  # skin
    0.03,  # grass
])

# (noise contrast, noise slope) per texture: contrast is the std of the multiplier
_NOISE = {
    S.TEX_ASPHALT: (0.22, 1.0), S.TEX_SIDEWALK: (0.15, 1.2), S.TEX_KERB: (0.12, 1.2), S.TEX_FACADE: (0.18, 1.1),
    S.TEX_PAINT: (0.05, 1.0), S.TEX_BARK: (0.25, 0.9), S.TEX_FOLIAGE: (0.35, 0.8), S.TEX_METAL: (0.1, 1.2),
    S.TEX_CARPAINT: (0.12, 1.3), S.TEX_GLASS: (0.15, 1.4), S.TEX_TYRE: (0.15, 1.0), S.TEX_CLOTH: (0.22, 1.0),
    S.TEX_SKIN: (0.08, 1.4), S.TEX_GRASS: (0.3, 0.9),
}


def _fractal_noise(rng: np.random.Generator, n: int, slope: float) -> np.ndarray:
    """Periodic (n, n) noise with amplitude ~ 1 / f**slope, zero mean, unit std."""
    fy = np.fft.fftfreq(n)[:, None]
    fx = np.fft.rfftfreq(n)[None, :]
    f = np.hypot(fx, fy)
    f[0, 0] = 1.0
    amp = 1.0 / f**slope
    amp[0, 0] = 0.0
    amp[f > 0.35] = 0.0  # keep below Nyquist: bilinear sampling then stays smooth
    spec = amp * np.exp(2j * np.pi * rng.random(amp.shape))
    img = np.fft.irfft2(spec, s=(n, n))
    return (img - img.mean()) / (img.std() + 1e-12)


def _pattern(tex: int, n: int) -> np.ndarray:
    """Kind-specific multiplicative pattern on one tile (1 = none)."""
    v, u = np.mgrid[0:n, 0:n]
    p = np.ones((n, n))
    if tex == S.TEX_FACADE:  # bricks: rows of 8 texels, staggered joints
        row = v // 8
        joint = ((u + (row % 2) * 16) % 32 < 2) | (v % 8 < 1)
        p = np.where(joint, 0.7, 1.0)
        # windows: dark rectangles on a 64-texel (2.56 m) grid
        win = ((u % 64) > 18) & ((u % 64) < 46) & ((v % 64) > 14) & ((v % 64) < 50)
        p = p * np.where(win, 0.35, 1.0)
    elif tex == S.TEX_SIDEWALK:  # paving slabs
        p = np.where((u % 32 < 1) | (v % 32 < 1), 0.75, 1.0)
    elif tex == S.TEX_TYRE:  # tread
        p = np.where((u % 8) < 3, 0.6, 1.0)
    elif tex == S.TEX_CARPAINT:  # panel lines
        p = np.where((u % 96 < 2) | (v % 128 < 2), 0.75, 1.0)
    return p


def make_atlas(seed: int) -> np.ndarray:
    """(N_TEXTURES, TILE, TILE) float32 luminance multipliers, deterministic for ``seed``."""
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0x7E47]))
    atlas = np.empty((S.N_TEXTURES, TILE, TILE), np.float32)
    for t in range(S.N_TEXTURES):
        contrast, slope = _NOISE[t]
        noise = _fractal_noise(rng, TILE, slope)
        atlas[t] = np.clip((1.0 + contrast * noise) * _pattern(t, TILE), 0.15, 2.0)
    return atlas


def wrapped_strip(atlas: np.ndarray) -> np.ndarray:
    """The atlas as one (N * (TILE + 1), TILE + 1) float32 image for ``cv2.remap``.

    Each tile gets one extra row and column copied from its first ones, so that bilinear
    interpolation at texel TILE - 1 + f wraps within its own tile instead of bleeding into
    the next tile of the strip.
    """
    n_tex, n, _ = atlas.shape
    p = n + 1
    strip = np.empty((n_tex, p, p), np.float32)
    strip[:, :n, :n] = atlas
    strip[:, :n, n] = atlas[:, :, 0]
    strip[:, n, :n] = atlas[:, 0, :]
    strip[:, n, n] = atlas[:, 0, 0]
    return strip.reshape(n_tex * p, p)


def sample_strip(strip: np.ndarray, tex: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Bilinear, wrapping atlas values at texel coordinates (u, v) of tiles ``tex``.

    ``strip`` comes from ``wrapped_strip``; ``tex``, ``u`` and ``v`` are float32 arrays of one
    shape (H, W) (texel units; ``tex`` holds integral tile ids). ``u`` and ``v`` are overwritten.
    OpenCV's remap does the gathers and the interpolation in one pass, several times faster
    than four NumPy gathers (docs/bench/synthetic.md). OpenCV limits the query's rows and columns
    and the strip's height (N * 257 = 3598 rows now) to under 32767 each. With OpenCV 5.1 the
    lookup is within 3e-5 of an exact float64 bilinear (tests/synthetic/test_synth_textures.py
    holds it to 1e-3); a release that rounded the position to 1/32 texel would be off by ~1e-2.
    """
    p = strip.shape[1]
    n = np.float32(p - 1)
    u -= np.floor(u * (1 / n)) * n
    v -= np.floor(v * (1 / n)) * n
    v += tex * np.float32(p)
    return cv2.remap(strip, u, v, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
