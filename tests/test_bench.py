"""The benchmark's peers are independent implementations of eps (MuJoCo C, Pinocchio, MuJoCo's
batch engine, closed-form NumPy): at the same points they must agree with dtl_jax's sweep, or the
speed table in BENCHMARKS.md compares different computations."""

import pytest

from dtl_jax import bench

from conftest import LAYOUTS

#: The loop and batch peers take f_lam, f_lamlam by central differences with step ``FD_STEP``
#: (1e-3 m): truncation O(h^2) times the IK map's higher derivatives, ~1e-6 relative on these
#: arms (2.0e-6 to 3.4e-5 in BENCHMARKS.md, float32 included). The closed form is exact (float64).
FD_REL = 1e-4
CLOSED_FORM_REL = 1e-9


@pytest.mark.parametrize("layout, peers", [
    ("paper_2link.toml", ("mujoco-c-loop", "pinocchio-loop", "mujoco-batch", "numpy-closed-form")),
    # 55 s of compiling the UR5e's sweep; the two-link case runs the same bench code and peers, and
    # test_six_axis.py holds the UR5e's path terms to MuJoCo C's differences in the default run.
    pytest.param("ur5e_conveyor.toml", ("mujoco-c-loop", "mujoco-batch"), marks=pytest.mark.slow),
], ids=["two-link", "ur5e"])
def test_every_peer_computes_dtl_jaxs_eps(layout, peers, tmp_path):
    out = tmp_path / "table.md"
    rows = bench.run([LAYOUTS / layout], sizes=[2000], peers=peers, out=out)
    ours = [r for r in rows if r["method"].startswith("dtl_jax")]
    assert len(ours) == 1 and ours[0]["points"] == 2000 and ours[0]["points_per_s"] > 0
    assert "float64" in ours[0]["method"]  # conftest enables x64: the reference precision
    got = {r["method"]: r for r in rows if not r["method"].startswith("dtl_jax")}
    assert set(got) == set(peers)
    for name, r in got.items():
        tol = CLOSED_FORM_REL if name == "numpy-closed-form" else FD_REL
        # nan would mean no point finite in both: the problem lies inside the GTL, so that fails too.
        assert r["rel_diff"] < tol, (name, r["rel_diff"])
        assert r["seconds"] > 0
    table = out.read_text()
    assert sum(line.startswith("| ") for line in table.splitlines()) == 1 + len(rows)  # header, one row per method
    for name in peers:
        assert f"| {name} " in table
