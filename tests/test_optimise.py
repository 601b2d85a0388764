"""The differentiable DTL length: its forward-mode derivatives against the closed form and
against central differences of the length itself, on the paper's two-link arm.

Four lines at once (vmapped, one compile): the GTL (v = 0) at d = 1.3, whose ends are workspace
edges (|p| = 2, so L = 2 sqrt(4 - d^2): dL/dd = -2 d / sqrt(4 - d^2)); DTL(0.4) at d = 1.3 and
DTL(0.7) at d = 1.0 (speed roots); DTL(0.7) at d = 0.7, which has two intervals.
"""

import jax
import jax.numpy as jnp
import numpy as np

from dtl_jax import optimise

CASES = [(0.0, 1.3), (0.4, 1.3), (0.7, 1.0), (0.7, 0.7)]
#: Central-difference step [m or rad]; L's roots are bisected to ~1e-15, so the difference has
#: rounding ~1e-10 and truncation ~H^2 L''' ~1e-10 on the speed roots.
H = 1e-5


def test_dtl_length_derivatives(paper_layout):
    _, f = optimise.dtl_length(paper_layout)
    v = jnp.array([c[0] for c in CASES])
    d = jnp.array([c[1] for c in CASES])
    n = jnp.array([0.0, 1.0, 0.0])

    def L(d, a, v):  # offset d along y, direction turned by a about z at the foot
        return f(d * n, jnp.array([jnp.cos(a), jnp.sin(a), 0.0]), v)

    Lv = jax.vmap(L)
    zeros = jnp.zeros_like(d)
    lengths = np.asarray(Lv(d, zeros, v))
    dd, da, dv = map(np.asarray, jax.vmap(jax.jacfwd(L, argnums=(0, 1, 2)))(d, zeros, v))
    fd_d = (np.asarray(Lv(d + H, zeros, v)) - np.asarray(Lv(d - H, zeros, v))) / (2 * H)
    fd_a = (np.asarray(Lv(d, zeros + H, v)) - np.asarray(Lv(d, zeros - H, v))) / (2 * H)
    fd_v = (np.asarray(Lv(d, zeros, v + H)) - np.asarray(Lv(d, zeros, v - H))) / (2 * H)

    np.testing.assert_allclose(lengths[0], 2 * np.sqrt(4 - 1.3**2), atol=1e-8)
    assert abs(lengths[1] - (1.3405 + 1.3515)) < 1e-3  # the paper layout's DTL(0.4)
    # Workspace-edge roots: against the closed form (the GTL's ends sit ~1e-9 inside the edge).
    assert abs(dd[0] - (-2 * 1.3 / np.sqrt(4 - 1.3**2))) < 1e-6
    # Speed roots: against central differences of L.
    np.testing.assert_allclose(dd[1:], fd_d[1:], rtol=1e-6)
    np.testing.assert_allclose(dv[1:], fd_v[1:], rtol=1e-6)
    # Turning the line about its foot: the GTL's length is unchanged to first order (distance
    # d cos a); the DTLs' lengths change as the differences say.
    assert abs(da[0]) < 1e-6
    np.testing.assert_allclose(da[1:], fd_a[1:], atol=1e-6)
    assert dv[0] == 0.0  # the GTL does not depend on the speed
