"""cholupdate against fresh Cholesky factorizations, and its failure/recovery paths."""

from __future__ import annotations

import numpy as np
import pytest

from t2biped.errors import ShapeError
from t2biped.estimation import SRUKF, UKF, CholeskyUpdateError, cholupdate, nearest_pd_cholesky
from t2biped.estimation.cholupdate import cholupdate_or_refactor


def random_spd(rng: np.random.Generator, n: int, cond: float = 1e3) -> np.ndarray:
    Qm, _ = np.linalg.qr(rng.standard_normal((n, n)))
    lam = np.geomspace(1.0, 1.0 / cond, n)
    return (Qm * lam) @ Qm.T


@pytest.mark.parametrize("n", [1, 2, 5, 12, 30])
@pytest.mark.parametrize("weight", [1.0, 2.0, 0.37])
def test_rank1_update_matches_fresh_cholesky(n: int, weight: float) -> None:
    rng = np.random.default_rng(n)
    P = random_spd(rng, n)
    L = np.linalg.cholesky(P)
    x = rng.standard_normal(n)
    got = cholupdate(L, x, weight)
    want = np.linalg.cholesky(P + weight * np.outer(x, x))
    assert np.allclose(np.triu(got, 1), 0.0)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12 * np.abs(want).max())


@pytest.mark.parametrize("n", [1, 3, 12, 30])
def test_rank1_downdate_matches_fresh_cholesky(n: int) -> None:
    rng = np.random.default_rng(100 + n)
    P = random_spd(rng, n, cond=1e2)
    L = np.linalg.cholesky(P)
    x = rng.standard_normal(n)
    # Scale x so that the downdated matrix keeps half of the variance along x: x^T P^-1 x = 0.5.
    x *= np.sqrt(0.5 / (x @ np.linalg.solve(P, x)))
    got = cholupdate(L, x, -1.0)
    want = np.linalg.cholesky(P - np.outer(x, x))
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-11 * np.abs(want).max())


@pytest.mark.parametrize("weight", [1.0, -1.0])
def test_rank_k_equals_k_successive_rank1(weight: float) -> None:
    rng = np.random.default_rng(7)
    n, k = 12, 6
    P = random_spd(rng, n, cond=10.0)
    L = np.linalg.cholesky(P)
    X = 0.2 * rng.standard_normal((n, k))
    if weight < 0:  # keep P - X X^T positive definite
        X *= 0.5 / np.sqrt(np.linalg.eigvalsh(X.T @ np.linalg.solve(P, X)).max())
    block = cholupdate(L, X, weight)
    seq = L
    for j in range(k):
        seq = cholupdate(seq, X[:, j], weight)
    fresh = np.linalg.cholesky(P + weight * X @ X.T)
    np.testing.assert_allclose(block, fresh, atol=1e-12)
    np.testing.assert_allclose(seq, fresh, atol=1e-12)


def test_negative_diagonal_signs_are_kept() -> None:
    """A root with negative diagonal entries (as QR gives) is a valid input."""
    rng = np.random.default_rng(3)
    P = random_spd(rng, 6)
    sign = np.array([1, -1, 1, -1, -1, 1.0])
    L = np.linalg.cholesky(P) * sign
    x = rng.standard_normal(6)
    got = cholupdate(L, x, 2.0)
    np.testing.assert_allclose(got @ got.T, P + 2.0 * np.outer(x, x), atol=1e-12)
    assert np.all(np.sign(np.diagonal(got)) == sign)


def test_weight_zero_is_a_copy() -> None:
    L = np.linalg.cholesky(random_spd(np.random.default_rng(0), 4))
    out = cholupdate(L, np.ones(4), 0.0)
    assert out is not L and np.array_equal(out, L)


