"""The report of a reproduction, as a :class:`~.document.Document`, from :class:`~.results.Results`.

:func:`build` writes the pictures it needs into the report's folder (the damage strips,
small copies of the cases' own pictures, the mesh-objectivity maps; a case without files,
as in a fixture, gets none) and returns the document; its tables come from the cases'
``summary.json`` values and from the claims (:mod:`.claims_table`) only.
"""

from __future__ import annotations

import math
import os
import re
from collections import Counter
from pathlib import Path

from .. import claims as paper
from ..claims import MET
from .claims_table import _onset, evaluate, note_texts
from .document import Bullets, Document, Figure, Heading, Note, Paragraph, Table
from .figures import damage_columns, small_copy
from .results import Results

__all__ = ["build", "bar_table", "motion_summary", "claims_counts", "coarse_plan", "docs_link", "FIELD_FIGURES"]

# The meshes of the paper: the bars at h̄ = 20 mm, the ring's and the slab's scenarios' own sizes
PAPER_BAR_SIZE = 20.0

# The cases of the paper's Figs. 3-7 and 9-12: (figure, bar, U- m/s, picture file, what)
FIELD_FIGURES = [
    ("3", "heavy", 1.5625, "velocity.png", "velocity field U+"),
    ("4", "heavy", 1.5625, "lines.png", "U+ along two horizontal lines"),
    ("5", "heavy", 1.5625, "divergence.png", "div U+"),
    ("6", "heavy", 3.125, "velocity.png", "velocity field U+"),
    ("7", "heavy", 3.125, "divergence.png", "div U+"),
    ("9", "light", 6.25, "velocity.png", "velocity field U+"),
    ("10", "light", 6.25, "divergence.png", "div U+"),
    ("11", "light", 12.5, "velocity.png", "velocity field U+"),
    ("12", "light", 12.5, "divergence.png", "div U+"),
]


def motion_summary(s: dict | None) -> str:
    """The pieces' motions, grouped: ``rebounds ×3 (+1.00 U-); falls ×4 (−0.48 U-, rotating)``."""
    if s is None:
        return "—"
    groups: dict[str, list[dict]] = {}
    for f in s.get("fragments") or []:
        if not f.get("debris"):
            groups.setdefault(f.get("motion") or "?", []).append(f)
    parts = []
    for motion, frags in groups.items():
        vn = [f["normal_velocity"] / f["reference_speed"] for f in frags
              if f.get("normal_velocity") is not None and f.get("reference_speed")]
        bits = [f"{min(vn):+.2f} U-" if vn and abs(max(vn) - min(vn)) < 0.01 else
                f"{min(vn):+.2f} to {max(vn):+.2f} U-" if vn else ""]
        if any(f.get("rotates") for f in frags):
            bits.append("rotating")
        bits = [b for b in bits if b]
        parts.append(f"{motion} ×{len(frags)}" + (f" ({', '.join(bits)})" if bits else ""))
    return "; ".join(parts) or "—"


def _pieces(s: dict | None) -> str:
    if s is None:
        return "failed"
    n, d = s["n_fragments"], s.get("n_debris") or 0
    return f"{n - d}" + (f" (+{d} debris)" if d else "") + (" ?" if s.get("ambiguity") else "")


def bar_table(results: Results, bar: str) -> Table:
    """velocity → regime, pieces (and debris), the pieces' motion; printed | calibrated."""
    rows = []
    for v in results.plan.velocities(bar):
        row = [f"{v:g}"]
        for p in ("printed", "calibrated"):
            case = results.bar(p, bar, v)
            s = None if case is None else case.summary
            if case is None:
                row += ["not run", "", ""]
            elif s is None:
                row += [f"failed: {case.message}", "", ""]
            else:
                regime = s["regime"]["regime"] + ("" if s.get("converged") else ", not converged")
                row += [regime, _pieces(s), motion_summary(s)]
        rows.append(row)
    return Table(["U- (m/s)", "printed: regime", "pieces", "motion of the pieces", "calibrated: regime", "pieces",
                  "motion of the pieces"], rows,
                 "Pieces: mesh-scale debris (under 9 cells or 1 % of the area) counted apart; '?': another piece count "
                 "within 0.5 % of the best J (summary.json → ambiguity). Motions from summary.json fragments[]: normal "
                 "velocity over U- (> 0 away from the support), rotating when the rotation matters.")


