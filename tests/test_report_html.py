"""The reproduction report as a page to read: the HTML at a phone's width (viewport,
tables in sideways-scrolling boxes, pictures never wider than the page nor larger than
their pixels, wide pictures scrolling at a phone's width), links to the docs that are
links and resolve, the notes under the claims table (each said once, computed from the
results), the warning at the top of a report on coarse meshes; and, where Chromium is
installed, the page measured in a browser at 1400 and 390 px (slow).

Mutations seen to fail (each made by hand, each undone):

* document.py: the viewport ``<meta>`` dropped (test_page_declares_the_viewport...);
  the ``<div class="table">`` wrapper dropped; ``overflow-x: auto`` → ``visible``;
  links to files rendered as text again (``label (<code>path</code>)``,
  test_links_to_the_docs_are_links_that_resolve); ``png_width`` reading bytes 12:16
  (the chunk length: every picture "wide") and ``WIDE_FIGURE`` 900 → 9000
  (test_wide_pictures_scroll_at_a_phones_width);
* report.py: the notes written in each row instead of once (the reason text in the
  cell: test_each_note_is_said_once_under_the_claims_table); ``coarse_plan`` →
  ``False`` and ``bar_size > 20`` → ``>= 20`` (test_a_report_on_coarse_meshes_says_so...);
  ``docs_link`` returning ``"../" + name`` always (the link from a folder outside
  docs/ does not resolve);
* claims_table.py: ``_onset`` with ``broken[0]`` → ``broken[-1]`` (the first fracture
  at the wrong speed) and ``contact_to_mass`` without the segment length (1 mm per
  support: 12.5 instead of 2,000) (test_notes_follow_the_results); the trade-off note
  counting ``partly`` as met.
"""

from __future__ import annotations

import copy
import re
import shutil
import sys
from pathlib import Path

import pytest
from matplotlib.figure import Figure as MplFigure

from percussion.studies.reproduction import FULL, QUICK, Case, Plan, Results
from percussion.studies.reproduction import claims_table as ct
from percussion.studies.reproduction.document import (Document, Figure, Note, Paragraph, Table, WIDE_FIGURE,
                                                       png_width, to_html, to_markdown)
from percussion.studies.reproduction.report import build, coarse_plan, docs_link

ROOT = Path(__file__).resolve().parents[1]
V = 1562.5

# the falling bar's printed parameters, as summary.json → parameters holds them
BAR = {"geometry": {"kind": "rectangle", "length": 4000.0, "height": 200.0, "origin": [0.0, 0.0]},
       "material": {"rho": 3e-05, "mu": 500.0, "lambda": 100.0, "r": 0.5, "q": 1.01, "c": 1000.0, "k": 0.1,
                    "w": 2000.0},
       "obstacles": [{"segment": [[a, 0.0], [b, 0.0]], "normal": [0.0, 1.0], "lambda_s": 100.0, "gap": 0.0}
                     for a, b in ((0.0, 160.0), (1920.0, 2080.0), (3840.0, 4000.0))]}


def _summary(n=1, regime="not fractured", motion="rebounds", v=V, rho=3e-5, debris=0):
    parameters = copy.deepcopy(BAR)
    parameters["material"]["rho"] = rho
    frags = [{"area": 800000.0 / n, "motion": motion, "touches_obstacles": [0, 1, 2] if n == 1 else [1],
              "rotates": False, "normal_velocity": v, "reference_speed": v, "fit_residual": 1e-12, "debris": False}
             for _ in range(n)]
    return {"n_fragments": n + debris, "n_debris": debris, "damaged_area_fraction": 0.0 if n == 1 else 0.1,
            "impact_speed": v, "mesh": {"h": 20.0, "n_elements": 2000}, "converged": True, "ambiguity": None,
            "regime": {"regime": regime, "zones": []}, "fragments": frags, "parameters": parameters,
            "kinetic_energy_before": 1.0, "kinetic_energy_after": 0.5, "objective": 1.0}


PLAN = Plan("fixture", heavy_velocities=(1.5625, 3.125), light_velocities=(6.25,), objectivity_sizes=(),
            objectivity_ring_sizes=(), ring=False, slab=False)


