"""``percussion calibrate`` and its score (``percussion.studies.claims``).

The claim rules are checked on hand-made ``summary.json`` dicts whose expected terms are
worked out by hand from the rules' text (docs/calibration.md); the study on a tiny mesh
(20 x 2, one velocity per bar) checks the files, resuming, a killed trial run again and
the refusals. No solve is needed for the rules.
"""

from __future__ import annotations

import csv
import json
import sys

import pytest

from percussion.cli import main
from percussion.studies import claims
from percussion.studies.claims import CLAIMS, score

# ---------------------------------------------------------------- hand-made summaries


def frag(area=1.0, motion="falls", touches=(), rotates=False, vn=None, ref=1562.5):
    return {"area": area, "motion": motion, "touches_obstacles": list(touches), "rotates": rotates,
            "normal_velocity": vn, "reference_speed": ref}


def zone(x, kind="band", area=0.01, through=True):
    return {"kind": kind, "centroid": [x, 100.0], "area_fraction": area, "through": through}


def summ(n=None, frags=None, zones=(), daf=None):
    frags = frags if frags is not None else [frag() for _ in range(n or 1)]
    n = len(frags) if n is None else n
    return {"n_fragments": n, "fragments": frags, "regime": {"zones": list(zones)},
            "damaged_area_fraction": sum(z["area_fraction"] for z in zones) if daf is None else daf}


SUPPORTS = (80.0, 2000.0, 3920.0)  # the falling bar's supports' middles


def paper() -> dict:
    """The paper's sequence as summaries: every claim met."""
    fragmented = [zone(x, "diffuse", 0.04) for x in SUPPORTS]
    five = [frag(motion="stops on the obstacle", touches=[1], vn=0.0)] + [
        frag(motion="falls", rotates=True) for _ in range(4)]
    light_rebounding = lambda n: summ(frags=[frag(motion="rebounds", touches=[i % 3]) for i in range(n)])  # noqa: E731
    return {
        ("heavy", 0.5): summ(1, daf=0.0), ("heavy", 1.0): summ(1, daf=0.0),
        ("heavy", 1.5625): summ(frags=five, zones=[zone(x) for x in (1000, 1900, 2100, 3000)]),
        ("heavy", 3.125): summ(7),
        ("heavy", 6.25): summ(5, zones=[zone(1000), *fragmented]),
        ("heavy", 12.5): summ(5, zones=[zone(1000), *fragmented]),
        ("heavy", 25.0): summ(2, zones=fragmented),
        ("heavy", 50.0): summ(2, zones=[zone(x, "diffuse", 0.045) for x in SUPPORTS]),
        ("light", 6.25): light_rebounding(4), ("light", 12.5): light_rebounding(4),
        ("light", 25.0): light_rebounding(6), ("light", 50.0): light_rebounding(6),
    }


def term(name, cases):
    return CLAIMS[name][1](cases)


def test_the_paper_sequence_meets_every_claim_and_nothing_meets_none():
    s = score(paper())
    assert s.terms == {n: 1.0 for n in CLAIMS} and s.value == 1.0 and s.missed == []
    empty = score({})
    assert empty.value == 0.0 and empty.met == []


def test_pieces_is_graded_by_the_distance_to_the_count():
    assert [claims.pieces(n, 5) for n in (5, 4, 6, 3, 2, 8, 1)] == pytest.approx([1, 2 / 3, 2 / 3, 1 / 3, 0, 0, 0])
    assert claims.pieces(None, 5) == 0.0


def test_heavy_intact_below_1():
    c = paper()
    assert term("heavy_intact_below_1", c) == 1.0
    c[("heavy", 0.5)] = summ(1, daf=0.2)          # one piece, damaged: 0.5
    assert term("heavy_intact_below_1", c) == pytest.approx(0.75)
    c[("heavy", 1.0)] = summ(3, daf=0.2)          # broken and damaged: 0
    assert term("heavy_intact_below_1", c) == pytest.approx(0.25)
    c[("heavy", 0.5)] = None                      # failed case
    assert term("heavy_intact_below_1", c) == 0.0
    c[("heavy", 0.5)] = summ(1, daf=0.0255)       # halfway between 0.001 and 0.05
    assert term("heavy_intact_below_1", c) == pytest.approx((0.5 + 0.25) / 2)