def claims_counts(table: list[dict]) -> dict:
    """``{parameters: Counter(verdict)}`` over the claims table."""
    return {p: Counter(e[p]["verdict"] for e in table) for p in ("printed", "calibrated")}


def _copy(results: Results, case, name: str, folder: Path, target: str) -> Path | None:
    if case is None or case.folder is None or case.summary is None:
        return None
    return small_copy(Path(case.folder) / name, folder / "img" / target)


#: ``docs/`` of the repository this package runs from (a source checkout or an editable
#: install); an installed package has none beside it, and the links then assume the report
#: is in ``docs/reproduction/``
DOCS = Path(__file__).resolve().parents[4] / "docs"


def docs_link(folder: Path, name: str) -> str:
    """The path from the report's ``folder`` to ``docs/<name>`` (:data:`DOCS`), relative,
    with ``/``; ``../<name>`` (the report in ``docs/reproduction/``) where :data:`DOCS` has
    no such page."""
    if (DOCS / name).is_file():
        return Path(os.path.relpath(DOCS / name, Path(folder).resolve())).as_posix()
    return f"../{name}"


_REPO_LINK = re.compile(r"\]\(\.\./([\w\-]+\.md)")


def _relink(text: str, folder: Path) -> str:
    """``text`` with its links ``](../<page>.md`` to the docs pointed from ``folder`` (:func:`docs_link`)."""
    return _REPO_LINK.sub(lambda m: "](" + docs_link(folder, m.group(1)), text)


def coarse_plan(plan) -> bool:
    """Whether ``plan`` runs the bars, the ring or the slab on meshes coarser than the
    paper's (as ``--quick`` does)."""
    return (plan.bar_size > PAPER_BAR_SIZE or (plan.ring and plan.ring_size is not None)
            or (plan.slab and plan.slab_size is not None))


def _material(results: Results, parameters: str) -> dict | None:
    for (p, b, _), c in sorted(results.bars.items(), key=lambda kv: kv[0][2]):
        if p == parameters and b == "heavy" and c.summary is not None:
            return (c.summary.get("parameters") or {}).get("material")
    return None


def _ratios(results: Results) -> str:
    """How far the calibrated material is from the printed one, from the cases' parameters."""
    pr, ca = _material(results, "printed"), _material(results, "calibrated")
    if not pr or not ca or not all(pr.get(k) and ca.get(k) for k in ("rho", "mu", "c")):
        return ""
    f = lambda x: f"{x:,.0f}" if x >= 10 else f"{x:.2g}"  # noqa: E731
    ratio = lambda k: ca[k] / pr[k]  # noqa: E731
    parts = [f"{f(ratio('rho'))} times the printed density", f"μ {f(ratio('mu'))} times the printed",
             f"c {f(1 / ratio('c'))} times smaller" if ratio("c") < 1 else f"c {f(ratio('c'))} times the printed"]
    return "It is a set that reproduces more of the sequence, not the paper's values: " + ", ".join(parts) + "."


def _scores(results: Results) -> str:
    """The calibration's score (:func:`percussion.studies.claims.score`) of both sets on
    this run's bars, when the plan holds every case it needs."""
    need = [("heavy", v) for v in paper.HEAVY_VELOCITIES] + [("light", v) for v in paper.LIGHT_VELOCITIES]
    if not all(results.bar(p, b, v) is not None for p in ("printed", "calibrated") for b, v in need):
        return ""
    sc = {p: paper.score(results.summaries(p)) for p in ("printed", "calibrated")}
    n = len(paper.CLAIMS)
    return (f"On these cases the calibration's score is {sc['calibrated'].value:.3f} with "
            f"{len(sc['calibrated'].met)} of {n} falling-bar claims met, against {sc['printed'].value:.3f} and "
            f"{len(sc['printed'].met)} of {n} for the printed set")


