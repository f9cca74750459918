"""What a run writes and says (issue 12, files and conventions): units in summary.json
and lines.csv, result.vtu's beta_before and field data, the output folder that holds
another scenario's results, progress on stderr, the pictures.

Mutations checked (each made in ``src/``, seen to make the named tests fail, undone):

- ``output.units.UNITS``: ``fragments[].angular_velocity`` removed, ``regime.zones[].extent``
  removed: test_every_number_in_the_summary_has_a_unit; ``impulse`` given ``N*s/mm^2``,
  ``objective`` given ``N*mm``: test_the_units_named;
  ``units.unit_of`` without the ``*`` fallback: test_every_number_in_the_summary_has_a_unit.
- ``operators.facet_load`` without the ``0.5`` (each node its facet's whole length):
  test_the_impulse_is_per_mm_of_boundary.
- ``post.lines.column_names`` back to ``x``: test_lines_csv_names_its_units.
- ``output.report.write_outputs``: ``beta_before`` left out, ``field_data`` not passed:
  test_result_vtu_has_beta_before_and_field_data; ``output.vtu._field_data_xml``: the
  NaN check off, the ``=`` check off: test_field_data_refusals; ``quoteattr`` replaced by
  plain ``"..."`` quoting: test_field_data_refusals (the file no longer parses).
- ``api._run`` (``percussion run``): ``check_output_folder`` not called: test_another_scenarios_results_are_not_replaced;
  the own-restart exemption off: test_restart_from_the_folders_own_checkpoint_may_change_parameters;
  any ``--restart`` exempt: the same test (another folder's checkpoint); ``--force``
  ignored: test_another_scenarios_results_are_not_replaced.
- ``output.report.recorded_parameters``: the checkpoint not read:
  test_another_name_and_an_interrupted_run_are_named; a JSON error not caught:
  test_an_unreadable_summary_is_not_replaced; ``_flatten`` not descending into lists of
  tables, ``differing_keys`` ignoring keys on one side only: test_differing_keys.
- ``api._run`` (``percussion run``): the ``->`` line back on stdout, ``progress.Progress`` log lines on stdout,
  the live line without the ``isatty`` test: test_stdout_is_the_result_line_and_progress_goes_to_stderr;
  ``sys.stdout.isatty`` for ``sys.stderr.isatty``: test_on_a_terminal_one_line_is_redrawn_on_stderr;
  ``progress.close`` not called: the same test (cursor and line left).
- ``progress``: stages counted from 0: test_stdout_is_the_result_line_and_progress_goes_to_stderr;
  ``stage_counts`` all ``len(q_path)``: test_stage_counts_follow_each_starts_path; the
  other starts left out of the live line, ``transient=False``, ``no_wrap=False``:
  test_the_live_line.
- ``output.conditions``: the obstacle strip on the body's side, ``_outward`` always ``+n``,
  every load taken for a push, ``bounds`` without the decorations:
  test_conditions_are_drawn_outside_the_body; ``report.write_outputs`` not passing the
  conditions to ``plot_divergence``: test_every_picture_of_a_run_draws_its_conditions;
  the ``quiverkey`` call removed, ``reference_speed`` trying 1, 2, 5 in that order:
  test_velocity_picture_has_a_scale_key; ``_clean`` off, ``DEBRIS_CELLS = 1``,
  ``DEBRIS_AREA = 0``, the deforms range off:
  test_fragment_legend_rounds_noise_and_leaves_out_debris; the
  symmetric-log branch off: test_divergence_scale_shows_the_opening_cracks; every line
  solid and 1.2 wide: test_coinciding_lines_both_show; ``_fit_title`` never wrapping:
  test_long_titles_go_on_two_lines; the noise floor of ``plot_lines`` off:
  test_float_noise_along_lines_is_drawn_flat.
- ``scenarios/falling-bar.toml``'s old comment ``N s per mm of boundary`` back:
  test_the_built_ins_and_the_readme_state_one_unit_of_percussion.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from test_cli import TINY as CLI_TINY

from percussion.cli import main
from percussion.mesh import rectangle
from percussion.output.units import UNITS, unit_of
from percussion.output.vtu import read_field_data, read_vtu, write_vtu
from percussion.post.regime import classify

# the tiny bar of test_cli with a downward blow on the middle of its upper face, one start
BLOW = (1800.0, 2200.0, -2.0)  # x0, x1 (mm), py (N s/mm^2)
TINY = CLI_TINY.replace("[before]", f"""
[[percussions]]
segment = [[{BLOW[0]}, 200.0], [{BLOW[1]}, 200.0]]
impulse = [0.0, {BLOW[2]}]

