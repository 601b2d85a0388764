"""Every command's bad input: exit code 2, one line on stderr naming the culprit and what is
allowed, no traceback, nothing written, and all of it found before any computation."""

import json

import pytest

from conftest import LAYOUTS
import dtl_jax
from dtl_jax import cli

LAY = str(LAYOUTS / "paper_2link.toml")
TURNTABLE = str(LAYOUTS / "scara_turntable.toml")

# (arguments, text the message must contain); {tmp} is the test's directory. Every output path
# is under {tmp}/out, which must stay empty.
CASES = [
    (["profile", "{tmp}/missing.toml", "--out", "{tmp}/out/p.png"], "missing.toml"),
    (["profile", LAY, "--speed", "-1", "--out", "{tmp}/out/p.png"], "--speed -1.0: must be a positive finite number [m/s]"),
    (["profile", LAY, "--speed", "inf", "--out", "{tmp}/out/p.png"], "--speed inf"),
    (["profile", LAY, "--offset", "nan", "--out", "{tmp}/out/p.png"], "--offset nan: must be a finite number [m]"),
    (["profile", LAY, "--points", "1", "--out", "{tmp}/out/p.png"], "--points 1: from 2 to 1e+08"),
    (["profile", LAY, "--out", "{tmp}/out"], "is a directory"),
    (["profile", LAY, "--out", "{tmp}/file/p.png"], "cannot create the directory"),
    (["contour", LAY, "--offsets", "1:0:5", "--out", "{tmp}/out/c.png"], "A < B"),
    (["contour", LAY, "--lam=-2:2", "--out", "{tmp}/out/c.png"], "--lam '-2:2': expected A:B:N"),
    (["contour", LAY, "--lam", "-2:2", "--out", "{tmp}/out/c.png"], "--lam '-2:2': expected A:B:N"),  # a negative value after a space
    (["contour", LAY, "--out", "{tmp}/out/c.png", "--npz", "{tmp}/file/c.npz"], "--npz"),
    (["dtl", LAY, "--speed", "0"], "--speed 0.0"),
    (["dtl", LAY, "--offset", "inf"], "--offset inf"),
    (["sweep", LAY, "--directions", "1,0", "--out", "{tmp}/out/s.npz"], "--directions '1,0': expected 'x,y,z;x,y,z;...'"),
    (["sweep", LAY, "--directions", "-1,0", "--out", "{tmp}/out/s.npz"], "--directions '-1,0': expected"),
    (["sweep", LAY, "--directions", "0,1,0", "--out", "{tmp}/out/s.npz"], "--directions[0] is parallel to the layout's conveyor.normal"),
    # An arc's axes in the flags' words (they said "offsets: ...", the API's argument).
    (["sweep", TURNTABLE, "--offsets", "0:0.6:7", "--out", "{tmp}/out/s.npz"], "--offsets: an arc's radii must be > 0"),
    (["contour", TURNTABLE, "--offsets", "0:0.6:7", "--out", "{tmp}/out/c.png"], "--offsets: an arc's radii must be > 0"),
    (["sweep", TURNTABLE, "--directions", "0,1,0", "--out", "{tmp}/out/s.npz"], "--directions: an arc conveyor has none to sweep"),
    (["sweep", LAY, "--directions", "2,0,0", "--out", "{tmp}/out/s.npz"], "unit vector"),
    (["sweep", LAY, "--origins", "0,0,nan", "--out", "{tmp}/out/s.npz"], "--origins"),
    (["sweep", LAY, "--lam=2:1:5", "--out", "{tmp}/out/s.npz"], "A < B"),
    (["sweep", LAY, "--chunk-points", "0", "--out", "{tmp}/out/s.npz"], "--chunk-points must be >= 1"),
    # An empty value (a script's unset variable) is refused, not taken as the default.
    (["sweep", LAY, "--directions", "", "--out", "{tmp}/out/s.npz"], "--directions '': expected 'x,y,z;x,y,z;...'"),
    (["sweep", LAY, "--origins", "", "--out", "{tmp}/out/s.npz"], "--origins '': expected"),
    (["sweep", LAY, "--offsets", "", "--out", "{tmp}/out/s.npz"], "--offsets '': expected A:B:N"),
    (["contour", LAY, "--lam", "", "--out", "{tmp}/out/c.png"], "--lam '': expected A:B:N"),
    (["sweep", LAY, "--out", "{tmp}/file/s.npz"], "cannot create the directory"),
    (["optimise", LAY, "--vary", "offset,yaw", "--out", "{tmp}/out/b.toml"], "--vary: unknown parameter 'yaw'; allowed for a line: offset, height, direction, pitch"),
    (["optimise", LAY, "--bounds", "offset=2", "--out", "{tmp}/out/b.toml"], "--bounds 'offset=2': expected NAME=LO:HI"),
    (["optimise", LAY, "--bounds", "offset=1:0", "--out", "{tmp}/out/b.toml"], "--bounds offset: expected finite lo < hi, got (1.0, 0.0)"),
    # The flags' words, not the API's (bounds['offset'], vary:): what the user typed.
    (["optimise", LAY, "--bounds", "yaw=0:1", "--out", "{tmp}/out/b.toml"], "--bounds: unknown parameter 'yaw'; allowed: offset, height, direction, pitch"),
    (["optimise", LAY, "--speed", "nan", "--out", "{tmp}/out/b.toml"], "--speed nan"),
    (["optimise", LAY, "--window", "0", "--out", "{tmp}/out/b.toml"], "--window 0.0: must be a positive finite number [m]"),
    (["optimise", LAY, "--starts", "0", "--out", "{tmp}/out/b.toml"], "--starts must be from 1 to 10000"),
    # Sizes no machine holds (7 TiB of results: a MemoryError traceback, before), a name the file
    # system refuses (its temporary file's name was longer still: the result was lost at the end).
    (["optimise", LAY, "--starts", "1000000000000", "--out", "{tmp}/out/b.toml"], "--starts must be from 1 to 10000"),
    (["profile", LAY, "--points", "1000000000000", "--out", "{tmp}/out/p.png"], "--points 1000000000000: from 2 to 1e+08"),
    (["profile", LAY, "--out", "{tmp}/out/p.png", "--json", "{tmp}/out/" + "a" * 260 + ".json"], "File name too long"),
    (["dtl", LAY, "--offset", "-inf"], "--offset -inf: must be a finite number"),
    (["optimise", LAY, "--out", "{tmp}/out/b.toml", "--figure", "{tmp}/file/b.png"], "--figure"),
    (["reproduce-paper", "--layout", "{tmp}/missing.toml", "--out", "{tmp}/out/r"], "missing.toml"),
    (["reproduce-paper", "--out", "{tmp}/file/r"], "cannot create the directory"),
    # The paper's Section IV holds for its planar two-link arm only (it left a lone fig2.png, before).
    (["reproduce-paper", "--layout", str(LAYOUTS / "scara_conveyor.toml"), "--out", "{tmp}/out/r"], "this layout has 4 joints with task = ['x', 'y', 'z', 'rz']"),
    (["dtl", "layouts/no_such_layout.toml"], "no_such_layout.toml: file: cannot be read"),
    (["draw", LAY, "--out", "{tmp}/out"], "is a directory"),
    (["draw", LAY, "--speed", "-1", "--out", "{tmp}/out/c.png"], "--speed -1.0: must be a positive finite number [m/s]"),
    (["profile", LAY, "--out", "{tmp}/out/p.png", "--cell", "{tmp}/file/c.png"], "--cell"),
    (["optimise", LAY, "--out", "{tmp}/out/b.toml", "--cell", "{tmp}/file/c.png"], "--cell"),
    (["layouts", "copy", "no_such_layout", "{tmp}/out/c"], "no such layout; bundled: paper_2link"),
    (["layouts", "copy", "paper_2link"], "layouts copy: give NAME and DIR"),
    (["layouts", "copy", "paper_2link", "{tmp}/file"], "is a file; give a directory"),
    (["layouts", "paper_2link"], "layouts paper_2link: unknown; to copy one, say 'dtl-jax layouts copy NAME DIR'"),
    # Untracked belt motion (the planar arm holds x, y): a sweep direction and a search's pitch.
    (["sweep", LAY, "--directions", "0.6,0,0.8", "--out", "{tmp}/out/s.npz"], "directions[0] moves the part along z, which robot.task = ['x', 'y'] does not hold"),
    (["optimise", LAY, "--vary", "offset,pitch", "--out", "{tmp}/out/b.toml"], "--vary: pitch (it turns the belt towards [0.0, 0.0, 1.0]) moves the part along z"),
    (["optimise", LAY, "--vary", "offset", "--bounds", "height=0:1", "--out", "{tmp}/out/b.toml"], "--bounds height: not varied (--vary offset): add it to --vary, or drop its bound"),
    (["profile", LAY, "--out", "{tmp}/out/p.txt"], "--out {tmp}/out/p.txt: a figure is written as .png, .pdf, .svg (by the suffix), not .txt"),
    (["optimise", LAY, "--out", "{tmp}/out/b.toml", "--figure", "{tmp}/out/f"], "--figure {tmp}/out/f: a figure is written as .png, .pdf, .svg (by the suffix), not no suffix"),
    (["optimise", LAY, "--window", "1", "--objective", "longest", "--out", "{tmp}/out/b.toml"], "--objective: for --speed searches"),
    # Two outputs in one file, or an output over the input layout: one result would be lost.
    (["profile", LAY, "--out", "{tmp}/out/p.png", "--json", "{tmp}/out/p.png"], "--json {tmp}/out/p.png: is also --out; give each output a file of its own"),
    (["optimise", LAY, "--out", "{tmp}/out/b.toml", "--figure", "{tmp}/out/b.toml"], "--figure {tmp}/out/b.toml: is also --out"),
    (["contour", LAY, "--out", LAY], f"--out {LAY}: is also the input layout"),
    # A parameter bounded twice (the last would win without a word), outputs whose suffix is not
    # what the command writes, an axis too large to hold, a flag's value blamed on the file.
    (["optimise", LAY, "--bounds", "offset=0.5:1,offset=1:2", "--out", "{tmp}/out/b.toml"], "offset is bounded twice"),
    (["sweep", LAY, "--out", "{tmp}/out/s.txt"], "--out {tmp}/out/s.txt: sweep writes a .npz file; give a name ending in .npz"),
    (["optimise", LAY, "--out", "{tmp}/out/b.png"], "optimise writes a .toml file"),
    (["contour", LAY, "--out", "{tmp}/out/c.png", "--npz", "{tmp}/out/c.json"], "--npz {tmp}/out/c.json: contour writes a .npz file"),
    (["profile", LAY, "--out", "{tmp}/out/p.png", "--json", "{tmp}/out/p.txt"], "--json {tmp}/out/p.txt: give a name ending in .json"),
    (["contour", LAY, "--lam=-1:1:10000000000", "--out", "{tmp}/out/c.png"], "N = 10000000000 points; at most 1e+08 on one axis"),
    (["dtl", LAY, "--offset", "1e300"], "--offset 1e+300: "),
    (["dtl", LAY, "--grid", "1"], "--grid 1: from 2 to 1e+08"),
    # An absolute path into a missing folder that happens to be called layouts is a missing file.
    (["dtl", "{tmp}/layouts/paper_2link.toml"], "{tmp}/layouts/paper_2link.toml: file: cannot be read"),
    (["profile", LAY, "--out", "/proc/p.png"], "--out /proc/p.png: the directory /proc is not writable (creating a file there failed: "),
    # A sweep origin 5 m above the planar arm's plane: computed as if in it, before.
    (["sweep", LAY, "--origins", "0,0,0;0,0,5", "--out", "{tmp}/out/s.npz"], "origins[1] + offsets[0] * normal[0] puts the line at z = 5 m, but the tool is at z = 0 m"),
]


