"""The command line: outputs of a run, exit codes, clear errors.

test_summary_terms_are_those_of_the_written_fields was checked against these mutations
(each made in ``src/``, a scratch copy, seen to fail, undone): ``functional.contact``
``λs/4``; ``functional.kinetic`` × 1.01; ``discrete``: contact mass with ``2 λs``;
``operators``: mass matrix × 1.01.
"""

import json

import meshio
import numpy as np
import pytest

import by_hand
from conftest import TINY_BAR_TOML

from percussion.cli import main
from percussion.scenario import load, to_dict

TINY = TINY_BAR_TOML

SUMMARY_KEYS = {
    "scenario", "mesh", "parameters", "kinetic_energy_before", "kinetic_energy_after", "objective",
    "objective_terms", "constraint_violation", "kkt_residual", "converged", "iterations", "wall_time_s",
    "n_fragments", "fragments", "damaged_area_fraction",
}


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("cli")
    (d / "tiny.toml").write_text(TINY)
    code = main(["run", str(d / "tiny.toml"), "--out", str(d / "out"), "--quiet"])
    return d, code


def test_run_writes_the_summary_contract(run_dir):
    d, code = run_dir
    assert code == 0
    s = json.loads((d / "out" / "summary.json").read_text())
    assert SUMMARY_KEYS <= set(s)
    assert s["mesh"] == {"n_elements": 40, "n_nodes": 63, "h": pytest.approx(np.sqrt(200 * 100))}
    assert set(s["constraint_violation"]) >= {"divergence", "contact", "damage_bounds"}
    assert s["kinetic_energy_after"] <= s["kinetic_energy_before"]
    # 1.5625 m/s: the tiny bar rebounds whole (SPEC §5), one piece moving up rigidly
    assert s["n_fragments"] == 1 and s["damaged_area_fraction"] == 0.0
    frag = s["fragments"][0]
    assert frag["area"] == pytest.approx(4000 * 200)
    m, lambda_s_A = 3e-5 * 4000 * 200, 100.0 * 600.0  # rigid-limit restitution, SPEC §1
    assert frag["velocity"][1] == pytest.approx(1562.5 * (lambda_s_A - m) / (lambda_s_A + m), rel=1e-3)
    assert abs(frag["angular_velocity"]) < 1e-6 and frag["fit_residual"] < 1e-3
    assert s["parameters"]["material"]["rho"] == 3e-5


def test_run_writes_fields_and_pictures(run_dir):
    d, _ = run_dir
    m = meshio.read(d / "out" / "result.vtu")
    assert {"U_plus", "beta_plus", "U_before", "contact_reaction"} <= set(m.point_data)
    assert {"div_U_plus", "strain_rate_norm", "pressure", "fragment_id"} <= set(m.cell_data)
    assert np.all(m.cell_data["fragment_id"][0] == 0)  # one piece
    assert np.all(m.cell_data["pressure"][0] >= 0) and np.all(m.point_data["contact_reaction"] >= 0)
    assert m.point_data["U_plus"].shape == (63, 3)
    for name in ("damage.png", "velocity.png", "divergence.png", "fragments.png", "lines.png", "lines.csv",
                 "checkpoint.npz"):
        assert (d / "out" / name).stat().st_size > 1000


def test_summary_terms_are_those_of_the_written_fields(run_dir):
    """The kinetic, contact and cohesion terms of summary.json recomputed by hand from
    result.vtu (U+, U-, β+ on its rectangles; tests/by_hand.py) and the scenario's
    obstacles; the bar rebounds rigidly, so they are all of J but the concave term at
    the rigid points' rounding-level strain rates."""
    d, _ = run_dir
    s = json.loads((d / "out" / "summary.json").read_text())
    m = meshio.read(d / "out" / "result.vtu")
    X, cells = m.points[:, :2], m.cells_dict["quad"]
    U, U_before, beta = m.point_data["U_plus"][:, :2], m.point_data["U_before"][:, :2], m.point_data["beta_plus"]
    scenario = load(d / "tiny.toml")
    mat, terms = scenario.material, s["objective_terms"]
    kinetic = mat.rho / 2 * by_hand.integral_of_square(X, cells, U - U_before)
    contact = sum(
        o.lambda_s / 2 * by_hand.edge_integral_of_square(X, by_hand.edges_on_segment(X, cells, o.segment), U + U_before)
        for o in scenario.obstacles
    )
    cohesion = 2 * mat.w * by_hand.integral(X, cells, 1 - beta)
    assert terms["kinetic"] == pytest.approx(kinetic, rel=1e-12)
    assert terms["contact"] == pytest.approx(contact, rel=1e-12)
    assert terms["cohesion"] == pytest.approx(cohesion, abs=1e-12 * kinetic)
    assert s["objective"] == pytest.approx(kinetic + contact + cohesion, rel=1e-6)


