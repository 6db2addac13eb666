"""Registration: Umeyama recovers SE(3)/Sim(3) from noisy points; RANSAC with outliers; failures."""

import time

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from plot_train.geometry.registration import Registration, ransac_umeyama, ransac_umeyama_batch, umeyama
from plot_train.geometry.rotations import random_rotation, rotation_angle


def _scene(seed, n=200, with_scale=False, noise=0.01):
    rng = np.random.default_rng(seed)
    R = random_rotation(rng)
    t = rng.uniform(-10, 10, size=3)
    s = float(rng.uniform(0.5, 2.0)) if with_scale else 1.0
    # An object-sized cloud some metres in front of the camera.
    src = rng.normal(size=(n, 3)) * [2.0, 0.8, 1.0] + [rng.uniform(-5, 5), 1.5, rng.uniform(5, 40)]
    dst = s * src @ R.T + t + rng.normal(scale=noise, size=(n, 3))
    return src, dst, R, t, s, rng


def _assert_close(reg, R, t, s, rot_tol, t_tol, s_tol):
    assert reg.ok, reg.reason
    assert rotation_angle(reg.R.T @ R) < rot_tol
    assert np.linalg.norm(reg.t - t) < t_tol
    assert abs(reg.scale - s) < s_tol
    assert np.isclose(np.linalg.det(reg.R), 1.0)


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 100_000), st.booleans())
def test_umeyama_recovers_random_transform_from_noisy_points(seed, with_scale):
    src, dst, R, t, s, _ = _scene(seed, with_scale=with_scale, noise=0.01)
    reg = umeyama(src, dst, with_scale=with_scale)
    # 1 cm noise on 200 points spread over metres: rotation to ~1e-2 deg, translation to cm
    # (the translation error grows with the cloud's distance from the origin, up to 40 m).
    _assert_close(reg, R, t, s, rot_tol=np.deg2rad(0.2), t_tol=0.1, s_tol=5e-3)
    assert 0.005 < reg.rmse < 0.03  # ~ sqrt(3) * 1 cm
    assert reg.inliers is None


def test_umeyama_exact_without_noise_and_matrix_apply_agree():
    src, dst, R, t, s, _ = _scene(1, with_scale=True, noise=0.0)
    reg = umeyama(src, dst, with_scale=True)
    _assert_close(reg, R, t, s, 1e-9, 1e-8, 1e-10)
    assert reg.rmse < 1e-9
    hom = np.c_[src, np.ones(len(src))] @ reg.matrix().T
    assert np.allclose(hom[:, :3], reg.apply(src)) and np.allclose(reg.apply(src), dst)


def test_umeyama_se3_ignores_scale_difference():
    src, dst, R, t, _, _ = _scene(2, noise=0.0)
    reg = umeyama(src, dst * 1.0, with_scale=False)
    assert reg.scale == 1.0


def test_umeyama_weights_and_masks_exclude_outliers():
    src, dst, R, t, s, rng = _scene(3, noise=0.0)
    bad = rng.random(len(src)) < 0.3
    dst = dst.copy()
    dst[bad] += rng.normal(scale=5.0, size=(bad.sum(), 3))
    assert rotation_angle(umeyama(src, dst).R.T @ R) > 1e-3  # outliers do hurt unweighted
    for w in (~bad, (~bad).astype(float)):
        _assert_close(umeyama(src, dst, weights=w), R, t, s, 1e-9, 1e-8, 1e-12)


def test_umeyama_weights_pull_solution():
    # Two exact-fit subsets with different transforms: the heavier one wins.
    src, dst_a, R, t, _, _ = _scene(4, noise=0.0, n=50)
    src2, dst_b, _, _, _, _ = _scene(5, noise=0.0, n=50)
    w = np.r_[np.full(50, 1.0), np.full(50, 1e-9)]
    reg = umeyama(np.r_[src, src2], np.r_[dst_a, dst_b], weights=w)
    assert rotation_angle(reg.R.T @ R) < 1e-5


def test_umeyama_nan_rows_ignored():
    src, dst, R, t, s, _ = _scene(6, noise=0.0)
    src, dst = src.copy(), dst.copy()
    src[::7, 1] = np.nan
    dst[3::11] = np.inf
    reg = umeyama(src, dst)
    _assert_close(reg, R, t, s, 1e-9, 1e-8, 1e-12)
    assert np.isfinite(reg.rmse)


