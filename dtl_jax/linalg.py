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


def solve(A: jax.Array, b: jax.Array) -> jax.Array:
    """x with A x = b, by Gaussian elimination with partial pivoting.

    Args:
        A: (n, n) matrix.
        b: (n,) or (n, k) right-hand side.

    Returns:
        x of b's shape; non-finite where A is singular (callers mask those points).
    """
    n = A.shape[0]
    vec = b.ndim == 1
    M = jnp.concatenate([A, b[:, None] if vec else b], axis=1)
    rows = jnp.arange(n)
    for k in range(n):
        # Partial pivoting: swap row k with the row of largest |entry| in column k at or below k.
        p = k + jnp.argmax(jnp.abs(M[k:, k]))
        perm = jnp.where(rows == k, p, jnp.where(rows == p, k, rows))
        M = M[perm]
        piv = M[k, k]
        factors = jnp.where(rows > k, M[:, k] / piv, 0.0)
        M = M - factors[:, None] * M[k][None, :]
    x = M[:, n:]
    for k in reversed(range(n)):  # back substitution
        xk = x[k] / M[k, k]
        x = x.at[k].set(xk)
        x = x - jnp.where(rows < k, 1.0, 0.0)[:, None] * M[:, k][:, None] * xk[None, :]
    return x[:, 0] if vec else x


def det(A: jax.Array) -> jax.Array:
    """Determinant of an (n, n) matrix by Gaussian elimination with partial pivoting."""
    n = A.shape[0]
    rows = jnp.arange(n)
    sign = jnp.ones((), A.dtype)
    for k in range(n):
        p = k + jnp.argmax(jnp.abs(A[k:, k]))
        sign = jnp.where(p != k, -sign, sign)
        perm = jnp.where(rows == k, p, jnp.where(rows == p, k, rows))
        A = A[perm]
        piv = A[k, k]
        safe = jnp.where(piv == 0, 1.0, piv)  # a zero pivot: the determinant is 0 (below)
        factors = jnp.where(rows > k, A[:, k] / safe, 0.0)
        A = A - factors[:, None] * A[k][None, :]
    return sign * jnp.prod(jnp.diagonal(A))


def inv(A: jax.Array) -> jax.Array:
    """(n, n) inverse by :func:`solve` (non-finite where A is singular)."""
    return solve(A, jnp.eye(A.shape[0], dtype=A.dtype))


def rcond(A: jax.Array) -> jax.Array:
    """Reciprocal Frobenius condition number 1 / (||A||_F ||A^-1||_F), in [0, 1/n].

    It brackets the singular-value ratio: sigma_min/sigma_max / n <= rcond <= sigma_min/sigma_max.
    0 where A is singular (or its inverse is not finite).
    """
    Ai = inv(A)
    ok = jnp.all(jnp.isfinite(Ai))
    prod = jnp.linalg.norm(A) * jnp.linalg.norm(jnp.where(ok, Ai, 0.0))
    return jnp.where(ok & (prod > 0), 1.0 / jnp.where(ok & (prod > 0), prod, 1.0), 0.0)