def test_bad_scenario_file_exits_2_with_a_message(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text(TINY.replace("q = 1.01", "q = 2.5"))
    assert main(["run", str(bad), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "material.q = 2.5" in err and "[1, 2]" in err
    assert not (tmp_path / "o" / "summary.json").exists()


def test_bad_override_exits_2(tmp_path, capsys):
    assert main(["run", "falling-bar", "--set", "material.rhoo=1", "--out", str(tmp_path)]) == 2
    assert "rho" in capsys.readouterr().err


def test_scenarios_and_show(capsys):
    assert main(["scenarios"]) == 0
    assert "falling-bar" in capsys.readouterr().out.split()
    assert main(["show", "falling-bar"]) == 0
    text = capsys.readouterr().out
    assert "lambda_s = 100.0" in text


def test_show_output_is_a_loadable_scenario(tmp_path, capsys):
    main(["show", "falling-bar"])
    path = tmp_path / "copy.toml"
    path.write_text(capsys.readouterr().out)
    assert to_dict(load(path)) == to_dict(load("falling-bar"))


@pytest.mark.slow
def test_a_sweep_case_runs_what_percussion_run_runs(tmp_path):
    """The child process of a sweep case (``percussion.studies.child``, run in its case
    folder) and ``percussion run`` call one function: the same files, the same summary,
    the same lines (but the folder's name and the time)."""
    import os
    import re
    import subprocess
    import sys

    (tmp_path / "tiny.toml").write_text(TINY)
    sets = ["--set", "solver.q_path=[1.01]"]
    command = subprocess.run([sys.executable, "-m", "percussion.cli", "run", str(tmp_path / "tiny.toml"), *sets,
                              "--out", str(tmp_path / "run"), "--quiet"], capture_output=True, text=True, timeout=300)
    (tmp_path / "case").mkdir()
    case = subprocess.run([sys.executable, "-m", "percussion.studies.child", str(os.getpid()),
                           str(tmp_path / "tiny.toml"), *sets], cwd=tmp_path / "case", capture_output=True,
                          text=True, timeout=300)
    assert command.returncode == case.returncode == 0, (command.stderr, case.stderr)
    assert sorted(p.name for p in (tmp_path / "run").iterdir()) == sorted(p.name for p in (tmp_path / "case").iterdir())
    a, b = (json.loads((tmp_path / d / "summary.json").read_text()) for d in ("run", "case"))
    assert a["objective"] == b["objective"] and a["parameters"] == b["parameters"] and a["n_fragments"] == b["n_fragments"]

    def same(text, folder):
        return re.sub(r"in \d+\.\d s", "in T s", text.replace(f"results in {folder}/", "results in OUT/"))

    assert same(command.stdout, str(tmp_path / "run")) == same(case.stdout, ".")
    assert command.stdout.startswith("percussion: tiny-bar: J = ") and command.stderr == case.stderr


def test_no_module_below_the_command_line_imports_it():
    """The layers' arrows run downwards: the command line (``percussion.cli``) imports the
    rest; nothing imports it (a sweep case's child process runs ``percussion.api.run``)."""
    import ast
    from pathlib import Path

    import percussion

    root = Path(percussion.__file__).parent
    climbing = []
    for path in sorted(root.rglob("*.py")):
        if path.name in ("cli.py", "__main__.py") and path.parent == root:
            continue
        package = ".".join(("percussion", *path.relative_to(root).with_suffix("").parts[:-1]))
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = package.split(".")
                base = base[: len(base) - node.level + 1] if node.level else []
                module = ".".join([*base, node.module] if node.module else base)
                names = [module] + [f"{module}.{a.name}" for a in node.names]
            if any(n == "percussion.cli" or n.startswith("percussion.cli.") for n in names):
                climbing.append(f"{path.relative_to(root)}:{node.lineno}")
    assert climbing == []


def test_the_exit_codes_are_the_documented_ones():
    from percussion.exit_codes import ExitCode
    from percussion.studies.runner import status_of

    assert {c.name: int(c) for c in ExitCode} == {"OK": 0, "INPUT": 2, "NOT_CONVERGED": 3, "SOLVER": 4,
                                                  "INTERRUPTED": 130}
    assert [status_of(int(c)) for c in ExitCode] == ["converged", "failed", "not converged", "failed", "interrupted"]