@pytest.mark.parametrize("n, expected", [(5, 1.0), (4, 2 / 3), (1, 0.0), (7, 1 / 3)])
def test_heavy_five_pieces(n, expected):
    c = paper()
    c[("heavy", 1.5625)] = summ(n)
    assert term("heavy_1.5625_five_pieces", c) == pytest.approx(expected)


def test_heavy_no_bounce_by_area():
    c = paper()
    assert term("heavy_1.5625_no_bounce", c) == 1.0
    c[("heavy", 1.5625)] = summ(frags=[frag(motion="rebounds", touches=[0, 1, 2])])  # the printed parameters
    assert term("heavy_1.5625_no_bounce", c) == 0.0
    c[("heavy", 1.5625)] = summ(frags=[frag(3.0, "rebounds", [0]), frag(1.0, "stops on the obstacle", [1])])
    assert term("heavy_1.5625_no_bounce", c) == pytest.approx(0.25)
    c[("heavy", 1.5625)] = summ(frags=[frag(1.0, "moves away"), frag(1.0, "falls")])
    assert term("heavy_1.5625_no_bounce", c) == pytest.approx(0.5)


def test_heavy_central_piece_stops_on_the_central_support():
    c = paper()
    assert term("heavy_1.5625_central_stops", c) == 1.0
    # the whole bar stopping on every support is not "the central piece"
    c[("heavy", 1.5625)] = summ(frags=[frag(motion="stops on the obstacle", touches=[0, 1, 2], vn=0.0)])
    assert term("heavy_1.5625_central_stops", c) == 0.0
    # a central piece rebounding at +V: 0; at +V/2: half of the partial credit 0.5
    c[("heavy", 1.5625)] = summ(frags=[frag(motion="rebounds", touches=[1], vn=1562.5), frag()])
    assert term("heavy_1.5625_central_stops", c) == 0.0
    c[("heavy", 1.5625)] = summ(frags=[frag(motion="rebounds", touches=[1], vn=781.25), frag()])
    assert term("heavy_1.5625_central_stops", c) == pytest.approx(0.25)
    # stopped on an end support only: not the central one
    c[("heavy", 1.5625)] = summ(frags=[frag(motion="stops on the obstacle", touches=[0], vn=0.0), frag()])
    assert term("heavy_1.5625_central_stops", c) == 0.0


def test_the_central_support_is_read_from_the_parameters():
    c = paper()
    s = summ(frags=[frag(motion="stops on the obstacle", touches=[0], vn=0.0), frag(), frag()])
    # obstacles listed middle first: index 0 is the central one
    s["parameters"] = {"geometry": {"height": 200.0}, "obstacles": [
        {"segment": [[1920.0, 0.0], [2080.0, 0.0]]}, {"segment": [[0.0, 0.0], [160.0, 0.0]]},
        {"segment": [[3840.0, 0.0], [4000.0, 0.0]]}]}
    c[("heavy", 1.5625)] = s
    assert term("heavy_1.5625_central_stops", c) == 1.0


def test_heavy_other_pieces_rotate():
    c = paper()
    assert term("heavy_1.5625_others_rotate", c) == 1.0
    c[("heavy", 1.5625)] = summ(frags=[frag(touches=[1]), frag(rotates=True), frag(rotates=False),
                                       frag(rotates=True), frag(rotates=False)])
    assert term("heavy_1.5625_others_rotate", c) == pytest.approx(0.5)
    c[("heavy", 1.5625)] = summ(frags=[frag(rotates=True)])  # one piece
    assert term("heavy_1.5625_others_rotate", c) == 0.0


def test_heavy_seven_pieces():
    c = paper()
    assert term("heavy_3.125_seven_pieces", c) == 1.0
    c[("heavy", 3.125)] = summ(1)
    assert term("heavy_3.125_seven_pieces", c) == 0.0
    c[("heavy", 3.125)] = summ(6)
    assert term("heavy_3.125_seven_pieces", c) == pytest.approx(2 / 3)


