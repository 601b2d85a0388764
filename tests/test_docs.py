"""The layout study in docs/ runs on the current code, and its numbers are the paper's arm's."""

import importlib.util

import numpy as np
import pytest

import dtl_jax
from conftest import ROOT

#: Beside test_optimise: the study's placement search and its 64 x 1024 map run the programs
#: that module compiles.
pytestmark = pytest.mark.xdist_group("optimise")


def test_layout_study_runs_and_exports(tmp_path):
    spec = importlib.util.spec_from_file_location("layout_study", ROOT / "docs" / "layout_study.py")
    study = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(study)
    out = study.main(tmp_path)

    for name in ("profile.png", "contour.png", "placement.png", "best.toml", "sweep.npz", "summary.json"):
        assert (tmp_path / name).stat().st_size > 0, name
    # The paper's line (d = 1.3): the GTL is |p| <= 2, lam = +-sqrt(4 - d^2) (eq. (38)).
    ((a, b),) = out["gtl_m"]
    assert b == pytest.approx(np.sqrt(4 - 1.3**2), abs=1e-8) and a == pytest.approx(-b, abs=1e-8)
    # The search beats the layout's own line and the map's best row (to the map's spacing: its
    # lam step 4 mm at each of two ends, its offsets 22 mm apart).
    assert out["best_dtl_length_m"] > sum(y - x for x, y in out["dtl_m"])
    assert out["best_dtl_length_m"] >= out["map_best_dtl_length_m"] - 2 * 4.0 / 1023
    best = dtl_jax.load_layout(tmp_path / "best.toml")
    np.testing.assert_allclose(dtl_jax.dynamic_tracking_line(best, 0.4), out["best_dtl_m"], atol=1e-9)
    s = dtl_jax.load_sweep(tmp_path / "sweep.npz")
    assert s.shape == (1, 1, 64, 1024) and s.meta["layout"] == "paper-2link"
