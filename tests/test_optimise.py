"""Placement search on the paper's two-link arm: the objective's gradient against the closed form
and central differences, the surrogate off the workspace, and both searches against a dense grid.

Every call evaluates 8 placements varying (offset, direction): one compiled program (the search's
own, ``optimise._objective_batch``) serves every test here, so the module compiles it once.
"""

import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st
from numpy.lib.stride_tricks import sliding_window_view

import dtl_jax
from dtl_jax import optimise
from twolink_reference import TwoLink
from conftest import LAYOUTS, central_differences, rrr_layout

VARY = ("offset", "direction")
#: (offset d [m], direction psi [rad], speed v [m/s]) for the derivative checks. Row 0: the GTL
#: (v = 0) at d = 1.3, whose ends are workspace edges |p| = 2, so L = 2 sqrt(4 - d^2) and
#: dL/dd = -2 d / sqrt(4 - d^2); turning it about the base leaves L unchanged (dL/dpsi = 0) while
#: q1 stays in range. Rows 1-5: speed roots, including two DTL intervals (d = 0.7, v = 0.7) and
#: turned lines. Row 6: the DTL starts where q1 reaches its lower end (-30 deg). Row 7: beyond
#: reach (d = 2.3): the surrogate.
CASES = [(1.3, 0.0, 0.0), (1.3, 0.0, 0.4), (1.0, 0.0, 0.7), (0.7, 0.0, 0.7), (0.9, 0.15, 0.4), (1.2, -0.3, 0.5), (-1.5, 1.0566, 0.4), (2.3, 0.0, 0.4)]
#: Central-difference step [m or rad]: the roots are bisected to ~1e-15 m, so differences carry
#: rounding ~1e-10 and truncation ~H^2 L''' ~1e-10.
H = 1e-5
SPEED = 0.4
WINDOW = 1.0
#: One pytest-xdist worker for the module: its tests share one compiled program.
pytestmark = pytest.mark.xdist_group("optimise")


@pytest.fixture(scope="module")
def objective(paper_layout):
    return optimise.placement_objective(paper_layout, VARY, bounds={"offset": (-2.5, 2.5)})


@pytest.fixture(scope="module")
def dense(paper_layout):
    """A dense grid over the same bounds, by ``sweep`` (no root refinement, no derivatives): the
    DTL(0.4) length and the best window-1.0 speed of every (direction, offset) line, to the
    lam spacing (4 mm, i.e. about 0.3% of the lengths)."""
    psi = np.linspace(-1.4, 1.4, 9)
    offsets = np.linspace(-2.0, 2.0, 301)
    lam = np.linspace(*dtl_jax.search_range(paper_layout), 1024)
    s = dtl_jax.sweep(paper_layout, offsets=offsets, lam=lam, directions=np.stack([np.cos(psi), np.sin(psi), 0 * psi], 1), progress=False)
    vbar = np.where(s.in_gtl, s.vbar, 0.0)[0]  # (K, D, N)
    dl = lam[1] - lam[0]
    length = np.sum(s.in_gtl[0] & (vbar >= SPEED) & (s.vmin[0] <= SPEED), axis=-1) * dl
    k = int(np.ceil(WINDOW / dl))
    win = sliding_window_view(vbar, k + 1, axis=-1).min(-1)  # each window's slowest point (vmin is 0 here)
    assert np.all(s.vmin[0][s.in_gtl[0]] == 0)
    return dict(psi=psi, offsets=offsets, length=length, speed=win.max(-1))