@pytest.mark.parametrize("argv, expected", CASES, ids=[" ".join(a[:1] + a[2:4]) for a, _ in CASES])
def test_bad_input_exits_2_with_one_clear_line(tmp_path, capsys, monkeypatch, argv, expected):
    (tmp_path / "out").mkdir()
    (tmp_path / "file").write_text("a file where a directory is expected")

    def no_computation(*a, **k):
        raise AssertionError("computed before the input was checked")

    import importlib

    # Every jitted entry point of the package: a bad input must be refused before any of them.
    for module, name in [("speed", "evaluate_line_jit"), ("sweep", "_sweep_jit"), ("sweep", "_region_jit"), ("tracking", "_refine_jit"), ("optimise", "_objective_batch")]:
        monkeypatch.setattr(importlib.import_module(f"dtl_jax.{module}"), name, no_computation)
    args = [a.format(tmp=tmp_path) for a in argv]
    assert cli.main(args) == 2
    err = capsys.readouterr().err
    assert err.startswith("dtl-jax: error: ") and len(err.strip().splitlines()) == 1, err
    assert expected.format(tmp=tmp_path) in err, err
    assert "Traceback" not in err
    assert not any((tmp_path / "out").iterdir())


def test_values_starting_with_minus_need_no_equals_sign():
    """argparse takes "-2:2:201" for an option; the CLI reads "--lam -2:2:201" as "--lam=-2:2:201"
    (also --offsets, --directions, --origins), and leaves a following option alone."""
    argv = ["sweep", LAY, "--lam", "-2:2:201", "--offsets", "-.5:1:3", "--directions", "-1,0,0", "--origins", "0,0,0", "--out", "s.npz"]
    args = cli._parser().parse_args(cli._join_signed_values(argv))
    assert (args.lam, args.offsets, args.directions, args.origins) == ("-2:2:201", "-.5:1:3", "-1,0,0", "0,0,0")
    assert cli._join_signed_values(["sweep", LAY, "--lam", "--out", "s.npz"]) == ["sweep", LAY, "--lam", "--out", "s.npz"]
    # "-1e-1" does not look like a number to argparse (it refused it with its usage text): read
    # as --offset=-1e-1; a negative speed reaches the CLI's own check.
    args = cli._parser().parse_args(cli._join_signed_values(["dtl", LAY, "--offset", "-1e-1", "--speed", "-2E0"]))
    assert (args.offset, args.speed) == (-0.1, -2.0)


