"""``percussion reproduce``: the claims table's new rules (each true and false on hand-written
summaries), the report built from fixture summaries (its tables, Markdown and HTML
agreeing, the HTML self-contained), the errors of the command, and one small end-to-end
run (a 40 × 2 bar at two speeds, both parameter sets, the mesh-objectivity bars at two
sizes, the ring and the slab on coarse meshes; one worker) that writes report.md and
report.html and, run again into the same folder, reuses every case.

Mutations checked (each made by hand in ``claims_table.py``, each made a test here fail,
each undone):

* ``compression_larger``: ``>`` turned into ``<`` (test_compression_larger_*);
* ``OPENING`` 0.01 → 0.1 (test_opening_fractures_show_high_div);
* ``opening_is_high_div``: the rigidity factor dropped (``0.5 + 0.5 * rigid`` → ``1.0``), the
  opening factor dropped (``float(opens) *`` removed);
* ``line_verdict``: ``all(at_fracture)`` → ``any(at_fracture)``; ``FLAT_FRACTION`` 0.7 → 0.0;
  ``DAMAGED`` 0.5 → 0.05 (test_line_verdict_*);
* ``well_defined_fractures``: ``== "fractured"`` dropped (only the pieces counted);
* ``light_central_rebound``: ``"rebounds"`` → ``"falls"``;
* ``ring_fragmented_above_contact``: 30° → 90°; ``down=True`` → ``False``;
* ``ring_vertical_fracture_top``: ``kind == "band"`` → ``"diffuse"``;
* ``slab_minor_and_major``: ``<= 0.5 *`` → ``<= 1.0 *``;
* ``mesh_objective``: 0.02 → 0.2; 0.25 → 1.0;
* ``verdict_word``: ``>= 0.5`` → ``> 0.5`` (a 0.5 term would read "differs").
"""

from __future__ import annotations

import copy
import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

from percussion.cli import main
from percussion.studies import claims as paper
from percussion.studies.objectivity import Objectivity
from percussion.studies.reproduction import Case, Plan, Results, reproduce
from percussion.studies.reproduction import claims_table as ct
from percussion.studies.reproduction.document import Document, Figure, Paragraph, Table, to_html, to_markdown
from percussion.studies.reproduction.report import bar_table, build, motion_summary

H, V = 20.0, 1562.5


def zone(kind="band", through=True, x=2000.0, y=100.0, area=10000.0, mode="opening", div=None, v=V, h=H):
    """A ``regime.zones[]`` entry; ``div`` as a multiple of U-/h̄ (default: 0.02 opening, 0.001 closed)."""
    div = (0.02 if mode == "opening" else 0.001) if div is None else div
    return {"kind": kind, "through": through, "centroid": [x, y], "area": area, "area_fraction": area / 800000.0,
            "mode": mode, "mean_div_U_plus": div * v / h}


def fragment(motion="falls", touches=(), rotates=False, vn=-0.5, residual=1e-12, area=100000.0, debris=False, v=V):
    return {"area": area, "motion": motion, "touches_obstacles": list(touches), "rotates": rotates,
            "normal_velocity": vn * v, "reference_speed": v, "fit_residual": residual, "debris": debris}


def summary(n=1, regime="not fractured", zones=(), fragments=None, debris=0, damaged=0.0, v=V, h=H, geometry=None):
    s = {"n_fragments": n, "n_debris": debris, "damaged_area_fraction": damaged, "impact_speed": v,
         "mesh": {"h": h, "n_elements": 2000}, "converged": True, "ambiguity": None,
         "regime": {"regime": regime, "zones": list(zones)},
         "fragments": list(fragments if fragments is not None else [fragment(v=v)] * n),
         "kinetic_energy_before": 1.0, "kinetic_energy_after": 0.5, "objective": 1.0}
    if geometry:
        s["parameters"] = {"geometry": geometry}
    return s


def case(s):
    return Case(s)


# ------------------------------------------------------------------ the new rules, both ways

def test_well_defined_fractures_needs_pieces_and_bands():
    assert ct.well_defined_fractures(case(summary(5, "fractured"))) == 1.0
    assert ct.well_defined_fractures(case(summary(1, "not fractured"))) == 0.0
    assert ct.well_defined_fractures(case(summary(5, "fragmented"))) == 0.0
    assert ct.well_defined_fractures(case(summary(3, "fractured", debris=2))) == 0.0  # 1 piece + 2 debris