def test_failing_downdate_raises() -> None:
    rng = np.random.default_rng(11)
    P = random_spd(rng, 5)
    L = np.linalg.cholesky(P)
    x = rng.standard_normal(5)
    x *= np.sqrt(2.0 / (x @ np.linalg.solve(P, x)))   # x^T P^-1 x = 2 > 1: P - x x^T indefinite
    with pytest.raises(CholeskyUpdateError, match="positive definite"):
        cholupdate(L, x, -1.0)
    # exactly singular (x^T P^-1 x = 1): rejected by the rtol test, not returned as a singular root
    x1 = x / np.sqrt(2.0)
    with pytest.raises(CholeskyUpdateError):
        cholupdate(L, x1 * (1 + 1e-15), -1.0)


def test_failing_downdate_recovers_by_projection() -> None:
    rng = np.random.default_rng(12)
    P = random_spd(rng, 5, cond=10.0)
    L = np.linalg.cholesky(P)
    x = rng.standard_normal(5)
    x *= np.sqrt(1.5 / (x @ np.linalg.solve(P, x)))
    Lr, recovered = cholupdate_or_refactor(L, x, -1.0)
    assert recovered
    assert np.isfinite(Lr).all() and np.allclose(np.triu(Lr, 1), 0.0)
    # Independent truth: the eigenvalue-clipped P - x x^T.
    lam, V = np.linalg.eigh(P - np.outer(x, x))
    assert lam.min() < 0  # really indefinite
    target = (V * np.maximum(lam, 0.0)) @ V.T
    np.testing.assert_allclose(Lr @ Lr.T, target, atol=1e-10)
    # a successful downdate reports no recovery
    _, rec = cholupdate_or_refactor(L, 0.1 * x, -1.0)
    assert not rec


def test_nan_is_never_recovered_or_returned() -> None:
    L = np.eye(3)
    x = np.array([1.0, np.nan, 0.0])
    with pytest.raises(CholeskyUpdateError):
        cholupdate(L, x, 1.0)
    with pytest.raises(CholeskyUpdateError):
        cholupdate_or_refactor(L, x, -1.0)
    with pytest.raises(CholeskyUpdateError):
        nearest_pd_cholesky(np.full((2, 2), np.nan))


def test_bad_shapes() -> None:
    with pytest.raises(ShapeError):
        cholupdate(np.eye(3), np.ones(4))
    with pytest.raises(ShapeError):
        cholupdate(np.ones((3, 2)), np.ones(3))
    with pytest.raises(ShapeError, match="lower triangular"):
        cholupdate(np.triu(np.ones((3, 3))), np.ones(3))


def _square_model(X: np.ndarray, u: object) -> np.ndarray:
    return np.column_stack([X[:, 0] ** 2, X[:, 1]])


def _first(X: np.ndarray) -> np.ndarray:
    return X[:, :1]


def test_srukf_counts_a_recovered_downdate() -> None:
    """beta = -3 makes W0c < 0 and the unscented covariance of x^2 indefinite (1 + Q - 3 < 0):
    the SRUKF's W0c downdate must fail, recover (counted), and stay finite."""
    Q, R = 1e-2 * np.eye(2), np.eye(1)
    kw = dict(alpha=1.0, beta=-3.0, kappa=0.0)
    sr = SRUKF(_square_model, _first, Q, R, [0.0, 0.0], np.eye(2), **kw)
    assert sr.weights.Wc0 < 0
    sr.predict()
    assert sr.n_recoveries == 1 and sr.n_cholupdate_recoveries == 1
    assert np.isfinite(sr.sqrtP).all() and np.linalg.eigvalsh(sr.P).min() > 0
    # the full-covariance UKF's prior is indefinite here; it recovers when it next factors it
    uk = UKF(_square_model, _first, Q, R, [0.0, 0.0], np.eye(2), **kw)
    uk.predict()
    assert np.linalg.eigvalsh(uk.P_prior).min() < 0
    uk.update([0.1])
    sr.update([0.1])
    assert uk.n_recoveries >= 1
    assert np.isfinite(uk.x).all() and np.isfinite(sr.x).all()