def test_layouts_lists_and_copies_the_bundled_ones(tmp_path, capsys):
    import dtl_jax

    assert cli.main(["layouts"]) == 0
    listing = capsys.readouterr().out
    for name in dtl_jax.bundled_layouts():
        assert name in listing
    assert cli.main(["layouts", "copy", "ur5e_conveyor", str(tmp_path / "cell")]) == 0
    copied = dtl_jax.load_layout(tmp_path / "cell" / "ur5e_conveyor.toml")
    bundled = dtl_jax.load_layout(dtl_jax.bundled_layout("ur5e_conveyor"))
    assert copied.mjcf == (tmp_path / "cell" / "robots" / "ur5e.xml").resolve()
    assert copied.mjcf.read_bytes() == bundled.mjcf.read_bytes()
    # The same layout apart from where it lives.
    assert copied.with_conveyor() == __import__("dataclasses").replace(bundled, source=copied.source, mjcf=copied.mjcf)
    # A second copy into the same folder is refused (exit 2), and --force replaces the files.
    (tmp_path / "cell" / "ur5e_conveyor.toml").write_text("edited")
    assert cli.main(["layouts", "copy", "ur5e_conveyor", str(tmp_path / "cell")]) == 2
    assert "exists already" in capsys.readouterr().err
    assert (tmp_path / "cell" / "ur5e_conveyor.toml").read_text() == "edited"
    assert cli.main(["layouts", "copy", "ur5e_conveyor", str(tmp_path / "cell"), "--force"]) == 0
    assert dtl_jax.load_layout(tmp_path / "cell" / "ur5e_conveyor.toml") == copied