def _counts_text(counts: Counter) -> str:
    return (f"**{counts['agrees']} agree**, {counts['partly']} partly, {counts['differs']} differ"
            + (f", {counts['not run']} not run" if counts["not run"] else ""))


def _intro(doc: Document, results: Results, table: list[dict], folder: Path) -> None:
    counts = claims_counts(table)
    n = len(table)
    calibration, claims_page = docs_link(folder, "calibration.md"), docs_link(folder, "paper-claims.md")
    if coarse_plan(results.plan):
        doc.add(Note(f"**Coarse meshes.** This report's plan ({results.plan.name}) runs the cases on meshes coarser "
                     "than the paper's. The fractures are bands as wide as an element, so the pieces, and the verdicts "
                     "of several claims, may differ from those of the full report (`percussion reproduce`, the "
                     f"paper's meshes; [docs/reproduction.md]({docs_link(folder, 'reproduction.md')})). Judge the "
                     "paper by the full report."))
    doc.add(Paragraph(
        "Does the Freddi–Frémond theory, as this package implements it, predict what the paper shows? This page is "
        f"written by `percussion reproduce` ([docs/reproduction.md]({docs_link(folder, 'reproduction.md')})): it runs "
        "the paper's studies — the heavy and light falling bars over the paper's speeds, the mesh-objectivity study, "
        f"the ring and the slab — and checks every claim of the paper ([docs/paper-claims.md]({claims_page})) against "
        "the results, with the paper's printed parameters and with the calibrated ones (`falling-bar-calibrated`, "
        f"[docs/calibration.md]({calibration}))."))
    doc.add(Heading(2, "In short"))
    onset = ". ".join(_relink(t, folder) for t in (_onset(results, "printed", "heavy"),
                                                   _onset(results, "printed", "light", explain=False)) if t)
    mesh = next((e for e in table if e["key"] == "heavy_mesh_objective"), None)
    mesh_notes = note_texts(results, [{"printed": {"notes": ["mesh"]}, "calibrated": {"notes": []}}])
    mesh_text = " ".join(_relink(t, folder) + "." for t in mesh_notes.values() if t)
    items = [
        f"**With the printed parameters**, of the {n} claims {_counts_text(counts['printed'])}."
        + (f" {onset}." if onset else ""),
        f"**With the calibrated set**: {_counts_text(counts['calibrated'])} (it is defined for the bars only; the "
        "ring and the slab rows have no calibrated set)."
        + (f" {_scores(results)} ([docs/calibration.md]({calibration}))." if _scores(results) else "")
        + (f" {_ratios(results)}" if _ratios(results) else ""),
    ]
    if mesh is not None and mesh["printed"]["verdict"] != "not run":
        word = {p: mesh[p]["verdict"] for p in ("printed", "calibrated")}
        items.append(f"**Mesh objectivity** (section 4): printed **{word['printed']}**, calibrated "
                     f"**{word['calibrated']}**." + (f" {mesh_text}" if mesh_text else ""))
    items += [f"The full claims table is [section 6](#6-every-claim-of-the-paper). Plan of this run: "
              f"{results.plan.describe()}.", _timing_line(results.timing)]
    doc.add(Bullets(items))


