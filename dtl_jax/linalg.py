"""Small dense linear algebra (n <= ~8) in plain jnp ops, unrolled over the static size.

Why not ``jnp.linalg``: on CPU its LAPACK kernels (getrf, gesdd) split a batch over XLA's thread
pool, and with vmapped calls inside ``lax.scan`` bodies that pool deadlocks (seen with jaxlib 0.10.2
on 2 cores: every thread waiting, 0% CPU). For the 2x2 to 6x6 Jacobians here, unrolled Gaussian
elimination is also faster than a custom call per point, fuses on GPU, and differentiates by
ordinary autodiff.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


def _entries(A: jax.Array) -> list[list[jax.Array]]:
    return [[A[i, j] for j in range(A.shape[1])] for i in range(A.shape[0])]


def _sum(terms):
    out = terms[0]
    for t in terms[1:]:
        out = out + t
    return out


# Small products entry by entry: under vmap each entry is one contiguous (N,) array and XLA fuses
# the lot into elementwise loops; a batched dot_general of 6x6 matrices is a library call per
# point on CPU (J^T J: 510 ns per point against 19 ns so, measured on the 2-core CPU).
def matmul(A: jax.Array, B: jax.Array) -> jax.Array:
    """A B for small matrices, (m, k) x (k, n) -> (m, n)."""
    a, b = _entries(A), _entries(B)
    return jnp.stack([jnp.stack([_sum([a[i][k] * b[k][j] for k in range(B.shape[0])]) for j in range(B.shape[1])]) for i in range(A.shape[0])])


def matvec(A: jax.Array, x: jax.Array) -> jax.Array:
    """A x for a small (m, n) matrix and (n,) vector."""
    a = _entries(A)
    return jnp.stack([_sum([a[i][k] * x[k] for k in range(A.shape[1])]) for i in range(A.shape[0])])


def gram(A: jax.Array) -> jax.Array:
    """A^T A (n, n) of a small (m, n) matrix, each entry once (it is symmetric)."""
    a, n = _entries(A), A.shape[1]
    G = [[None] * n for _ in range(n)]
    for i in range(n):
        for j in range(i, n):
            G[i][j] = G[j][i] = _sum([a[k][i] * a[k][j] for k in range(A.shape[0])])
    return jnp.stack([jnp.stack(row) for row in G])


def solve(A: jax.Array, b: jax.Array) -> jax.Array:
    """x with A x = b, by Gaussian elimination with partial pivoting.

    Args:
        A: (n, n) matrix.
        b: (n,) or (n, k) right-hand side.

    Returns:
        x of b's shape; non-finite where A is singular (callers mask those points).
    """
    return solve_det(A, b)[0]


def solve_spd(A: jax.Array, b: jax.Array) -> jax.Array:
    """x with A x = b for a symmetric positive definite A, by LDL^T (square-root-free
    Cholesky), unrolled.

    No pivoting and no square roots: a fraction of :func:`solve`'s operations (no selects; the
    Newton steps' J^T J + mu I, whose program size this sets) and n divisions. Only A's lower
    triangle is read.

    Args:
        A: (n, n) symmetric positive definite matrix.
        b: (n,) right-hand side.

    Returns:
        x (n,); large where A is nearly singular, non-finite where A_jj <= 0 (callers mask
        those points).
    """
    n = A.shape[0]
    a = _entries(A)
    L = [[None] * n for _ in range(n)]  # unit lower triangular: L[i][k] for k < i
    D, inv_d = [None] * n, [None] * n
    for j in range(n):
        # A_ij - sum_k L_ik L_jk D_k, with W_jk = L_jk D_k formed once per row j.
        W = [L[j][k] * D[k] for k in range(j)]
        d = a[j][j] - _sum([L[j][k] * W[k] for k in range(j)]) if j else a[j][j]
        # Rounding can leave a nearly singular A's pivot at or below 0: floored at A_jj's
        # rounding level, the solution is large but finite, as elimination's would be.
        D[j] = jnp.maximum(d, jnp.finfo(A.dtype).eps * a[j][j])
        inv_d[j] = 1.0 / D[j]
        for i in range(j + 1, n):
            s = a[i][j] - _sum([L[i][k] * W[k] for k in range(j)]) if j else a[i][j]
            L[i][j] = s * inv_d[j]
    y = [None] * n
    for i in range(n):  # L y = b
        y[i] = b[i] - _sum([L[i][k] * y[k] for k in range(i)]) if i else b[i]
    x = [None] * n
    for i in reversed(range(n)):  # D L^T x = y
        z = y[i] * inv_d[i]
        x[i] = z - _sum([L[k][i] * x[k] for k in range(i + 1, n)]) if i < n - 1 else z
    return jnp.stack(x)


#: Largest n solved entry by entry (:func:`solve_det`) whatever the right-hand side; larger ones
#: too for a vector b, and by array steps for a matrix b (an inverse).
ENTRIES_MAX_N = 3


def solve_det(A: jax.Array, b: jax.Array) -> tuple[jax.Array, jax.Array]:
    """:func:`solve` and det(A) from the same elimination (0 where a pivot is exactly 0).

    For a vector b, or n <= ``ENTRIES_MAX_N``, entry by entry (see :func:`matmul`), the pivot
    row chosen by selects, not a gather. For a matrix b (say the identity: an inverse) and
    larger n, each pivot step is a few operations on the whole (n, n + k) array [A | b] (the
    pivot row found by argmax and swapped in by selects on row masks), unrolled over the static
    n. Entry by entry, every entry of the result becomes its own fusion that recomputes the
    elimination up to it (XLA duplicates cheap producers into each consumer, and an
    elimination's entries all feed each other): a 6x6 inverse was 13,000 instructions and 3.3 s
    of compile time, and 5x the run time in a walk's loop; with one column (or n <= 3) the
    duplication is small, and over a wide batch the entries run faster than the array steps
    (BENCHMARKS.md, "Elimination as array steps").
    """
    if b.ndim == 1 or A.shape[0] <= ENTRIES_MAX_N:
        return _solve_det_entries(A, b)
    return _solve_det_rows(A, b)


def _solve_det_entries(A: jax.Array, b: jax.Array) -> tuple[jax.Array, jax.Array]:
    """:func:`solve_det` entry by entry (see :func:`matmul`); the pivot row chosen by selects."""
    n = A.shape[0]
    vec = b.ndim == 1
    B = b[:, None] if vec else b
    k_rhs = B.shape[1]
    M = [row_a + row_b for row_a, row_b in zip(_entries(A), _entries(B))]
    sign = jnp.ones((), A.dtype)
    singular = jnp.zeros((), bool)
    pivots = []
    for k in range(n):
        # Partial pivoting: row k trades places with the row of largest |entry| in column k at or
        # below k (the first such row on ties, as argmax would pick).
        best, best_i, best_abs = M[k], jnp.asarray(k), jnp.abs(M[k][k])
        for i in range(k + 1, n):
            take = jnp.abs(M[i][k]) > best_abs
            best_abs = jnp.where(take, jnp.abs(M[i][k]), best_abs)
            best_i = jnp.where(take, i, best_i)
            best = [jnp.where(take, x, y) for x, y in zip(M[i], best)]
        row_k = M[k]
        for i in range(k + 1, n):
            M[i] = [jnp.where(best_i == i, y, x) for x, y in zip(M[i], row_k)]
        M[k] = best
        sign = jnp.where(best_i != k, -sign, sign)
        piv = M[k][k]
        pivots.append(piv)
        singular = singular | (piv == 0)
        for i in range(k + 1, n):
            f = M[i][k] / piv
            M[i] = M[i][: k + 1] + [M[i][j] - f * M[k][j] for j in range(k + 1, n + k_rhs)]
    x = [[None] * k_rhs for _ in range(n)]
    for k in reversed(range(n)):  # back substitution
        for c in range(k_rhs):
            acc = M[k][n + c]
            for j in range(k + 1, n):
                acc = acc - M[k][j] * x[j][c]
            x[k][c] = acc / M[k][k]
    X = jnp.stack([jnp.stack(row) for row in x])
    d = jnp.where(singular, 0.0, sign * _prod(pivots))
    return (X[:, 0] if vec else X), d


def _prod(terms):
    out = terms[0]
    for t in terms[1:]:
        out = out * t
    return out


def _solve_det_rows(A: jax.Array, b: jax.Array) -> tuple[jax.Array, jax.Array]:
    """:func:`solve_det` by pivot steps on the whole (n, n + k) array [A | b]."""
    n = A.shape[0]
    vec = b.ndim == 1
    M = jnp.concatenate([A, b[:, None] if vec else b], axis=1)
    rows = jnp.arange(n)
    sign = jnp.ones((), A.dtype)
    pivots = []
    for k in range(n):
        # Partial pivoting: row k trades places with the row of largest |entry| in column k at or
        # below k (the first such row on ties: argmax's choice).
        p = jnp.argmax(jnp.where(rows >= k, jnp.abs(M[:, k]), -1.0))
        at_p, at_k = (rows == p)[:, None], (rows == k)[:, None]
        row_p = jnp.sum(jnp.where(at_p, M, 0.0), axis=0)
        M = jnp.where(at_k, row_p, jnp.where(at_p, M[k], M))
        sign = jnp.where(p != k, -sign, sign)
        pivots.append(row_p[k])
        # Rows below k lose their column-k entry (the rows at and above it keep theirs).
        f = jnp.where(rows > k, M[:, k] / row_p[k], 0.0)
        M = M - f[:, None] * row_p
    U = M[:, :n]
    x = [None] * n
    for k in reversed(range(n)):  # back substitution, a row of the right-hand side at a time
        acc = M[k, n:]
        for j in range(k + 1, n):
            acc = acc - U[k, j] * x[j]
        x[k] = acc / U[k, k]
    X = jnp.stack(x)
    piv = jnp.stack(pivots)
    d = jnp.where(jnp.any(piv == 0), 0.0, sign * jnp.prod(piv))
    return (X[:, 0] if vec else X), d


def det(A: jax.Array) -> jax.Array:
    """Determinant of an (n, n) matrix by Gaussian elimination with partial pivoting."""
    return solve_det(A, jnp.zeros(A.shape[0], A.dtype))[1]


def inv(A: jax.Array) -> jax.Array:
    """(n, n) inverse by :func:`solve` (non-finite where A is singular)."""
    return solve(A, jnp.eye(A.shape[0], dtype=A.dtype))


def rcond(A: jax.Array, Ai: jax.Array | None = None) -> jax.Array:
    """Reciprocal Frobenius condition number 1 / (||A||_F ||A^-1||_F), in [0, 1/n].

    It brackets the singular-value ratio: sigma_min/sigma_max / n <= rcond <= sigma_min/sigma_max.
    0 where A is singular (or its inverse is not finite). ``Ai``: A's inverse if already known.
    """
    Ai = inv(A) if Ai is None else Ai
    ok = jnp.all(jnp.isfinite(Ai))
    prod = jnp.linalg.norm(A) * jnp.linalg.norm(jnp.where(ok, Ai, 0.0))
    return jnp.where(ok & (prod > 0), 1.0 / jnp.where(ok & (prod > 0), prod, 1.0), 0.0)