def test_a_layout_argument_may_name_a_bundled_layout(tmp_path, monkeypatch):
    """Outside the source tree the README's layouts/NAME.toml, or NAME, is the bundled layout; a
    file of that path, where one exists, comes first; another folder's name is not a bundle."""
    from pathlib import Path

    from dtl_jax.layout import bundled_layout, resolve_layout_path

    monkeypatch.chdir(tmp_path)
    assert resolve_layout_path("paper_2link") == (bundled_layout("paper_2link"), True)
    assert resolve_layout_path("layouts/paper_2link.toml") == (bundled_layout("paper_2link"), True)
    assert resolve_layout_path("elsewhere/paper_2link.toml") == (Path("elsewhere/paper_2link.toml"), False)
    (tmp_path / "layouts").mkdir()
    (tmp_path / "layouts" / "paper_2link.toml").write_text("mine")
    assert resolve_layout_path("layouts/paper_2link.toml") == (Path("layouts/paper_2link.toml"), False)


def test_a_conveyor_far_from_the_robot_is_bad_input(tmp_path, capsys):
    """An origin 1e17 m away (float64 spacing 16 m there) is refused by the layout, not left to
    overflow the interval search."""
    import shutil

    shutil.copytree(LAYOUTS / "robots", tmp_path / "robots")
    far = tmp_path / "far.toml"
    far.write_text((LAYOUTS / "paper_2link.toml").read_text().replace("origin = [0.0, 0.0, 0.0]", "origin = [1e17, 0.0, 0.0]"))
    assert cli.main(["dtl", str(far)]) == 2
    err = capsys.readouterr().err
    assert err == f"dtl-jax: error: {far}: conveyor.origin: the distance of the origin from the robot's base must be at most 200000 m (100000 x the robot's reach bound 2 m), got 1e+17 m\n"