def _timing_line(t: dict) -> str:
    if not t:
        return "Timing: not recorded (built from fixtures)."
    runs = [r for r in t.get("runs") or [t] if r.get("ran")]
    computed = (f"The cases were computed by {len(runs)} command(s) taking {sum(r['wall_s'] for r in runs):.0f} s of "
                f"wall time together ({sum(r['ran'] for r in runs)} case(s) run; " if runs else "(")
    return (computed + f"the cases' own wall times add up to {t.get('case_time_s', 0):.0f} s) on "
            f"{t.get('machine', 'this machine')}, with {t.get('workers', 1)} Dask worker(s); this last command, "
            f"`{t.get('command', 'percussion reproduce')}` on {t.get('date', '')}, took {t.get('wall_s', 0):.0f} s "
            f"({t.get('ran', 0)} case(s) run, {t.get('kept', 0)} kept from before).")


def _bars(doc: Document, results: Results, folder: Path, bar: str, number: int, fig: str) -> None:
    doc.add(Heading(2, f"{number}. The {bar} bar (Fig. {fig})"))
    vs = results.plan.velocities(bar)
    columns = {f"{p} parameters": {v: results.bar(p, bar, v) for v in vs} for p in ("printed", "calibrated")}
    if any(c is not None and c.folder is not None for col in columns.values() for c in col.values()):
        path = damage_columns(folder / "img" / f"{bar}-damage.png",
                              f"{bar.capitalize()} bar: damage β+ after the collision, by falling speed", vs, columns)
        doc.add(Figure(path, f"The {bar} bar's damage β+ (blue sound, red broken) at each speed, like the paper's "
                             f"Fig. {fig}: printed parameters (left), calibrated (right)."))
    doc.add(bar_table(results, bar))


def _fields(doc: Document, results: Results, folder: Path) -> None:
    doc.add(Heading(2, "3. Velocity, div U+ and the horizontal-velocity lines (Figs. 3–7, 9–12)"))
    doc.add(Paragraph("Each case's own pictures (`percussion run`'s velocity.png, divergence.png, lines.png), scaled "
                      "down; printed parameters first, then calibrated."))
    rows = []
    for number, bar, v, name, what in FIELD_FIGURES:
        for p in ("printed", "calibrated"):
            case = results.bar(p, bar, v)
            s = None if case is None else case.summary
            rows.append([f"Fig. {number}", f"{bar} {v:g} m/s", p, what,
                         "not run" if case is None else _pieces(s) + (f", {s['regime']['regime']}" if s else ""),
                         motion_summary(s)])
            path = _copy(results, case, name, folder, f"{bar}-{v:g}-{p}-{name}")
            if path is not None:
                doc.add(Figure(path, f"Fig. {number}: {bar} bar, {v:g} m/s, {p} parameters — {what}.", width="85%"))
    doc.add(Table(["paper", "case", "parameters", "picture", "pieces, regime", "motion of the pieces"], rows))