def _results(plan: Plan = PLAN, broken_at_3125: bool = False) -> Results:
    """The printed bar whole at every speed (or broken at 3.125 m/s), the calibrated one in
    five pieces at 1.5625 and four light pieces at 6.25 m/s."""
    r = Results(plan)
    for v in plan.heavy_velocities:
        r.bars[("printed", "heavy", v)] = Case(_summary(v=1000 * v))
        r.bars[("calibrated", "heavy", v)] = Case(_summary(5, "fractured", "falls", v=1000 * v, rho=7.89e-3))
    if broken_at_3125:
        r.bars[("printed", "heavy", 3.125)] = Case(_summary(7, "fractured", "falls", v=3125.0))
    for v in plan.light_velocities:
        r.bars[("printed", "light", v)] = Case(_summary(v=1000 * v, rho=3e-6))
        r.bars[("calibrated", "light", v)] = Case(_summary(4, "fractured", v=1000 * v, rho=7.89e-4))
    return r


def _png(path: Path, width_px: int) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    MplFigure(figsize=(width_px / 100, 1), dpi=100).savefig(path)
    return path


# ------------------------------------------------------------------ the page at any width

def test_page_declares_the_viewport_and_every_table_scrolls_in_its_box(tmp_path):
    doc, _ = build(_results(), tmp_path)
    page = to_html(doc)
    assert '<meta name="viewport" content="width=device-width, initial-scale=1">' in page
    n = page.count("<table>")
    assert n == len(doc.tables) >= 4
    assert page.count('<div class="table"><table>') == n and page.count("</table></div>") == n
    style = re.search(r"<style>(.*?)</style>", page, flags=re.S).group(1)
    assert re.search(r"div\.table \{[^}]*overflow-x: auto", style)
    assert re.search(r"figure img \{[^}]*max-width: 100%", style)


def test_wide_pictures_scroll_at_a_phones_width(tmp_path):
    wide, narrow = _png(tmp_path / "wide.png", 1200), _png(tmp_path / "narrow.png", 500)
    assert (png_width(wide), png_width(narrow)) == (1200, 500)
    assert png_width(tmp_path / "wide.png") > WIDE_FIGURE > png_width(narrow)
    page = to_html(Document("t").add(Figure(wide, "wide"), Figure(narrow, "narrow", width="70%")))
    figures = re.findall(r"<figure[^>]*>", page)
    assert figures == ['<figure class="wide">', "<figure>"]
    assert 'style="max-width: 70%"' in page and "width: 70%" not in page.replace("max-width: 70%", "")
    style = re.search(r"<style>(.*?)</style>", page, flags=re.S).group(1)
    phone = style[style.index("@media (max-width: 600px)"):]
    assert "figure.wide div.picture { overflow-x: auto" in phone and "figure.wide img { max-width: none" in phone
    (tmp_path / "not.png").write_bytes(b"GIF89a" + bytes(30))
    assert png_width(tmp_path / "not.png") == 0


@pytest.fixture
def docs_of_this_checkout(monkeypatch):
    """The report's links point at this checkout's docs/, as from an editable install (a
    package installed with ``pip install .`` has no docs/ beside it: see the next test)."""
    import percussion.studies.reproduction.report as report

    monkeypatch.setattr(report, "DOCS", ROOT / "docs")


def test_without_docs_beside_the_package_the_links_assume_docs_reproduction(tmp_path, monkeypatch):
    import percussion.studies.reproduction.report as report

    monkeypatch.setattr(report, "DOCS", tmp_path / "no-docs")
    assert docs_link(tmp_path / "somewhere", "calibration.md") == "../calibration.md"
    monkeypatch.setattr(report, "DOCS", ROOT / "docs")
    here = tmp_path / "a" / "b"
    here.mkdir(parents=True)
    assert (here / docs_link(here, "calibration.md")).resolve() == ROOT / "docs" / "calibration.md"