def test_heavy_fractures_with_fragmented_zones_over_the_supports():
    c = paper()
    name = "heavy_6.25_12.5_fractures_and_fragmented"
    assert term(name, c) == 1.0
    c[("heavy", 6.25)] = summ(3, zones=[zone(1000), zone(3000)])            # fractures only: 0.5
    assert term(name, c) == pytest.approx(0.75)
    c[("heavy", 12.5)] = summ(1, zones=[])                                  # nothing: 0
    assert term(name, c) == pytest.approx(0.25)
    # one piece, diffuse over the middle support only: 0 + 0.5/3
    c[("heavy", 12.5)] = summ(1, zones=[zone(2000, "diffuse")])
    assert term(name, c) == pytest.approx((0.5 + 0.5 / 3) / 2)
    # a diffuse zone far from every support does not count
    c[("heavy", 12.5)] = summ(1, zones=[zone(1000, "diffuse")])
    assert term(name, c) == pytest.approx(0.25)
    # two pieces are a fracture even where no band runs through (a band that stops part-way)
    c[("heavy", 12.5)] = summ(2, zones=[zone(1000, through=False)])
    assert term(name, c) == pytest.approx(0.5)
    c[("heavy", 12.5)] = summ(1, zones=[zone(1000, through=False)])
    assert term(name, c) == pytest.approx(0.25)


def test_heavy_only_fragmentation_over_the_supports_at_25_50():
    c = paper()
    name = "heavy_25_50_only_fragmentation"
    assert term(name, c) == 1.0
    # the printed parameters' 7 pieces: bands at the support edges (over them) and at mid-span
    bands = [zone(x, "band", 0.03) for x in (180, 1900, 2100, 3820)] + [zone(x, "band", 0.03) for x in (1060, 2940)]
    c[("heavy", 25.0)] = summ(7, zones=bands)
    assert term(name, c) == pytest.approx((0.5 * 0 + 0.5 * 4 / 6 + 1.0) / 2)
    c[("heavy", 50.0)] = summ(1, zones=[])
    assert term(name, c) == pytest.approx((0.5 * 4 / 6) / 2)


def test_heavy_fragmented_zones_barely_change_from_25_to_50():
    c = paper()
    name = "heavy_25_50_zones_stable"
    assert term(name, c) == 1.0                                         # 0.12 -> 0.135: x 1.125
    c[("heavy", 50.0)] = summ(2, zones=[zone(x, "diffuse", 0.08) for x in SUPPORTS])   # x 2: 0
    assert term(name, c) == 0.0
    c[("heavy", 50.0)] = summ(2, zones=[zone(x, "diffuse", 0.02) for x in SUPPORTS])   # / 2: 0
    assert term(name, c) == 0.0
    ratio = 1.5
    c[("heavy", 50.0)] = summ(2, zones=[zone(x, "diffuse", 0.04 * ratio) for x in SUPPORTS])
    import math

    expected = (math.log(2) - math.log(ratio)) / (math.log(2) - math.log(1.25))
    assert term(name, c) == pytest.approx(expected)
    c[("heavy", 25.0)] = summ(7, zones=[zone(1000)])                    # no diffuse zone at 25: 0
    assert term(name, c) == 0.0


def test_light_pieces_rebound():
    c = paper()
    assert term("light_rebounds", c) == 1.0
    c[("light", 6.25)] = summ(frags=[frag(motion="stops on the obstacle", touches=[1])])
    assert term("light_rebounds", c) == pytest.approx(0.75)
    c[("light", 12.5)] = summ(frags=[frag(motion="deforms", touches=[0, 1, 2])])
    c[("light", 25.0)] = None
    c[("light", 50.0)] = summ(frags=[frag(1.0, "rebounds", [0]), frag(1.0, "falls"), frag(3.0, "deforms", [1])])
    assert term("light_rebounds", c) == pytest.approx(0.25 / 4)


def test_light_four_pieces_and_more_parts_than_the_heavy_bar():
    c = paper()
    c[("light", 6.25)] = summ(3)
    c[("light", 12.5)] = summ(1)
    assert term("light_6.25_four_pieces", c) == pytest.approx(2 / 3)
    assert term("light_12.5_four_pieces", c) == 0.0
    assert term("light_more_parts_at_high_velocity", c) == 1.0
    c[("light", 25.0)] = summ(2)                     # as many as the heavy bar: not more
    assert term("light_more_parts_at_high_velocity", c) == 0.5
    c[("heavy", 50.0)] = None
    assert term("light_more_parts_at_high_velocity", c) == 0.0


# ---------------------------------------------------------------- the study on a tiny mesh

TINY = ["--mesh", "20x2", "--velocities", "12.5", "--workers", "2", "--quiet", "--set", "solver.moves=0",
        "--set", 'solver.starts=["continuation"]']


