"""``percussion sweep`` (issue 13): cases on Dask, one folder each, the table, never losing work.

Tiny cases (the falling bar on 50 × 2 elements, the ``continuation`` start only: about
2 s of ``percussion run`` each, most of it the process start) on real ``LocalCluster``s;
the file takes about 45 s on the 2-core machine.

Checked against these mutations (each made in ``src/percussion/studies/``, seen to fail,
undone): the table's ``objective`` × (1 + 1e-12) (table values); the obstacle column
from ``0.99 × speed`` instead of ``normal_velocity`` (rigid-rebound restitution); done
cases not recognized as done (kill and rerun: the finished case's files rewritten); no
``flock`` on ``.sweep.lock`` (second sweep); a task's exception not recorded (failing
cases); earlier cases of the folder left out of the table, a case done under another
name not recognized (new values); the ``--set`` prefix of the message replaced (bad
values); exit 2 taken as converged (status; the run's folder without ``summary.json``
is still recorded failed); ``--restart`` not passed for an interrupted attempt (kill and
rerun); an attempt at other parameters continued (attempt test); quotes not tracked in
the ``;`` split; no ``PR_SET_PDEATHSIG`` in the case's process (lost worker).
"""

import csv
import io
import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
import tomllib
from pathlib import Path

import pytest

import percussion
from percussion.cli import main
from percussion.scenario import ScenarioError
from percussion.studies import SweepError
from percussion.studies.cases import case_name, parse_vary, plan_cases, split_values
from percussion.studies.regime_map import grid_cells, order_key
from percussion.studies.runner import PARTIAL, message_of, run_case, status_of
from percussion.studies.sweep import LOCK_FILE
from percussion.studies.table import lookup

RUN_FILES = ("summary.json", "result.vtu", "damage.png", "velocity.png", "divergence.png", "fragments.png",
             "lines.csv", "lines.png", "temperature.png")  # what percussion run writes (README, Outputs)
SET = ["mesh.nx=50", "mesh.ny=2", 'solver.starts=["continuation"]']
SET_ARGS = [a for s in SET for a in ("--set", s)]
THREE = "before.velocity=[0,-1000];[0,-6250];[0,-12500]"
NAMES = ["velocity=0,-1000", "velocity=0,-6250", "velocity=0,-12500"]
ROW_FROM_SUMMARY = {  # table column: summary.json key
    "objective": "objective",
    "kkt_residual": "kkt_residual",
    "n_fragments": "n_fragments",
    "converged": "converged",
    "kinetic_energy_before": "kinetic_energy_before",
    "kinetic_energy_after": "kinetic_energy_after",
    "damaged_area_fraction": "damaged_area_fraction",
    "solve_time_s": "wall_time_s",
    "start": "start",
}


def _summary(folder: Path) -> dict:
    return json.loads((folder / "summary.json").read_text())


def _stats(folder: Path) -> dict:
    return {p.name: (p.stat().st_ino, p.stat().st_mtime_ns, p.stat().st_size) for p in sorted(folder.iterdir())}


@pytest.fixture(scope="module")
def three(tmp_path_factory):
    out = tmp_path_factory.mktemp("sweep") / "three"
    notes = []
    table = percussion.sweep("falling-bar", [THREE], SET, out=out, workers=2, say=notes.append)
    return out, table, notes


@pytest.mark.slow
def test_three_case_sweep_writes_three_folders_and_three_rows(three):
    out, table, _ = three
    assert table.exit_code == 0 and table.failed == [] and sorted(table.ran) == sorted(NAMES)
    assert sorted(p.name for p in out.iterdir() if p.is_dir() and not p.name.startswith(".")) == sorted(NAMES)
    for name in NAMES:
        for f in (*RUN_FILES, "case.json", "checkpoint.npz"):
            assert (out / name / f).is_file(), (name, f)
        case = json.loads((out / name / "case.json").read_text())
        assert case["status"] == "converged" and case["exit_code"] == 0
    lines = (out / "sweep.csv").read_text().splitlines()
    assert len(lines) == 4 and lines[0].startswith("before.velocity,case,status,exit_code,message")
    data = json.loads((out / "sweep.json").read_text())
    assert [c["case"] for c in data["cases"]] == NAMES  # in the order of the values
    assert data["vary"] == {"before.velocity": ["[0,-1000]", "[0,-6250]", "[0,-12500]"]}
    assert data["units"]["objective"] == "N*mm (per mm of depth in 2-D)"
    assert data["units"]["obstacle0_normal_velocity"] == "mm/s"
    assert (out / "regime_map.png").stat().st_size > 10_000
    # no attempt left behind, and a finished case holds no trace of having been one
    assert [p.name for p in (out / PARTIAL).iterdir() if p.is_dir()] == []
    for name in NAMES:
        assert not (out / name / "attempt.json").exists()
        log = (out / name / "run.log").read_text()
        assert PARTIAL not in log and str(out) not in log, log
        assert "results in ./" in log  # the run's own line: its output folder is the case folder


