"""Weighted Umeyama / Procrustes alignment in SE(3) and Sim(3), and a RANSAC wrapper.

Convention (all functions of this module):
    ``src`` and ``dst`` are (N, 3) point sets in metres, row i of one matched to row i of the
    other; the frames are the caller's (for PLOT: an object's points in frame t and in the
    keyframe, or background points in two camera frames).
    The result maps src into dst: ``dst_i ~= scale * R @ src_i + t`` (R (3, 3) rotation with
    det +1, t (3,) metres, scale > 0; scale == 1 for SE(3)).
    ``weights`` are (N,) non-negative floats or a boolean mask; rows with weight 0, or with a
    non-finite coordinate or weight, take no part.
    Failure is a value, not an exception: degenerate input (fewer than 3 usable points,
    coincident or collinear points, wrong shapes) gives ``ok=False``, a ``reason``, the identity
    transform and ``rmse = inf``; no NaN ever comes out.

Reference: S. Umeyama, "Least-squares estimation of transformation parameters between two point
patterns", IEEE TPAMI 13(4), 1991 (eqs. 38-42: SVD of the cross-covariance, the reflection fixed
through the sign of det(U) det(V), scale = tr(D S) / sigma_src^2).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

# Points count as collinear when the second principal spread (std) is below this fraction of
# the first: the rotation about the line is then fixed by noise alone.
COLLINEAR_TOL = 1e-4
# Source points count as coincident below this RMS spread (metres).
COINCIDENT_TOL = 1e-9
# RANSAC ranks its hypotheses on at most this many points (a seeded random subset).
_SCORE_POINTS = 2000
# Hypotheses x points per matrix product while ranking: 18 * 12,000 multiply-adds stays under
# OpenBLAS's threading threshold (65536 * 4, interface/gemm.c), so no BLAS threads wake up.
_BLOCK = 12_000


@dataclass
class Registration:
    """A similarity transform src -> dst and how it was found.

    Fields:
        R: (3, 3) rotation, det +1.
        t: (3,) translation in metres (dst frame).
        scale: > 0; 1.0 for SE(3).
        ok: False when the input was degenerate (then R = I, t = 0, scale = 1).
        reason: empty when ok, otherwise why not.
        inliers: (N,) bool over the input rows (RANSAC only; None from :func:`umeyama`).
        rmse: weighted root-mean-square residual in metres over the points used (the inliers
            for RANSAC); ``inf`` when not ok.
    """

    R: np.ndarray
    t: np.ndarray
    scale: float = 1.0
    ok: bool = True
    reason: str = ""
    inliers: np.ndarray | None = None
    rmse: float = float("inf")

    def apply(self, points: np.ndarray) -> np.ndarray:
        """Map (..., 3) points from the src frame to the dst frame: ``scale * R @ p + t``."""
        p = np.asarray(points, dtype=np.float64)
        return self.scale * (p @ self.R.T) + self.t

    def matrix(self) -> np.ndarray:
        """4x4 homogeneous matrix with the scale folded in: [[scale * R, t], [0, 0, 0, 1]]."""
        M = np.eye(4)
        M[:3, :3] = self.scale * self.R
        M[:3, 3] = self.t
        return M

    @staticmethod
    def failure(reason: str, inliers: np.ndarray | None = None) -> Registration:
        """The identity with ``ok=False`` and ``reason``."""
        return Registration(R=np.eye(3), t=np.zeros(3), scale=1.0, ok=False, reason=reason,
                            inliers=inliers, rmse=float("inf"))


def _prepare(src, dst, weights) -> tuple[np.ndarray, np.ndarray, np.ndarray, str]:
    """Shapes checked, invalid rows zeroed with weight 0. Returns (src, dst, w, error)."""
    try:
        src = np.asarray(src, dtype=np.float64)
        dst = np.asarray(dst, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        return np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0), f"points are not numeric: {exc}"
    if src.ndim != 2 or src.shape[1] != 3:
        return src, dst, np.zeros(0), f"src: expected shape (N, 3), got {src.shape}"
    if dst.shape != src.shape:
        return src, dst, np.zeros(0), f"dst: expected shape {src.shape} like src, got {dst.shape}"
    n = src.shape[0]
    if weights is None:
        w = np.ones(n)
    else:
        try:
            w = np.asarray(weights, dtype=np.float64).reshape(-1)
        except (TypeError, ValueError) as exc:
            return src, dst, np.zeros(0), f"weights are not numeric: {exc}"
        if w.shape[0] != n:
            return src, dst, np.zeros(0), f"weights: expected shape ({n},), got {np.shape(weights)}"
    valid = np.isfinite(src).all(1) & np.isfinite(dst).all(1) & np.isfinite(w) & (w > 0)
    w = np.where(valid, w, 0.0)
    src = np.where(valid[:, None], src, 0.0)
    dst = np.where(valid[:, None], dst, 0.0)
    return src, dst, w, ""


def _det3(M: np.ndarray) -> np.ndarray:
    """Determinant of (..., 3, 3) matrices by cofactors: np.linalg.det's LU costs more than the
    fit itself on one 3x3 (only its sign is used here, on orthogonal U and V)."""
    return (M[..., 0, 0] * (M[..., 1, 1] * M[..., 2, 2] - M[..., 1, 2] * M[..., 2, 1])
            - M[..., 0, 1] * (M[..., 1, 0] * M[..., 2, 2] - M[..., 1, 2] * M[..., 2, 0])
            + M[..., 0, 2] * (M[..., 1, 0] * M[..., 2, 1] - M[..., 1, 1] * M[..., 2, 0]))


def _fit(src: np.ndarray, dst: np.ndarray, w: np.ndarray, with_scale: bool) -> Registration:
    """Weighted Umeyama on prepared arrays (invalid rows already carry weight 0): :func:`_fit_batch`
    on one problem, with the reason of its first failed check."""
    fit = _fit_batch(src[None], dst[None], w[None], with_scale)
    code = int(fit.code[0])
    if code:
        return Registration.failure(_FIT_FAILURES[code].format(used=int(fit.used[0]), scale=float(fit.raw_scale[0])))
    R, t, scale = fit.R[0], fit.t[0], float(fit.scale[0])
    res = dst - (scale * (src @ R.T) + t)
    rmse = float(np.sqrt((w * np.einsum("ij,ij->i", res, res)).sum() / w.sum()))
    return Registration(R=R, t=t, scale=scale, ok=True, reason="", inliers=None, rmse=rmse)


def umeyama(src: np.ndarray, dst: np.ndarray, weights: np.ndarray | None = None,
            with_scale: bool = False) -> Registration:
    """Weighted least-squares similarity (Sim(3)) or rigid (SE(3)) transform from src to dst.

    Minimises ``sum_i w_i ||dst_i - (s R src_i + t)||^2`` over R in SO(3), t, and s > 0 when
    ``with_scale`` (else s = 1).

    Convention: see the module docstring (src, dst (N, 3) metres; result maps src -> dst).
    Degenerate input returns ``ok=False`` with a reason; never raises, never returns NaN.
    ``inliers`` is None (no outlier rejection here; see :func:`ransac_umeyama`).
    """
    src, dst, w, err = _prepare(src, dst, weights)
    if err:
        return Registration.failure(err)
    return _fit(src, dst, w, with_scale)


def _draw_triplets(rng: np.random.Generator, n: int, k: int) -> np.ndarray:
    """(k, 3) rows of three distinct indices in [0, n), each row uniform over such triplets."""
    a = rng.integers(0, n, size=k)
    b = rng.integers(0, n - 1, size=k)
    c = rng.integers(0, n - 2, size=k)
    b = b + (b >= a)
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    c = c + (c >= lo)
    c = c + (c >= hi)
    return np.stack([a, b, c], axis=1)


def _fit_triplets(S: np.ndarray, D: np.ndarray, with_scale: bool):
    """Batched unweighted Umeyama on (K, 3, 3) point triplets. Returns R, t, s, good (K,)."""
    mu_s = S.mean(axis=1)
    mu_d = D.mean(axis=1)
    sc = S - mu_s[:, None]
    dc = D - mu_d[:, None]
    cross = np.einsum("kni,knj->kij", dc, sc) / 3.0
    U, sv, Vt = np.linalg.svd(cross)
    d = np.where(_det3(U) * _det3(Vt) >= 0, 1.0, -1.0)
    Dg = np.ones_like(sv)
    Dg[:, 2] = d
    R = (U * Dg[:, None, :]) @ Vt
    var_s = np.einsum("kni,kni->k", sc, sc) / 3.0

    def tri_ok(P):
        e1, e2 = P[:, 1] - P[:, 0], P[:, 2] - P[:, 0]
        # |e1 x e2| written out: np.cross / np.linalg.norm wrappers cost more than the arithmetic
        cx = e1[:, 1] * e2[:, 2] - e1[:, 2] * e2[:, 1]
        cy = e1[:, 2] * e2[:, 0] - e1[:, 0] * e2[:, 2]
        cz = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
        area2 = np.sqrt(cx * cx + cy * cy + cz * cz)
        edge2 = np.maximum(np.einsum("ki,ki->k", e1, e1), np.einsum("ki,ki->k", e2, e2))
        return area2 > COLLINEAR_TOL * np.maximum(edge2, COINCIDENT_TOL)

    good = tri_ok(S) & tri_ok(D) & (var_s > COINCIDENT_TOL**2)
    if with_scale:
        s = np.where(good, (sv * Dg).sum(1) / np.where(var_s > 0, var_s, 1.0), 1.0)
        good &= np.isfinite(s) & (s > 0)
        s = np.where(good, s, 1.0)
    else:
        s = np.ones(len(S))
    t = mu_d - s[:, None] * np.einsum("kij,kj->ki", R, mu_s)
    return R, t, s, good


def _point_features(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Per-point features (N, 18) such that :func:`_hypothesis_features` @ them.T = residuals^2."""
    n = p.shape[0]
    qp = (q[:, :, None] * p[:, None, :]).reshape(n, 9)  # vec(q p^T), row-major
    return np.concatenate([np.einsum("ni,ni->n", p, p)[:, None], np.ones((n, 1)),
                           np.einsum("ni,ni->n", q, q)[:, None], q, p, qp], axis=1)