def rows(out):
    with open(out / "trials.csv", newline="") as f:
        return list(csv.DictReader(f))


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    out = tmp_path_factory.mktemp("calibration")
    assert main(["calibrate", "--trials", "2", "--out", str(out), *TINY]) == 0
    return out


@pytest.mark.slow
def test_a_two_trial_study_writes_its_files(study):
    assert (study / "study.db").is_file()
    r = rows(study)
    assert [x["number"] for x in r] == ["0", "1"] and {x["state"] for x in r} == {"COMPLETE"}
    assert r[0]["enqueued"] == "printed" and float(r[0]["lambda_s"]) == 100.0 and float(r[0]["mu"]) == 500.0
    best = json.loads((study / "best.json").read_text())
    assert best["score"] == max(float(x["score"]) for x in r)
    assert set(best["terms"]) == set(CLAIMS) and best["printed"]["trial"] == 0
    # the score is the mean of the stored terms, and the pieces are those of the cases' summaries
    for x in r:
        terms = [float(x[f"term:{n}"]) for n in CLAIMS]
        assert float(x["score"]) == pytest.approx(sum(terms) / len(terms))
        pieces = json.loads(x["pieces"])
        for bar in ("heavy", "light"):
            case = study / x["folder"] / bar / "velocity=0.0,-12500.0" / "summary.json"
            assert pieces[f"{bar} 12.5"] == json.loads(case.read_text())["n_fragments"]
    row = r[best["trial"]]
    assert best["parameters"] == pytest.approx({n: float(row[n]) for n in best["parameters"]})
    from percussion.studies.calibrate import scenario_sets

    heavy, light = scenario_sets({"lambda_s": 100.0, "mu": 500.0, "lambda": 100.0, "w": 2000.0, "c": 1000.0,
                                  "k": 0.1, "rho_scale": 2.0})
    assert "obstacles.lambda_s=100.0" in heavy and "material.rho=6e-05" in heavy and "material.rho=6e-06" in light


@pytest.mark.slow
def test_the_same_command_resumes_and_a_killed_trial_is_run_again(study):
    before = rows(study)
    assert main(["calibrate", "--trials", "3", "--out", str(study), *TINY]) == 0
    after = rows(study)
    assert len(after) == 3 and after[2]["state"] == "COMPLETE"
    for a, b in zip(before, after):
        assert a == b                                   # the old trials untouched
    # a command killed during trial 3 leaves it RUNNING in the study; its parameters are
    # those of trial 0 here, so that its sweeps' folder holds finished cases (kept, not run again)
    import optuna

    study_ = optuna.load_study(study_name="falling-bar", storage=f"sqlite:///{study / 'study.db'}")
    from percussion.studies.calibrate import PARAMETERS

    dists = {n: optuna.distributions.FloatDistribution(lo, hi, log=True) for n, (_, _, lo, hi) in PARAMETERS.items()}
    study_.enqueue_trial(study_.trials[0].params)
    killed = study_.ask(dists)
    assert killed.params == study_.trials[0].params
    case = study / after[0]["folder"] / "heavy" / "velocity=0.0,-12500.0" / "summary.json"
    stamp = case.stat().st_mtime_ns
    assert main(["calibrate", "--trials", "4", "--out", str(study), *TINY]) == 0
    r = rows(study)
    assert [x["state"] for x in r] == ["COMPLETE", "COMPLETE", "COMPLETE", "FAIL", "COMPLETE"]
    assert r[4]["retry_of"] == str(killed.number)
    assert {n: float(r[4][n]) for n in PARAMETERS} == pytest.approx(killed.params)
    assert r[4]["folder"] == r[0]["folder"] and case.stat().st_mtime_ns == stamp   # not solved again
    assert r[4]["score"] == r[0]["score"]
    # a third command that draws: it continues the sampler, it does not start it again (which
    # drew trial 2's point once more, its folder done, in a second)
    assert main(["calibrate", "--trials", "6", "--out", str(study), *TINY]) == 0
    r = rows(study)
    assert [x["state"] for x in r] == ["COMPLETE", "COMPLETE", "COMPLETE", "FAIL", "COMPLETE", "COMPLETE", "COMPLETE"]
    drawn = [x for x in r if x["state"] == "COMPLETE" and not x["retry_of"]]
    points = [tuple(float(x[n]) for n in PARAMETERS) for x in drawn]
    assert [x["number"] for x in drawn] == ["0", "1", "2", "5", "6"]
    assert len(set(points)) == len(points), points    # never a completed point again
    assert len({x["folder"] for x in drawn}) == len(drawn)
    for x in r[5:]:  # each new trial solved its own cases
        heavy = study / x["folder"] / "heavy" / "velocity=0.0,-12500.0"
        assert json.loads((heavy / "case.json").read_text())["status"] in ("converged", "not converged")