def _objectivity(doc: Document, results: Results, folder: Path, table: list[dict]) -> None:
    from ..objectivity import picture

    doc.add(Heading(2, "4. Mesh objectivity (Fig. 13)"))
    study = results.objectivity
    rows = list(getattr(study, "rows", None) or [])
    if not rows:
        doc.add(Paragraph("Not run in this plan."))
        return
    doc.add(Paragraph(f"The heavy bar at 5 m/s on h̄ = {', '.join(f'{s:g}' for s in results.plan.objectivity_sizes)} mm "
                      "with both parameter sets, and the ring at element sizes "
                      f"{', '.join(f'{s:g}' for s in results.plan.objectivity_ring_sizes)} mm; each β+ sampled on one "
                      "400 × 20 grid over the bar (`percussion.studies.objectivity`)."
                      + ("" if any(math.isclose(s, 5.0) for s in results.plan.objectivity_sizes) else
                         " The paper's h̄/4 = 5 mm (32,000 elements) is not in this plan; "
                         f"[docs/mesh_objectivity.md]({docs_link(folder, 'mesh_objectivity.md')}) has the three "
                         "meshes without the non-local moves.")))
    out = []
    for r in rows:
        name = f"{'bar' if r['study'] == 'bar' else 'ring'}, {r['parameters']}"
        if "h" not in r:
            out.append([name, f"{r.get('size')}", "", f"{r['status']}: {r.get('message', '')}", "", "", "", "", ""])
            continue
        diff = r.get("mean_abs_damage_difference_to_finest")
        lw, lc = r.get("length_k_over_w"), r.get("length_k_over_c")
        out.append([name, f"{r['h']:g}", f"{r['n_elements']:,}", f"{r['pieces_without_debris']}"
                    + (f" (+{r['n_debris']})" if r["n_debris"] else ""), r["regime"],
                    f"{r['kinetic_energy_ratio']:.3f}", f"{100 * r['damaged_area_fraction']:.1f} %",
                    "–" if diff is None else f"{diff:.3f}",
                    f"{lw:.3g} / {lc:.3g}" if lw is not None and lc is not None else "–"])
    doc.add(Table(["case", "h̄ (mm)", "elements", "pieces (+ debris)", "regime", "K+/K-", "damaged area",
                   "mean |β+ − β+(finest)|", "sqrt(k/w) / sqrt(k/c) (mm)"], out))
    path = picture(study, folder / "img" / "mesh-objectivity.png")
    if path is not None:
        doc.add(Figure(path, "The heavy bar at 5 m/s: β+ sampled on the common grid, by mesh and parameter set."))
    entry = next(e for e in table if e["key"] == "heavy_mesh_objective")
    lengths = [max(r["length_k_over_w"], r["length_k_over_c"]) for r in rows
               if r.get("length_k_over_w") is not None and r.get("length_k_over_c") is not None and "h" in r]
    below = bool(lengths) and max(lengths) < min(r["h"] for r in rows if "h" in r)
    doc.add(Paragraph(f"Verdict (rule of section 6): printed **{entry['printed']['verdict']}**, calibrated "
                      f"**{entry['calibrated']['verdict']}**. The only length in the functional is that of the gradient "
                      "term k|∇β|²: sqrt(k/w) and sqrt(k/c), in the last column"
                      + (", below every h̄ run here, so a band is as narrow as the mesh allows and its area, and whether "
                         "a thin ligament survives, follow h̄." if below else ".")))


def _ring_and_slab(doc: Document, results: Results, folder: Path) -> None:
    doc.add(Heading(2, "5. The ring (Figs. 14–16) and the slab (Figs. 18–19)"))
    for name, case, figs, what in (
            ("ring", results.ring, (("damage.png", "14", "damage β+"), ("divergence.png", "14", "div U+"),
                                    ("velocity.png", "15–16", "velocity field U+")),
             "`annular-disk`: outer radius 500 mm, inner 300 mm, 25 m/s on a flat floor, the paper's Fig. 14 material"),
            ("slab", results.slab, (("damage.png", "18", "damage β+"), ("velocity.png", "18–19", "velocity field U+"),
                                    ("divergence.png", "18", "div U+")),
             "`slab-impact`: span 1524 mm, 152.4 mm thick, clamped at both ends, struck on the middle tenth of its top")):
        doc.add(Heading(3, f"The {name}"))
        if case is None:
            doc.add(Paragraph("Not run in this plan."))
            continue
        s = case.summary
        if s is None:
            doc.add(Paragraph(f"The {name} case failed: {case.message}"))
            continue
        doc.add(Paragraph(f"{what} (printed parameters; the paper gives no sizes, speed or impulse: the scenario's "
                          f"choices). {s['mesh']['n_elements']:,} elements (h̄ = {s['mesh']['h']:.3g} mm): "
                          f"{_pieces(s)} piece(s), {s['regime']['regime']}, damaged area "
                          f"{100 * s['damaged_area_fraction']:.1f} %, kinetic energy after / before "
                          f"{s['kinetic_energy_after'] / s['kinetic_energy_before']:.3f}"
                          if s['kinetic_energy_before'] else f"{what}: {_pieces(s)} piece(s), {s['regime']['regime']}."))
        for file, number, label in figs:
            path = _copy(results, case, file, folder, f"{name}-{file}")
            if path is not None:
                doc.add(Figure(path, f"Fig. {number}: the {name}, {label}.", width="70%"))