def test_links_to_the_docs_are_links_that_resolve(tmp_path, docs_of_this_checkout):
    out = tmp_path / "somewhere" / "report"
    out.mkdir(parents=True)
    doc, _ = build(_results(), out)
    page = to_html(doc)
    hrefs = re.findall(r'\bhref="([^"]*)"', page)
    files = [h for h in hrefs if not h.startswith(("#", "http://", "https://"))]
    assert {Path(h).name for h in files} >= {"reproduction.md", "paper-claims.md", "calibration.md", "sweep.md"}
    for h in files:  # relative to the report's folder, to the repository's docs
        target = (out / h.split("#")[0]).resolve()
        assert target.is_file() and target.parent == ROOT / "docs", h
    assert not re.search(r"\(<code>[^<]*\.md</code>\)", page)  # no link shown as its path
    assert docs_link(ROOT / "docs" / "reproduction", "calibration.md") == "../calibration.md"
    md = to_markdown(doc, out)
    assert all((out / h).resolve().is_file() for h in re.findall(r"\]\((?!#|https?://)([^)#]+)", md)
               if not h.startswith("img/"))


# ------------------------------------------------------------------ the notes

def test_each_note_is_said_once_under_the_claims_table(tmp_path):
    results = _results()
    doc, table = build(results, tmp_path)
    md = to_markdown(doc, tmp_path)
    onset = ct.note_texts(results, table)[("printed", "heavy onset")]
    assert onset.startswith("With the printed parameters the heavy bar is not fractured at any speed run")
    rows = [e for e in table if "heavy onset" in e["printed"]["notes"]]
    assert len(rows) >= 5  # many claims share it ...
    section = md[md.index("## 6. Every claim of the paper"):]
    said = onset.split(" ([")[0]  # the text before its link (the link is relative to the report's folder)
    assert section.count(said) == 1  # ... and it is written once
    claims = next(t for t in doc.tables if t.header[-1] == "notes")
    refs = [row[-1] for row in claims.rows]
    label = re.search(r"\*\*\((\w+)\)\*\* " + re.escape(said), section).group(1)
    assert sum(f"({label})" in r.split("; calibrated")[0] for r in refs) == len(rows)
    assert all(len(r) < 60 for r in refs)  # the cells hold labels, not paragraphs
    # a claim that agrees carries no note
    agree = [i for i, e in enumerate(table) if all(e[p]["verdict"] in ("agrees", "—", "not run")
                                                   for p in ("printed", "calibrated"))]
    assert agree and all(refs[i] == "—" for i in agree)


def test_notes_follow_the_results():
    whole, broken = _results(), _results(broken_at_3125=True)
    t_whole, t_broken = ct.evaluate(whole), ct.evaluate(broken)
    texts = ct.note_texts(broken, t_broken)
    onset = texts[("printed", "heavy onset")]
    assert onset.startswith("With the printed parameters the heavy bar is not fractured at 1.5625 m/s and first "
                            "fractures at 3.125 m/s (7 pieces, fractured)")
    # λs·l / (ρ A) by hand: 100 × 3 × 160 / (3e-5 × 4000 × 200) = 48000 / 24 = 2000
    assert "2,000 times its mass" in onset
    assert ct.contact_to_mass(_summary()) == pytest.approx(2000.0)
    assert ct.contact_to_mass(_summary(rho=3e-6)) == pytest.approx(20000.0)
    assert ct.contact_to_mass({"parameters": {"geometry": {"kind": "annulus"}}}) is None
    # the first fracture, not the last, with a third speed broken too
    three = Plan("three", heavy_velocities=(1.5625, 3.125, 6.25), light_velocities=(6.25,), objectivity_sizes=(),
                 objectivity_ring_sizes=(), ring=False, slab=False)
    r3 = _results(three, broken_at_3125=True)
    r3.bars[("printed", "heavy", 6.25)] = Case(_summary(3, "fractured", "falls", v=6250.0))
    assert ct.note_texts(r3, ct.evaluate(r3))[("printed", "heavy onset")].startswith(
        "With the printed parameters the heavy bar is not fractured at 1.5625 m/s and first fractures at 3.125 m/s "
        "(7 pieces, fractured)")
    # the calibrated set meets the falling-bar claims that agree (not those partly met), counted from the table
    whole.bars[("calibrated", "light", 6.25)] = Case(_summary(3, "fractured", v=6250.0, rho=7.89e-4))  # 3 of 4: partly
    t_whole = ct.evaluate(whole)
    assert any(e["calibrated"]["verdict"] == "partly" for e in t_whole if e["key"] in ct.paper.CLAIMS)
    met = sum(e["calibrated"]["verdict"] == "agrees" for e in t_whole if e["key"] in ct.paper.CLAIMS)
    run = sum(e["calibrated"]["verdict"] != "not run" for e in t_whole if e["key"] in ct.paper.CLAIMS)
    trade = ct.note_texts(whole, t_whole)[("calibrated", "trade-off")]
    assert trade.startswith(f"The calibrated set meets {met} of the {run} falling-bar claims")
    assert 0 < met < run