def test_a_conveyor_too_far_for_float32_is_bad_input_there_only(tmp_path, capsys):
    """An origin 1.9e5 m along the belt (float32 spacing 1.6 cm there; within ``FAR_REACHES``):
    --float32 put the GTL's ends 1-2 cm off with zero-length pieces, exit 0; now exit 2 naming
    the key and the spacing. In float64 it is the paper's GTL moved by 1.9e5 m."""
    import shutil

    from dtl_jax.tracking import geometric_tracking_line

    shutil.copytree(LAYOUTS / "robots", tmp_path / "robots")
    far = tmp_path / "far.toml"
    far.write_text((LAYOUTS / "paper_2link.toml").read_text().replace("origin = [0.0, 0.0, 0.0]", "origin = [190000.0, 0.0, 0.0]"))
    assert cli.main(["--float32", "dtl", str(far)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"dtl-jax: error: {far}: conveyor.origin: ") and "float32 numbers are 0.0156 m apart" in err, err
    assert cli.main(["sweep", str(LAYOUTS / "paper_2link.toml"), "--float32", "--lam=-190001:-189998:11", "--out", str(tmp_path / "s.npz")]) == 2
    assert "--lam: the largest of lam is 190001 m, where float32 numbers are 0.0156 m apart" in capsys.readouterr().err
    assert not (tmp_path / "s.npz").exists()
    import jax

    import dtl_jax

    jax.config.update("jax_enable_x64", True)  # cli.main(["--float32", ...]) turned it off
    (a, b), = geometric_tracking_line(dtl_jax.load_layout(far))  # float64 (this suite's)
    # The paper's GTL (-1.519868, 1.519868) at d = 1.3, moved: to float64's spacing at 1.9e5 m.
    assert a + 190000.0 == pytest.approx(-1.5198684159, abs=1e-9) and b + 190000.0 == pytest.approx(1.5198684159, abs=1e-9)


def test_outputs_that_cannot_be_written_are_refused_before_computing(tmp_path, capsys, monkeypatch):
    """reproduce-paper into a folder where paper.json is a directory computed 54 s, overwrote the
    figures, then failed; a copy into a folder whose robots/ is a file left the TOML alone in it.
    Both are refused with nothing written; a 245-byte output name (legal, but its temporary file's
    name was not) is written."""
    import importlib

    def no_computation(*a, **k):
        raise AssertionError("computed before the outputs were checked")

    rp = tmp_path / "rp"
    (rp / "paper.json").mkdir(parents=True)
    (rp / "fig2.png").write_text("an earlier figure")
    monkeypatch.setattr(importlib.import_module("dtl_jax.sweep"), "_sweep_jit", no_computation)
    monkeypatch.setattr(importlib.import_module("dtl_jax.tracking"), "_refine_jit", no_computation)
    assert cli.main(["reproduce-paper", "--out", str(rp)]) == 2
    assert f"--out {rp / 'paper.json'}: is a directory" in capsys.readouterr().err
    assert (rp / "fig2.png").read_text() == "an earlier figure"
    cp = tmp_path / "cp"
    cp.mkdir()
    (cp / "robots").write_text("a file")
    assert cli.main(["layouts", "copy", "paper_2link", str(cp)]) == 2
    assert "robots: file: is a file, where the folder for planar_2r.xml must be" in capsys.readouterr().err
    assert sorted(x.name for x in cp.iterdir()) == ["robots"]
    monkeypatch.undo()
    long = tmp_path / ("a" * 240 + ".json")
    assert cli.main(["profile", LAY, "--points", "11", "--out", str(tmp_path / "p.png"), "--json", str(long)]) == 0
    assert long.is_file() and sorted(x.name for x in tmp_path.iterdir() if x.name.startswith(".")) == []
    # eps = inf at the ends (outside the GTL: the profile pads it by 3 %) is JSON's null, as the
    # README says, where vbar is 0.
    data = json.loads(long.read_text())
    assert data["eps"][0] is None and data["eps"][-1] is None and data["vbar"][0] == 0.0
    assert all((e is None) == (v == 0.0) for e, v in zip(data["eps"], data["vbar"]))


def test_a_run_too_large_for_memory_exits_2(tmp_path, capsys, monkeypatch):
    """A MemoryError (numpy's "Unable to allocate 7.28 TiB" for a sweep of 10^12 points: each
    axis within its bound) is one line and exit 2, not a traceback."""
    import dtl_jax

    def too_large(*a, **k):
        raise MemoryError("Unable to allocate 7.28 TiB for an array with shape (10000, 100000000) and data type float64")

    monkeypatch.setattr(dtl_jax, "sweep", too_large)
    assert cli.main(["sweep", LAY, "--lam", "-2:2:11", "--out", str(tmp_path / "s.npz")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("dtl-jax: error: not enough memory for this run (Unable to allocate 7.28 TiB") and len(err.strip().splitlines()) == 1


def test_an_analysis_without_an_answer_exits_2_but_other_runtime_errors_propagate(capsys, monkeypatch):
    """AnalysisError (here the interval search's overflow, from its own raise) is one line and exit
    2; any other RuntimeError (an XLA failure, say) is a crash and keeps its traceback."""
    import numpy as np

    from dtl_jax import tracking

    def overflowing(*a, **k):
        return tracking.Intervals(start=np.zeros(tracking.MAX_INTERVALS), end=np.zeros(tracking.MAX_INTERVALS), count=np.int32(0), overflow=np.True_).as_list()

    monkeypatch.setattr(tracking, "tracking_lines", overflowing)
    assert cli.main(["dtl", LAY]) == 2
    err = capsys.readouterr().err
    assert err.startswith("dtl-jax: error: more than 32 intervals on one line") and len(err.strip().splitlines()) == 1, err

    def broken(*a, **k):
        raise RuntimeError("INTERNAL: something in XLA")

    monkeypatch.setattr(tracking, "tracking_lines", broken)
    with pytest.raises(RuntimeError, match="INTERNAL"):
        cli.main(["dtl", LAY])


@pytest.mark.parametrize(
    ("flag", "value", "message"),
    [
        ("--offsets", "0.5:3e5:3", "--offsets[2]: |offset| must be at most 200000 m (100000 x the robot's reach bound 2 m), got 300000 m"),
        ("--origins", "0,0,0;0,-3e5,0", "--origins[1]: the distance of the origin from the robot's base must be at most 200000 m (100000 x the robot's reach bound 2 m), got 300000 m"),
    ],
)
def test_a_sweep_far_from_the_robot_is_bad_input(tmp_path, capsys, flag, value, message):
    """The sweep's own offsets and origins obey the layout's bound (``layout.FAR_REACHES``)."""
    assert cli.main(["sweep", str(LAYOUTS / "paper_2link.toml"), flag, value, "--lam", "-2:2:11", "--out", str(tmp_path / "s.npz")]) == 2
    assert capsys.readouterr().err == f"dtl-jax: error: {message}\n"
    assert not (tmp_path / "s.npz").exists()


def test_an_empty_gtl_says_why(capsys):
    """dtl with the line beyond reach (offset 2.5 m, reach 2 m): the answer [] and, on stderr,
    every point of the search grid counted as not reached."""
    from dtl_jax.tracking import GRID

    assert cli.main(["dtl", str(LAYOUTS / "paper_2link.toml"), "--offset", "2.5"]) == 0
    out, err = capsys.readouterr()
    assert json.loads(out)["gtl"] == [] and json.loads(out)["dtl"] == []
    assert err == f"dtl-jax: note: no point of the line is in the GTL (of {GRID} grid points: {GRID} not reached, 0 joint range, 0 singular)\n"


def test_an_empty_dtl_says_how_fast_the_line_can_go(capsys):
    """dtl at 1.2 m/s on the paper's line (d = 1.3 m), faster than vbar anywhere on it: the
    answer [] and, on stderr, the highest vbar on the GTL and where, against the closed form
    (``twolink_reference``) maximised on a dense grid."""
    import re

    import numpy as np
    from twolink_reference import TwoLink

    arm = TwoLink()
    lam = np.linspace(-1.5, 1.5, 30001)
    vbar = np.array([1.0 / arm.eps(np.array([x, 1.3]), np.array([1.0, 0.0]))[0] for x in lam])
    assert cli.main(["dtl", str(LAYOUTS / "paper_2link.toml"), "--speed", "1.2"]) == 0
    out, err = capsys.readouterr()
    assert json.loads(out)["dtl"] == [] and json.loads(out)["gtl"] != []
    m = re.fullmatch(r"dtl-jax: note: DTL\(1.2\) is empty: on the GTL vbar is at most (\S+) m/s at the 2048 grid points \(at lam = (\S+) m; "
                     r"a DTL narrower than their (\S+) mm spacing about a peak can be missed\)\n", err)
    assert m, err
    # The search grid (2048 points over 4 m: 2 mm apart) samples vbar near its flat maximum:
    # within 1e-3 m/s of it, at a lam within a few spacings of the closed form's.
    assert abs(float(m.group(1)) - vbar.max()) < 1e-3 and abs(float(m.group(2)) - lam[np.argmax(vbar)]) < 0.02, (m.groups(), vbar.max(), lam[np.argmax(vbar)])
    lo, hi = dtl_jax.search_range(dtl_jax.load_layout(LAYOUTS / "paper_2link.toml"))
    assert float(m.group(3)) == float(f"{(hi - lo) / 2047 * 1e3:.3g}")  # the query grid's spacing


def test_an_empty_dtl_from_a_limit_too_small_for_floats_says_so(tmp_path, capsys):
    """A velocity limit of 1e-308 rad/s on the horizontal paper arm (g = 0: nothing to hold):
    |f_lam| / 1e-308 overflows, vbar = 0 everywhere. The note blamed v_min exceeding vbar."""
    text = (LAYOUTS / "paper_2link.toml").read_text().replace('mjcf = "robots/', f'mjcf = "{(LAYOUTS / "robots").as_posix()}/')
    assert "velocity = [0.8, 1.0]" in text
    (tmp_path / "tiny.toml").write_text(text.replace("velocity = [0.8, 1.0]", "velocity = [1e-308, 1.0]"))
    assert cli.main(["dtl", str(tmp_path / "tiny.toml")]) == 0
    out, err = capsys.readouterr()
    assert json.loads(out)["dtl"] == [] and json.loads(out)["gtl"] != []
    assert err.endswith("the velocity bound on eps is infinite at every point (vbar = 0): a limit too small for the float range\n"), err


def test_a_flag_that_moves_the_line_off_the_arms_plane_is_blamed(tmp_path, capsys):
    """The layout (normal along z, offset 0: the line in the planar arm's plane) is valid; its
    --offset 0.5 would lift the line 0.5 m above the plane. The error names the flag, not the
    file's conveyor.normal."""
    import shutil

    shutil.copytree(LAYOUTS / "robots", tmp_path / "robots")
    text = (LAYOUTS / "paper_2link.toml").read_text()
    text = text.replace("normal = [0.0, 1.0, 0.0]", "normal = [0.0, 0.0, 1.0]").replace("offset = 1.3 ", "offset = 0.0 ")
    (tmp_path / "up.toml").write_text(text)
    import dtl_jax

    assert dtl_jax.load_layout(tmp_path / "up.toml").conveyor.normal == (0.0, 0.0, 1.0)
    assert cli.main(["dtl", str(tmp_path / "up.toml"), "--offset", "0.5"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("dtl-jax: error: --offset 0.5: ") and "z = 0.5 m" in err and "Traceback" not in err, err