@pytest.mark.slow
def test_the_regime_strip_names_the_unit_of_the_varied_key(three):
    from percussion.studies.regime_map import grid_figure, key_label, strip_figure

    out, table, _ = three
    fig = strip_figure(out, table.rows, "before.velocity", "title")
    texts = [t.get_text() for t in fig.texts]
    assert "before.velocity (mm/s)" in texts
    grid = grid_figure([{**r, "material.rho": 3e-5} for r in table.rows], ["before.velocity", "material.rho"], "t")
    ax = grid.axes[0]
    assert (ax.get_xlabel(), ax.get_ylabel()) == ("before.velocity (mm/s)", "material.rho (N*s^2/mm^4)")
    assert key_label("obstacles.lambda_s") == "obstacles.lambda_s (N*s^2/mm^3)"
    assert key_label("obstacles[1].gap") == "obstacles[1].gap (mm)"
    assert key_label("mesh.nx") == "mesh.nx" and key_label("solver.moves") == "solver.moves"  # counts: no unit


@pytest.mark.slow
def test_table_values_are_those_of_the_summaries(three):
    out, table, _ = three
    data = json.loads((out / "sweep.json").read_text())
    csv_rows = list(csv.DictReader(io.StringIO((out / "sweep.csv").read_text())))
    assert len(csv_rows) == 3
    for row, csv_row in zip(data["cases"], csv_rows):
        s = _summary(out / row["folder"])
        for col, key in ROW_FROM_SUMMARY.items():
            assert row[col] == s[key], col
        assert row["regime"] == s["regime"]["regime"]
        assert row["kinetic_energy_ratio"] == pytest.approx(s["kinetic_energy_after"] / s["kinetic_energy_before"])
        assert row["before.velocity"] == s["parameters"]["before"]["velocity"]
        # the CSV holds the same numbers (repr: exact round trip) and the values as TOML
        for col in ("objective", "kkt_residual", "kinetic_energy_after", "damaged_area_fraction"):
            assert float(csv_row[col]) == s[col]
        assert int(csv_row["n_fragments"]) == s["n_fragments"] and csv_row["converged"] == "true"
        assert tomllib.loads("v = " + csv_row["before.velocity"])["v"] == s["parameters"]["before"]["velocity"]
    assert table.rows == data["cases"]


@pytest.mark.slow
def test_obstacle_columns_give_the_rigid_rebound_velocity(three):
    """At 1 m/s the bar rebounds whole: the velocity of the piece over every support is the
    rigid-limit restitution V (λs A − m) / (λs A + m) (SPEC §1; A = 480 mm of contact: three
    supports of 160 mm, m = ρ × area)."""
    out, table, _ = three
    row = next(r for r in table.rows if r["folder"] == "velocity=0,-1000")
    m, lambda_s_A = 3e-5 * 4000 * 200, 100.0 * 480.0
    expected = 1000.0 * (lambda_s_A - m) / (lambda_s_A + m)
    for i in range(3):
        assert row[f"obstacle{i}_normal_velocity"] == pytest.approx(expected, rel=1e-4)
        assert row[f"obstacle{i}_motion"] == "rebounds"
    assert row["n_fragments"] == 1 and row["regime"] == "not fractured"
    broken = next(r for r in table.rows if r["folder"] == "velocity=0,-12500")
    assert broken["n_fragments"] > 1 and broken["regime"] == "fractured"


def _sweep_cmd(out, vary, workers=1):
    return [sys.executable, "-m", "percussion.cli", "sweep", "falling-bar", "--vary", vary, *SET_ARGS,
            "--workers", str(workers), "--out", str(out), "--progress"]