def _hypothesis_features(R: np.ndarray, t: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Per-hypothesis features (K, 18) for the expanded squared residual

    ||s R p + t - q||^2 = s^2 |p|^2 + |t|^2 + |q|^2 - 2 t.q + 2 s (R^T t).p - 2 s <R, q p^T>_F,

    so that all K x N residuals come out of one matrix product (no (K, N, 3) array).
    """
    K = R.shape[0]
    Rt_t = np.einsum("kij,ki->kj", R, t)  # R^T t
    return np.concatenate([(s**2)[:, None], np.einsum("ki,ki->k", t, t)[:, None], np.ones((K, 1)),
                           -2.0 * t, 2.0 * s[:, None] * Rt_t, -2.0 * s[:, None] * R.reshape(K, 9)],
                          axis=1)


def ransac_umeyama(src: np.ndarray, dst: np.ndarray, weights: np.ndarray | None = None,
                   with_scale: bool = False, threshold: float = 0.3, iterations: int = 200,
                   seed: int = 0, min_inliers: int = 3) -> Registration:
    """Robust :func:`umeyama`: RANSAC over minimal 3-point samples, then a weighted refit.

    Steps: draw ``iterations`` triplets of distinct usable points (uniformly, from
    ``np.random.default_rng(seed)``); fit each in closed form (batched SVD; triplets whose
    source or destination triangle is degenerate are discarded); score all hypotheses in a few
    matrix products with the truncated cost ``sum_i w_i min(r_i^2, threshold^2)`` (MSAC: like
    counting inliers, with ties broken by how well the inliers fit), over all usable points or,
    above 2,000 of them, a seeded random subset of 2,000; take the best hypothesis' inliers
    (residual ``r_i < threshold``, metres in the dst frame), refit weighted Umeyama on them and
    re-select inliers with the refit, until the set stops changing (at most 5 rounds).

    Convention: see the module docstring. ``inliers`` is an (N,) bool mask over the input rows
    (False for unusable rows). ``rmse`` is over the final inliers. Fewer than
    ``max(3, min_inliers)`` inliers, or no usable hypothesis, gives ``ok=False`` with a reason
    (the mask is still filled in where one was found). Same inputs and seed, same result.
    """
    return ransac_umeyama_batch([(src, dst, weights)], with_scale=with_scale, threshold=threshold,
                                iterations=iterations, seeds=[seed], min_inliers=min_inliers)[0]


# Umeyama's degeneracy checks, in the order they are tested; _BatchFit.code holds the first that
# failed (0: none). The texts are format strings over the fit's ``used`` and ``raw_scale``.
_FIT_FAILURES = {
    1: "fewer than 3 points with positive weight (got {used})",
    2: "non-finite covariance (overflow in the input?)",
    3: "coincident source points (no spread)",
    4: "collinear source points (rotation about the line undetermined)",
    5: "coincident or collinear destination points",
    6: "non-positive scale ({scale:g})",
}


class _BatchFit(NamedTuple):
    """B weighted Umeyama fits: R (B, 3, 3), t (B, 3), scale (B,) (the identity where a check
    failed), code (B,) int (see ``_FIT_FAILURES``), used (B,) points with weight > 0, raw_scale (B,)."""

    R: np.ndarray
    t: np.ndarray
    scale: np.ndarray
    code: np.ndarray
    used: np.ndarray
    raw_scale: np.ndarray

    @property
    def ok(self) -> np.ndarray:
        return self.code == 0


def _fit_batch(src: np.ndarray, dst: np.ndarray, w: np.ndarray, with_scale: bool) -> _BatchFit:
    """Weighted Umeyama on B problems at once: (B, N, 3) points, (B, N) weights (padding has weight 0).

    One implementation for :func:`umeyama` (B = 1) and RANSAC's stacked refits.
    """
    B = src.shape[0]
    used = np.count_nonzero(w > 0, axis=1)
    W = np.where(used > 0, w.sum(1), 1.0)
    # stacked matmuls throughout: einsum's generic loops are several times slower on these shapes
    mu_s = (w[:, None, :] @ src)[:, 0] / W[:, None]
    mu_d = (w[:, None, :] @ dst)[:, 0] / W[:, None]
    sc = src - mu_s[:, None]
    dc = dst - mu_d[:, None]
    wsc_t = (sc * w[..., None]).transpose(0, 2, 1)
    cov_src = (wsc_t @ sc) / W[:, None, None]
    cross = ((dc * w[..., None]).transpose(0, 2, 1) @ sc) / W[:, None, None]
    # one overflowing problem must fail alone (code 2), not raise LinAlgError for the whole stack
    finite = np.isfinite(cov_src).all((1, 2)) & np.isfinite(cross).all((1, 2))
    cov_src[~finite] = 0.0
    cross[~finite] = 0.0
    ev = np.linalg.eigvalsh(cov_src)[:, ::-1]  # descending variances
    U, S, Vt = np.linalg.svd(cross)  # cross is Sigma_xy of Umeyama (dst x src^T)
    D = np.ones((B, 3))
    D[:, 2] = np.where(_det3(U) * _det3(Vt) >= 0, 1.0, -1.0)
    R = (U * D[:, None, :]) @ Vt
    with np.errstate(divide="ignore", invalid="ignore"):
        raw_scale = (S * D).sum(1) / ev.sum(1) if with_scale else np.ones(B)
    failed = [used < 3, ~finite, ev[:, 0] <= COINCIDENT_TOL**2, ev[:, 1] <= (COLLINEAR_TOL**2) * ev[:, 0],
              (S[:, 0] <= 0) | (S[:, 1] <= (COLLINEAR_TOL**2) * S[:, 0]),
              ~(np.isfinite(raw_scale) & (raw_scale > 0))]
    code = np.zeros(B, int)
    for k in range(len(failed), 0, -1):  # the first failed check wins
        code[failed[k - 1]] = k
    ok = code == 0
    scale = np.where(ok, raw_scale, 1.0)
    R = np.where(ok[:, None, None], R, np.eye(3))
    t = np.where(ok[:, None], mu_d - scale[:, None] * (R @ mu_s[..., None])[..., 0], 0.0)
    return _BatchFit(R, t, scale, code, used, raw_scale)


@dataclass
class _LivePair:
    """One pair of a batch that passed the input checks: its usable rows and RANSAC draws."""

    b: int  # index of the pair in the batch
    n_all: int  # rows of the input (the inlier mask's length)
    idx: np.ndarray  # rows with positive weight
    p_all: np.ndarray  # (n, 3) usable source points
    q_all: np.ndarray  # (n, 3) usable destination points
    w_v: np.ndarray  # (n,) their weights
    p: np.ndarray  # (n, 3) centred source points
    q: np.ndarray  # (n, 3) centred destination points
    samples: np.ndarray  # (K, 3) triplet indices
    sub: np.ndarray  # indices of the scoring subset


@dataclass
class _Stack:
    """The live pairs padded into stacked arrays (0 weight = padding)."""

    P: np.ndarray  # (L, N, 3) centred source points
    Q: np.ndarray
    Pa: np.ndarray  # (L, N, 3) source points as given
    Qa: np.ndarray
    Wv: np.ndarray  # (L, N) weights of the usable rows
    Ws: np.ndarray  # (L, M) weights of the scoring subset
    S3: np.ndarray  # (L, K, 3, 3) source triplets
    D3: np.ndarray
    Fp: np.ndarray  # (L, M, 18) point features of the scoring subset


def _check_pairs(pairs, threshold, K, seeds, out) -> list[_LivePair]:
    """Validate each pair (failures go straight into ``out``) and draw its hypotheses."""
    bad_threshold = not (threshold > 0 and np.isfinite(threshold))
    live = []
    for b, pair in enumerate(pairs):
        src, dst, w, err = _prepare(pair[0], pair[1], pair[2] if len(pair) > 2 else None)
        if err:
            out[b] = Registration.failure(err)
            continue
        idx = np.flatnonzero(w > 0)
        n = idx.size
        if n < 3:
            out[b] = Registration.failure(f"fewer than 3 points with positive weight (got {n})",
                                          inliers=np.zeros(src.shape[0], dtype=bool))
            continue
        if bad_threshold:  # checked where ransac_umeyama checks it, so the reasons agree
            out[b] = Registration.failure(f"threshold must be a positive number of metres, got {threshold}")
            continue
        p_all, q_all = src[idx], dst[idx]
        # centred, so the expanded residual formula does not lose digits far from the origin
        p, q = p_all - p_all.mean(0), q_all - q_all.mean(0)
        rng = np.random.default_rng(seeds[b])
        samples = _draw_triplets(rng, n, K)
        # hypotheses are ranked on a seeded subset of at most _SCORE_POINTS points (plenty to
        # tell inlier fractions apart)
        sub = np.sort(rng.choice(n, _SCORE_POINTS, replace=False)) if n > _SCORE_POINTS else np.arange(n)
        live.append(_LivePair(b, src.shape[0], idx, p_all, q_all, w[idx], p, q, samples, sub))
    return live


def _stack_pairs(live: list[_LivePair], K: int) -> _Stack:
    L = len(live)
    N = max(len(e.idx) for e in live)
    M = max(len(e.sub) for e in live)
    st = _Stack(np.zeros((L, N, 3)), np.zeros((L, N, 3)), np.zeros((L, N, 3)), np.zeros((L, N, 3)),
                np.zeros((L, N)), np.zeros((L, M)), np.empty((L, K, 3, 3)), np.empty((L, K, 3, 3)),
                np.zeros((L, M, 18)))
    for i, e in enumerate(live):
        n = len(e.idx)
        st.P[i, :n], st.Q[i, :n], st.Pa[i, :n], st.Qa[i, :n], st.Wv[i, :n] = e.p, e.q, e.p_all, e.q_all, e.w_v
        st.Ws[i, :len(e.sub)] = e.w_v[e.sub]
        st.S3[i], st.D3[i] = e.p[e.samples], e.q[e.samples]
        st.Fp[i, :len(e.sub)] = _point_features(e.p[e.sub], e.q[e.sub])
    return st


def _best_hypotheses(live: list[_LivePair], st: _Stack, K: int, th2: float, with_scale: bool):
    """(good (L, K), inliers (L, N) of each pair's lowest-MSAC-cost hypothesis)."""
    L = len(live)
    usable = st.Wv > 0
    R, t, s, good = _fit_triplets(st.S3.reshape(L * K, 3, 3), st.D3.reshape(L * K, 3, 3), with_scale)
    Fh = _hypothesis_features(R, t, s).reshape(L, K, 18)
    good = good.reshape(L, K)
    # MSAC cost sum_i w_i min(r_i^2, th^2), pair by pair, in products small enough that BLAS never
    # starts threads for them (see _BLOCK): on a loaded machine waking BLAS threads costs ~20 ms
    # per call, 100x the work
    cost = np.empty((L, K))
    for i, e in enumerate(live):
        m = len(e.sub)
        rows = max(1, _BLOCK // m)
        fp = st.Fp[i, :m]
        for k0 in range(0, K, rows):
            r2 = Fh[i, k0:k0 + rows] @ fp.T  # (rows, m) squared residuals
            np.clip(r2, 0.0, th2, out=r2)
            cost[i, k0:k0 + rows] = r2 @ st.Ws[i, :m]
    cost[~good] = np.inf
    best = np.argmin(cost, axis=1)
    Rb = R.reshape(L, K, 3, 3)[np.arange(L), best]
    tb = t.reshape(L, K, 3)[np.arange(L), best]
    sb = s.reshape(L, K)[np.arange(L), best]
    res = st.Q - (sb[:, None, None] * (st.P @ Rb.transpose(0, 2, 1)) + tb[:, None])
    inl = ((res * res).sum(2) < th2) & usable
    return good, inl


def _refine(st: _Stack, good: np.ndarray, inl: np.ndarray, th2: float, with_scale: bool):
    """Up to 5 weighted refits on the inliers: (R, t, scale, refit succeeded, inliers, squared residuals)."""
    L, N = st.Wv.shape
    usable = st.Wv > 0
    have = np.zeros(L, bool)  # a refit succeeded at least once
    regR, regt, regs = np.tile(np.eye(3), (L, 1, 1)), np.zeros((L, 3)), np.ones(L)
    active = good.any(1)
    r2_final = np.full((L, N), np.inf)  # squared residuals of each pair's latest refit (read where one succeeded)
    for _ in range(5):
        act = active & (inl.sum(1) >= 3)
        if not act.any():
            break
        refit = _fit_batch(st.Pa, st.Qa, np.where(inl, st.Wv, 0.0), with_scale)
        upd = act & refit.ok
        regR[upd], regt[upd], regs[upd] = refit.R[upd], refit.t[upd], refit.scale[upd]
        have |= upd
        res = st.Qa - (regs[:, None, None] * (st.Pa @ regR.transpose(0, 2, 1)) + regt[:, None])
        r2_final = (res * res).sum(2)
        new_inl = (r2_final < th2) & usable
        changed = (new_inl != inl).any(1)
        inl = np.where((upd & changed)[:, None], new_inl, inl)
        active = upd & changed
    return regR, regt, regs, have, inl, r2_final


def ransac_umeyama_batch(pairs: list[tuple], with_scale: bool = False, threshold: float = 0.3,
                         iterations: int = 200, seeds: list[int] | None = None,
                         min_inliers: int = 3) -> list[Registration]:
    """:func:`ransac_umeyama` on many pairs at once: ``pairs`` of (src, dst) or (src, dst, weights).

    The same steps, conventions and failure values, and the same random draws for the same seed
    (``seeds[i]`` for pair i; default 0, 1, ..., B - 1); :func:`ransac_umeyama` is this function
    on one pair. Which pairs share a batch can change results only at the level of rounding (an
    inlier within rounding of the threshold may flip). The hypotheses of all pairs are fitted,
    ranked and refitted in a few stacked array operations: for PLOT's 8-20 object registrations
    per reference frame this is several times faster than a Python loop over ~60 small NumPy
    calls each (docs/bench/plot.md).
    """
    B = len(pairs)
    seeds = list(range(B)) if seeds is None else list(seeds)
    if len(seeds) != B:
        raise ValueError(f"seeds: expected {B} seeds, one per pair, got {len(seeds)}")
    out: list[Registration | None] = [None] * B
    min_inliers = max(3, int(min_inliers))
    bad_threshold = not (threshold > 0 and np.isfinite(threshold))
    th2 = float(threshold) ** 2 if not bad_threshold else 0.0
    K = max(1, int(iterations))
    live = _check_pairs(pairs, threshold, K, seeds, out)
    if not live:
        return out  # type: ignore[return-value]
    st = _stack_pairs(live, K)
    good, inl = _best_hypotheses(live, st, K, th2, with_scale)
    regR, regt, regs, have, inl, r2_final = _refine(st, good, inl, th2, with_scale)
    for i, e in enumerate(live):  # rmse over the final inliers, weighted
        n = len(e.idx)
        mask = np.zeros(e.n_all, dtype=bool)
        if not good[i].any():
            out[e.b] = Registration.failure("every sampled triplet was degenerate (coincident or collinear points)",
                                            inliers=mask)
            continue
        li = inl[i, :n]
        mask[e.idx[li]] = True
        count = int(np.count_nonzero(li))
        if not have[i]:
            out[e.b] = Registration.failure(
                f"no non-degenerate refit on the best hypothesis' {count} inliers", inliers=mask)
        elif count < min_inliers:
            out[e.b] = Registration.failure(f"only {count} inliers (< min_inliers={min_inliers})", inliers=mask)
        else:
            wi = st.Wv[i, :n][li]
            rmse = float(np.sqrt((wi * r2_final[i, :n][li]).sum() / wi.sum()))
            out[e.b] = Registration(R=regR[i].copy(), t=regt[i].copy(), scale=float(regs[i]), ok=True, reason="",
                                    inliers=mask, rmse=rmse)
    return out  # type: ignore[return-value]
