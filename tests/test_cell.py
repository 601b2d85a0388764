"""The workcell drawing's numbers (plots.cell_geometry): the arm drawn from MuJoCo C's body
positions holds the tool on the belt at the DTL's ends and middle, its links are the MJCF's, and
the stretches are the GTL and DTL(v); the CLI's draw writes the figure."""

import numpy as np
import pytest

import dtl_jax
from conftest import LAYOUTS, drawn_axes
from dtl_jax import cli
from dtl_jax.plots import cell_geometry

#: The poses are IK solutions (Newton's residual below ~1e-13 m in float64) evaluated again by
#: mj_kinematics: the tool is on the belt to ~1e-12 m.
ON_BELT = 1e-9


@pytest.mark.parametrize("name", ["paper_2link", "ur5e_conveyor"])
def test_the_drawn_arm_holds_the_tool_on_the_belt(name):
    lay = dtl_jax.load_layout(LAYOUTS / f"{name}.toml")
    geo = cell_geometry(lay)
    assert geo["dtl"] == dtl_jax.dynamic_tracking_line(lay) and geo["gtl"] == dtl_jax.geometric_tracking_line(lay)
    assert len(geo["chains"]) == 3 and geo["dtl"]
    lo, hi = geo["dtl"][0][0], geo["dtl"][-1][1]
    np.testing.assert_allclose(geo["lam"], [lo, 0.5 * (lo + hi), hi], atol=1e-5)
    c = lay.conveyor
    for lam, chain in zip(geo["lam"], geo["chains"]):
        on_line = np.asarray(c.origin) + c.offset * np.asarray(c.normal) + lam * np.asarray(c.direction)
        np.testing.assert_allclose(chain[-1], on_line, atol=ON_BELT)
    F = geo["frame"]
    np.testing.assert_allclose(F @ F.T, np.eye(3), atol=1e-12)
    if name == "paper_2link":
        # Table I: l1 = l2 = 1 m from the first joint at the origin.
        for chain in geo["chains"]:
            np.testing.assert_allclose(np.linalg.norm(np.diff(chain, axis=0), axis=1), [1.0, 1.0], atol=1e-12)
            np.testing.assert_allclose(chain[0], [0.0, 0.0, 0.0], atol=1e-15)


def test_a_line_beyond_reach_draws_the_belt_and_no_arm():
    lay = dtl_jax.load_layout(LAYOUTS / "paper_2link.toml").with_conveyor(offset=2.5)
    geo = cell_geometry(lay)
    assert geo["gtl"] == [] and geo["dtl"] == [] and geo["chains"] == []
    fig = dtl_jax.plot_cell(lay)
    assert len(fig.axes) == 2


def test_draw_writes_the_figure(tmp_path, capsys):
    out = tmp_path / "cell.png"
    assert cli.main(["draw", str(LAYOUTS / "paper_2link.toml"), "--speed", "0.7", "--out", str(out)]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.stat().st_size > 20_000
    assert "note" not in capsys.readouterr().err
    # A speed no point allows: the figure has no DTL, and draw says why, as profile and dtl do
    # (the paper line's vbar peaks near 1.01 m/s, at its middle: Fig. 2).
    assert cli.main(["draw", str(LAYOUTS / "paper_2link.toml"), "--speed", "5", "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert "dtl-jax: note: DTL(5) is empty: on the GTL vbar is at most 1.01" in err and "at the 2048 grid points" in err, err


def test_with_a_dtl_in_pieces_the_poses_are_in_its_longest_interval():
    """Offset 0.3 m: the paper arm's DTL(0.4) is two intervals with a gap over the base (where
    q2 would leave its range). The drawn poses are the longer interval's ends and middle, each
    in the GTL by the closed form (``twolink_reference``), not a middle pose in the gap."""
    from twolink_reference import TwoLink

    lay = dtl_jax.load_layout(LAYOUTS / "paper_2link.toml").with_conveyor(offset=0.3)
    geo = cell_geometry(lay)
    assert len(geo["dtl"]) == 2
    a, z = max(geo["dtl"], key=lambda iv: iv[1] - iv[0])
    assert a <= geo["lam"][0] < geo["lam"][1] < geo["lam"][2] <= z
    arm = TwoLink()
    for lam, chain in zip(geo["lam"], geo["chains"]):
        np.testing.assert_allclose(chain[-1][:2], [lam, 0.3], atol=1e-9)  # the tool on the belt
        assert arm.in_gtl(arm.ik(np.array([lam, 0.3])))


@pytest.mark.parametrize("radius", [0.3, 1000.0], ids=["turntable", "1-km-arc"])
def test_an_arc_is_drawn_from_its_centre_or_from_the_first_joint_where_the_centre_is_far(radius):
    """The bundled turntable (r = 0.3 m, centre 0.75 m out) is drawn in its plane from the centre;
    a 1 km arc past the same SCARA (centre 1000.45 m out) from the first joint, so that the ticks
    read the view's own numbers (they read 1000.15 m with a "+1e3" offset text over the axis
    label before; plot_regions': tests/test_arc.py). Either way the drawn tool is on the arc at the poses' lam."""
    lay = dtl_jax.load_layout(LAYOUTS / "scara_turntable.toml")
    if radius != 0.3:
        lay = lay.with_conveyor(radius=radius, centre=[0.45 + radius, 0.0, 0.25])
    c = lay.conveyor
    geo = cell_geometry(lay)
    far = np.linalg.norm(np.asarray(c.centre) - lay.robot.base) > 10 * lay.robot.reach
    assert far == (radius > 1)
    np.testing.assert_array_equal(geo["origin"], lay.robot.base if far else c.centre)
    e1, e2 = np.asarray(c.start), np.cross(c.axis, c.start)
    for lam, chain in zip(geo["lam"], geo["chains"]):
        t = lam / radius
        np.testing.assert_allclose(chain[-1], np.asarray(c.centre) + radius * (np.cos(t) * e1 + np.sin(t) * e2), atol=ON_BELT)
    for ax in drawn_axes(dtl_jax.plot_cell(lay), 2.0):  # the view's own numbers
        assert ax.get_xlabel().endswith(", from the first joint") == far