def test_compression_larger_true_when_closed_bands_are_larger():
    s = summary(3, "fractured", [zone(mode="closed", area=30000.0), zone(mode="opening", area=10000.0)])
    assert ct.compression_larger(case(s)) == 1.0


def test_compression_larger_false_when_traction_bands_are_larger_or_one_mode_missing():
    s = summary(3, "fractured", [zone(mode="closed", area=10000.0), zone(mode="opening", area=30000.0)])
    assert ct.compression_larger(case(s)) == 0.0
    only_closed = summary(3, "fractured", [zone(mode="closed", area=30000.0)])
    assert ct.compression_larger(case(only_closed)) == 0.0
    not_through = summary(3, "fractured", [zone(mode="closed", area=3e4, through=False), zone(mode="opening")])
    assert ct.compression_larger(case(not_through)) == 0.0


def test_opening_fractures_show_high_div():
    good = summary(3, "fractured", [zone(mode="opening", div=0.02)], [fragment()] * 3)
    assert ct.opening_is_high_div(case(good)) == 1.0
    low = summary(3, "fractured", [zone(mode="closed", div=0.005)], [fragment()] * 3)
    assert ct.opening_is_high_div(case(low)) == 0.0  # rigid pieces, but no band opens
    partial = summary(3, "fractured", [zone(mode="opening", div=0.02, through=False)], [fragment()] * 3)
    assert ct.opening_is_high_div(case(partial)) == 0.0
    bent = summary(3, "fractured", [zone(mode="opening", div=0.02)], [fragment(residual=0.3)] * 3)
    assert ct.opening_is_high_div(case(bent)) == 0.5
    nothing = summary(1, "not fractured", [], [fragment(residual=0.3)])
    assert ct.opening_is_high_div(case(nothing)) == 0.0


def _line(jump_at=2000.0, ramp=False):
    x = np.arange(0.0, 4001.0, 10.0)
    if ramp:  # a bending bar: U+_x changes everywhere, a little at each step
        return x, V * (x / 4000.0 - 0.5)  # 0.0025 U- per 10 mm step: not rigid
    ux = np.where(x < jump_at, -0.2 * V, 0.2 * V)
    k = np.searchsorted(x, jump_at)
    ux[k - 1:k + 1] = [-0.05 * V, 0.05 * V]  # the jump spread over a band of two samples
    return x, ux


def test_line_verdict_true_for_a_jump_at_a_fracture_and_rigid_elsewhere():
    x, ux = _line()
    beta = np.where(np.abs(x - 2000.0) <= 20.0, 0.3, 1.0)  # damaged (β+ ≤ 0.5), not broken through
    score, text = ct.line_verdict(x, ux, beta, V, H)
    assert score == 1.0, text
    assert text.startswith("1 jump(s), 1 at a fracture")


def test_line_verdict_false_for_a_jump_away_from_damage_a_bending_line_or_no_jump():
    x, ux = _line()
    sound = np.ones_like(x)
    assert ct.line_verdict(x, ux, sound, V, H)[0] == 0.0  # a jump where the bar is sound
    far = np.where(np.abs(x - 3000.0) <= 20.0, 0.0, 1.0)
    assert ct.line_verdict(x, ux, far, V, H)[0] == 0.0  # damage, but 1000 mm from the jump
    x2, bend = _line(ramp=True)
    damaged = np.where(np.abs(x2 - 2000.0) <= 20.0, 0.0, 1.0)
    assert ct.line_verdict(x2, bend, damaged, V, H)[0] == 0.0  # not piecewise rigid
    assert ct.line_verdict(x, np.full_like(x, 0.3 * V), damaged, V, H)[0] == 0.0  # rigid, no jump
    # two jumps, one at a fracture and one not: every jump must be at a fracture
    ux2 = ux + np.where(x >= 3000.0, 0.2 * V, 0.0)
    score, text = ct.line_verdict(x, ux2, np.where(np.abs(x - 2000.0) <= 20.0, 0.0, 1.0), V, H)
    assert score == 0.0 and text.startswith("2 jump(s), 1 at a fracture"), text