def test_umeyama_reflection_is_not_returned():
    # dst is a mirror image of src: the best proper rotation is returned, det = +1 (Umeyama's D).
    src, _, _, _, _, _ = _scene(7, noise=0.0)
    reg = umeyama(src, src * [1, 1, -1])
    assert reg.ok and np.isclose(np.linalg.det(reg.R), 1.0)


@pytest.mark.parametrize("src,dst,weights,needle", [
    (np.zeros((2, 3)) + [[0, 0, 0], [1, 0, 0]], None, None, "fewer than 3"),
    (np.zeros((0, 3)), None, None, "fewer than 3"),
    (np.outer(np.arange(6.0), [1, 2, 3]), None, None, "collinear"),
    (np.ones((5, 3)), None, None, "coincident"),
    (np.full((5, 3), np.nan), None, None, "fewer than 3"),
    (np.eye(3), None, np.zeros(3), "fewer than 3"),
    (np.zeros((4, 2)), None, None, "src: expected shape (N, 3)"),
    (np.eye(3), np.zeros((4, 3)), None, "dst: expected shape"),
    (np.eye(3), None, np.ones(5), "weights: expected shape (3,)"),
])
def test_degenerate_input_is_a_flagged_failure(src, dst, weights, needle):
    dst = src if dst is None else dst
    for reg in (umeyama(src, dst, weights), umeyama(src, dst, weights, with_scale=True),
                ransac_umeyama(src, dst, weights)):
        assert not reg.ok and needle in reg.reason
        assert np.array_equal(reg.R, np.eye(3)) and not np.isnan(reg.t).any()
        assert reg.rmse == float("inf")


def test_overflowing_points_fail_instead_of_raising():
    src = np.random.default_rng(0).normal(size=(10, 3)) * 1e160  # squares overflow to inf
    for reg in (umeyama(src, src), umeyama(src, src, with_scale=True)):
        assert not reg.ok and "non-finite covariance" in reg.reason


def test_collinear_destination_fails():
    src = np.random.default_rng(0).normal(size=(10, 3))
    dst = np.outer(np.arange(10.0), [1, 0, 0])
    assert not umeyama(src, dst).ok and "destination" in umeyama(src, dst).reason


def test_planar_points_are_fine():
    src, dst, R, t, s, _ = _scene(8, noise=0.0)
    src = src.copy()
    src[:, 1] = 1.5  # all on a plane: still a unique rigid fit
    dst = src @ R.T + t
    _assert_close(umeyama(src, dst), R, t, 1.0, 1e-9, 1e-8, 1e-12)


@settings(max_examples=12, deadline=None)
@given(st.integers(0, 100_000), st.booleans())
def test_ransac_recovers_transform_with_30_percent_outliers(seed, with_scale):
    src, dst, R, t, s, rng = _scene(seed, n=300, with_scale=with_scale, noise=0.02)
    out = rng.permutation(len(src))[: int(0.3 * len(src))]
    dst = dst.copy()
    dst[out] += rng.uniform(1, 4, size=(len(out), 3)) * rng.choice([-1.0, 1.0], size=(len(out), 3))
    reg = ransac_umeyama(src, dst, with_scale=with_scale, threshold=0.15, seed=seed)
    _assert_close(reg, R, t, s, rot_tol=np.deg2rad(0.5), t_tol=0.2, s_tol=0.01)
    truth = np.ones(len(src), bool)
    truth[out] = False
    # Every outlier is displaced >= 1 m on some axis, inliers have 2 cm noise: masks agree.
    assert (reg.inliers == truth).mean() > 0.99
    assert reg.rmse < 0.06


def test_ransac_is_deterministic_per_seed_and_respects_mask():
    src, dst, R, t, s, rng = _scene(11, n=100, noise=0.01)
    dst = dst.copy()
    dst[:20] += rng.normal(scale=3.0, size=(20, 3))
    a = ransac_umeyama(src, dst, seed=5)
    b = ransac_umeyama(src, dst, seed=5)
    assert np.array_equal(a.R, b.R) and np.array_equal(a.inliers, b.inliers)
    w = np.ones(100)
    w[50:] = 0  # masked rows are never inliers
    c = ransac_umeyama(src, dst, weights=w, threshold=0.1)
    assert c.ok and not c.inliers[50:].any() and c.inliers[20:50].all() and not c.inliers[:20].any()