[before]""") + 'starts = ["direct"]\n'
assert TINY.count("[[percussions]]") == 1 and TINY.endswith('q_path = [2.0, 1.01]\nstarts = ["direct"]\n')


def write_tiny(folder, text=TINY):
    path = folder / "tiny.toml"
    path.write_text(text, encoding="utf-8")
    return path


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("units")
    code = main(["run", str(write_tiny(d)), "--out", str(d / "out"), "--quiet"])
    return d, code, json.loads((d / "out" / "summary.json").read_text(encoding="utf-8"))


def is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def is_array(v) -> bool:
    """A number or a (nested) list of numbers: a point, a segment."""
    return is_number(v) or (isinstance(v, list) and bool(v) and all(is_array(x) for x in v))


def numeric_leaves(obj, path=""):
    """``(path, value)`` of every number (or None, a number's absence) of a JSON tree,
    list elements as ``[]``; (nested) lists of numbers count as one leaf."""
    if isinstance(obj, dict):
        for key, value in obj.items():
            yield from numeric_leaves(value, f"{path}.{key}" if path else key)
    elif isinstance(obj, list):
        if is_array(obj):
            yield path, obj
        else:
            for value in obj:
                if isinstance(value, (dict, list)):
                    yield from numeric_leaves(value, f"{path}[]")
    elif obj is None or is_number(obj):
        yield path, obj


def test_every_number_in_the_summary_has_a_unit(run_dir):
    _, code, s = run_dir
    assert code == 0
    # the tiny bar has no damaged zone: add the regime of a bar cut by a band
    bar = rectangle(400.0, 40.0, 20, 4)
    x = bar.nodes[:, 0]
    beta = np.where(np.abs(x - 200.0) <= 20.0, 0.0, 1.0)
    s = dict(s, regime=classify(bar, beta, div_U_plus=np.ones(bar.n_cells), velocity_scale=1000.0))
    assert s["regime"]["zones"]
    missing = sorted({p for p, _ in numeric_leaves({k: v for k, v in s.items() if k != "units"})
                      if unit_of(p) is None})
    assert missing == []


def test_the_units_named(run_dir):
    _, _, s = run_dir
    units = s["units"]
    assert "N, mm, s" in units["system"] and "per mm of depth" in units["system"]
    assert units["keys"] == UNITS
    expected = {
        "impact_speed": "mm/s",
        "fragments[].velocity": "mm/s",
        "fragments[].angular_velocity": "rad/s",
        "fragments[].area": "mm^2",
        "mesh.h": "mm",
        "objective": "N*mm per mm of depth",
        "objective_terms.kinetic": "N*mm per mm of depth",
        "energy_balance.dissipated_volume": "N*mm per mm of depth",
        "energy_balance.relative_discrepancy": "1",
        "kinetic_energy_after": "N*mm per mm of depth",
        "regime.zones[].mean_div_U_plus": "1/s",
        "wall_time_s": "s",
        "parameters.material.rho": "N*s^2/mm^4",
    }
    assert {k: unit_of(k) for k in expected} == expected
    assert unit_of("impulse").startswith("N*s/mm ")
    assert unit_of("parameters.percussions[].impulse").startswith("N*s/mm^2 ")
    assert units["fields"]["U_plus"] == "mm/s" and units["fields"]["div_U_plus"] == "1/s"
    assert units["fields"]["pressure"] == "N*s/mm^2"


def test_the_impulse_is_per_mm_of_boundary(run_dir):
    """``impulse`` in N s/mm^2 on a segment of length L: the summary's total is |py| L
    (N s per mm of depth), and its work is ∫ P·U+ over the segment."""
    _, _, s = run_dir
    x0, x1, py = BLOW
    assert s["impulse"] == pytest.approx(abs(py) * (x1 - x0), rel=1e-12)
    assert s["parameters"]["percussions"][0]["impulse"] == [0.0, py]


def test_lines_csv_names_its_units(run_dir):
    d, _, _ = run_dir
    header = (d / "out" / "lines.csv").read_text(encoding="utf-8").splitlines()[0].split(",")
    assert header[0] == "x (mm)"
    assert header[1:] == ["U+_x at y=50 mm (mm/s)", "U+_y at y=50 mm (mm/s)",
                          "U+_x at y=150 mm (mm/s)", "U+_y at y=150 mm (mm/s)"]


def test_the_built_ins_and_the_readme_state_one_unit_of_percussion():
    from pathlib import Path

    from percussion.scenario import builtin_names, builtin_text

    for name in builtin_names():
        text = builtin_text(name)
        assert "impulses in N s)" not in text and "N s per mm of boundary" not in text, name
        if "impulse" in text:
            assert "N s/mm^2" in text, name
    root = Path(__file__).parents[1]
    readme = (root / "README.md").read_text(encoding="utf-8")
    guide = (root / "docs" / "scenarios.md").read_text(encoding="utf-8")  # the scenario keys' units
    assert "impulse per unit length" not in readme + guide and "N·s/mm²" in guide


def test_result_vtu_has_beta_before_and_field_data(run_dir):
    """Read back with meshio (as ParaView's reader sees the file): beta_before a point
    field, and the field data the summary's values."""
    import meshio

    d, _, s = run_dir
    m = meshio.read(d / "out" / "result.vtu")
    assert m.point_data["beta_before"].shape == (63,)
    np.testing.assert_array_equal(m.point_data["beta_before"], 1.0)  # the bar is sound before
    assert set(m.field_data) == {"scenario=tiny-bar", "J", "impact_speed", "impulse", "kkt_residual",
                                 "n_fragments", "converged"}
    assert m.field_data["J"][0] == s["objective"] and m.field_data["impact_speed"][0] == 1562.5
    assert m.field_data["converged"].dtype == np.int8 and m.field_data["converged"][0] == 1
    assert read_field_data(d / "out" / "result.vtu") == {
        "scenario": "tiny-bar", "J": s["objective"], "impact_speed": 1562.5, "impulse": s["impulse"],
        "kkt_residual": s["kkt_residual"], "n_fragments": 1, "converged": True,
    }
    # the fields are where they were: the file still reads as a mesh with its fields
    mesh, point, cell = read_vtu(d / "out" / "result.vtu")
    assert mesh.n_nodes == 63 and {"U_plus", "beta_plus", "beta_before"} <= set(point) and "fragment_id" in cell


def test_field_data_refusals(tmp_path):
    mesh = rectangle(2.0, 1.0, 2, 1)
    for bad, match in (({"J": float("nan")}, "NaN"), ({"a=b": 1.0}, "must not hold")):
        with pytest.raises(ValueError, match=match):
            write_vtu(tmp_path / "out.vtu", mesh, {"u": np.zeros(mesh.n_nodes)}, field_data=bad)
        assert list(tmp_path.iterdir()) == []
    path = write_vtu(tmp_path / "ok.vtu", mesh, field_data={"name": 'a "quoted" <name>', "flag": False, "n": 7})
    back = read_field_data(path)
    assert back == {"name": 'a "quoted" <name>', "flag": False, "n": 7} and isinstance(back["n"], int)


# ---------------------------------------------------------------- the output folder


def run_quiet(capsys, *args) -> tuple[int, str]:
    code = main(["run", *args, "--quiet"])
    return code, capsys.readouterr().err


def copy_of_the_run(run_dir, folder):
    """``folder/tiny.toml`` and ``folder/out``, a copy of what ``percussion run tiny.toml
    --out out --quiet`` wrote in ``run_dir`` (the run is made once for the module)."""
    import shutil

    d, code, _ = run_dir
    assert code == 0
    shutil.copytree(d / "out", folder / "out")
    return write_tiny(folder), folder / "out"


@pytest.mark.slow
def test_another_scenarios_results_are_not_replaced(run_dir, tmp_path, capsys):
    path, out = copy_of_the_run(run_dir, tmp_path)
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    code, err = run_quiet(capsys, str(path), "--out", str(out), "--set", "mesh.ny=3", "--set", "material.w=3000")
    assert code == 2
    assert err.startswith(f"percussion: error: {out}/ holds the results of tiny-bar with other parameters "
                          "(its summary.json differs in material.w, mesh.ny); run with --force")
    assert err.count("\n") == 1 and "--out DIR" in err
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before  # nothing touched
    # the same scenario again replaces its own results
    assert run_quiet(capsys, str(path), "--out", str(out))[0] == 0
    # --force replaces them
    assert run_quiet(capsys, str(path), "--out", str(out), "--set", "mesh.ny=3", "--force")[0] == 0
    assert json.loads((out / "summary.json").read_text())["parameters"]["mesh"]["ny"] == 3


def test_another_name_and_an_interrupted_run_are_named(run_dir, tmp_path, capsys):
    path, out = copy_of_the_run(run_dir, tmp_path)
    (out / "summary.json").unlink()  # as an interrupted run leaves it: only the checkpoint
    code, err = run_quiet(capsys, str(write_tiny(tmp_path, TINY.replace('"tiny-bar"', '"other"'))), "--out", str(out))
    assert code == 2
    assert f"{out}/ holds the results of another scenario, 'tiny-bar' (its checkpoint.npz differs in name)" in err


def test_an_unreadable_summary_is_not_replaced(tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    (out / "summary.json").write_text("{not json", encoding="utf-8")
    code, err = run_quiet(capsys, str(write_tiny(tmp_path)), "--out", str(out))
    assert code == 2 and "holds a summary.json that cannot be read" in err and "--force" in err
    assert (out / "summary.json").read_text(encoding="utf-8") == "{not json"


@pytest.mark.slow
def test_restart_from_the_folders_own_checkpoint_may_change_parameters(run_dir, tmp_path, capsys):
    path, out = copy_of_the_run(run_dir, tmp_path)
    code, err = run_quiet(capsys, str(path), "--out", str(out), "--restart", str(out / "checkpoint.npz"),
                          "--set", "solver.max_iterations=45")
    assert code == 0, err
    assert json.loads((out / "summary.json").read_text())["parameters"]["solver"]["max_iterations"] == 45
    # another folder's checkpoint does not open this folder
    other = tmp_path / "other"
    assert run_quiet(capsys, str(path), "--out", str(other), "--set", "material.w=3000")[0] == 0
    code, err = run_quiet(capsys, str(path), "--out", str(other), "--restart", str(out / "checkpoint.npz"))
    assert code == 2 and "differs in material.w" in err


def test_differing_keys():
    from percussion.output.report import differing_keys

    a = {"name": "x", "mesh": {"nx": 2}, "obstacles": [{"gap": 0.0}, {"gap": 1.0}], "v": [0.0, 1.0]}
    assert differing_keys(a, a) == []
    b = {"name": "x", "mesh": {"size": 5.0}, "obstacles": [{"gap": 0.0}], "v": [0.0, 2.0]}
    assert differing_keys(a, b) == ["mesh.nx", "mesh.size", "obstacles[1].gap", "v"]


# ---------------------------------------------------------------- progress on stderr

FOUR = ["--set", 'solver.starts=["continuation","direct","convex","homotopy"]']


@pytest.mark.slow
def test_stdout_is_the_result_line_and_progress_goes_to_stderr(tmp_path, capsys):
    code = main(["run", str(write_tiny(tmp_path)), "--out", str(tmp_path / "out"), "--progress", *FOUR])
    captured = capsys.readouterr()
    assert code == 0
    assert captured.out.count("\n") == 1 and captured.out.startswith("percussion: tiny-bar: J = ")
    lines = captured.err.splitlines()
    assert lines[0] == f"percussion: tiny-bar -> {tmp_path / 'out'}/"
    logs = [line for line in lines[1:] if line.startswith("percussion: [")]
    assert len(logs) == len(json.loads((tmp_path / "out" / "summary.json").read_text())["history"])
    for start, stages in (("continuation", "2"), ("direct", "1"), ("convex", "2"), ("homotopy", "1")):
        assert any(line.startswith(f"percussion: [{start}] stage 1/{stages} q=") for line in logs), start
    assert any(line.startswith("percussion: [continuation] stage 2/2 q=1.01") for line in logs)
    assert all(" J=" in line and " KKT=" in line and " t=" in line for line in logs)
    # no progress when stderr is not a terminal, none with --quiet
    for extra in ([], ["--quiet"]):
        assert main(["run", str(write_tiny(tmp_path)), "--out", str(tmp_path / "q"), "--force", *extra]) == 0
        captured = capsys.readouterr()
        assert captured.out.count("\n") == 1 and "percussion: [" not in captured.err and "\x1b[" not in captured.err
        assert ("-> " in captured.err) == (not extra)


def test_stage_counts_follow_each_starts_path():
    from percussion.progress import stage_counts

    assert stage_counts([2.0, 1.5, 1.2, 1.01]) == {"continuation": 4, "direct": 1, "convex": 2, "homotopy": 1, "coarse": 1}


def test_the_live_line(monkeypatch):
    """The live line through rich on a string stream taken for a terminal (200 columns):
    the latest start in full, the others' stages, removed at the end; cut with an
    ellipsis on a narrow terminal, never wrapped."""
    import io

    from percussion.progress import Progress, live_line

    rec = {"start": "continuation", "stage": 1, "q": 1.5, "iteration": 3, "objective": 3.9425e9, "kkt": 1.3e-3}
    other = {"start": "direct", "stage": 0, "q": 1.01, "iteration": 9, "objective": 3.9e9, "kkt": 1e-6}
    counts = {"continuation": 6, "direct": 1}
    line = live_line(rec, {"direct": other, "continuation": rec}, counts, 12.34)
    assert line == "  12.3 s  continuation stage 2/6 q=1.5 it 3  J=3.942500e+09  KKT=1.3e-03  |  direct 1/1"
    assert live_line(dict(rec, start="restart"), {}, counts, 0.0).startswith("   0.0 s  restart stage 2 q=1.5")
    moving = dict(rec, start="coarse+moves", stage=0, q=1.01, move=4)  # the 5th local solve of the moves
    assert live_line(moving, {}, counts, 1.0).startswith("   1.0 s  coarse+moves stage 1/1 move 5 q=1.01")
    for columns, shown in (("200", "direct 1/1"), ("60", "…")):
        monkeypatch.setenv("COLUMNS", columns)
        stream = io.StringIO()
        progress = Progress([2.0, 1.5, 1.01], "live", stream=stream)
        for r in (other, rec):
            progress(dict(r, relative_change=None, conic_iterations=1, time_s=0.1))
        progress.close()
        text = stream.getvalue()
        assert "continuation stage 2/3 q=1.5 it 3" in text and shown in text
        assert text.count("\n") == 1  # one line, redrawn
        assert text.endswith("\x1b[2K")  # and erased: the result line takes its place


@pytest.mark.slow
@pytest.mark.skipif(not hasattr(__import__("os"), "openpty"), reason="needs a pseudo-terminal")
def test_on_a_terminal_one_line_is_redrawn_on_stderr(tmp_path):
    import os
    import subprocess
    import sys

    master, slave = os.openpty()
    proc = subprocess.Popen([sys.executable, "-m", "percussion.cli", "run", str(write_tiny(tmp_path)), "--out",
                             str(tmp_path / "out"), *FOUR], stdout=subprocess.PIPE, stderr=slave, stdin=slave)
    os.close(slave)
    err = b""
    while True:
        try:
            chunk = os.read(master, 65536)
        except OSError:  # the other end closed
            break
        if not chunk:
            break
        err += chunk
    out = proc.stdout.read().decode()
    assert proc.wait(timeout=60) == 0
    os.close(master)
    text = err.decode()
    assert out.count("\n") == 1 and out.startswith("percussion: tiny-bar: J = ")
    assert text.count("\r\x1b[2K") > 10 and "stage 1/1 q=1.01" in text and " KKT=" in text
    assert "percussion: [" not in text  # no log lines
    # the cursor back, the line erased; then only the warnings (the printed k's damage length)
    live, *warnings = text.split("percussion: warning: ")
    assert live.endswith("\x1b[?25h\r\x1b[1A\x1b[2K")
    assert len(warnings) == 1 and warnings[0].startswith("the damage lengths") and warnings[0].endswith("\r\n")


# ---------------------------------------------------------------- pictures


def test_conditions_are_drawn_outside_the_body():
    """Obstacle strips on the obstacle's side, clamp strips outside the body, load arrows
    from outside onto the loaded face (a push) or away from it (a pull); the plot's
    limits take them in."""
    from percussion.output.conditions import Conditions, bounds, decorations

    bar = rectangle(400.0, 40.0, 20, 4)
    conditions = Conditions(
        obstacles=((np.array([[0.0, 0.0], [100.0, 0.0]]), np.array([0.0, 1.0])),),
        clamped=(np.array([[400.0, 0.0], [400.0, 40.0]]),),
        loads=((np.array([[150.0, 40.0], [250.0, 40.0]]), np.array([0.0, -3.0])),
               (np.array([[0.0, 0.0], [0.0, 40.0]]), np.array([-1.0, 0.0]))),
    )
    items = decorations(bar, conditions)
    assert [kind for kind, _, _ in items] == ["obstacle", "clamp", "load", "load"]
    obstacle, clamp, push, pull = (points for _, points, _ in items)
    assert obstacle[:, 1].min() == pytest.approx(-4.0) and obstacle[:, 1].max() == 0.0  # below the floor
    assert clamp[:, 0].min() == 400.0 and clamp[:, 0].max() == pytest.approx(404.0)  # right of the end face
    tails, tips = push[:, 0], push[:, 1]
    assert np.all(tails[:, 1] > 40.0) and np.allclose(tips[:, 1], 40.0) and np.all(tips[:, 0] > 150.0)
    assert np.allclose(pull[:, 0, 0], 0.0) and np.all(pull[:, 1, 0] < 0.0)  # pulled out to the left
    lo, hi = bounds(bar, conditions)
    assert lo[1] == pytest.approx(-4.0) and hi[0] == pytest.approx(404.0) and hi[1] > 40.0 and lo[0] < 0.0


@pytest.mark.slow
def test_every_picture_of_a_run_draws_its_conditions(monkeypatch, tmp_path):
    """write_outputs hands each body picture the scenario's conditions."""
    from percussion.output import plots, report

    seen = {}

    def spy(name, real):
        def wrapper(*args, **kwargs):
            seen[name] = kwargs.get("conditions")
            return real(*args, **kwargs)
        return wrapper

    for name in ("plot_damage", "plot_velocity", "plot_divergence", "plot_fragments"):
        monkeypatch.setattr(report, name, spy(name, getattr(plots, name)))
    from percussion import load, solve

    r = solve(load(write_tiny(tmp_path)))
    report.write_outputs(r, tmp_path / "out")
    assert set(seen) == {"plot_damage", "plot_velocity", "plot_divergence", "plot_fragments"}
    for conditions in seen.values():
        assert len(conditions.obstacles) == 3 and len(conditions.loads) == 1


def test_velocity_picture_has_a_scale_key(monkeypatch, tmp_path):
    from matplotlib.axes import Axes

    from percussion.output.plots import plot_velocity, reference_speed

    assert [reference_speed(v) for v in (12500.0, 17300.0, 25000.0, 999.0, 0.3, 0.0)] == [
        10000.0, 10000.0, 20000.0, 500.0, 0.2, 0.0]
    keys = []
    real = Axes.quiverkey
    monkeypatch.setattr(Axes, "quiverkey", lambda self, *a, **k: keys.append(k) or real(self, *a, **k))
    bar = rectangle(4000.0, 200.0, 40, 4)
    U = np.column_stack([np.zeros(bar.n_nodes), np.full(bar.n_nodes, -12500.0)])
    plot_velocity(tmp_path / "v.png", bar, U, "v")
    assert len(keys) == 1 and keys[0]["U"] == 10000.0 and keys[0]["label"] == "scale: 10 m/s"


def test_fragment_legend_rounds_noise_and_leaves_out_debris(tmp_path):
    from matplotlib.image import imread

    from percussion.output.plots import DEBRIS_CELLS, piece_labels, split_pieces

    pieces = [
        {"id": 0, "velocity": [-9.41e-17, 12500.0], "angular_velocity": 1.08e-9, "motion": "rebounds"},
        {"id": 1, "velocity": [-111.0, -5890.0], "angular_velocity": -27.1, "motion": "falls", "rotates": True},
        {"id": 2, "velocity": [0.0, -16800.0], "angular_velocity": 0.0, "motion": "deforms",
         "normal_velocity_range": [-18800.0, -15300.0]},
    ]
    assert piece_labels(pieces, 12500.0, 200.0) == [
        "0: v = (0, 12.5) m/s, ω = 0 rad/s, rebounds",
        "1: v = (-0.111, -5.89) m/s, ω = -27.1 rad/s, falls, rotates",
        "2: deforms, U+·n from -18.8 to -15.3 m/s",
    ]
    # a bar in three: two pieces of 40 cells and a 4-cell one between broken columns
    bar = rectangle(400.0, 40.0, 40, 4)
    column = np.floor(bar.cell_centroids[:, 0] / 10.0).astype(int)
    fid = np.where(column < 10, 0, np.where(column >= 30, 1, -1))
    fid[(column == 20) & (bar.cell_centroids[:, 1] < 40.0)] = 2
    assert np.count_nonzero(fid == 2) == 4 < DEBRIS_CELLS
    dicts = [{"id": i, "n_cells": int(np.count_nonzero(fid == i)), "area": 100.0 * np.count_nonzero(fid == i),
              "centroid": list(bar.cell_centroids[fid == i].mean(axis=0)), "velocity": [0.0, v],
              "angular_velocity": w, "motion": "moves"}
             for i, v, w in ((0, 1000.0, 0.0), (1, -1000.0, 0.0), (2, 5000.0, 492.0))]
    legends = []
    from matplotlib.figure import Figure

    real = Figure.legend

    def grab(self, *args, **kwargs):
        legends.append([h.get_label() for h in kwargs["handles"]])
        return real(self, *args, **kwargs)

    import percussion.output.plots as plots

    try:
        Figure.legend = grab
        path = plots.plot_fragments(tmp_path / "f.png", bar, fid, dicts, "pieces")
    finally:
        Figure.legend = real
    (labels,) = legends
    assert labels[:2] == ["0: v = (0, 1) m/s, ω = 0 rad/s, moves", "1: v = (0, -1) m/s, ω = 0 rad/s, moves"]
    assert labels[2] == f"1 piece(s) under {DEBRIS_CELLS} cells or 1 % of the area: mesh-scale debris, no velocity shown"
    assert labels[3].startswith("broken") and not any("492" in label for label in labels)
    assert imread(path).shape[1] == 1800
    # the area bound: a 39-cell piece of a 4,000-cell body (under 1 %) is debris too
    areas = np.ones(4000)
    fid = np.full(4000, -1)
    fid[:3000], fid[3000:3039], fid[3100:3108] = 0, 1, 2
    pieces = [{"id": i} for i in range(3)]
    listed, small, rest = split_pieces(pieces, fid, areas)
    assert [f["id"] for f in listed] == [0] and [f["id"] for f in small] == [1, 2] and rest == small


def test_divergence_scale_shows_the_opening_cracks():
    from percussion.output.plots import divergence_scale

    div = np.array([0.0, 0.0, 2.0, 30.0, 4000.0])  # one bright cell, cracks at 2-30 x the threshold
    norm, label, ticks = divergence_scale(div, opening=1.0)
    assert norm(30.0) > 0.4 and norm(2.0) > 0.1  # linear would give 0.0075 and 0.0005
    assert norm(0.0) == 0.0 and norm(4000.0) == pytest.approx(1.0)
    assert ticks == [0.0, 1.0, 10.0, 100.0, 1000.0] and "log scale above 1" in label
    norm, label, ticks = divergence_scale(np.array([0.0, 5.0]), opening=1.0)  # nothing far above: linear
    assert ticks is None and norm(2.5) == pytest.approx(0.5) and label == "div U+ (1/s)"


def test_coinciding_lines_both_show(tmp_path):
    """Two lines with the same values (a symmetric ring's two halves): both colours are
    in the picture."""
    from matplotlib.image import imread

    from percussion.output.plots import plot_lines

    x = np.linspace(0.0, 100.0, 50)
    same = np.stack([np.column_stack([x, -x])] * 2)
    img = imread(plot_lines(tmp_path / "l.png", x, same, [10.0, 30.0], "lines"))[..., :3]
    blue, orange = np.array([0.12, 0.47, 0.71]), np.array([1.0, 0.5, 0.05])  # tab:blue, tab:orange
    for colour in (blue, orange):
        assert np.count_nonzero(np.abs(img - colour).max(axis=2) < 0.08) > 500


def test_long_titles_go_on_two_lines():
    from percussion.output.plots import _fit_title

    long = "div U+ (opening fractures > 0) — annular-disk, |U-| = 25 m/s, fragmented, 13 piece(s)"
    assert _fit_title(long, 7.5) == long.replace(" — ", "\n") and _fit_title(long, 12.0) == long


def test_float_noise_along_lines_is_drawn_flat(monkeypatch, tmp_path):
    from matplotlib.axes import Axes

    from percussion.output.plots import plot_lines

    limits = []
    real = Axes.set_ylim
    monkeypatch.setattr(Axes, "set_ylim", lambda self, *a, **k: limits.append(a) or real(self, *a, **k))
    x = np.linspace(0.0, 100.0, 20)
    rebound = np.stack([np.column_stack([1e-9 * x, np.full(20, 12500.0)])] * 2)  # U_x: noise; U_y: 12.5 m/s
    plot_lines(tmp_path / "l.png", x, rebound, [10.0, 30.0], "lines")
    assert limits.count((-0.0125, 0.0125)) == 1  # the U_x panel only (matplotlib sets others itself)