# ------------------------------------------------------------------ coarse meshes

def test_a_report_on_coarse_meshes_says_so_at_the_top(tmp_path):
    assert coarse_plan(QUICK) and not coarse_plan(FULL) and not coarse_plan(PLAN)
    assert coarse_plan(Plan("x", bar_size=40.0)) and coarse_plan(Plan("x", ring_size=20.0))
    assert not coarse_plan(Plan("x", ring_size=20.0, ring=False))
    coarse = Plan("quick-like", bar_size=40.0, heavy_velocities=(1.5625, 3.125), light_velocities=(6.25,),
                  objectivity_sizes=(), objectivity_ring_sizes=(), ring=False, slab=False)
    doc, _ = build(_results(coarse), tmp_path)
    assert isinstance(doc.blocks[0], Note) and "Coarse meshes" in doc.blocks[0].text
    assert "verdicts of several claims, may differ" in doc.blocks[0].text
    page = to_html(doc)
    assert page.index('<div class="note">') < page.index("<h2")
    assert to_markdown(doc, tmp_path).split("\n")[2].startswith("> **Coarse meshes.**")
    full, _ = build(_results(), tmp_path)
    assert not any(isinstance(b, Note) for b in full.blocks)


def test_markdown_and_html_agree_on_notes_and_links(tmp_path):
    doc = Document("t").add(Note("**careful** see [x](../calibration.md)"), Paragraph("p"), Table(["a"], [["1"]]))
    md, page = to_markdown(doc, tmp_path), to_html(doc)
    assert "> **careful** see [x](../calibration.md)" in md
    assert '<div class="note"><p><strong>careful</strong> see <a href="../calibration.md">x</a></p></div>' in page


# ------------------------------------------------------------------ in a browser

@pytest.mark.slow
def test_the_report_in_headless_chromium_at_1400_and_390_px(tmp_path, capsys):
    sys.path.insert(0, str(ROOT / "tools"))
    try:
        import check_report_browser as check
    finally:
        sys.path.remove(str(ROOT / "tools"))
    if check.find_chromium(None) is None:
        pytest.skip("no chromium (apt-get install chromium)")
    out = tmp_path / "docs" / "reproduction"
    doc, _ = build(_results(), out)
    _png(out / "img" / "strip.png", 1200)
    doc.add(Figure(out / "img" / "strip.png", "a wide picture"))
    (out / "report.html").write_text(to_html(doc), encoding="utf-8")
    code = check.main(["--page", str(out / "report.html"), "--out", str(tmp_path / "shots")])
    said = capsys.readouterr().out
    assert code == 0, said
    assert "1400 px: ok" in said and "390 px: ok" in said and "(1 scroll sideways)" in said
    assert all((tmp_path / "shots" / f"report-{w}{s}.png").is_file() for w in (1400, 390) for s in ("", "-claims"))
    # and a page without the viewport and the table boxes fails at a phone's width
    bad = to_html(doc).replace('<meta name="viewport" content="width=device-width, initial-scale=1">', "")
    bad = bad.replace('<div class="table">', "<div>").replace("figure.wide div.picture { overflow-x: auto;", "x {")
    (out / "bad.html").write_text(bad, encoding="utf-8")
    assert check.main(["--page", str(out / "bad.html"), "--widths", "390", "--out", str(tmp_path / "bad")]) == 1
    said = capsys.readouterr().out
    assert "no <meta name=viewport" in said and "not in a sideways-scrolling box" in said
    shutil.rmtree(tmp_path / "bad", ignore_errors=True)