def test_gradient_against_closed_form_and_differences(paper_layout, objective):
    theta = np.array([c[:2] for c in CASES])
    v = np.array([c[2] for c in CASES])
    ev = objective(theta, v)
    assert np.all(np.isfinite(ev.gradient))
    fd = np.zeros_like(theta)
    for i in range(theta.shape[1]):
        e = np.zeros_like(theta)
        e[:, i] = H
        fd[:, i] = (objective(theta + e, v).objective - objective(theta - e, v).objective) / (2 * H)

    np.testing.assert_allclose(ev.length[0], 2 * np.sqrt(4 - 1.3**2), atol=1e-8)
    assert abs(ev.length[1] - (1.3405 + 1.3515)) < 1e-3  # the paper layout's DTL(0.4)
    assert ev.length[3] > 0 and ev.longest[3] < ev.length[3]  # two intervals
    # Workspace-edge roots, against the closed form (the GTL's ends sit ~1e-9 inside the edge).
    assert abs(ev.gradient[0, 0] - (-2 * 1.3 / np.sqrt(4 - 1.3**2))) < 1e-6
    assert abs(ev.gradient[0, 1]) < 1e-6
    # Speed roots, against central differences of the length.
    np.testing.assert_allclose(ev.gradient[1:7], fd[1:7], rtol=1e-6, atol=1e-6)
    assert np.all(np.abs(ev.gradient[1:7, 0]) > 0.1)  # not trivially zero
    # Row 6's DTL starts where q1 = lo, so there dlam/dd = -(J^-1 n)_1 / (J^-1 b)_1 (closed form);
    # its end is a speed root (differenced here with the default-grid DTL).
    def dtl(d):
        return dtl_jax.dynamic_tracking_line(optimise.placement_layout(paper_layout, {"offset": d, "direction": CASES[6][1]}), CASES[6][2])

    ((start, _),) = dtl(CASES[6][0])
    c = optimise.placement_layout(paper_layout, dict(zip(VARY, CASES[6][:2]))).conveyor
    arm = TwoLink()
    q = arm.ik(c.foot[:2] + start * np.array(c.direction[:2]))
    assert abs(np.mod(q[0] - arm.q_lo[0] + np.pi, 2 * np.pi) - np.pi) < 1e-9  # (ik wraps a hair below lo by 2 pi)
    Jinv = np.linalg.inv(arm.jac(q))
    d_start = -(Jinv @ np.array(c.normal[:2]))[0] / (Jinv @ np.array(c.direction[:2]))[0]
    d_end = (dtl(CASES[6][0] + H)[0][1] - dtl(CASES[6][0] - H)[0][1]) / (2 * H)
    assert abs(ev.gradient[6, 0] - (d_end - d_start)) < 1e-6


#: Placements (offset, direction) beyond the two-link arm's reach whose point nearest the base
#: points within q1's range [-30, 210] deg (90 deg + direction for a positive offset, -90 deg +
#: direction for a negative one), so that there the nearest reachable point is the stretched
#: arm's (q2 = 0 is allowed): r = |p| - 2. (2.3, 0.2) is the verifier's (Gauss-Newton cycled
#: there: gradient 2.3e-3 off); the last row, (-2.4, -0.5), points outside q1's range (the range
#: penalty binds: gradient only).
BEYOND = [(2.3, 0.0), (2.3, 0.2), (2.05, -0.4), (2.45, 0.5), (2.2, -1.2), (-2.3, 1.3), (2.01, 0.9), (-2.4, -0.5)]
#: The outside surrogate against the closed form: the distances are Newton-converged to rounding.
SURROGATE_TOL = 1e-12
#: Its gradient against central differences (step H): the objective is smooth here (one sub-grid
#: point wins nearby), so truncation H^2 f'''/6 ~ 1e-10 / r^2 (r >= 0.01 m) and rounding
#: ~1e-16 / H = 1e-11: 1e-7 leaves a margin; Gauss-Newton's stalled minimum was 1e-5..2e-3 off.
SURROGATE_GRAD_TOL = 1e-7


def test_surrogate_beyond_reach_is_the_distance_and_its_derivative(paper_layout, objective):
    """Beyond reach L = 0 and the objective is the surrogate -reach - r, r the least distance
    from the LM sub-grid's points (every REACH_STRIDE-th grid point, the grid centred on the
    base's projection) to the reachable set: here the closed form min_k |p_k| - 2. Its gradient
    is finite, points back toward the arm and equals central differences of the objective."""
    from dtl_jax import tracking

    theta = np.array(BEYOND)
    ev = objective(theta, SPEED)
    assert np.all(ev.length == 0) and np.all(ev.objective < -2.0)
    np.testing.assert_array_equal(ev.objective, ev.surrogate)
    hw = tracking.search_half_width(paper_layout.robot)
    sub = np.linspace(-hw, hw, optimise.SEARCH_GRID)[:: optimise.REACH_STRIDE]
    for k in range(len(BEYOND) - 1):
        d, psi = BEYOND[k]
        b, n = np.array([np.cos(psi), np.sin(psi)]), np.array([-np.sin(psi), np.cos(psi)])
        p = d * n[None] + sub[:, None] * b[None]  # the base is the origin: the grid is centred on the foot
        near = p[np.argmin(np.linalg.norm(p, axis=1))]
        assert -30.0 < np.degrees(np.arctan2(near[1], near[0])) < 180.0  # within q1's range
        np.testing.assert_allclose(ev.surrogate[k], -2.0 - (np.min(np.linalg.norm(p, axis=1)) - 2.0), rtol=0, atol=SURROGATE_TOL)
    g = ev.gradient
    assert np.all(np.isfinite(g)) and np.all(g[:, 0] * np.sign(theta[:, 0]) < -0.5)
    fd = np.zeros_like(theta)
    for i in range(theta.shape[1]):
        e = np.zeros_like(theta)
        e[:, i] = H
        fd[:, i] = (objective(theta + e, SPEED).objective - objective(theta - e, SPEED).objective) / (2 * H)
    np.testing.assert_allclose(g, fd, rtol=0, atol=SURROGATE_GRAD_TOL)