@pytest.mark.slow
def test_killed_sweep_run_again_finishes_the_missing_cases_only(three, tmp_path):
    out = tmp_path / "killed"
    vary = "before.velocity=[0,-1000];[0,-12500];[0,-3000]"
    names = ["velocity=0,-1000", "velocity=0,-12500", "velocity=0,-3000"]
    proc = subprocess.Popen(_sweep_cmd(out, vary), start_new_session=True, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 60
    finished, started = [], []
    # kill once the first case is done and the second has written a checkpoint
    while not (finished and started) and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.01)
        finished = list(out.glob("*/case.json"))
        started = list(out.glob(f"{PARTIAL}/*/checkpoint.npz"))
    os.killpg(proc.pid, signal.SIGKILL)  # the sweep, its Dask workers and the cases' processes
    proc.wait()
    finished = list(out.glob("*/case.json"))
    assert len(finished) == 1, "the sweep should have been killed after its first case"
    done = finished[0].parent
    before = _stats(done)
    inode = done.stat().st_ino
    interrupted = [p.parent.name for p in out.glob(f"{PARTIAL}/*/checkpoint.npz")]
    again = subprocess.run(_sweep_cmd(out, vary), capture_output=True, text=True, timeout=120)
    assert again.returncode == 0, again.stderr
    assert "1 done before, kept (not run again)" in again.stderr
    rows = json.loads((out / "sweep.json").read_text())["cases"]
    assert [r["case"] for r in rows] == names and all(r["status"] == "converged" for r in rows)
    assert _stats(done) == before and done.stat().st_ino == inode  # not recomputed, not rewritten
    # the case killed mid-solve went on from its checkpoint, to the same J as without the kill
    assert interrupted == ["velocity=0,-12500"]
    assert "1 continue from the checkpoint of an interrupted attempt" in again.stderr
    case = json.loads((out / interrupted[0] / "case.json").read_text())
    assert case["resumed"] is True and "--restart" in (out / interrupted[0] / "run.log").read_text()
    resumed = next(r for r in rows if r["case"] == "velocity=0,-12500")
    uninterrupted = next(r for r in three[1].rows if r["case"] == "velocity=0,-12500")
    assert resumed["objective"] == pytest.approx(uninterrupted["objective"], rel=1e-9)
    assert resumed["n_fragments"] == uninterrupted["n_fragments"]


