"""Properties over random conveyor lines for a planar arm (the paper's two-link) and a SCARA
(the shipped Cobra 600 model), by hypothesis: eps >= 0 and never NaN, DTLs sorted, disjoint,
nested in the GTL and in each other, mirrored by reversing b, zero-length lines, and vbar scaling
with the limits.

Lines are drawn around the arm, many of them missing its workspace (an empty GTL and DTL, not an
error). The robots stay fixed, so every example runs the already compiled functions.
"""

import dataclasses

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

import dtl_jax
from conftest import LAYOUTS

#: Mirror tolerance [m]: both lines' roots are bisected to ~1e-15 m, but a GTL end at a fold of
#: the workspace sits ~1e-9 m inside it, differently on the two grids.
MIRROR_TOL = 1e-7
#: Scaling tolerance (relative): vbar is 1/eps with eps a max of square roots of the same ratios.
SCALE_RTOL = 1e-12

#: A point's eps reached by homotopy and by the walk (the same IK solution): Newton stops at
#: 64 eps (1 + reach) of residual, ~1e-13 rad in q.
ZERO_LENGTH_RTOL = 1e-9

SETTINGS = settings(max_examples=6, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.function_scoped_fixture])


def _layout(name, d, psi):
    lay = dtl_jax.load_layout(LAYOUTS / f"{name}.toml")
    c = lay.conveyor
    b0, n0 = np.array(c.direction), np.array(c.normal)
    b, n = np.cos(psi) * b0 + np.sin(psi) * n0, np.cos(psi) * n0 - np.sin(psi) * b0
    return lay.with_conveyor(direction=b, normal=n, offset=d)


def _check_intervals(ivs):
    flat = [x for iv in ivs for x in iv]
    assert all(np.isfinite(flat))
    assert all(a < b for a, b in ivs), ivs
    assert all(b1 < a2 for (_, b1), (a2, _) in zip(ivs, ivs[1:])), ivs  # sorted and disjoint


def _inside(inner, outer, tol=1e-9):
    return all(any(a >= c - tol and b <= e + tol for c, e in outer) for a, b in inner)


# Explicit examples besides the drawn ones: lines with one and two DTL intervals, and lines that
# miss the workspace (so that no property holds only vacuously).
@SETTINGS
@given(d=st.floats(-2.6, 2.6), psi=st.floats(-np.pi, np.pi), v1=st.floats(0.2, 2.0), ratio=st.floats(1.05, 3.0))
@example(d=1.3, psi=0.0, v1=0.4, ratio=1.75).via("the paper's line: DTL(0.4), DTL(0.7)")
@example(d=0.7, psi=0.0, v1=0.5, ratio=1.4).via("two DTL(0.7) intervals")
@example(d=2.5, psi=0.4, v1=0.4, ratio=2.0).via("beyond reach")
def test_random_planar_lines(d, psi, v1, ratio):
    _check_line("paper_2link", d, psi, v1, v1 * ratio)


@pytest.mark.xdist_group("scara")  # beside test_layout's SCARA case: one compile
@SETTINGS
@given(d=st.floats(-0.8, 0.8), psi=st.floats(-np.pi, np.pi), v1=st.floats(0.2, 3.0), ratio=st.floats(1.05, 3.0))
@example(d=0.5, psi=0.0, v1=0.5, ratio=2.0).via("the shipped layout's line")
@example(d=0.75, psi=1.0, v1=0.5, ratio=2.0).via("beyond reach")
def test_random_scara_lines(d, psi, v1, ratio):
    _check_line("scara_conveyor", d, psi, v1, v1 * ratio)


def _check_line(name, d, psi, v1, v2):
    lay = _layout(name, d, psi)

    lo, hi = dtl_jax.search_range(lay)
    prof = dtl_jax.speed_profile(lay, np.linspace(lo, hi, 2048))
    assert not np.any(np.isnan(prof.eps)) and np.all(prof.eps >= 0)
    assert not np.any(np.isnan(prof.vbar)) and not np.any(np.isnan(prof.vmin))

    # A zero-length line (one point, twice): the same finite values at both copies. On the
    # paper's arm the ranges leave one IK solution, so where both are in the GTL they agree.
    inside = np.flatnonzero(prof.in_gtl)
    j = inside[inside.size // 2] if inside.size else prof.lam.size // 2
    pt = dtl_jax.speed_profile(lay, [prof.lam[j], prof.lam[j]])
    assert not np.any(np.isnan(pt.eps)) and np.all(pt.eps >= 0) and not np.any(np.isnan(pt.vmin))
    np.testing.assert_array_equal(pt.eps[0], pt.eps[1])
    if name == "paper_2link" and pt.in_gtl[0] and prof.in_gtl[j]:
        np.testing.assert_allclose(pt.eps[0], prof.eps[j], rtol=ZERO_LENGTH_RTOL)

    gtl = dtl_jax.geometric_tracking_line(lay)
    dtl1, dtl2 = dtl_jax.dynamic_tracking_line(lay, v1), dtl_jax.dynamic_tracking_line(lay, v2)
    for ivs in (gtl, dtl1, dtl2):
        _check_intervals(ivs)
    assert _inside(dtl1, gtl) and _inside(dtl2, gtl)
    if np.all(prof.vmin[prof.in_gtl] == 0):  # no gravity band: faster lines only shrink
        assert _inside(dtl2, dtl1)

    # Reversing b (same foot, same normal) mirrors the DTL: lam -> -lam.
    rev = lay.with_conveyor(direction=-np.array(lay.conveyor.direction))
    mirrored = [(-b, -a) for a, b in reversed(dtl1)]
    back = dtl_jax.dynamic_tracking_line(rev, v1)
    assert len(back) == len(mirrored), (back, mirrored)
    np.testing.assert_allclose(np.array(back).reshape(-1, 2), np.array(mirrored).reshape(-1, 2), atol=MIRROR_TOL)


@SETTINGS
@given(d=st.floats(-2.2, 2.2), psi=st.floats(-np.pi, np.pi), k=st.floats(0.2, 5.0))
def test_vbar_scales_with_the_limits(d, psi, k):
    """Horizontal arm (g = 0): velocity limits x k, accelerations and torques x k^2 give vbar x k
    (eps_v = |f_lam| / V, eps_a = sqrt(|f_lamlam| / A), eps_t = sqrt(|h| / tau))."""
    lay = _layout("paper_2link", d, psi)
    fast = dataclasses.replace(lay, velocity=tuple(k * x for x in lay.velocity), acceleration=tuple(k * k * x for x in lay.acceleration),
                               torque=tuple(k * k * x for x in lay.torque))
    lam = np.linspace(*dtl_jax.search_range(lay), 2048)
    a, b = dtl_jax.speed_profile(lay, lam), dtl_jax.speed_profile(fast, lam)
    np.testing.assert_array_equal(a.in_gtl, b.in_gtl)
    np.testing.assert_allclose(b.vbar[a.in_gtl], k * a.vbar[a.in_gtl], rtol=SCALE_RTOL)
    np.testing.assert_array_equal(a.binding, b.binding)