def test_read_lines(tmp_path):
    (tmp_path / "lines.csv").write_text(
        "x (mm),U+_x at y=50 mm (mm/s),U+_y at y=50 mm (mm/s),U+_x at y=150 mm (mm/s),U+_y at y=150 mm (mm/s)\n"
        "0.0,1.0,2.0,3.0,4.0\n10.0,5.0,6.0,7.0,8.0\n")
    (y1, x1, u1), (y2, _, u2) = ct.read_lines(tmp_path)
    assert (y1, y2) == (50.0, 150.0)
    assert list(x1) == [0.0, 10.0] and list(u1) == [1.0, 5.0] and list(u2) == [3.0, 7.0]


def test_light_central_crack_rule():
    central = [fragment("falls", (0,)), fragment("rebounds", (1,), vn=0.3), fragment("falls", (2,))]
    assert ct.light_central_rebound(case(summary(3, "fractured", fragments=central))) == 1.0
    falling = [fragment("falls", (0,)), fragment("falls", (1,)), fragment("falls", (2,))]
    assert ct.light_central_rebound(case(summary(3, "fractured", fragments=falling))) == 0.0
    whole = [fragment("rebounds", (0, 1, 2), vn=1.0)]
    assert ct.light_central_rebound(case(summary(1, fragments=whole))) == 0.0


RING = {"kind": "annulus", "center": [0.0, 500.0], "inner_radius": 300.0, "outer_radius": 500.0}


def test_ring_fragmented_zone_above_the_contact():
    below = summary(2, "fragmented", [zone("diffuse", True, 20.0, 100.0)], geometry=RING)
    assert ct.ring_fragmented_above_contact(below) == 1.0
    top = summary(2, "fragmented", [zone("diffuse", True, 0.0, 900.0)], geometry=RING)
    assert ct.ring_fragmented_above_contact(top) == 0.0
    side = summary(2, "fragmented", [zone("diffuse", True, 400.0, 400.0)], geometry=RING)  # 76° from the bottom
    assert ct.ring_fragmented_above_contact(side) == 0.0
    partial = summary(2, "fragmented", [zone("diffuse", False, 0.0, 100.0)], geometry=RING)
    assert ct.ring_fragmented_above_contact(partial) == 0.0
    band = summary(2, "fractured", [zone("band", True, 0.0, 100.0)], geometry=RING)
    assert ct.ring_fragmented_above_contact(band) == 0.0


def test_ring_vertical_fracture_at_the_top():
    assert ct.ring_vertical_fracture_top(summary(2, "fractured", [zone("band", True, 30.0, 900.0)], geometry=RING)) == 1.0
    assert ct.ring_vertical_fracture_top(summary(2, "fractured", [zone("band", True, 400.0, 800.0)], geometry=RING)) == 0.0
    assert ct.ring_vertical_fracture_top(summary(2, "fractured", [zone("band", False, 0.0, 900.0)], geometry=RING)) == 0.0
    assert ct.ring_vertical_fracture_top(summary(2, "fractured", [zone("diffuse", True, 0.0, 900.0)], geometry=RING)) == 0.0
    assert ct.ring_vertical_fracture_top(summary(2, "fractured", [zone("band", True, 0.0, 100.0)], geometry=RING)) == 0.0


def test_slab_minor_and_major_cracks():
    assert ct.slab_minor_and_major(summary(2, "fractured", [zone(area=1000.0), zone(through=False, area=300.0)])) == 1.0
    assert ct.slab_minor_and_major(summary(2, "fractured", [zone(area=1000.0)])) == 0.5
    assert ct.slab_minor_and_major(summary(1, "fractured", [zone(through=False, area=1000.0), zone(area=300.0)])) == 0.5
    assert ct.slab_minor_and_major(summary(2, "fractured", [zone(area=1000.0), zone(area=800.0)])) == 0.5
    assert ct.slab_minor_and_major(summary(1)) == 0.0


def _objectivity(pieces, areas, diffs):
    rows = [{"study": "bar", "parameters": "printed", "h": h, "pieces_without_debris": n, "damaged_area_fraction": a,
             "mean_abs_damage_difference_to_finest": d} for h, n, a, d in zip((20.0, 10.0), pieces, areas, diffs)]
    return Results(Plan("fixture"), objectivity=Objectivity(rows=rows))