@pytest.mark.slow
def test_failing_cases_are_recorded_and_the_others_complete(tmp_path, capsys):
    """One case's run fails (moving away from the supports: no collision, exit 2), one
    case's task raises (its attempt folder is blocked by a file); the third completes.
    Run again: the failed cases are tried again, the finished one kept."""
    out = tmp_path / "failing"
    (out / PARTIAL).mkdir(parents=True)
    (out / PARTIAL / "velocity=0,-2000").write_text("in the way")
    vary = "before.velocity=[0,-1000];[0,1000];[0,-2000]"
    code = main(["sweep", "falling-bar", "--vary", vary, *SET_ARGS, "--workers", "2", "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 4
    rows = {r["case"]: r for r in json.loads((out / "sweep.json").read_text())["cases"]}
    assert rows["velocity=0,-1000"]["status"] == "converged"
    up = rows["velocity=0,1000"]
    assert up["status"] == "failed" and up["exit_code"] == 2 and "no collision" in up["message"]
    assert up["converged"] is False and up["objective"] is None
    raised = rows["velocity=0,-2000"]
    assert raised["status"] == "failed" and "FileExistsError" in raised["message"]
    assert "case velocity=0,1000 failed: error: falling-bar.toml: no collision" in err
    assert (out / "regime_map.png").is_file()
    kept = _stats(out / "velocity=0,-1000")
    (out / PARTIAL / "velocity=0,-2000").unlink()
    code = main(["sweep", "falling-bar", "--vary", vary, *SET_ARGS, "--workers", "2", "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 4 and "2 failed before, run again" in err
    rows = {r["case"]: r for r in json.loads((out / "sweep.json").read_text())["cases"]}
    assert len(rows) == 3 and rows["velocity=0,-2000"]["status"] == "converged"
    assert rows["velocity=0,1000"]["status"] == "failed"
    assert _stats(out / "velocity=0,-1000") == kept


@pytest.mark.slow
def test_a_case_whose_process_dies_is_recorded_as_failed(tmp_path):
    """Crash isolation: the case's ``percussion run`` process killed (SIGKILL, as the
    out-of-memory killer does) -> the task returns a failed record naming the signal and
    publishes it; the task itself does not raise."""
    import psutil

    out = tmp_path / "crash"
    source = "falling-bar"
    [vary] = parse_vary(["before.velocity=[0,-12500]"], source, [*SET[:2], "mesh.nx=200"])
    [case] = plan_cases(source, [vary], [*SET[:2], "mesh.nx=200"])
    import dataclasses

    result = {}
    thread = threading.Thread(target=lambda: result.update(run_case(str(out), source, dataclasses.asdict(case))))
    thread.start()
    me = psutil.Process()
    child = None
    deadline = time.monotonic() + 30
    while child is None and time.monotonic() < deadline:
        time.sleep(0.05)
        child = next((c for c in me.children() if "percussion.studies.child" in " ".join(c.cmdline())), None)
    assert child is not None
    time.sleep(0.3)
    child.kill()
    thread.join(60)
    assert result["status"] == "failed" and result["exit_code"] == -signal.SIGKILL
    assert "killed by SIGKILL" in result["message"]
    assert json.loads((out / case.name / "case.json").read_text())["status"] == "failed"
    assert not (out / case.name / "summary.json").exists()


@pytest.mark.slow
def test_sweep_runs_on_the_scheduler_given(tmp_path):
    from distributed import Client, LocalCluster

    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        with Client(cluster) as client:
            workers = set(client.scheduler_info()["workers"])
        table = percussion.sweep("falling-bar", ["material.rho=3e-5;3e-6"], [*SET, "before.velocity=[0,-1000]"],
                                 out=tmp_path / "remote", scheduler=cluster.scheduler_address)
    assert len(table.rows) == 2 and table.exit_code == 0
    assert {r["worker"] for r in table.rows} <= workers and all(r["worker"] for r in table.rows)


@pytest.mark.slow
def test_new_values_add_cases_and_keep_the_old(three, tmp_path):
    out = tmp_path / "more"
    shutil.copytree(three[0], out)
    old = {n: _stats(out / n) for n in NAMES}
    notes = []
    table = percussion.sweep("falling-bar", ["before.velocity=[0,-1000];[0,-1562.5]"], SET, out=out, workers=1,
                             say=notes.append)
    assert table.ran == ["velocity=0,-1562.5"] and table.kept == ["velocity=0,-1000"]
    assert "1 done before, kept (not run again), 1 new" in notes[0]
    assert "2 case(s) of earlier sweeps" in notes[1]
    rows = json.loads((out / "sweep.json").read_text())["cases"]
    assert [r["case"] for r in rows] == ["velocity=0,-1000", "velocity=0,-1562.5", "velocity=0,-12500",
                                         "velocity=0,-6250"]
    assert {n: _stats(out / n) for n in NAMES} == old
    # another key: the case rho = 3e-5 at 12.5 m/s is the earlier velocity=0,-12500, not run again
    table = percussion.sweep("falling-bar", ["material.rho=3e-5"], [*SET, "before.velocity=[0,-12500]"], out=out)
    assert table.ran == [] and table.kept == ["velocity=0,-12500"] and len(table.rows) == 4
    assert all(r["material.rho"] == 3e-5 for r in table.rows)  # read from each case's parameters
    assert {n: _stats(out / n) for n in NAMES} == old


@pytest.mark.slow
def test_other_parameters_under_the_same_names_are_refused(three, tmp_path):
    out = tmp_path / "other"
    shutil.copytree(three[0], out)
    table_before = (out / "sweep.csv").read_bytes()
    with pytest.raises(SweepError, match=r"velocity=0,-1000/ holds that case with other parameters .*mesh\.ny"):
        percussion.sweep("falling-bar", [THREE], [*SET, "mesh.ny=3"], out=out)
    assert (out / "sweep.csv").read_bytes() == table_before


def test_a_second_sweep_into_the_same_folder_is_refused(tmp_path, capsys):
    from conftest import held_lock

    out = tmp_path / "busy"
    out.mkdir()
    with held_lock(out / LOCK_FILE):
        code = main(["sweep", "falling-bar", "--vary", THREE, *SET_ARGS, "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and "is being written by another sweep (pid 1 on elsewhere)" in err
    assert sorted(p.name for p in out.iterdir()) == [LOCK_FILE]


def test_bad_values_are_named_before_anything_runs(tmp_path, capsys):
    out = tmp_path / "bad"
    code = main(["sweep", "falling-bar", "--vary", "material.rho=3e-5;3e-6;1e-5;-1;2e-5", "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and not out.exists()
    # the message of run --set for the same value, named by its place
    assert ("--vary material.rho, value 4 of 5 ('-1'): falling-bar.toml: material.rho = -1 is out of range: "
            "rho must be > 0 (from --set material.rho=-1)") in err
    assert "Traceback" not in err
    for vary, message in [
        ("material.rho=3e-5;abc", "--vary material.rho, value 2 of 2 ('abc'): 'abc' is not a valid value"),
        ("material.rhoo=1", "--vary material.rhoo: unknown key material.rhoo; did you mean 'rho'?"),
        ("material.rho=3e-5;3.0e-5", "gives the same scenario as value 1 ('3e-5')"),
        ("material.rho=1;;2", "value 2 of 3 (''): empty value"),
        ("material.rho", "expected KEY=V1;V2;..."),
    ]:
        assert main(["sweep", "falling-bar", "--vary", vary, "--out", str(out)]) == 2
        assert message in capsys.readouterr().err
    assert main(["sweep", "falling-bar", "--vary", "material.rho=1", "--set", "material.rho=2"]) == 2
    assert "also given to --set" in capsys.readouterr().err
    assert main(["sweep", "falling-bar", "--out", str(out)]) == 2
    assert "nothing to vary" in capsys.readouterr().err
    assert not out.exists()


def test_without_distributed_the_message_says_what_to_install(monkeypatch, tmp_path, capsys):
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed -> ImportError
    code = main(["sweep", "falling-bar", "--vary", "material.rho=3e-5;3e-6", "--out", str(tmp_path / "x")])
    assert code == 2
    assert capsys.readouterr().err == (
        "percussion: error: percussion sweep needs dask.distributed: pip install 'percussion[sweep]'\n")


def test_values_are_split_at_semicolons_outside_strings():
    assert split_values("[0,-1000];[0,-1562.5] ; 3") == ["[0,-1000]", "[0,-1562.5]", "3"]
    assert split_values('"a;b";\'c;d\';e') == ['"a;b"', "'c;d'", "e"]
    assert split_values('"x\\";y";z') == ['"x\\";y"', "z"]


def test_case_names_are_readable_and_distinct():
    assert case_name({"before.velocity": [0, -1562.5], "material.rho": 3e-05}) == "velocity=0,-1562.5__rho=3e-05"
    assert case_name({"obstacles[0].gap": 1, "obstacles[1].gap": 2}) == "obstacles_0_.gap=1__obstacles_1_.gap=2"
    long = case_name({"name": "x" * 300})
    assert len(long) == 120 and "~" in long
    assert case_name({"name": "a/b"}) == "name=a_b"
    [vary] = parse_vary(["name=a/b;a_b"], "falling-bar", [])
    names = [c.name for c in plan_cases("falling-bar", [vary], [])]
    assert len(set(names)) == 2 and all(n.startswith("name=a_b~") for n in names)
    # a mapping from Python: values as TOML
    [vary] = parse_vary({"before.velocity": [[0, -1000.0], "[0, -2000]"]}, "falling-bar", [])
    assert vary.texts == ("[0, -1000.0]", "[0, -2000]") and vary.values == ([0, -1000.0], [0, -2000])


def test_every_combination_is_a_case_first_key_slowest():
    varies = parse_vary(["material.rho=3e-5;3e-6", "before.velocity=[0,-1000];[0,-2000];[0,-3000]"],
                        "falling-bar", SET)
    cases = plan_cases("falling-bar", varies, SET)
    assert [c.name for c in cases[:3]] == ["rho=3e-05__velocity=0,-1000", "rho=3e-05__velocity=0,-2000",
                                           "rho=3e-05__velocity=0,-3000"]
    assert len(cases) == 6 and len({c.name for c in cases}) == 6
    assert cases[4].overrides == [*SET, "material.rho=3e-6", "before.velocity=[0,-2000]"]
    assert cases[4].parameters["material"]["rho"] == 3e-6 and cases[4].parameters["mesh"]["nx"] == 50
    with pytest.raises(ScenarioError, match="--vary before.velocity is given twice"):
        parse_vary(["before.velocity=[0,-1]", "before.velocity=[0,-2]"], "falling-bar", [])


def test_status_and_message_of_a_case_process():
    assert [status_of(c) for c in (0, 3, 2, 4, 130, -9, 1)] == [
        "converged", "not converged", "failed", "failed", "interrupted", "failed", "failed"]
    log = "percussion: warning: x\npercussion: solver failure: NaN in every start\nmore\n"
    assert message_of(4, log) == "solver failure: NaN in every start"
    assert message_of(-9, "").startswith("the case's process was killed by SIGKILL")
    assert message_of(1, "Traceback ...\nValueError: boom\n") == "exit code 1: ValueError: boom"
    assert message_of(0, log) == ""


def test_lookup_of_keys_in_parameters():
    p = {"material": {"rho": 3e-5}, "obstacles": [{"gap": 0.0}, {"gap": 0.0}, {"gap": 1.0}],
         "solver": {"interior_point": {"tolerance": 1e-9}}}
    assert lookup(p, "material.rho") == 3e-5
    assert lookup(p, "obstacles[2].gap") == 1.0
    assert lookup(p, "obstacles.gap") == [0.0, 0.0, 1.0]
    assert lookup({"obstacles": [{"gap": 2.0}] * 3}, "obstacles.gap") == 2.0
    assert lookup(p, "solver.interior_point.tolerance") == 1e-9
    assert lookup(p, "material.mu") is None and lookup(p, "obstacles[5].gap") is None


def test_regime_grid_and_order():
    assert sorted([[0, -12500], [0, -1000], [0, -6250]], key=order_key) == [[0, -1000], [0, -6250], [0, -12500]]
    assert sorted([3e-5, 3e-6, 1e-5], key=order_key) == [3e-6, 1e-5, 3e-5]
    rows = [
        {"a": 2, "b": 1.0, "status": "converged", "converged": True, "regime": "fractured", "n_fragments": 3},
        {"a": 1, "b": 1.0, "status": "not converged", "converged": False, "regime": "not fractured",
         "n_fragments": 1},
        {"a": 1, "b": 0.5, "status": "failed", "converged": False, "regime": None, "n_fragments": None},
    ]
    xs, ys, regime, text = grid_cells(rows, ["a", "b"])
    assert xs == [1, 2] and ys == [0.5, 1.0]
    assert regime == [["failed", "missing"], ["not fractured", "fractured"]]
    assert text == [["×", ""], ["1 nc", "3"]]


def test_the_live_display_keeps_the_last_cases_name_whole_at_80_columns():
    from rich.console import Console

    from percussion.studies.display import SweepDisplay

    name = "velocity=0.0,-12500.0,rho=3e-05"
    d = SweepDisplay(None, total=12, reused=3)
    d.update(running=2, slots=2)
    d.finished({"name": name, "status": "converged", "wall_time_s": 12.3},
               {"n_fragments": 7, "regime": "fragmented", "objective": 3.9e9})
    console = Console(file=io.StringIO(), width=80, soft_wrap=False)  # as the live display renders it
    shown = ["".join(s.text for s in line) for line in console.render_lines(d, console.options, pad=False)]
    assert all(len(line) <= 80 for line in shown)
    assert shown[0].startswith("sweep: 4/12 done (3 from before), 1 running, 0 failed, ")
    assert shown[1].startswith(f"last: {name}: converged, 7 piece(s), fragmented")
    assert "".join(shown[1:]).endswith("12.3 s") and "…" not in "".join(shown)


def test_progress_lines_count_cases_and_estimate_the_rest():
    from percussion.studies.display import SweepDisplay, duration

    assert [duration(s) for s in (4.4, 65, 7322)] == ["4 s", "1 min 05 s", "2 h 02 min"]
    stream = io.StringIO()
    d = SweepDisplay("log", total=4, reused=1, stream=stream)
    d.update(running=1, slots=1)
    assert d.line().startswith("sweep: 1/4 done (1 from before), 1 running, 0 failed, ") and d.estimate() is None
    d.finished({"name": "a", "status": "converged", "wall_time_s": 10.0},
               {"n_fragments": 7, "regime": "fractured", "objective": 3.9e9})
    d.finished({"name": "b", "status": "failed", "wall_time_s": 2.0, "message": "boom"}, None)
    lines = stream.getvalue().splitlines()
    assert lines[0].startswith("percussion: sweep [2/4] a: converged, 7 piece(s), fractured, J = 3.900000e+09, 10.0 s (")
    assert lines[1].startswith("percussion: sweep [3/4] b: FAILED: boom, 2.0 s (")
    # one case left, the mean of the two run: 6 s, counted down from the last one
    assert 5.0 < d.estimate() <= 6.0 and "1 running" not in d.line() and "1 failed" in d.line()
    quiet = io.StringIO()
    SweepDisplay(None, 1, 0, stream=quiet).finished({"name": "c", "status": "converged"}, {"n_fragments": 1,
                                                     "regime": "x", "objective": 1.0})
    assert quiet.getvalue() == ""


def test_an_attempt_at_other_parameters_is_not_continued(tmp_path):
    from percussion.studies.runner import _own_attempt

    partial = tmp_path / "p"
    partial.mkdir()
    _own_attempt(partial, {"a": 1})
    (partial / "checkpoint.npz").write_bytes(b"state")
    _own_attempt(partial, {"a": 1})  # the same case interrupted: its checkpoint is kept
    assert (partial / "checkpoint.npz").read_bytes() == b"state"
    _own_attempt(partial, {"a": 2})  # another case under that name: started afresh
    assert sorted(p.name for p in partial.iterdir()) == ["attempt.json"]
    (partial / "checkpoint.npz").write_bytes(b"state")
    (partial / "attempt.json").unlink()  # whose attempt is unknown
    _own_attempt(partial, {"a": 2})
    assert not (partial / "checkpoint.npz").exists()


@pytest.mark.slow
def test_a_lost_worker_leaves_no_case_computing(tmp_path):
    """The process running a case's task killed (a lost Dask worker): the case's
    ``percussion run`` process dies with it (PR_SET_PDEATHSIG) instead of computing on
    into the folder that Dask's retry of the case will use."""
    import dataclasses

    import psutil

    [vary] = parse_vary(["before.velocity=[0,-12500]"], "falling-bar", ["mesh.nx=200", "mesh.ny=10"])
    [case] = plan_cases("falling-bar", [vary], ["mesh.nx=200", "mesh.ny=10"])
    code = ("import json, sys; from percussion.studies.runner import run_case; "
            "run_case(sys.argv[1], 'falling-bar', json.loads(sys.argv[2]))")
    worker = subprocess.Popen([sys.executable, "-c", code, str(tmp_path), json.dumps(dataclasses.asdict(case))])
    try:
        child = None
        deadline = time.monotonic() + 30
        while child is None and time.monotonic() < deadline:
            time.sleep(0.05)
            child = next((c for c in psutil.Process(worker.pid).children() if "percussion.studies.child" in
                          " ".join(c.cmdline())), None)
        assert child is not None
        while not (tmp_path / PARTIAL / case.name / "checkpoint.npz").exists() and time.monotonic() < deadline:
            time.sleep(0.05)  # solving (not starting up: the child checks its parent at its start)
        assert child.is_running()
        worker.kill()
        worker.wait()
        assert psutil.wait_procs([child], timeout=5)[1] == [], "the case's process outlived its worker"
    finally:
        worker.kill()
        if child is not None and child.is_running():
            child.kill()  # do not leave it computing when the check fails
    assert not (tmp_path / case.name).exists()  # nothing published


@pytest.mark.slow
def test_a_case_runs_without_the_dask_workers_allocator_setting(tmp_path, monkeypatch):
    """Dask's nanny sets MALLOC_TRIM_THRESHOLD_=65536 in its workers (1.5 × the CPU time
    of a solve at 8,000 elements): the case's process starts without it, with the rest of
    the worker's environment."""
    import dataclasses

    import psutil

    monkeypatch.setenv("MALLOC_TRIM_THRESHOLD_", "65536")
    monkeypatch.setenv("PERCUSSION_TEST_SENTINEL", "kept")
    source = "falling-bar"
    [vary] = parse_vary(["before.velocity=[0,-12500]"], source, [*SET[:2], "mesh.nx=200"])
    [case] = plan_cases(source, [vary], [*SET[:2], "mesh.nx=200"])
    result = {}
    thread = threading.Thread(target=lambda: result.update(run_case(str(tmp_path / "env"), source, dataclasses.asdict(case))))
    thread.start()
    me, child, environ = psutil.Process(), None, None
    deadline = time.monotonic() + 30
    while environ is None and time.monotonic() < deadline:
        time.sleep(0.02)
        child = next((c for c in me.children() if "percussion.studies.child" in " ".join(c.cmdline())), None)
        if child is not None:
            try:
                environ = child.environ()
            except psutil.Error:
                child = None
    assert environ is not None
    child.kill()
    thread.join(60)
    assert environ.get("PERCUSSION_TEST_SENTINEL") == "kept"
    assert "MALLOC_TRIM_THRESHOLD_" not in environ


# ------------------------------------------------------------ refused input leaves nothing


def test_an_out_that_is_a_file_is_refused_by_name(tmp_path, capsys):
    afile = tmp_path / "table.csv"
    afile.write_text("x")
    code = main(["sweep", "falling-bar", "--vary", THREE, *SET_ARGS, "--out", str(afile)])
    err = capsys.readouterr().err
    assert code == 2 and err == f"percussion: error: --out {afile}: it exists and is not a folder\n"
    code = main(["sweep", "falling-bar", "--vary", THREE, *SET_ARGS, "--out", str(afile / "sub")])
    err = capsys.readouterr().err
    assert code == 2 and f"--out {afile / 'sub'}: {afile} exists and is not a folder" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["table.csv"] and afile.read_text() == "x"


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.parametrize("address, needle", [
    (None, "cannot connect (Connection refused); is `dask scheduler` running there?"),
    ("nonsense", "not a scheduler address"),
    ("foo://127.0.0.1:8786", "unknown address scheme 'foo'"),
    ("tcp://127.0.0.1", "not a scheduler address"),
])
def test_a_bad_scheduler_is_refused_at_once_and_leaves_no_folder(tmp_path, capsys, address, needle):
    address = address or f"tcp://127.0.0.1:{_free_port()}"  # nothing listens there
    out = tmp_path / "new" / "sweep"
    t0 = time.perf_counter()
    code = main(["sweep", "falling-bar", "--vary", THREE, *SET_ARGS, "--scheduler", address, "--out", str(out)])
    err = capsys.readouterr().err
    assert time.perf_counter() - t0 < 5.0
    assert code == 2 and err.startswith(f"percussion: error: --scheduler {address}: ") and needle in err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert list(tmp_path.iterdir()) == []


def test_a_refused_command_removes_only_what_it_created(tmp_path):
    from percussion.studies.folders import claimed_folder

    def refused(holder):
        return ValueError(f"busy: {holder}")

    out = tmp_path / "a" / "b"
    with pytest.raises(KeyError):
        with claimed_folder(out, ".lock", refused, ValueError) as held:
            assert held == out.resolve() and (out / ".lock").is_file()
            raise KeyError("refused inside")
    assert list(tmp_path.iterdir()) == []  # a/, a/b/ and the lock: all this call made
    # an existing folder stays, with what it held; a folder that got content stays whole
    (tmp_path / "kept").mkdir()
    (tmp_path / "kept" / "mine.txt").write_text("x")
    with pytest.raises(KeyError):
        with claimed_folder(tmp_path / "kept" / "new", ".lock", refused, ValueError) as held:
            (held / "result.csv").write_text("written")
            raise KeyError("after writing")
    assert sorted(p.name for p in (tmp_path / "kept").iterdir()) == ["mine.txt", "new"]
    assert sorted(p.name for p in (tmp_path / "kept" / "new").iterdir()) == [".lock", "result.csv"]
    # a folder held by another command: refused, nothing removed
    from conftest import held_lock

    busy = tmp_path / "busy"
    busy.mkdir()
    with held_lock(busy / ".lock"):
        with pytest.raises(ValueError, match="busy: pid 1 on elsewhere"):
            with claimed_folder(busy, ".lock", refused, ValueError):
                pass
    assert sorted(p.name for p in busy.iterdir()) == [".lock"]


# ------------------------------------------------------ a real scheduler and its workers


def _dask(*args, log):
    return subprocess.Popen([sys.executable, "-m", "dask", *args], stdout=log, stderr=subprocess.STDOUT,
                            start_new_session=True)


@pytest.mark.slow
def test_a_sweep_on_a_dask_scheduler_and_workers_survives_a_worker_killed_mid_case(tmp_path):
    """``dask scheduler`` and two ``dask worker`` processes (no nanny: the worker process
    is the command) on the loopback, as a user starts them; the sweep given
    ``--scheduler``. One worker is killed (SIGKILL) while its case is solving, after the
    case wrote a checkpoint: the case's process dies with it, the scheduler gives the case
    to the other worker, which continues it from the checkpoint; every case converges."""
    import psutil

    info = tmp_path / "scheduler.json"
    log = open(tmp_path / "dask.log", "wb")
    procs = [_dask("scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard", "--scheduler-file",
                   str(info), log=log)]
    try:
        deadline = time.monotonic() + 60
        while not info.is_file() and time.monotonic() < deadline:
            time.sleep(0.1)
        address = json.loads(info.read_text())["address"]
        for _ in range(2):
            procs.append(_dask("worker", address, "--nthreads", "1", "--no-nanny", "--no-dashboard",
                               "--memory-limit", "0", log=log))
        from distributed import Client

        with Client(address, timeout="30s") as client:
            client.wait_for_workers(2, timeout=60)
            workers = {pid: a for a, pid in client.run(os.getpid).items()}
        out = tmp_path / "remote"
        vary = "before.velocity=[0,-6250];[0,-12500]"
        cmd = [sys.executable, "-m", "percussion.cli", "sweep", "falling-bar", "--vary", vary, *SET_ARGS,
               "--set", "mesh.nx=200", "--scheduler", address, "--out", str(out), "--progress"]
        sweep_proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        killed = None
        deadline = time.monotonic() + 120
        while killed is None and time.monotonic() < deadline and sweep_proc.poll() is None:
            time.sleep(0.05)
            for p in procs[1:]:
                try:
                    children = psutil.Process(p.pid).children()
                except psutil.Error:
                    continue
                child = next((c for c in children if "percussion.studies.child" in " ".join(c.cmdline())), None)
                if child is None:
                    continue
                try:
                    attempt = Path(child.cwd())  # the case's attempt folder, OUT/.partial/<case>/
                except psutil.Error:
                    continue
                case = attempt.name
                if (attempt / "checkpoint.npz").is_file():
                    os.kill(p.pid, signal.SIGKILL)
                    killed = (p, child, case)
                    break
        assert killed is not None, "no case was caught solving"
        worker, child, case = killed
        assert psutil.wait_procs([child], timeout=10)[1] == [], "the case's process outlived its worker"
        stdout, stderr = sweep_proc.communicate(timeout=240)
        assert sweep_proc.returncode == 0, stderr
        rows = {r["case"]: r for r in json.loads((out / "sweep.json").read_text())["cases"]}
        assert sorted(rows) == ["velocity=0,-12500", "velocity=0,-6250"]
        assert all(r["status"] == "converged" for r in rows.values())
        record = json.loads((out / case / "case.json").read_text())
        survivor = next(a for pid, a in workers.items() if pid != worker.pid)
        assert record["worker"] == survivor and record["resumed"] is True
        assert {r["worker"] for r in rows.values()} <= set(workers.values())
        assert "2 case(s): 2 run now" in stdout
    finally:
        for p in reversed(procs):
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
        for p in reversed(procs):
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
        log.close()