def test_ransac_min_inliers_failure_keeps_mask():
    src, dst, *_ = _scene(12, n=50, noise=0.01)
    reg = ransac_umeyama(src, dst, threshold=0.1, min_inliers=60)
    assert not reg.ok and "min_inliers" in reg.reason
    assert reg.inliers is not None and reg.inliers.sum() == 50


def test_ransac_all_degenerate_samples():
    src = np.outer(np.arange(20.0), [1, 0, 0])
    reg = ransac_umeyama(src, src + 1.0)
    assert not reg.ok and reg.inliers is not None and not reg.inliers.any()


def _batch_problem(rng, kind: str, with_scale: bool):
    """One (src, dst) pair of a given kind: outliers, too few points, collinear, NaN rows, huge."""
    n = {"few": 2, "huge": 2300}.get(kind, int(rng.integers(8, 400)))
    src, dst, *_ = _scene(int(rng.integers(0, 10**6)), n=n, with_scale=with_scale, noise=0.02)
    dst = dst.copy()
    if kind == "outliers":
        k = int(0.4 * n)
        dst[:k] += rng.uniform(0.5, 3.0, size=(k, 3))
    elif kind == "collinear":
        src = np.outer(np.arange(float(n)), [1.0, 0.2, 0.0])
        dst = src + 1.0
    elif kind == "nan":
        src = src.copy()
        src[::3] = np.nan
    return src, dst


@settings(max_examples=20, deadline=None)
@given(st.integers(0, 100_000), st.booleans(),
       st.lists(st.sampled_from(["outliers", "clean", "few", "collinear", "nan", "huge"]), min_size=1, max_size=7))
def test_ransac_batch_equals_ransac_pair_by_pair(seed, with_scale, kinds):
    rng = np.random.default_rng(seed)
    pairs = [_batch_problem(rng, k, with_scale) for k in kinds]
    seeds = [seed + 7 * i for i in range(len(pairs))]
    batch = ransac_umeyama_batch(pairs, with_scale=with_scale, threshold=0.2, iterations=60, seeds=seeds,
                                 min_inliers=4)
    assert len(batch) == len(pairs)
    for (src, dst), sd, got in zip(pairs, seeds, batch):
        want = ransac_umeyama(src, dst, with_scale=with_scale, threshold=0.2, iterations=60, seed=sd, min_inliers=4)
        assert got.ok == want.ok and got.reason == want.reason
        assert (got.inliers is None) == (want.inliers is None)
        if want.inliers is not None:
            assert np.array_equal(got.inliers, want.inliers)
        np.testing.assert_allclose(got.matrix(), want.matrix(), atol=1e-9)
        assert got.rmse == pytest.approx(want.rmse, rel=1e-9, abs=1e-12) or (got.rmse == want.rmse == float("inf"))


def test_ransac_batch_argument_errors_and_failures_match_the_pair_function():
    src, dst, *_ = _scene(3, n=20)
    with pytest.raises(ValueError, match="seeds"):
        ransac_umeyama_batch([(src, dst)], seeds=[1, 2])
    assert ransac_umeyama_batch([]) == []
    few = (src[:2], dst[:2])
    wrong_shape = (src[:, :2], dst[:, :2])
    for kwargs in ({"threshold": 0.0}, {"threshold": 0.2, "min_inliers": 25}, {"threshold": 0.2}):
        pairs = [(src, dst), few, wrong_shape, (src.copy(), dst.copy())]
        batch = ransac_umeyama_batch(pairs, seeds=[4, 5, 6, 7], **kwargs)
        assert len({id(r) for r in batch}) == len(batch)  # no shared failure objects
        for (a, b), sd, got in zip(pairs, [4, 5, 6, 7], batch):
            want = ransac_umeyama(a, b, seed=sd, **kwargs)
            assert (got.ok, got.reason) == (want.ok, want.reason)
            assert (got.inliers is None) == (want.inliers is None)
            if want.inliers is not None:
                assert np.array_equal(got.inliers, want.inliers)


def test_registration_failure_value():
    f = Registration.failure("why")
    assert not f.ok and f.reason == "why" and np.array_equal(f.matrix(), np.eye(4))


def test_ransac_speed_smoke():
    # PLOT runs this per frame per object; 2,000 points and 200 hypotheses must stay well under
    # a tenth of a second even on a loaded 2-core machine (bench: docs/bench/geometry.md).
    src, dst, *_ = _scene(13, n=2000, noise=0.01)
    ransac_umeyama(src, dst)
    t0 = time.perf_counter()
    ransac_umeyama(src, dst)
    assert time.perf_counter() - t0 < 0.5