def test_mesh_objective_rule():
    v = ct.mesh_objective(_objectivity((7, 7), (0.10, 0.11), (0.01, 0.0)), "printed")
    assert v.term == 1.0 and v.word == "agrees"
    v = ct.mesh_objective(_objectivity((1, 3), (0.004, 0.04), (0.03, 0.0)), "printed")
    assert v.term == 0.0 and v.word == "differs", v.observed
    v = ct.mesh_objective(_objectivity((7, 7), (0.196, 0.143), (0.046, 0.0)), "printed")
    assert math.isclose(v.term, 1 / 3) and v.word == "differs"
    assert ct.mesh_objective(Results(Plan("fixture")), "printed").word == "not run"


def test_verdict_words():
    assert [ct.verdict_word(t) for t in (None, 0.0, 0.49, 0.5, 0.67, 0.999, 1.0)] == [
        "not run", "differs", "differs", "partly", "partly", "agrees", "agrees"]


# ------------------------------------------------------------------ the report from fixtures

PLAN = Plan("fixture", heavy_velocities=(1.5625, 3.125), light_velocities=(6.25,), objectivity_sizes=(),
            objectivity_ring_sizes=(), ring=False, slab=False)


def _fixture_results() -> Results:
    r = Results(PLAN)
    rigid_rebound = summary(1, "not fractured", fragments=[fragment("rebounds", (0, 1, 2), vn=1.0)])
    five = summary(5, "fractured", [zone(mode="closed", area=3e4, x=2100.0), zone(mode="opening", area=1e4, x=1000.0)],
                   [fragment("falls", (0,), rotates=True), fragment("stops on the obstacle", (1,), vn=0.0),
                    fragment("falls", (2,), rotates=True), fragment("falls", rotates=True),
                    fragment("falls", rotates=True)])
    for v in PLAN.heavy_velocities:
        r.bars[("printed", "heavy", v)] = Case(copy.deepcopy(rigid_rebound))
    r.bars[("calibrated", "heavy", 1.5625)] = Case(five)
    r.bars[("calibrated", "heavy", 3.125)] = Case(None, status="failed", message="out of memory")
    r.bars[("printed", "light", 6.25)] = Case(copy.deepcopy(rigid_rebound))
    r.bars[("calibrated", "light", 6.25)] = Case(summary(4, "fractured", fragments=[fragment("rebounds", (1,), vn=0.2)]
                                                        + [fragment("falls")] * 3))
    return r


def test_bar_table_from_fixture_summaries():
    t = bar_table(_fixture_results(), "heavy")
    assert [row[0] for row in t.rows] == ["1.5625", "3.125"]
    assert t.rows[0][1:4] == ["not fractured", "1", "rebounds ×1 (+1.00 U-)"]
    assert t.rows[0][4:6] == ["fractured", "5"]
    assert "stops on the obstacle ×1 (+0.00 U-)" in t.rows[0][6] and "falls ×4 (-0.50 U-, rotating)" in t.rows[0][6]
    assert t.rows[1][4] == "failed: out of memory"


def test_motion_summary_groups_pieces_and_leaves_out_debris():
    s = summary(3, fragments=[fragment("rebounds", vn=1.0), fragment("rebounds", vn=0.98),
                              fragment("falls", debris=True)])
    assert motion_summary(s) == "rebounds ×2 (+0.98 to +1.00 U-)"
    assert motion_summary(None) == "—"


def test_claims_table_has_every_claim_of_spec_section_5():
    table = ct.evaluate(_fixture_results())
    assert len(table) == 22
    keys = [e["key"] for e in table]
    assert len(set(keys)) == 22
    assert set(paper.CLAIMS) <= set(keys)  # every rule of the calibration's score is a row
    for e in table:
        assert e["paper"] and e["rule"]
        for p in ("printed", "calibrated"):
            assert e[p]["verdict"] in ("agrees", "partly", "differs", "not run", "—")