def test_the_sampler_draws_the_same_trials_whichever_command_runs_them(tmp_path):
    """The study's sampler for trial n depends on the seed and n: a study run by four
    commands (storage reloaded, a new sampler each time) draws exactly the points of the
    same study run by one, through the random start-up trials and TPE's modelled ones."""
    import math

    import optuna

    from percussion.studies.calibrate import N_STARTUP_TRIALS, PARAMETERS, sampler

    optuna.logging.set_verbosity(optuna.logging.WARNING)

    def objective(trial):
        x = [math.log10(trial.suggest_float(n, lo, hi, log=True)) for n, (_, _, lo, hi) in PARAMETERS.items()]
        return -sum((v - 1.0) ** 2 for v in x)

    n = N_STARTUP_TRIALS + 4
    one = optuna.create_study(sampler=sampler(0), direction="maximize")
    one.optimize(objective, n_trials=n)
    url = f"sqlite:///{tmp_path / 'study.db'}"
    for upto in (2, 3, N_STARTUP_TRIALS + 1, n):
        study = optuna.create_study(study_name="s", storage=url, sampler=sampler(0), direction="maximize",
                                    load_if_exists=True)
        study.optimize(objective, n_trials=upto - len(study.trials))
    assert [t.params for t in study.trials] == [t.params for t in one.trials]
    points = {tuple(t.params.values()) for t in one.trials}
    assert len(points) == n
    other = optuna.create_study(sampler=sampler(1), direction="maximize")
    other.optimize(objective, n_trials=2)
    assert other.trials[0].params != one.trials[0].params  # the seed matters


@pytest.mark.parametrize("argv, needle", [
    (["--trials", "-1"], "--trials -1: give a whole number >= 1"),
    (["--trials", "0"], "--trials 0"),
    (["--workers", "0"], "--workers 0"),
    (["--storage", "nosuchdb://x/y"], "--storage nosuchdb://x/y: cannot open it"),
    (["--mesh", "100"], "--mesh '100': give NXxNY"),
    (["--set", "material.mu=3"], "--set 'material.mu=3'"),
    (["--set", "solver.moves=-3"], "solver.moves"),
    (["--velocities", "fast"], "--velocities 'fast'"),
    (["--velocities", "-3"], "velocity -3.0"),
    (["--scheduler", "tcp://127.0.0.1:1"], "--scheduler tcp://127.0.0.1:1: cannot connect (Connection refused)"),
])
def test_bad_options_exit_2_with_a_message(tmp_path, capsys, argv, needle):
    assert main(["calibrate", "--out", str(tmp_path / "c"), "--quiet", *argv]) == 2
    err = capsys.readouterr().err
    assert needle in err and "Traceback" not in err and err.count("\n") == 1
    assert list(tmp_path.iterdir()) == []  # no folder, no lock, no study left behind


def test_a_bad_storage_into_an_existing_folder_leaves_it_as_it_was(tmp_path, capsys):
    (tmp_path / "notes.txt").write_text("mine")
    assert main(["calibrate", "--out", str(tmp_path), "--quiet", "--storage", "nosuchdb://x/y"]) == 2
    assert "--storage nosuchdb://x/y: cannot open it" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["notes.txt"]


