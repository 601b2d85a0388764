"""The exact gravity band (beyond Theorem 2): a vertical two-link arm whose gravity torque exceeds
its limit on part of the line, against the closed form solved directly for u = v^2."""

import numpy as np
import pytest

import dtl_jax
from twolink_reference import TwoLink, speed_band

#: One pytest-xdist worker for the module: its tests share one robot, so one compile.
pytestmark = pytest.mark.xdist_group("gravity")

# Paper-sized links, vertical: joint axes along -y so the arm moves in the x-z plane under gravity.
MJCF = """
<mujoco>
  <compiler angle="radian"/>
  <option gravity="0 0 -9.81"/>
  <worldbody>
    <body name="l1">
      <joint name="a" type="hinge" axis="0 -1 0" range="-3.1 3.1"/>
      <inertial pos="0.5 0 0" mass="1" diaginertia="1e-10 1e-10 1e-10"/>
      <body name="l2" pos="1 0 0">
        <joint name="b" type="hinge" axis="0 -1 0" range="0.01 3.0"/>
        <inertial pos="0.5 0 0" mass="1" diaginertia="1e-10 1e-10 1e-10"/>
        <site name="tool" pos="1 0 0"/>
      </body>
    </body>
  </worldbody>
</mujoco>
"""
LAYOUT = """
name = "vertical-2link"
[robot]
mjcf = "arm.xml"
site = "tool"
task = ["x", "z"]
[limits]
velocity = [3.0, 3.0]
acceleration = [12.0, 12.0]
torque = [12.0, 6.0]
[conveyor]
origin = [0.0, 0.0, 0.0]
direction = [1.0, 0.0, 0.0]
normal = [0.0, 0.0, 1.0]
offset = {offset}
speed = 0.5
[ik]
seed = [-0.9, 1.5]
"""
REF = TwoLink(q_lo=(-3.1, 0.01), q_hi=(3.1, 3.0), vel=(3.0, 3.0), acc=(12.0, 12.0), tau=(12.0, 6.0), gravity=9.81)
#: Same formulas, different arrangement (ours divides the room by |h|): rounding only.
RTOL = 1e-9


@pytest.fixture(scope="module")
def layouts(tmp_path_factory):
    d = tmp_path_factory.mktemp("vertical")
    (d / "arm.xml").write_text(MJCF)
    out = {}
    for off in (-0.6, -1.2):
        p = d / f"l{off}.toml"
        p.write_text(LAYOUT.format(offset=off))
        out[off] = dtl_jax.load_layout(p)
    return out


@pytest.mark.parametrize("offset", [-0.6, -1.2])
def test_band_matches_closed_form(layouts, offset):
    lay = layouts[offset]
    lam = np.linspace(-2.0, 2.0, 801)
    prof = dtl_jax.speed_profile(lay, lam)
    b = np.array([1.0, 0.0])
    n_band = n_empty = 0
    for i, x in enumerate(lam):
        ref = speed_band(REF, np.array([x, offset]), b)
        if not prof.in_gtl[i]:
            assert REF.ik(np.array([x, offset])) is None or not REF.in_gtl(REF.ik(np.array([x, offset])))
            continue
        if ref is None:
            n_empty += 1
            assert prof.vbar[i] == 0 and np.isinf(prof.vmin[i]) and np.isinf(prof.eps[i])
            continue
        assert prof.vbar[i] == pytest.approx(ref[1], rel=RTOL)
        assert prof.vmin[i] == pytest.approx(ref[0], rel=RTOL, abs=1e-12)
        n_band += ref[0] > 0
    # The case is not trivial: somewhere the arm cannot hold still yet can track (a band), and
    # somewhere no speed works at all.
    assert n_band > 10 and n_empty > 10
    assert not np.any(np.isnan(prof.vmin)) and not np.any(np.isnan(prof.vbar))


def test_dtl_uses_the_band(layouts):
    """DTL(v) = {v_min <= v <= vbar}: slow speeds lose the stretch where only a band is feasible."""
    offset = -0.6
    lay = layouts[offset]
    lam = np.linspace(-2.0, 2.0, 4001)
    # The band from the closed form (GTL membership and [v_min, vbar]) at every grid point.
    band = np.full((lam.size, 2), np.nan)
    for i, x in enumerate(lam):
        q = REF.ik(np.array([x, offset]))
        ref = speed_band(REF, np.array([x, offset]), np.array([1.0, 0.0])) if q is not None and REF.in_gtl(q) else None
        if ref is not None:
            band[i] = ref
    for v in (0.3, 0.8):
        got = dtl_jax.dynamic_tracking_line(lay, v)
        inside = (band[:, 0] <= v) & (band[:, 1] >= v)  # NaN (out of the GTL, or no speed) compares False
        # Every grid point inside is in an interval, and every point outside is not (up to the grid).
        covered = np.zeros_like(inside)
        for a, c in got:
            covered |= (lam >= a - 1e-9) & (lam <= c + 1e-9)
        assert np.array_equal(covered, inside), v
    # Not trivial: at 0.3 m/s some points fast enough for vbar are too slow for v_min.
    assert np.sum((band[:, 1] >= 0.3) & (band[:, 0] > 0.3)) > 10