def test_claims_table_verdicts_from_fixture_summaries():
    table = {e["key"]: e for e in ct.evaluate(_fixture_results())}
    # heavy 0.5 and 1 m/s are not in the plan
    assert table["heavy_intact_below_1"]["printed"]["verdict"] == "not run"
    five = table["heavy_1.5625_five_pieces"]
    assert (five["printed"]["verdict"], five["calibrated"]["verdict"]) == ("differs", "agrees")
    # the note is computed from the results: the printed bar is whole at both speeds of the plan
    assert five["printed"]["notes"] == ["heavy onset"] and five["printed"]["reason"] == (
        "With the printed parameters the heavy bar is not fractured at any speed run (1.5625, 3.125 m/s)")
    assert five["calibrated"]["reason"] == "" and five["calibrated"]["notes"] == []
    assert table["heavy_1.5625_central_stops"]["calibrated"]["verdict"] == "agrees"
    # the calibrated 3.125 m/s case failed: it scores 0
    assert table["heavy_3.125_seven_pieces"]["calibrated"]["verdict"] == "differs"
    assert "failed" in table["heavy_3.125_seven_pieces"]["calibrated"]["observed"]
    # compression bands larger at 1.5625 (1), the failed 3.125 case 0: mean 0.5
    comp = table["heavy_compression_larger"]["calibrated"]
    assert comp["term"] == 0.5 and comp["verdict"] == "partly"
    assert table["light_6.25_four_pieces"]["calibrated"]["verdict"] == "agrees"
    assert table["light_central_crack"]["printed"]["verdict"] == "not run"  # light 12.5 not planned
    assert table["ring_vertical_fracture_top"]["printed"]["verdict"] == "not run"
    assert table["ring_vertical_fracture_top"]["calibrated"]["verdict"] == "—"
    # without files the lines cannot be read: the rule scores 0 and says why
    lines = table["heavy_lines_jump"]["calibrated"]
    assert lines["term"] == 0.0 and "no lines.csv" in lines["observed"]


def _cells(md_table: str) -> list[list[str]]:
    return [[c.strip().replace("\\|", "|") for c in re.split(r"(?<!\\)\|", line.strip())[1:-1]]
            for line in md_table.splitlines() if line.startswith("|") and not line.startswith("|---")]


def test_markdown_and_html_hold_the_same_tables(tmp_path):
    doc, _ = build(_fixture_results(), tmp_path)
    md, page = to_markdown(doc, tmp_path), to_html(doc)
    assert len(doc.tables) >= 5
    html_tables = re.findall(r"<table>(.*?)</table>", page, flags=re.S)
    assert len(html_tables) == len(doc.tables)
    for t, h in zip(doc.tables, html_tables):
        html_rows = re.findall(r"<tr>(.*?)</tr>", h, flags=re.S)
        assert len(html_rows) == len(t.rows) + 1
        for row, html_row in zip([t.header, *t.rows], html_rows):
            cells = re.findall(r"<t[hd]>(.*?)</t[hd]>", html_row, flags=re.S)
            text = [re.sub(r"<[^>]+>", "", c).replace("&lt;", "<").replace("&gt;", ">").replace("&amp;", "&")
                    for c in cells]
            assert text == [re.sub(r"\*\*|`", "", str(c)) for c in row]
        # the same rows are in the Markdown
        assert any(all(str(c).replace("\n", " ") in line for c in t.rows[0][:2])
                   for line in md.splitlines() if line.startswith("|"))
    assert sum(len(_cells(block)) for block in md.split("\n\n") if block.startswith("|")) == \
        sum(len(t.rows) + 1 for t in doc.tables)


def test_html_is_self_contained_and_embeds_the_pictures(tmp_path):
    from matplotlib.figure import Figure as MplFigure

    png = tmp_path / "img" / "a.png"
    png.parent.mkdir()
    fig = MplFigure(figsize=(1, 1))
    fig.savefig(png)
    doc = Document("t").add(Paragraph("see [the calibration](../calibration.md), [the web](https://example.org) and "
                                      "[below](#x); `a<b` **c & d**"), Figure(png, "a picture"),
                            Table(["a", "b"], [["1 | 2", "x"]]))
    page = to_html(doc)
    srcs = re.findall(r'\bsrc="([^"]*)"', page)
    assert srcs and all(s.startswith("data:image/png;base64,") for s in srcs)
    assert re.findall(r'\bhref="([^"]*)"', page) == ["../calibration.md", "https://example.org", "#x"]
    assert '<a href="../calibration.md">the calibration</a>' in page
    assert "<code>a&lt;b</code>" in page and "<strong>c &amp; d</strong>" in page
    md = to_markdown(doc, tmp_path)
    assert "![a picture](img/a.png)" in md and "| 1 \\| 2 | x |" in md