def test_the_history_legend_covers_no_trial_name(tmp_path):
    from percussion.studies.calibrate import history_figure, plot_history

    two = [{"number": 0, "state": "COMPLETE", "score": 0.0, "enqueued": "printed"},
           {"number": 1, "state": "COMPLETE", "score": 0.0, "enqueued": "earlier search"}]
    many = two + [{"number": i, "state": "COMPLETE", "score": min(1.0, 0.1 * i), "enqueued": None}
                  for i in range(2, 12)] + [{"number": 12, "state": "FAIL", "score": None}]
    retried_last = many[:11] + [{**many[11], "enqueued": "earlier search"}]  # a named point at the right end
    for rows in (two, many, retried_last, [{**two[0], "score": 1.0}]):
        fig = history_figure(rows)
        fig.canvas.draw()
        renderer = fig.canvas.get_renderer()
        ax = fig.axes[0]
        legend = ax.get_legend().get_window_extent(renderer)
        frame = ax.get_window_extent(renderer)
        names = [t for t in ax.texts if t.get_text() in ("printed", "earlier search")]
        assert len(names) == sum(1 for r in rows if r.get("enqueued"))
        for t in names:
            box = t.get_window_extent(renderer)
            assert not box.overlaps(legend), t.get_text()
            assert frame.x0 <= box.x0 and box.x1 <= frame.x1 and frame.y0 <= box.y0 and box.y1 <= frame.y1, t.get_text()
        assert not legend.overlaps(frame)
    assert plot_history(two, tmp_path / "history.png").stat().st_size > 5_000
    assert history_figure([{"number": 0, "state": "FAIL", "score": None}]) is None


def test_the_help_names_every_file_and_the_default_workers(capsys, monkeypatch):
    import os

    from percussion.studies.cluster import default_workers

    for command in ("calibrate", "sweep"):
        with pytest.raises(SystemExit):
            main([command, "--help"])
        text = " ".join(capsys.readouterr().out.split())
        assert "(default: one per two cores, at least 1)" in text
        if command == "calibrate":
            for name in ("study.db", "trials.csv", "best.json", "history.png", "importance.json"):
                assert f" {name} " in text, name
    monkeypatch.setattr(os, "cpu_count", lambda: 16)
    assert default_workers() == 8  # what the help says
    monkeypatch.setattr(os, "cpu_count", lambda: 1)
    assert default_workers() == 1


def test_without_optuna_the_command_says_how_to_install_it(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "optuna", None)
    assert main(["calibrate", "--out", str(tmp_path), "--trials", "1"]) == 2
    assert "percussion calibrate needs optuna: pip install 'percussion[calibrate]'" in capsys.readouterr().err


# ---------------------------------------------------------------- the calibrated built-ins

CALIBRATED = {"obstacles.lambda_s": 3.72, "mu": 20800.0, "lambda": 70.0, "w": 2250.0, "c": 1.01, "k": 2.2,
              "rho_scale": 263.0}  # trial 59 of the study of docs/calibration.md, 3 digits


@pytest.mark.parametrize("name, rho", [("falling-bar-calibrated", 3e-5), ("falling-bar-light-calibrated", 3e-6)])
def test_the_calibrated_bars_are_the_printed_bars_with_the_studys_values(name, rho):
    import tomllib

    from percussion.scenario import builtin_text, from_dict, load, to_dict

    cal = to_dict(load(name))
    printed = to_dict(load(name.replace("-calibrated", "")))
    assert cal["name"] == name and tomllib.loads(builtin_text(name))["name"] == name
    m = cal["material"]
    assert m["rho"] == pytest.approx(rho * CALIBRATED["rho_scale"])
    assert {k: m[k] for k in ("mu", "lambda", "w", "c", "k")} == {k: CALIBRATED[k] for k in ("mu", "lambda", "w", "c", "k")}
    assert [o["lambda_s"] for o in cal["obstacles"]] == [3.72] * 3
    # everything else is the printed bar's: geometry, mesh, supports, velocity, r, q, solver
    for key in ("geometry", "mesh", "before", "solver", "clamped", "percussions"):
        assert cal.get(key) == printed.get(key), key
    assert [(o["segment"], o["normal"], o["gap"]) for o in cal["obstacles"]] == \
        [(o["segment"], o["normal"], o["gap"]) for o in printed["obstacles"]]
    assert (m["r"], m["q"]) == (printed["material"]["r"], printed["material"]["q"])
    assert "#" in builtin_text(name) and "percussion calibrate" in builtin_text(name)


def test_a_second_calibration_into_the_same_folder_is_refused(tmp_path, capsys):
    from conftest import held_lock
    from percussion.studies.calibrate import LOCK_FILE

    out = tmp_path / "busy"
    out.mkdir()
    with held_lock(out / LOCK_FILE):
        code = main(["calibrate", "--trials", "1", "--out", str(out), *TINY])
    err = capsys.readouterr().err
    assert code == 2 and "is used by another calibration (pid 1 on elsewhere)" in err
    assert "study.db" not in {p.name for p in out.iterdir()}