def _claims(doc: Document, results: Results, table: list[dict], folder: Path) -> None:
    doc.add(Heading(2, "6. Every claim of the paper"))
    doc.add(Paragraph(
        f"One row per claim of [docs/paper-claims.md]({docs_link(folder, 'paper-claims.md')}). Verdict: **agrees** "
        f"when the rule's term is ≥ {MET}, **partly** when ≥ 0.5, **differs** below, **not run** when the plan did not "
        "hold the cases. The rules of `percussion.studies.claims` (the calibration's score) are used as they are; the "
        "others are stated in `percussion.studies.reproduction.claims_table` and in the rules table below. Where a "
        "rule cannot decide the whole claim, the rules table says which part is judged from the picture. Where a "
        "claim does not agree, the last column names the notes below the table that bear on it; each note is "
        "computed from this run's results."))
    texts = note_texts(results, table)
    labels: dict[tuple[str, str], str] = {}
    for e in table:
        for p in ("printed", "calibrated"):
            for k in e[p].get("notes", []):
                if texts.get((p, k)) and (p, k) not in labels:
                    labels[(p, k)] = _letter(len(labels))
    rows = []
    for i, e in enumerate(table, 1):
        refs = "; ".join(f"{p}: " + ", ".join(f"({labels[(p, k)]})" for k in e[p]["notes"] if (p, k) in labels)
                         for p in ("printed", "calibrated") if any((p, k) in labels for k in e[p].get("notes", [])))
        rows.append([str(i), e["subject"], e["paper"], e["printed"]["observed"], f"**{e['printed']['verdict']}**",
                     e["calibrated"]["observed"], f"**{e['calibrated']['verdict']}**", refs or "—"])
    doc.add(Table(["#", "subject", "the paper says", "printed: the product gives", "printed",
                   "calibrated: the product gives", "calibrated", "notes"], rows))
    if labels:
        doc.add(Heading(3, "Why a claim does not agree"))
        doc.add(Bullets([f"**({label})** {_relink(texts[(p, k)], folder)}."
                         for (p, k), label in labels.items()]))
    doc.add(Heading(3, "The rules"))
    doc.add(Table(["#", "claim", "rule"], [[str(i), e["key"], e["rule"]] for i, e in enumerate(table, 1)]))


def _letter(i: int) -> str:
    """a, b, …, z, aa, ab, …"""
    return _letter(i // 26 - 1) + chr(97 + i % 26) if i >= 26 else chr(97 + i)


def build(results: Results, folder: str | Path) -> tuple[Document, list[dict]]:
    """The document and the claims table of ``results``; pictures go to ``folder/img/``."""
    folder = Path(folder)
    table = evaluate(results)
    doc = Document("Reproducing Freddi and Frémond's collisions: what this package predicts")
    _intro(doc, results, table, folder)
    _bars(doc, results, folder, "heavy", 1, "2")
    _bars(doc, results, folder, "light", 2, "8")
    _fields(doc, results, folder)
    _objectivity(doc, results, folder, table)
    _ring_and_slab(doc, results, folder)
    _claims(doc, results, table, folder)
    doc.add(Heading(2, "How this report was made"))
    doc.add(Paragraph(f"`{results.timing.get('command', 'percussion reproduce')}`; plan: {results.plan.describe()}. "
                      + _timing_line(results.timing) + " Every case is `percussion run` in its own process, run through "
                      f"`percussion sweep` (Dask LocalCluster; [docs/sweep.md]({docs_link(folder, 'sweep.md')})): the case folders are under `runs/` (not "
                      "kept in the repository), and the same command into the same folder reuses every finished case."))
    return doc, table
