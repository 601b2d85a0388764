"""dtl_jax.linalg's entry-by-entry products and elimination against NumPy's LAPACK (float64), by
hypothesis over sizes 1..6, including matrices that need every row swap and exactly singular ones."""

import jax
import jax.numpy as jnp
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from dtl_jax import linalg

#: Both sides are backward-stable eliminations in float64 on matrices with condition number
#: <= ~1e4 (drawn below): relative agreement to ~1e-16 * cond * n.
RTOL = 1e-10

SETTINGS = settings(max_examples=25, deadline=None, derandomize=True)


def _matrix(seed, n, m=None):
    rng = np.random.default_rng(seed)
    return rng.normal(size=(n, n if m is None else m))


def _conditioned(rng, n):
    """A random (n, n) matrix with singular values log-spaced over [1e-2, 1e2]."""
    U, _ = np.linalg.qr(rng.normal(size=(n, n)))
    V, _ = np.linalg.qr(rng.normal(size=(n, n)))
    return U @ np.diag(np.logspace(-2, 2, n)) @ V


@SETTINGS
@given(st.integers(1, 6), st.integers(0, 10**6), st.integers(1, 3))
def test_products_match_numpy(n, seed, m):
    A, B, x = _matrix(seed, n, m), _matrix(seed + 1, m, n), np.random.default_rng(seed).normal(size=m)
    np.testing.assert_allclose(linalg.matmul(jnp.asarray(A), jnp.asarray(B)), A @ B, rtol=RTOL, atol=1e-14)
    np.testing.assert_allclose(linalg.matvec(jnp.asarray(A), jnp.asarray(x)), A @ x, rtol=RTOL, atol=1e-14)
    G = np.asarray(linalg.gram(jnp.asarray(A)))
    np.testing.assert_allclose(G, A.T @ A, rtol=RTOL, atol=1e-14)
    assert np.array_equal(G, G.T)


#: Both eliminations (``solve_det`` picks one by n), each checked at every size.
ELIMINATIONS = {"entries": linalg._solve_det_entries, "rows": linalg._solve_det_rows}


@SETTINGS
@given(st.integers(1, 6), st.integers(0, 10**6), st.sampled_from(sorted(ELIMINATIONS)))
def test_solve_and_det_match_numpy(n, seed, how):
    solve_det = ELIMINATIONS[how]
    rng = np.random.default_rng(seed)
    # Conditioning bounded (singular values in [1e-2, 1e2]); rows in an order that makes partial
    # pivoting swap at every step (largest first column entry last).
    A = _conditioned(rng, n)
    A = A[np.argsort(np.abs(A[:, 0]))]
    b, Bm = rng.normal(size=n), rng.normal(size=(n, 2))
    x, d = solve_det(jnp.asarray(A), jnp.asarray(b))
    np.testing.assert_allclose(x, np.linalg.solve(A, b), rtol=RTOL, atol=RTOL * np.abs(np.linalg.solve(A, b)).max())
    np.testing.assert_allclose(solve_det(jnp.asarray(A), jnp.asarray(Bm))[0], np.linalg.solve(A, Bm), rtol=RTOL, atol=RTOL * 100)
    np.testing.assert_allclose(float(d), np.linalg.det(A), rtol=RTOL)
    np.testing.assert_allclose(float(linalg.det(jnp.asarray(A))), np.linalg.det(A), rtol=RTOL)


@SETTINGS
@given(st.integers(2, 6), st.integers(0, 10**6))
def test_an_exactly_singular_matrix_has_det_zero_and_rcond_zero(n, seed):
    A = _matrix(seed, n)
    A[:, -1] = 0.0  # a zero column: some pivot is exactly 0
    for solve_det in ELIMINATIONS.values():
        assert float(solve_det(jnp.asarray(A), jnp.zeros(n))[1]) == 0.0
    assert float(linalg.det(jnp.asarray(A))) == 0.0
    assert float(linalg.rcond(jnp.asarray(A))) == 0.0


def test_vmapped_solve_is_the_same_point_by_point():
    """The walk calls these under vmap: the batched program gives each point's own numbers."""
    for n, k in ((4, None), (4, 3)):  # a vector b (entries) and a matrix b (array steps)
        A = np.stack([_matrix(s, n) for s in range(16)])
        b = np.random.default_rng(0).normal(size=(16, n) if k is None else (16, n, k))
        batched = np.asarray(jax.jit(jax.vmap(linalg.solve))(jnp.asarray(A), jnp.asarray(b)))
        for i in range(16):
            np.testing.assert_allclose(batched[i], np.linalg.solve(A[i], b[i]), rtol=RTOL, atol=1e-12)


@SETTINGS
@given(st.integers(1, 6), st.integers(0, 10**6))
def test_solve_spd_matches_numpy(n, seed):
    # Newton's J^T J + mu I: SPD with condition number up to 1e8 (J's singular values in
    # [1e-2, 1e2]); LDL^T of an SPD matrix is backward stable, so agreement to ~1e-16 * cond: 1e-7
    # relative.
    rng = np.random.default_rng(seed)
    J = _conditioned(rng, n)
    A, b = J.T @ J, rng.normal(size=n)
    x = np.asarray(linalg.solve_spd(jnp.asarray(A), jnp.asarray(b)))
    ref = np.linalg.solve(A, b)
    np.testing.assert_allclose(x, ref, rtol=1e-6, atol=1e-6 * np.abs(ref).max())


def test_solve_spd_of_a_singular_matrix_is_large_but_finite():
    # J^T J of a rank-deficient J: the floored pivot keeps the step finite (Newton clips it) where
    # elimination's would be too, instead of inf or NaN from a pivot that rounding left at or below 0.
    J = np.array([[1.0, 2.0, 3.0], [2.0, 4.0, 6.0], [0.0, 1.0, 1.0]])
    for dtype in (jnp.float64, jnp.float32):
        x = np.asarray(linalg.solve_spd(jnp.asarray(J.T @ J, dtype), jnp.asarray([1.0, 0.0, 0.0], dtype)))
        assert np.all(np.isfinite(x)) and np.abs(x).max() > 1e3