_placements = st.lists(st.tuples(st.floats(-2.6, 2.6), st.floats(-np.pi, np.pi)), min_size=8, max_size=8)


@settings(max_examples=6, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(theta=_placements, v=st.floats(0.05, 3.0))
# Lines through the base (its singular point), touching the reach circle (a zero-length GTL) and
# a hair either side of it, beyond reach, and q1's range end.
@example(theta=[(0.0, 0.0), (0.0, 1.0), (2.0, 0.0), (2.0 - 1e-9, 0.3), (2.0 + 1e-9, -0.3), (-2.0, 2.0), (2.6, 0.0), (-1.5, 1.0566)], v=0.4)
def test_objective_and_gradient_are_finite_everywhere(objective, theta, v):
    """Value and gradient finite for any placement and speed, the DTL-length and the window
    objective both; lengths >= 0 and the longest interval within the total."""
    theta = np.array(theta)
    for ev in (objective(theta, v), objective(theta, v, window=WINDOW)):
        for x in ev:
            assert np.all(np.isfinite(x)), ev
        assert np.all(ev.length >= 0) and np.all(ev.longest <= ev.length + 1e-12)
        assert np.all(ev.surrogate <= 0)


def test_optimise_placement_reaches_dense_grid_optimum(paper_layout, dense, tmp_path):
    res = dtl_jax.optimise_placement(paper_layout, SPEED, vary=VARY, bounds={"offset": (-2.5, 2.5)}, starts=8, steps=60, progress=False)
    best_grid = dense["length"].max()
    assert res.dtl_length >= 0.99 * best_grid, (res.params, res.dtl_length, best_grid)
    assert res.history["objective"].shape == (8, 61) and res.line_evaluations == 8 * 61
    lo, hi = res.bounds["offset"]
    assert np.all((res.history["params"][..., 0] >= lo) & (res.history["params"][..., 0] <= hi))
    # The result is the longest by a fresh query among each start's best by the search grid
    # (which can miss a gap): none of them is longer, and res.best names the one returned.
    fresh = [dtl_jax.dtl_length(optimise.placement_layout(paper_layout, dict(zip(res.vary, res.history["params"][s, t]))), SPEED)
             for s, t in enumerate(np.argmax(res.history["objective"], axis=1))]
    assert res.dtl_length == max(fresh), (res.dtl_length, fresh)
    assert dict(zip(res.vary, res.history["params"][res.best])) == res.params
    # The result's layout is the placement: its DTL is the result's, and it survives TOML.
    assert dtl_jax.dynamic_tracking_line(res.layout) == res.dtl
    path = dtl_jax.save_layout(res.layout, tmp_path / "best.toml")
    back = dtl_jax.load_layout(path)
    assert back.conveyor == res.layout.conveyor
    assert dtl_jax.dynamic_tracking_line(back) == res.dtl


def test_starts_outside_the_workspace_recover(paper_layout, dense):
    """Every start misses the workspace or has an empty DTL(0.4): beyond reach (|d| > 2) or at
    offsets where q1's range excludes the line; the surrogate leads each one back."""
    starts = np.array([[2.3, 0.0], [2.45, 0.5], [-2.3, 0.0], [-1.9, 0.0], [-2.45, -0.7], [2.2, -0.4], [-2.2, 1.0], [2.4, 1.3]])
    res = dtl_jax.optimise_placement(paper_layout, SPEED, vary=VARY, bounds={"offset": (-2.5, 2.5)}, starts=starts, steps=60, progress=False)
    assert np.all(res.history["value"][:, 0] == 0)
    assert np.all(res.history["value"].max(axis=1) > 0)  # every start found a DTL
    assert res.dtl_length >= 0.99 * dense["length"].max()


def test_max_line_speed_against_dense_grid(paper_layout, dense):
    res = dtl_jax.max_line_speed(paper_layout, WINDOW, vary=VARY, bounds={"offset": (-2.5, 2.5)}, starts=8, steps=60, progress=False)
    assert res.speed >= 0.99 * dense["speed"].max(), (res.params, res.speed, dense["speed"].max())
    # Exact at the placement found: a window at that speed, none just above it.
    assert max(b - a for a, b in res.dtl) >= WINDOW
    above = dtl_jax.dynamic_tracking_line(res.layout, res.speed * (1 + 1e-4))
    assert all(b - a < WINDOW for a, b in above)
    # The fastest of each start's best: none of them has a window just above the speed.
    for s, t in enumerate(np.argmax(res.history["objective"], axis=1)):
        other = optimise.placement_layout(paper_layout, dict(zip(res.vary, res.history["params"][s, t])))
        assert all(b - a < WINDOW for a, b in dtl_jax.dynamic_tracking_line(other, res.speed * (1 + 1e-4))), s
    assert dict(zip(res.vary, res.history["params"][res.best])) == res.params


def test_bad_arguments(paper_layout):
    with pytest.raises(ValueError, match="vary: unknown parameter 'yaw'"):
        dtl_jax.optimise_placement(paper_layout, vary=("offset", "yaw"))
    with pytest.raises(ValueError, match=r"bounds\['offset'\]: expected finite lo < hi"):
        dtl_jax.optimise_placement(paper_layout, bounds={"offset": (1.0, 0.5)})
    with pytest.raises(ValueError, match="speed: must be a positive"):
        dtl_jax.optimise_placement(paper_layout, speed=-1.0)
    with pytest.raises(ValueError, match="window: must be a positive"):
        dtl_jax.max_line_speed(paper_layout, 0.0)
    with pytest.raises(ValueError, match=r"starts: expected an int or a finite \(S, 2\) array"):
        dtl_jax.optimise_placement(paper_layout, starts=np.zeros((3, 1)))
    with pytest.raises(ValueError, match="longer than the reach ball"):
        dtl_jax.max_line_speed(paper_layout, 5.0)


def test_placement_layout_geometry(paper_layout):
    """placement_line's line equals the saved layout's: same foot, b and n (numpy and jax)."""
    lay = optimise.placement_layout(paper_layout, {"offset": 0.8, "direction": 0.3})
    c = lay.conveyor
    np.testing.assert_allclose(c.direction, [np.cos(0.3), np.sin(0.3), 0.0], atol=1e-15)
    np.testing.assert_allclose(c.normal, [-np.sin(0.3), np.cos(0.3), 0.0], atol=1e-15)
    np.testing.assert_allclose(c.foot, 0.8 * np.array(c.normal), atol=1e-15)
    fr = optimise.frame_of(paper_layout, jnp.float64)
    foot, b, n = optimise.placement_line(fr, jnp.array([0.8, 0.0, 0.3, 0.0]))
    np.testing.assert_allclose(np.asarray(foot), c.foot, atol=1e-15)
    np.testing.assert_allclose(np.asarray(b), c.direction, atol=1e-15)
    # Height moves the origin along the plane's upward normal (against gravity: +z here). On the
    # SCARA, which holds z (b0 = y, n0 = x, so b0 x n0 = -z, turned against gravity: h = +z); the
    # planar arm's tool stays at z = 0, so a belt raised off its plane is refused.
    scara = dtl_jax.load_layout(LAYOUTS / "scara_conveyor.toml")
    up = optimise.placement_layout(scara, {"height": 0.05})
    np.testing.assert_allclose(up.conveyor.origin, [0.0, 0.0, 0.30], atol=1e-15)
    with pytest.raises(dtl_jax.LayoutError, match="puts the line at z = 0.25 m, but the tool is at z = 0 m"):
        optimise.placement_layout(paper_layout, {"height": 0.25})
    # Pitch tilts b toward that normal; the normal keeps the yaw's turn; the planar arm holds
    # x, y only, so its belt may not tilt.
    tilt = optimise.placement_layout(scara, {"direction": 0.3, "pitch": 0.2}).conveyor
    np.testing.assert_allclose(tilt.direction, [np.cos(0.2) * np.sin(0.3), np.cos(0.2) * np.cos(0.3), np.sin(0.2)], atol=1e-15)
    np.testing.assert_allclose(tilt.normal, [np.cos(0.3), -np.sin(0.3), 0.0], atol=1e-15)
    with pytest.raises(dtl_jax.LayoutError, match="along z, which robot.task"):
        optimise.placement_layout(paper_layout, {"direction": 0.3, "pitch": 0.2})


def test_varying_an_offset_off_the_planar_arms_plane_is_refused(paper_layout):
    """A layout whose normal leaves the planar arm's plane loads at offset 0 (the line lies in
    the plane); varying its offset would move the belt above the plane, where the search saw the
    in-plane DTL (2.692 m at 0.5, 1 and 3 m above, gradient 0). Refused, as a layout at such an
    offset is."""
    up = paper_layout.with_conveyor(normal=[0.0, 0.0, 1.0], offset=0.0)
    assert dtl_jax.dtl_length(up) > 0
    with pytest.raises(ValueError, match=r"vary: offset \(it moves the belt along \[0.0, 0.0, 1.0\]\) moves the part along z"):
        optimise.placement_objective(up, vary=("offset",))
    optimise.placement_objective(paper_layout, vary=("offset",))  # in the plane: allowed


def test_cli_optimise_writes_layout_figure_and_json(paper_layout, tmp_path, capsys):
    import json

    from dtl_jax import cli

    lay = str(paper_layout.source)
    out, fig, js = tmp_path / "best.toml", tmp_path / "best.png", tmp_path / "best.json"
    args = ["optimise", lay, "--speed", "0.4", "--vary", "offset,direction", "--bounds", "offset=-2.5:2.5", "--starts", "8", "--steps", "6"]
    assert cli.main(args + ["--out", str(out), "--figure", str(fig), "--json", str(js)]) == 0
    assert "best: offset" in capsys.readouterr().out
    data = json.loads(js.read_text())
    best = dtl_jax.load_layout(out)
    assert [list(i) for i in dtl_jax.dynamic_tracking_line(best)] == data["dtl"]
    assert data["dtl_length"] > 0 and data["units"]["offset"] == "m" and data["units"]["direction"] == "rad"
    assert np.asarray(data["history"]["value"]).shape == (8, 7)
    assert fig.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # Bad input: one line on stderr, exit code 2, nothing written.
    bad = tmp_path / "bad.toml"
    assert cli.main(["optimise", lay, "--vary", "offset,yaw", "--out", str(bad)]) == 2
    assert "--vary: unknown parameter 'yaw'" in capsys.readouterr().err
    assert cli.main(["optimise", lay, "--bounds", "offset=2", "--out", str(bad)]) == 2
    assert cli.main(["optimise", lay, "--speed", "-1", "--out", str(bad)]) == 2
    assert not bad.exists()


def test_the_longest_interval_objective_against_the_closed_form(paper_layout, objective):
    """objective="longest" (the same compiled program: a traced flag): at offset 0.7, v = 0.7
    DTL(v) is two intervals (CASES[3]); the objective is the longer one's length, against the
    closed form's DTL (``twolink_reference.dtl_reference``), and its gradient matches central
    differences; "total" stays the sum."""
    from twolink_reference import dtl_reference

    longest = optimise.placement_objective(paper_layout, VARY, bounds={"offset": (-2.5, 2.5)}, objective="longest")
    v = CASES[3][2]
    # Rows: the case, then +-H in the offset, then copies: the module's 8 placements (its program).
    theta = np.array([CASES[3][:2]] * len(CASES)) + np.array([[0.0, 0.0], [H, 0.0], [-H, 0.0]] + [[0.0, 0.0]] * (len(CASES) - 3))
    ref = dtl_reference(TwoLink(), CASES[3][0], v)
    assert len(ref) == 2
    ev, tot = longest(theta, v), objective(theta, v)
    # Roots bisected to ~1e-12 m on both sides (the search's 32 steps from a 8 mm grid; the
    # reference's 80 steps from 1 mm).
    np.testing.assert_allclose(ev.objective[0], max(b - a for a, b in ref), atol=1e-9)
    np.testing.assert_allclose(tot.objective[0], sum(b - a for a, b in ref), atol=1e-9)
    assert ev.objective[0] == ev.longest[0] < ev.length[0]
    fd = (ev.objective[1] - ev.objective[2]) / (2 * H)
    assert abs(ev.gradient[0, 0] - fd) < 1e-6 and abs(ev.gradient[0, 0]) > 0.1
    with pytest.raises(ValueError, match="objective: expected one of"):
        optimise.placement_objective(paper_layout, VARY, objective="mean")


def test_the_longest_interval_and_the_window_end_at_a_joint_stop(tmp_path):
    """q1's range [-pi, pi] on the line x = -1.3 along y: every point passes its own range check,
    but q1 reaches pi at lam* ~ -0.93, splitting DTL(0.4) (``tracking``'s test of it). The
    longest interval is the right one (lam*, its end), against the closed form; a window of
    2.6 m fits the whole GTL (3.04 m) but neither piece (0.59, 2.45 m): its speed is 0; one of
    2.0 m fits the right piece, at the speed of its slowest point (the closed form's dense grid)."""
    from conftest import q1_opened_layout
    from twolink_reference import dtl_reference, q1_level_on_x_line

    lay = q1_opened_layout(tmp_path, -np.pi, np.pi)
    f = optimise.placement_objective(lay, ["offset"], bounds={"offset": (-2.5, 2.5)}, objective="longest")
    free = TwoLink(q_lo=(-10.0, 0.0), q_hi=(10.0, 4 * np.pi / 5))  # vbar of the same line, rotated (symmetric arm)
    (_, d_hi), = dtl_reference(free, 1.3, 0.4)
    cut = q1_level_on_x_line(np.pi)
    theta = np.full((1, 1), -1.3)
    np.testing.assert_allclose(f(theta, 0.4).objective[0], d_hi - cut, atol=1e-9)
    assert f(theta, 0.4, window=2.6).window_speed[0] == 0.0
    b = np.array([1.0, 0.0])
    lam = np.arange(cut, np.sqrt(4 - 1.3**2), 1e-3)
    vbar = np.array([1 / free.eps(np.array([x, 1.3]), b)[0] for x in lam])
    k = int(round(2.0 / 1e-3))
    ref = sliding_window_view(vbar, k + 1).min(-1).max()
    # The search grid's 8 mm spacing: its windows start and end up to a cell off the reference's
    # 1 mm ones, where vbar falls ~1 m/s per m at the DTL's ends (measured 0.0045 m/s off; the
    # window across the stop read 0.765).
    np.testing.assert_allclose(f(theta, 0.4, window=2.0).window_speed[0], ref, atol=0.01)


def test_bounds_for_parameters_not_varied_are_accepted_by_the_api(paper_layout):
    """A full ``default_bounds`` dict with one bound changed (the natural way to adjust one) is
    accepted: only the varied parameters' bounds are used (the CLI refuses a --bounds entry for
    a parameter not in --vary: there it can only be a slip)."""
    b = optimise.default_bounds(paper_layout)
    b["offset"] = (0.5, 2.0)
    f = optimise.placement_objective(paper_layout, VARY, bounds=b)  # height and pitch not varied
    assert np.all(np.isfinite(f(np.array([[1.3, 0.0]] * len(CASES)), 0.4).objective))  # 8 rows: the module's program


@pytest.mark.xdist_group("scara")  # one worker compiles the SCARA's programs
def test_scara_gradient_against_differences_of_the_dtl():
    """The SCARA (a slide joint: on a horizontal line its f_lamlam is 0 everywhere, where
    sqrt(|f_lamlam| / A) has an infinite derivative): the placement gradient is finite and equals
    central differences of ``dynamic_tracking_line`` lengths. It was 0 (a NaN masked away) at the
    first two placements, so the search never left its start there; at the third only the
    joint-range end counted (+0.60 against -0.51)."""
    lay = dtl_jax.load_layout(LAYOUTS / "scara_conveyor.toml")
    vary, v = ("offset", "direction"), 0.5
    f = optimise.placement_objective(lay, vary)
    theta = np.array([[0.5, 0.0], [0.531, -0.335], [0.45, 1.2]])
    ev = f(theta, v)

    def length(p):
        return sum(b - a for a, b in dtl_jax.dynamic_tracking_line(optimise.placement_layout(lay, dict(zip(vary, p))), v))

    for k, p in enumerate(theta):
        # The search's roots (32 bisection steps from its grid) against the query's (52 steps).
        assert abs(ev.length[k] - length(p)) < 1e-9
        fd = [(length(p + e) - length(p - e)) / (2 * H) for e in np.eye(2) * H]
        np.testing.assert_allclose(ev.gradient[k], fd, rtol=1e-6, atol=1e-6)
    assert np.all(np.abs(ev.gradient[:, 0]) > 0.4)  # not trivially zero


# 50 s of compiling; the same code in the default run: the minimiser at targets beyond the 3R's
# reach (test_ik.py::test_nearest_reachable_on_a_planar_3r_against_an_independent_minimiser) and
# the envelope gradient built on it (test_surrogate_beyond_reach_is_the_distance_and_its_derivative).
@pytest.mark.slow
@pytest.mark.xdist_group("planar3r")
def test_planar_3r_surrogate_beyond_reach_against_differences():
    """The UR5e's planar 3R (task x, y, rz): beyond reach the gradient equals central
    differences of the objective (Gauss-Newton's stalled minimum put the direction component
    60% off at the verifier's offset 1.1). Tolerance as SURROGATE_GRAD_TOL."""
    lay = dtl_jax.load_layout(LAYOUTS / "ur5e_planar3r_conveyor.toml")
    f = optimise.placement_objective(lay, VARY)
    theta = np.array([[1.1, 0.0], [1.05, 0.4], [-1.2, 0.3], [1.3, -0.7]])
    g, (fd,), ev, _ = central_differences(f, theta, (H,), speed=0.25)
    assert np.all(ev.length == 0) and np.all(ev.objective < -lay.robot.reach)
    np.testing.assert_allclose(g, fd, rtol=0, atol=SURROGATE_GRAD_TOL)


#: The in-GTL surrogate's and the window speed's gradients against central differences at two
#: steps (1e-4, 2e-4; their agreement to GRID_FD_TOL shows no kink within the step): the margin
#: and vbar are computed from Newton-converged q to ~1e-13, so rounding ~1e-13 / 1e-4 = 1e-9;
#: truncation h^2 f'''/6 was 1.4e-6 at h = 1e-3, so ~6e-8 at 2e-4. Leaving out the grid's motion
#: was 8e-5 off.
GRID_FD_TOL = 2e-7


def test_grid_motion_and_a_reached_target_in_the_gradients_on_the_rrr(tmp_path):
    """The yaw-pitch-pitch RRR, all four placement parameters. Row 0: the line's search grid is
    centred on the base's projection, so it moves with the height and pitch: the surrogate's best
    grid point (DTL(5 m/s) empty, inside the GTL) and the window's slowest one move along the
    line with it. Their derivatives must include that motion (left out: 1.9e-3 and 4.6e-3 off).
    Row 1: a line the seed's branch reaches only out of q2's range (GTL empty) but the other
    shoulder reaches within the ranges: the distance to the reachable set is 0 all about it,
    the objective is -reach and flat, and its gradient must be 0 (it was e / r . de with r ~ 1e-17,
    a rounding direction: -0.98 in the offset). Tolerance as GRID_FD_TOL."""
    lay = rrr_layout(tmp_path)
    vary = ("offset", "height", "direction", "pitch")
    f = optimise.placement_objective(lay, vary)
    theta = np.array([[-0.1, -0.1, 0.2, 0.2], [0.15, 0.1, 0.2, 0.1]])
    for kw in (dict(speed=5.0), dict(speed=5.0, window=0.3)):
        # One h per call: the 18-row program of both (and of both objectives).
        g, (fd1,), ev, blocks = central_differences(f, theta, (1e-4,), **kw)
        _, (fd2,), _, _ = central_differences(f, theta, (2e-4,), **kw)
        np.testing.assert_allclose(fd1, fd2, rtol=0, atol=GRID_FD_TOL)  # no kink within the steps
        np.testing.assert_allclose(g, fd1, rtol=0, atol=GRID_FD_TOL)
        row0, row1 = blocks
        if "window" in kw:
            assert np.all(ev.window_speed[row0] > 0.1)  # the window objective
        else:
            assert np.all(ev.length[row0] == 0) and np.all(ev.surrogate[row0] > -lay.robot.reach)  # the in-GTL surrogate
        assert abs(g[0, 1]) > 1e-3 and abs(g[0, 3]) > 1e-2  # height and pitch matter
        assert np.all(ev.length[row1] == 0) and np.all(ev.surrogate[row1] == -lay.robot.reach)
        assert np.all(g[1] == 0)


#: The RRR's flat starts (vary offset, direction 0, window 0.3 m): the seed's shoulder reaches
#: these lines only with q2 past its range, the other within it, so the objective is -reach - window
#: and its gradient 0 there (test_grid_motion_and_a_reached_target_in_the_gradients_on_the_rrr).
RRR_FLAT_STARTS = [[0.3], [0.45], [0.6]]


@pytest.mark.xdist_group("rrr-restarts")
def test_stalled_starts_restart_and_reach_the_dense_grid_optimum_on_the_rrr(tmp_path, monkeypatch):
    """Every start on the RRR's flat surrogate: without restarts the search stays there (speed
    0); with them, starts that made no progress for STALL_STEPS steps are redrawn, and the
    result is at least the best window speed of a dense offset grid (the exact speed, bisected
    with dynamic_tracking_line, at the grid's best offset: a feasible placement, so a lower bound
    of the optimum). (A grid must leave out offset 0: that line meets joint 1's axis, a singular
    point no grid point lands on, so the grid's windows across it read 0.300 m/s where none
    exists.)"""
    lay = rrr_layout(tmp_path)
    kw = dict(vary=("offset",), starts=np.array(RRR_FLAT_STARTS), progress=False)
    monkeypatch.setattr(optimise, "STALL_STEPS", 10**6)
    stuck = dtl_jax.max_line_speed(lay, 0.3, steps=15, **kw)  # the same program, fewer steps
    assert stuck.restarts == 0 and stuck.speed == 0.0
    assert np.all(stuck.history["objective"] == stuck.history["objective"][:, :1])  # flat: no start moved
    monkeypatch.undo()
    res = dtl_jax.max_line_speed(lay, 0.3, steps=40, **kw)
    assert res.restarts > 0
    # The dense grid over the offsets about the best (a lower bound of the optimum whatever its
    # span; the whole bounds, -0.8 to 0.8 m, found its best there too).
    offsets = np.linspace(-0.2, -0.05, 31)
    lam = np.linspace(*dtl_jax.search_range(lay), 2048)  # the queries' grid size: their program
    profs = [dtl_jax.speed_profile(optimise.placement_layout(lay, {"offset": float(o)}), lam) for o in offsets]
    vbar = np.array([np.where(p.in_gtl, p.vbar, 0.0) for p in profs])  # (offsets, lam)
    vmin = np.array([np.where(p.in_gtl, p.vmin, np.inf) for p in profs])
    k = int(np.ceil(0.3 / (lam[1] - lam[0])))
    lo, hi = sliding_window_view(vbar, k + 1, axis=-1).min(-1), sliding_window_view(vmin, k + 1, axis=-1).max(-1)
    grid = np.where(hi <= lo, lo, 0.0).max(-1)  # each offset's best window by its slowest point
    best = optimise.placement_layout(lay, {"offset": float(offsets[np.argmax(grid)])})
    ref = optimise._window_speed(best, 0.3, 1e-6, float(grid.max()), 0.0)
    assert ref > 0.2, ref  # the reference found a window
    assert res.speed >= ref, (res.speed, ref, res.params)
    assert max(b - a for a, b in res.dtl) >= 0.3


@pytest.mark.slow  # 2 min of compiling; test_grid_motion_and_a_reached_target_in_the_gradients_on_the_rrr covers the same code
@pytest.mark.xdist_group("ur5e")
def test_grid_motion_in_the_surrogate_and_window_gradients_on_the_ur5e():
    """The line's search grid is centred on the base's projection, so it moves with the height
    and pitch: the surrogate's best grid point (DTL(5 m/s) empty) and the window's slowest one
    move along the line with it. Their derivatives must include that motion: at fixed lam the
    height and pitch components were 4% off (-2.1069e-3 against -2.0255e-3)."""
    lay = dtl_jax.load_layout(LAYOUTS / "ur5e_conveyor.toml")
    vary = ("offset", "height", "direction", "pitch")
    f = optimise.placement_objective(lay, vary)
    theta = np.array([[0.45, 0.1, 0.2, 0.1]])  # the verifier's (asymmetric; kinks lie close by elsewhere)
    for kw in (dict(speed=5.0), dict(speed=5.0, window=0.3)):
        # One h per call: the 9-row program of both (and of both objectives).
        g, (fd1,), ev, blocks = central_differences(f, theta, (1e-4,), **kw)
        _, (fd2,), _, _ = central_differences(f, theta, (2e-4,), **kw)
        if "window" in kw:
            assert np.all(ev.window_speed[[b.start for b in blocks]] > 0)  # the window objective, at theta's rows
        else:
            assert np.all(ev.length == 0) and np.all(ev.objective > -lay.robot.reach)  # the in-GTL surrogate
        np.testing.assert_allclose(fd1, fd2, rtol=0, atol=GRID_FD_TOL)  # no kink within the steps
        np.testing.assert_allclose(g, fd1, rtol=0, atol=GRID_FD_TOL)
        assert np.all(np.abs(g[:, 1]) > 1e-3) and np.all(np.abs(g[:, 3]) > 1e-3)  # height and pitch matter