def test_an_empty_dtl_below_v_min_says_the_line_is_too_slow(tmp_path, capsys):
    """Torques of 6 and 3 N m cannot hold the vertical arm still anywhere on the line at -0.6 m:
    every GTL point needs some speed (v_min > 1.7 m/s by the closed form). dtl at 0.5 m/s: []
    and a note naming the smallest v_min, against the closed form's on a dense grid."""
    import json
    import re

    from dtl_jax import cli

    (tmp_path / "arm.xml").write_text(MJCF)
    p = tmp_path / "weak.toml"
    p.write_text(LAYOUT.format(offset=-0.6).replace("torque = [12.0, 6.0]", "torque = [6.0, 3.0]"))
    weak = TwoLink(q_lo=REF.q_lo, q_hi=REF.q_hi, vel=REF.vel, acc=REF.acc, tau=(6.0, 3.0), gravity=9.81)
    lam = np.linspace(-2.0, 2.0, 8001)
    vmin = []
    for x in lam:
        q = weak.ik(np.array([x, -0.6]))
        band = speed_band(weak, np.array([x, -0.6]), np.array([1.0, 0.0])) if q is not None and weak.in_gtl(q) else None
        if band is not None:
            vmin.append(band[0])
    assert min(vmin) > 1.7
    assert cli.main(["dtl", str(p), "--speed", "0.5"]) == 0
    out, err = capsys.readouterr()
    assert json.loads(out)["dtl"] == [] and json.loads(out)["gtl"] != []
    m = re.fullmatch(r"dtl-jax: note: DTL\(0.5\) is empty: on the GTL v_min is at least (\S+) m/s \(at lam = \S+ m\): slower, the torques cannot hold the part against gravity\n", err)
    assert m, err
    # The search grid (2 mm) against the dense one (0.5 mm): v_min's minimum sampled to ~1e-2.
    assert abs(float(m.group(1)) - min(vmin)) < 2e-2, (m.group(1), min(vmin))


def test_the_cli_says_when_gravity_alone_overloads_a_joint_everywhere(tmp_path, capsys):
    """With limits of 0.2 and 0.1 N m the arm cannot hold itself at any point of the line (the
    closed form: some joint's |g| exceeds its limit everywhere), so v-bar = 0 and v_min = inf on
    the whole GTL. The note said "vbar is at most 0 m/s"; it now says that holding the arm needs
    more torque than a limit, and where the overload is least (lam, joint, |g|: the closed form's)."""
    import re

    from dtl_jax import cli

    (tmp_path / "arm.xml").write_text(MJCF)
    p = tmp_path / "weakest.toml"
    p.write_text(LAYOUT.format(offset=-0.6).replace("torque = [12.0, 6.0]", "torque = [0.2, 0.1]"))
    tau = np.array([0.2, 0.1])
    lam = np.linspace(-2.0, 2.0, 8001)
    load = {}
    for x in lam:
        q = REF.ik(np.array([x, -0.6]))
        if q is not None and REF.in_gtl(q):
            load[x] = np.max(np.abs(REF.grav(q)) / tau)
    assert min(load.values()) > 1  # overloaded everywhere
    assert cli.main(["dtl", str(p)]) == 0
    err = capsys.readouterr().err
    m = re.fullmatch(r"dtl-jax: note: DTL\(0.5\) is empty: no speed is feasible on the GTL: holding the arm against gravity needs more torque than a limit at every point "
                     r"\(at best, lam = (\S+) m, joint '(\w)' needs (\S+) of its (\S+) N m or N\)\n", err)
    assert m, err
    x, joint, g, limit = float(m.group(1)), m.group(2), float(m.group(3)), float(m.group(4))
    q = REF.ik(np.array([x, -0.6]))
    k = "ab".index(joint)
    # The printed values (4 digits) are the closed form's at the printed lam, and that lam is
    # where the overload is least (45 times joint b's limit there), to the 4 digits printed.
    assert limit == tau[k] and abs(g - abs(REF.grav(q)[k])) <= 1e-3 * g
    assert np.max(np.abs(REF.grav(q)) / tau) == pytest.approx(min(load.values()), rel=1e-3)