# ------------------------------------------------------------------ the command

def test_bad_out_is_refused_without_a_traceback(tmp_path, capsys):
    afile = tmp_path / "report.txt"
    afile.write_text("x")
    assert main(["reproduce", "--out", str(afile), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "error: --out" in err and "not a folder" in err and "Traceback" not in err
    assert main(["reproduce", "--out", str(afile / "sub"), "--quiet"]) == 2
    assert f"--out {afile / 'sub'}: {afile} exists and is not a folder" in capsys.readouterr().err
    assert main(["reproduce", "--workers", "0", "--out", str(tmp_path / "r"), "--quiet"]) == 2
    assert "--workers 0" in capsys.readouterr().err


def test_run_json_records_the_command_as_given(tmp_path, monkeypatch, capsys):
    import percussion.studies.reproduction as reproduction

    seen = {}

    def fake(quick, out, workers=None, progress=None, say=None, command=None):
        seen.update(quick=quick, out=out, workers=workers, command=command)
        raise reproduction.ReproduceError("stop here")

    monkeypatch.setattr(reproduction, "reproduce", fake)
    out = tmp_path / "my results"
    assert main(["reproduce", "--quick", "--out", str(out), "--workers", "3", "--quiet"]) == 2
    assert seen == {"quick": True, "out": str(out), "workers": 3,
                    "command": f"percussion reproduce --quick --out '{out}' --workers 3 --quiet"}
    assert capsys.readouterr().err == "percussion: error: stop here\n"


TINY = Plan("tiny", bar_size=100.0, heavy_velocities=(1.5625, 12.5), light_velocities=(), objectivity_sizes=(100.0, 50.0),
            objectivity_ring_sizes=(), ring_size=50.0, slab_size=76.2)


@pytest.mark.slow
def test_small_reproduction_end_to_end_and_again(tmp_path, monkeypatch):
    import percussion.studies.reproduction.report as report

    monkeypatch.setattr(report, "DOCS", Path(__file__).resolve().parents[1] / "docs")  # as from a checkout
    out = tmp_path / "rep"
    r = reproduce(out=out, workers=1, plan=TINY)
    assert r.exit_code in (0, 3)
    t = r.results.timing
    assert t["command"] == f"percussion reproduce --out {out} --workers 1" and t["workers"] == 1
    assert t["ran"] == 10 and t["kept"] == 0  # 2 speeds x 2 sets, 2 sizes x 2 sets, the ring, the slab
    md, page = (out / "report.md").read_text(), (out / "report.html").read_text()
    assert "## 6. Every claim of the paper" in md and "6. Every claim of the paper" in page
    for f in r.files["figures"]:
        assert f.is_file() and f.stat().st_size < 200_000
        assert f"]({f.relative_to(out).as_posix()})" in md
    assert page.count('src="data:image/png;base64,') == len(r.files["figures"]) >= 8
    assert not re.findall(r'\bsrc="(?!data:)', page)
    for href in re.findall(r'\bhref="(?!https?://|#)([^"#]*)', page):  # links to the docs: they resolve
        assert (out / href).resolve().is_file(), href
    claims = json.loads((out / "claims.json").read_text())["claims"]
    assert len(claims) == 22 and claims == r.claims
    assert {"heavy_1.5625_five_pieces", "slab_minor_and_major"} <= {c["key"] for c in claims}
    slab = next(c for c in claims if c["key"] == "slab_minor_and_major")
    assert slab["printed"]["verdict"] != "not run"
    # again into the same folder: every case is kept, the report rewritten
    again = reproduce(out=out, workers=1, plan=TINY)
    assert again.results.timing["ran"] == 0 and again.results.timing["kept"] == 10
    assert again.claims == r.claims
    assert len(json.loads((out / "run.json").read_text())["runs"]) == 2
