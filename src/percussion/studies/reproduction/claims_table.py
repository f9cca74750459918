"""Every claim of the paper (``docs/paper-claims.md``) as a row: what the paper says, the
rule that decides it, what the product gives with the printed and with the calibrated
parameters, agree / differ, and why where it does not agree.

The falling-bar claims that :mod:`percussion.studies.claims` scores use its rules as they
are (one term in ``[0, 1]``). The others get a rule here, on ``summary.json`` values (and
for the horizontal-velocity lines on ``lines.csv`` and ``result.vtu``):

* **well-defined fractures** (heavy 1.5625 and 3.125 m/s): per case 1 when the bar is in
  at least two pieces (mesh-scale debris not counted) and its regime is ``fractured``
  (damage in bands, the diffuse area under the regime classifier's 2 %); mean of the two;
* **compression fractures larger than traction ones** (heavy 1.5625 and 3.125 m/s): a
  through band (``regime.zones[]``, kind ``band``, ``through``) is in compression when its
  ``mode`` is ``closed`` (mean div U+ under the classifier's opening threshold, 0.01 V/h̄:
  the volume constraint div U+ ≥ 0 holds it, the paper's "div U+ = 0"), in traction when
  ``opening``; per case 1 when the mean area of the compression bands exceeds that of the
  traction bands, 0 otherwise or without bands of both modes; mean of the two;
* **mesh objectivity** (heavy 5 m/s, the sizes run): the mean of three tests: the same
  number of pieces (debris not counted) on every mesh; the damaged area fractions within
  25 % of the largest; the mean |β+ − β+(finest)| on the common grid ≤ 0.02 on every
  coarser mesh;
* **horizontal-velocity lines** (heavy 1.5625 and 3.125 m/s, Fig. 4): see
  :func:`line_verdict`; per case the mean over its lines; mean of the two;
* **opening fractures show as high div U+** (the cases of Figs. 5, 7, 10, 12: heavy
  1.5625, 3.125, light 6.25, 12.5 m/s): per case 0 without a through band that opens
  (mean div U+ ≥ 0.01 V/h̄, ``mode`` ``opening``); with one, 0.5, and 1 when every piece
  is also rigid (fit residual ≤ 0.05, so div U+ ≈ 0 outside the bands and the opening
  bands are where it is high); mean of the cases;
* **the light bar's central crack** (light 6.25 and 12.5 m/s): per case 1 when the bar is
  in at least two pieces and a piece touching the central support only rebounds; the
  causality ("induced by the rebound") is judged from the pictures;
* **the ring's fragmented zone** above the contact: 1 when a zone of kind ``diffuse``
  runs through (meets the boundary along ≥ 2 separate stretches) with its centroid within
  30° of the downward vertical through the centre; its reaching the inner circle is judged
  from the picture;
* **the ring's vertical fracture at the top**: 1 when a band zone runs through with its
  centroid above the centre within 20° of the upward vertical;
* **the slab's minor and major cracks**: 0.5 when the largest band runs through (major)
  plus 0.5 when another, at most half as large, exists (minor); "as in the tests" is
  judged from the picture.

A term ≥ :data:`~percussion.studies.claims.MET` **agrees**, ≥ 0.5 agrees **partly**,
below **differs**; a claim whose cases were not planned is **not run**; a failed case
scores 0. A claim that does not agree names the **notes** (:data:`NOTES`) that bear on
it; each note's text is computed from the same results (the speeds at which a bar
breaks, the contact term's weight from the cases' parameters, the damage lengths, how
many claims a set meets together), so no measured fact is written here by hand.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from .. import claims as paper
from .results import Case, Results

__all__ = ["ClaimRow", "Verdict", "ROWS", "NOTES", "evaluate", "note_texts", "contact_to_mass", "line_verdict", "read_lines", "verdict_word",
           "FLAT_STEP", "LINE_JUMP", "FLAT_FRACTION", "OPENING", "RIGID_RESIDUAL"]

FLAT_STEP = 1e-3    # × U-: a step of U+_x between two line samples this small is rigid
LINE_JUMP = 0.05         # × U-: a run of non-rigid steps changing U+_x by this much is a jump
FLAT_FRACTION = 0.7  # the part of a line's steps that must be rigid
OPENING = 0.01      # × U-/h̄: a band whose mean div U+ reaches it opens (the regime classifier's)
RIGID_RESIDUAL = 0.05
DAMAGED = 0.5       # β+ at or below: damaged (the regime classifier's)


@dataclass
class Verdict:
    """``term`` in [0, 1] (None: not run, or not decided), what the product gave, and the
    word (:func:`verdict_word`)."""

    term: float | None
    observed: str
    word: str = ""

    def __post_init__(self):
        if not self.word:
            self.word = verdict_word(self.term)


def verdict_word(term: float | None) -> str:
    if term is None:
        return "not run"
    return "agrees" if term >= paper.MET else "partly" if term >= 0.5 else "differs"


@dataclass(frozen=True)
class ClaimRow:
    """One claim: ``key``, ``subject`` (heavy bar, light bar, ring, slab), the paper's
    words, the rule, ``needs`` ((bar, U-) cases; () for the ring, slab and objectivity),
    ``decide(results, parameters) -> Verdict``, ``notes``: per parameter set the keys of
    :data:`NOTES` that explain a verdict other than agrees, and ``sets``: the parameter
    sets it applies to."""

    key: str
    subject: str
    paper: str
    rule: str
    decide: Callable[[Results, str], Verdict]
    notes: dict
    sets: tuple = ("printed", "calibrated")


# ------------------------------------------------------------------ text helpers

def _n(s: dict | None) -> str:
    if s is None:
        return "failed"
    debris = f" (+{s['n_debris']} debris)" if s.get("n_debris") else ""
    return f"{s['n_fragments'] - (s.get('n_debris') or 0)}{debris}"


def _case_text(s: dict | None, v: float) -> str:
    if s is None:
        return f"{v:g}: failed"
    regime = (s.get("regime") or {}).get("regime", "?")
    return f"{v:g}: {_n(s)} piece(s), {regime}"


def _cases_text(results: Results, parameters: str, needs) -> str:
    return "; ".join(f"{bar} " * (len({b for b, _ in needs}) > 1) + _case_text(results.bar(parameters, bar, v).summary, v)
                     for bar, v in needs)


def _missing(results: Results, parameters: str, needs) -> list:
    return [(b, v) for b, v in needs if results.bar(parameters, b, v) is None]


# ------------------------------------------------------------------ rows from claims.py

def _from_claims(name: str, needs, observe: Callable[[Results, str], str] | None = None):
    rule = paper.CLAIMS[name][1]

    def decide(results: Results, parameters: str) -> Verdict:
        missing = _missing(results, parameters, needs)
        if missing:
            return Verdict(None, "not run (" + ", ".join(f"{b} {v:g} m/s" for b, v in missing) + " not in this plan)")
        term = float(rule(results.summaries(parameters)))
        text = observe(results, parameters) if observe else _cases_text(results, parameters, needs)
        return Verdict(term, f"{text} (term {term:.2f})")

    return decide


def _motions(results: Results, parameters: str) -> str:
    s = results.bar(parameters, "heavy", 1.5625).summary
    if s is None:
        return "1.5625: failed"
    frags = [f for f in s.get("fragments") or [] if not f.get("debris")]
    moves = ", ".join(f"{f['motion']}{' rotating' if f.get('rotates') else ''}" for f in frags[:9])
    return f"1.5625: {_n(s)} piece(s): {moves}"


def _central(results: Results, parameters: str) -> str:
    s = results.bar(parameters, "heavy", 1.5625).summary
    if s is None:
        return "1.5625: failed"
    mid = paper._central(s)
    on = [f for f in s.get("fragments") or [] if mid in (f.get("touches_obstacles") or [])]
    if not on:
        return "1.5625: no piece touches the central support"
    return "1.5625: on the central support: " + ", ".join(
        f"{f['motion']}" + (f" ({f['normal_velocity'] / f['reference_speed']:+.2f} U-)"
                            if f.get("normal_velocity") is not None and f.get("reference_speed") else "") for f in on)


def _light_rebound(results: Results, parameters: str) -> str:
    parts = []
    for v in paper.LIGHT_VELOCITIES:
        s = results.bar(parameters, "light", v).summary
        if s is None:
            parts.append(f"{v:g}: failed")
            continue
        touching = [f for f in s.get("fragments") or [] if f.get("touches_obstacles")]
        area = sum(f["area"] for f in touching)
        up = sum(f["area"] for f in touching if f.get("motion") == "rebounds")
        parts.append(f"{v:g}: {100 * up / area:.0f} % rebounds" if area else f"{v:g}: no piece on a support")
    return "; ".join(parts)


def _heavy_vs_light(results: Results, parameters: str) -> str:
    return "; ".join(f"{v:g}: light {_n(results.bar(parameters, 'light', v).summary)}, heavy "
                     f"{_n(results.bar(parameters, 'heavy', v).summary)}" for v in (25.0, 50.0))


def _diffuse(results: Results, parameters: str, velocities) -> str:
    parts = []
    for v in velocities:
        s = results.bar(parameters, "heavy", v).summary
        if s is None:
            parts.append(f"{v:g}: failed")
            continue
        parts.append(f"{v:g}: {_n(s)} piece(s), fragmented over {paper._diffuse_coverage(s) * 3:.0f} of 3 supports, "
                     f"diffuse area {100 * paper._diffuse_area(s):.1f} %")
    return "; ".join(parts)


# ------------------------------------------------------------------ new rules

def _per_case(needs, term: Callable[[dict], float], text: Callable[[dict, float], str]):
    def decide(results: Results, parameters: str) -> Verdict:
        missing = _missing(results, parameters, needs)
        if missing:
            return Verdict(None, "not run (" + ", ".join(f"{b} {v:g} m/s" for b, v in missing) + " not in this plan)")
        values, parts = [], []
        for bar, v in needs:
            case = results.bar(parameters, bar, v)
            s = case.summary
            t = 0.0 if s is None else float(term(case))
            values.append(t)
            parts.append(f"{bar} " * (len({b for b, _ in needs}) > 1) + ("%g: failed" % v if s is None else text(case, v)))
        value = sum(values) / len(values)
        return Verdict(value, "; ".join(parts) + f" (term {value:.2f})")

    return decide


def _pieces(s: dict) -> int:
    return int(s.get("n_fragments") or 0) - int(s.get("n_debris") or 0)


def well_defined_fractures(case: Case) -> float:
    s = case.summary
    return float(_pieces(s) >= 2 and (s.get("regime") or {}).get("regime") == "fractured")


def _through_bands(s: dict, mode: str) -> list[dict]:
    return [z for z in paper._zones(s) if z.get("kind") == "band" and z.get("through") and z.get("mode") == mode]


def compression_larger(case: Case) -> float:
    closed, opening = _through_bands(case.summary, "closed"), _through_bands(case.summary, "opening")
    if not closed or not opening:
        return 0.0
    return float(np.mean([z["area"] for z in closed]) > np.mean([z["area"] for z in opening]))


def _modes_text(case: Case, v: float) -> str:
    closed, opening = _through_bands(case.summary, "closed"), _through_bands(case.summary, "opening")
    mean = lambda zs: f"{np.mean([z['area'] for z in zs]):.3g} mm²" if zs else "none"  # noqa: E731
    return f"{v:g}: compression bands {len(closed)} (mean {mean(closed)}), traction {len(opening)} (mean {mean(opening)})"


def _velocity_scale(s: dict) -> tuple[float, float]:
    v = float(s.get("impact_speed") or math.hypot(*s["parameters"]["before"]["velocity"]))
    return v, float(s["mesh"]["h"])


def opening_is_high_div(case: Case) -> float:
    s = case.summary
    v, h = _velocity_scale(s)
    opens = any(z.get("kind") == "band" and z.get("through") and float(z.get("mean_div_U_plus") or 0.0) * h / v >= OPENING
                for z in paper._zones(s))
    rigid = all(float(f.get("fit_residual") or 0.0) <= RIGID_RESIDUAL for f in s.get("fragments") or [] if not f.get("debris"))
    return float(opens) * (0.5 + 0.5 * rigid)


def _div_text(case: Case, v: float) -> str:
    s = case.summary
    vv, h = _velocity_scale(s)
    bands = [z for z in paper._zones(s) if z.get("kind") == "band" and z.get("through")]
    if not bands:
        return f"{v:g}: no through band"
    top = max(float(z.get("mean_div_U_plus") or 0.0) * h / vv for z in bands)
    n_open = sum(float(z.get("mean_div_U_plus") or 0.0) * h / vv >= OPENING for z in bands)
    worst = max((float(f.get("fit_residual") or 0.0) for f in s.get("fragments") or [] if not f.get("debris")), default=0.0)
    return f"{v:g}: {n_open} of {len(bands)} through bands open (div U+ up to {top:.3f} U-/h̄), pieces' fit residual ≤ {worst:.2g}"


def light_central_rebound(case: Case) -> float:
    s = case.summary
    mid = paper._central(s)
    on = [f for f in s.get("fragments") or [] if (f.get("touches_obstacles") or []) == [mid]]
    return float(_pieces(s) >= 2 and any(f.get("motion") == "rebounds" for f in on))


def _central_text(case: Case, v: float) -> str:
    s = case.summary
    mid = paper._central(s)
    on = [f for f in s.get("fragments") or [] if (f.get("touches_obstacles") or []) == [mid]]
    what = ", ".join(f"{f['motion']}" for f in on) or "no piece on the central support only"
    return f"{v:g}: {_n(s)} piece(s); central: {what}"


# -- the lines of Fig. 4

def read_lines(folder: Path) -> list[tuple[float, np.ndarray, np.ndarray]]:
    """``[(y, x, U+_x)]`` of ``folder/lines.csv`` (one per horizontal line)."""
    with open(Path(folder) / "lines.csv", newline="", encoding="utf-8") as f:
        rows = list(csv.reader(f))
    header, data = rows[0], np.array([[float(c) for c in r] for r in rows[1:] if r], dtype=float)
    lines = []
    for j, name in enumerate(header):
        if name.startswith("U+_x at y="):
            y = float(name.split("y=")[1].split()[0])
            lines.append((y, data[:, 0], data[:, j]))
    return lines


def line_verdict(x: np.ndarray, ux: np.ndarray, beta: np.ndarray, speed: float, h: float) -> tuple[float, str]:
    """Is ``U+_x`` along one horizontal line piecewise rigid with jumps at fractures?

    A step between two neighbouring samples is **rigid** when ``|ΔU+_x| ≤ FLAT_STEP ×
    speed`` (a rigid piece has ``U+_x = v_x − ω (y − y_c)``: constant along a horizontal
    line). A maximal run of non-rigid steps whose total change reaches ``LINE_JUMP × speed``
    is a **jump**; it is **at a fracture** when ``β+ ≤ 0.5`` at some sample within ``h``
    of the run. The line scores 1 when it has a jump, every jump is at a fracture and at
    least ``FLAT_FRACTION`` of its steps are rigid; else 0. Returns ``(score, text)``.
    """
    x, ux, beta = (np.asarray(a, dtype=float) for a in (x, ux, beta))
    d = np.diff(ux)
    flat = np.abs(d) <= FLAT_STEP * speed
    runs, i = [], 0
    while i < len(d):
        if flat[i]:
            i += 1
            continue
        j = i
        while j < len(d) and not flat[j]:
            j += 1
        runs.append((i, j))  # steps i .. j-1: samples i .. j
        i = j
    jumps = [(a, b) for a, b in runs if abs(ux[b] - ux[a]) >= LINE_JUMP * speed]
    at_fracture = [bool(np.any(beta[(x >= x[a] - h) & (x <= x[b] + h)] <= DAMAGED)) for a, b in jumps]
    fraction = float(np.mean(flat)) if len(flat) else 0.0
    ok = bool(jumps) and all(at_fracture) and fraction >= FLAT_FRACTION
    text = f"{len(jumps)} jump(s), {sum(at_fracture)} at a fracture, {100 * fraction:.0f} % of the line rigid"
    return float(ok), text


def _line_scores(case: Case) -> list[tuple[float, float, str]]:
    from ...output.vtu import read_vtu
    from ...transfer import interpolate

    s = case.summary
    speed, h = _velocity_scale(s)
    mesh, points, _ = read_vtu(Path(case.folder) / "result.vtu")
    beta = np.asarray(points["beta_plus"], dtype=float)
    out = []
    for y, x, ux in read_lines(case.folder):
        b = interpolate(mesh, beta, np.column_stack([x, np.full_like(x, y)]))
        score, text = line_verdict(x, ux, b, speed, h)
        out.append((y, score, text))
    return out


def lines_jump_at_fractures(case: Case) -> float:
    if case.folder is None or not (Path(case.folder) / "lines.csv").is_file():
        return 0.0
    scores = _line_scores(case)
    return float(np.mean([sc for _, sc, _ in scores])) if scores else 0.0


def _lines_text(case: Case, v: float) -> str:
    if case.folder is None or not (Path(case.folder) / "lines.csv").is_file():
        return f"{v:g}: no lines.csv"
    return f"{v:g}: " + "; ".join(f"y = {y:g}: {t}" for y, _, t in _line_scores(case))


# -- mesh objectivity

def mesh_objective(results: Results, parameters: str) -> Verdict:
    study = results.objectivity
    rows = [r for r in (getattr(study, "rows", None) or []) if r["study"] == "bar" and r["parameters"] == parameters]
    if not rows:
        return Verdict(None, "not run")
    if any("h" not in r for r in rows):
        return Verdict(0.0, "a case failed: " + "; ".join(str(r.get("message")) for r in rows if "h" not in r))
    rows = sorted(rows, key=lambda r: -r["h"])
    same = len({r["pieces_without_debris"] for r in rows}) == 1
    areas = [r["damaged_area_fraction"] for r in rows]
    close = max(areas) <= 0 or (max(areas) - min(areas)) <= 0.25 * max(areas)
    diffs = [r.get("mean_abs_damage_difference_to_finest", 0.0) for r in rows[:-1]]
    alike = all(d <= 0.02 for d in diffs)
    term = (same + close + alike) / 3
    hs = ", ".join(f"{r['h']:g}" for r in rows)
    return Verdict(term, f"h̄ = {hs} mm: pieces {', '.join(str(r['pieces_without_debris']) for r in rows)}; damaged "
                         f"{', '.join(f'{100 * a:.1f} %' for a in areas)}; mean |Δβ+| to the finest "
                         f"{', '.join(f'{d:.3f}' for d in diffs)} (term {term:.2f})")


# -- the ring and the slab

def _geometry(s: dict) -> dict:
    return (s.get("parameters") or {}).get("geometry") or {}


def _angle_from(zone: dict, center, down: bool) -> float:
    """The angle (degrees) of the zone's centroid from the vertical through ``center``
    (downward or upward); 180 on the wrong side."""
    dx = float(zone["centroid"][0]) - float(center[0])
    dy = float(zone["centroid"][1]) - float(center[1])
    along = -dy if down else dy
    if along <= 0:
        return 180.0
    return math.degrees(math.atan2(abs(dx), along))


def ring_fragmented_above_contact(s: dict) -> float:
    c = _geometry(s).get("center", [0.0, 500.0])
    return float(any(z.get("kind") == "diffuse" and z.get("through") and _angle_from(z, c, True) <= 30.0
                     for z in paper._zones(s)))


def ring_vertical_fracture_top(s: dict) -> float:
    c = _geometry(s).get("center", [0.0, 500.0])
    return float(any(z.get("kind") == "band" and z.get("through") and _angle_from(z, c, False) <= 20.0
                     for z in paper._zones(s)))


def _zones_text(s: dict) -> str:
    c = _geometry(s).get("center")
    parts = []
    for z in sorted(paper._zones(s), key=lambda z: -float(z.get("area", 0.0)))[:6]:
        where = ""
        if c is not None:
            down, up = _angle_from(z, c, True), _angle_from(z, c, False)
            where = f" at {down:.0f}° from the bottom" if down < 180 else f" at {up:.0f}° from the top"
        parts.append(f"{z['kind']}{' through' if z.get('through') else ''}{where}, {100 * float(z['area_fraction']):.1f} %")
    more = len(paper._zones(s)) - len(parts)
    return "zones: " + ("; ".join(parts) if parts else "none") + (f"; {more} more" if more > 0 else "")


def slab_minor_and_major(s: dict) -> float:
    bands = sorted((z for z in paper._zones(s) if z.get("kind") == "band"), key=lambda z: -float(z.get("area", 0.0)))
    if not bands:
        return 0.0
    major = bool(bands[0].get("through"))
    minor = any(float(z.get("area", 0.0)) <= 0.5 * float(bands[0].get("area", 0.0)) for z in bands[1:])
    return 0.5 * major + 0.5 * minor


def _single(which: str, term: Callable[[dict], float]):
    def decide(results: Results, parameters: str) -> Verdict:
        case = getattr(results, which)
        if case is None:
            return Verdict(None, "not run")
        if case.summary is None:
            return Verdict(0.0, f"failed: {case.message}")
        t = float(term(case.summary))
        s = case.summary
        return Verdict(t, f"{_n(s)} piece(s), {s['regime']['regime']}; {_zones_text(s)} (term {t:.2f})")

    return decide


# ------------------------------------------------------------------ the notes

# A claim that does not agree gets the notes that bear on it: each a sentence computed from
# the same results (the speeds at which the bar breaks, the contact's scaling from the
# cases' parameters, how many claims the calibrated set meets together), never a copied
# measurement. The report writes each note once, under the claims table.

def _bar_cases(results: Results, parameters: str, bar: str) -> list[tuple[float, dict]]:
    """``[(U- m/s, summary)]`` of one bar and parameter set, slowest first, failed cases left out."""
    return sorted((u, c.summary) for (p, b, u), c in results.bars.items()
                  if p == parameters and b == bar and c.summary is not None)


def _speeds(vs) -> str:
    return ", ".join(f"{v:g}" for v in vs)


def contact_to_mass(s: dict) -> float | None:
    """``Σ λs·l / (ρ·A)``: the contact term's weight over the body's mass (per mm of depth),
    ``l`` each obstacle's segment length, ``A`` the rectangle's area; None when the case has
    no rectangle or no ``lambda_s``."""
    p = s.get("parameters") or {}
    g, m = p.get("geometry") or {}, p.get("material") or {}
    if g.get("kind") != "rectangle" or not m.get("rho"):
        return None
    weight = 0.0
    for o in p.get("obstacles") or []:
        if o.get("lambda_s") is None:
            return None
        (x0, y0), (x1, y1) = o["segment"]
        weight += float(o["lambda_s"]) * math.hypot(x1 - x0, y1 - y0)
    return weight / (float(m["rho"]) * float(g["length"]) * float(g["height"]))


def _count(s: dict) -> str:
    """``7 pieces``, ``1 piece (+2 debris)``."""
    n, d = _pieces(s), int(s.get("n_debris") or 0)
    return f"{n} piece{'' if n == 1 else 's'}" + (f" (+{d} debris)" if d else "")


def _onset(results: Results, parameters: str, bar: str, explain: bool = True) -> str:
    """Where the bar first fractures in this run; for the printed set (``explain``) the
    contact term's weight over the mass, which makes a whole rebound the cheaper answer."""
    cases = _bar_cases(results, parameters, bar)
    if not cases:
        return ""
    regime = lambda s: (s.get("regime") or {}).get("regime", "?")  # noqa: E731
    intact = [v for v, s in cases if regime(s) == "not fractured" and _pieces(s) <= 1]
    broken = [(v, s) for v, s in cases if v not in intact]
    who = f"with the {parameters} parameters the {bar} bar"
    if not broken:
        text = f"{who} is not fractured at any speed run ({_speeds(intact)} m/s)"
    elif not intact:
        v, s0 = broken[0]
        text = f"{who} is fractured at every speed run, already at {v:g} m/s ({_count(s0)}, {regime(s0)})"
    elif max(intact) < broken[0][0]:
        v, s0 = broken[0]
        text = (f"{who} is not fractured at {_speeds(intact)} m/s and first fractures at {v:g} m/s "
                f"({_count(s0)}, {regime(s0)})")
    else:
        text = f"{who} is not fractured at {_speeds(intact)} m/s and fractured at {_speeds(v for v, _ in broken)} m/s"
    ratio = contact_to_mass(cases[0][1])
    if ratio is not None and parameters == "printed" and explain:
        text += (f"; its contact term λs·l is {ratio:,.0f} times its mass ρA, so the contact points rebound almost "
                 "elastically and a whole rebound costs less in J than a crack through the bar "
                 "([paper-claims.md](../paper-claims.md#what-the-printed-parameters-give))")
    return text[0].upper() + text[1:]


def _stopped(results: Results, parameters: str) -> str:
    case = results.bar(parameters, "heavy", 1.5625)
    s = None if case is None else case.summary
    if s is None:
        return ""
    p = s.get("parameters") or {}
    m, obstacles = p.get("material") or {}, p.get("obstacles") or []
    if not obstacles or obstacles[paper._central(s)].get("lambda_s") is None or not m.get("mu"):
        return ""
    o = obstacles[paper._central(s)]
    (x0, y0), (x1, y1) = o["segment"]
    push = float(o["lambda_s"]) * float(s.get("impact_speed") or 0.0) * math.hypot(x1 - x0, y1 - y0)
    carry = float(m["mu"]) * 2.0 * float((p.get("geometry") or {}).get("height", 0.0))
    return (f"A piece stopped on the central support would need its contact percussion λs·U-·l = {push:.2g} carried by "
            f"a crack that carries about μ(1 + β-)h = {carry:.2g}" + (": with these parameters it is not a stationary "
                                                                     "point" if push > 10 * carry else ""))


def _fragmentation(results: Results, parameters: str) -> str:
    cases = _bar_cases(results, parameters, "heavy")
    if not cases:
        return ""
    diffuse = [v for v, s in cases if paper._diffuse_coverage(s) > 0]
    cut = [v for v, s in cases if v >= 25.0 and _pieces(s) > 1]
    if not diffuse:
        text = f"With the {parameters} parameters the damage over the supports stays in bands at every speed run"
    else:
        text = (f"With the {parameters} parameters the damage over the supports is diffuse (fragmented) at "
                f"{_speeds(diffuse)} m/s and in bands at the other speeds")
    if cut:
        text += f"; at {_speeds(cut)} m/s the bar is also cut between the supports"
    return text


def _tradeoff(results: Results, parameters: str, table: list[dict] | None = None) -> str:
    rows = [e for e in table or [] if e["key"] in paper.CLAIMS and e[parameters]["verdict"] != "not run"]
    if not rows:
        return ""
    met = sum(e[parameters]["verdict"] == "agrees" for e in rows)
    return (f"The {parameters} set meets {met} of the {len(rows)} falling-bar claims of the calibration's score that "
            "this plan runs, together: the calibration trades one claim against another "
            "([calibration.md](../calibration.md))")


def _mesh(results: Results, parameters: str) -> str:
    study = results.objectivity
    rows = [r for r in (getattr(study, "rows", None) or []) if r.get("study") == "bar"
            and r.get("parameters") == parameters and r.get("length_k_over_w") is not None]
    if not rows:
        return ""
    lw, lc, hs = rows[0]["length_k_over_w"], rows[0]["length_k_over_c"], sorted(r["h"] for r in rows)
    longest = max(lw, lc)
    if longest >= min(hs):
        return (f"The damage length of the {parameters} set, sqrt(k/w) = {lw:.2g} mm and sqrt(k/c) = {lc:.2g} mm, "
                f"reaches the element size h̄ = {_speeds(hs)} mm: the gradient term can hold a band wider than an "
                "element ([mesh_objectivity.md](../mesh_objectivity.md))")
    how = "far below" if longest < 0.1 * min(hs) else "below"
    return (f"The damage length of the {parameters} set, sqrt(k/w) = {lw:.2g} mm and sqrt(k/c) = {lc:.2g} mm, is {how} "
            f"h̄ = {_speeds(hs)} mm: the bands are as narrow as the mesh allows and follow it "
            "([mesh_objectivity.md](../mesh_objectivity.md))")


# Notes that state the scenario's choices, not a result
_CHOICES = {
    "ring": "The ring's radii, speed and contact arc are this package's choices (the paper gives none)",
    "slab": "The slab's span, loaded width and impulse are this package's choices (the paper gives none)",
}

#: note key -> ``(results, parameters, table) -> text`` ('' when the results hold nothing to say)
NOTES: dict[str, Callable[..., str]] = {
    "heavy onset": lambda r, p, t: _onset(r, p, "heavy"),
    "light onset": lambda r, p, t: _onset(r, p, "light"),
    "stopped piece": lambda r, p, t: _stopped(r, p),
    "fragmentation": lambda r, p, t: _fragmentation(r, p),
    "trade-off": _tradeoff,
    "mesh": lambda r, p, t: _mesh(r, p),
    "ring choices": lambda r, p, t: _CHOICES["ring"],
    "slab choices": lambda r, p, t: _CHOICES["slab"],
}

# ------------------------------------------------------------------ the rows

_ONSET = {"printed": ("heavy onset",), "calibrated": ("heavy onset", "trade-off")}
_CAL = {"printed": ("heavy onset",), "calibrated": ("trade-off",)}
_FRAG = {"printed": ("fragmentation",), "calibrated": ("fragmentation", "trade-off")}
_MESH = {"printed": ("mesh",), "calibrated": ("mesh",)}
_LIGHT = {"printed": ("light onset",), "calibrated": ("light onset", "trade-off")}

H = "heavy bar"
L = "light bar"


def _c(name):
    return paper.CLAIMS[name][0]


ROWS: list[ClaimRow] = [
    ClaimRow("heavy_intact_below_1", H, "No fracture below 1 m/s.", _c("heavy_intact_below_1"),
             _from_claims("heavy_intact_below_1", [("heavy", 0.5), ("heavy", 1.0)]),
             _ONSET),
    ClaimRow("heavy_well_defined_fractures", H, "Well-defined fractures for 1.5625 ≤ U- ≤ 3.125 m/s.",
             "per case [≥ 2 pieces, debris not counted, and regime fractured]; mean of the two",
             _per_case([("heavy", 1.5625), ("heavy", 3.125)], well_defined_fractures,
                       lambda c, v: _case_text(c.summary, v)),
             _CAL),
    ClaimRow("heavy_1.5625_five_pieces", H, "At 1.5625 m/s the bar breaks into five pieces.",
             _c("heavy_1.5625_five_pieces"), _from_claims("heavy_1.5625_five_pieces", [("heavy", 1.5625)]),
             _CAL),
    ClaimRow("heavy_1.5625_no_bounce", H, "… which do not bounce.", _c("heavy_1.5625_no_bounce"),
             _from_claims("heavy_1.5625_no_bounce", [("heavy", 1.5625)], _motions),
             _CAL),
    ClaimRow("heavy_1.5625_central_stops", H, "The central piece stops on the central support.",
             _c("heavy_1.5625_central_stops"), _from_claims("heavy_1.5625_central_stops", [("heavy", 1.5625)], _central),
             {"printed": ("heavy onset", "stopped piece"), "calibrated": ("stopped piece", "trade-off")}),
    ClaimRow("heavy_1.5625_others_rotate", H, "The other pieces rotate.", _c("heavy_1.5625_others_rotate"),
             _from_claims("heavy_1.5625_others_rotate", [("heavy", 1.5625)], _motions),
             _CAL),
    ClaimRow("heavy_3.125_seven_pieces", H, "At 3.125 m/s seven pieces.", _c("heavy_3.125_seven_pieces"),
             _from_claims("heavy_3.125_seven_pieces", [("heavy", 3.125)]),
             _CAL),
    ClaimRow("heavy_6.25_12.5_fractures_and_fragmented", H,
             "At 6.25–12.5 m/s fractures coexist with fragmented (powder) zones above the supports.",
             _c("heavy_6.25_12.5_fractures_and_fragmented"),
             _from_claims("heavy_6.25_12.5_fractures_and_fragmented", [("heavy", 6.25), ("heavy", 12.5)],
                          lambda r, p: _diffuse(r, p, (6.25, 12.5))),
             _FRAG),
    ClaimRow("heavy_25_50_only_fragmentation", H,
             "At 25–50 m/s only fragmentation above the supports (no well-defined fractures).",
             _c("heavy_25_50_only_fragmentation"),
             _from_claims("heavy_25_50_only_fragmentation", [("heavy", 25.0), ("heavy", 50.0)],
                          lambda r, p: _diffuse(r, p, (25.0, 50.0))),
             _FRAG),
    ClaimRow("heavy_25_50_zones_stable", H,
             "The fragmented zones barely change from 25 to 50 m/s although the energy is four times larger.",
             _c("heavy_25_50_zones_stable"),
             _from_claims("heavy_25_50_zones_stable", [("heavy", 25.0), ("heavy", 50.0)],
                          lambda r, p: _diffuse(r, p, (25.0, 50.0))),
             _FRAG),
    ClaimRow("heavy_compression_larger", H, "Fractures in compression are larger than those in traction.",
             "through bands: compression = mode closed (div U+ < 0.01 U-/h̄), traction = mode opening; per case "
             "[mean area of the compression bands > that of the traction bands] (0 without both); heavy 1.5625 and "
             "3.125 m/s, mean", _per_case([("heavy", 1.5625), ("heavy", 3.125)], compression_larger, _modes_text),
             _CAL),
    ClaimRow("heavy_mesh_objective", H, "The damage field is mesh-objective over h̄, h̄/2, h̄/4 at 5 m/s.",
             "mean of [same pieces on every mesh], [damaged area within 25 % of the largest], [mean |β+ − β+(finest)| on "
             "the common 400 × 20 grid ≤ 0.02 on every coarser mesh]; the sizes run", mesh_objective,
             _MESH),
    ClaimRow("heavy_lines_jump", H,
             "The horizontal velocity along two horizontal lines jumps at the fractures and is piecewise rigid elsewhere "
             "(Fig. 4).",
             f"lines.csv (y = h/4, 3h/4) and β+ on them: a step |ΔU+_x| ≤ {FLAT_STEP:g} U- is rigid; a run of other "
             f"steps changing U+_x by ≥ {LINE_JUMP:g} U- is a jump, at a fracture when β+ ≤ 0.5 within h̄ of it; a line scores "
             f"1 with ≥ 1 jump, all at fractures, ≥ {100 * FLAT_FRACTION:.0f} % of it rigid; heavy 1.5625 and 3.125 m/s, "
             "mean over lines and cases",
             _per_case([("heavy", 1.5625), ("heavy", 3.125)], lines_jump_at_fractures, _lines_text),
             _CAL),
    ClaimRow("heavy_light_opening_div", f"{H}, {L}", "Opening fractures show as high div U+ (Figs. 5, 7, 10, 12).",
             f"per case [a through band with mean div U+ ≥ {OPENING:g} U-/h̄] × (0.5 + 0.5 [every piece rigid: fit "
             f"residual ≤ {RIGID_RESIDUAL:g}, so div U+ ≈ 0 elsewhere]); heavy 1.5625, 3.125, light 6.25, 12.5 m/s, mean",
             _per_case([("heavy", 1.5625), ("heavy", 3.125), ("light", 6.25), ("light", 12.5)], opening_is_high_div,
                       _div_text),
             {"printed": ("heavy onset", "light onset"), "calibrated": ("trade-off",)}),
    ClaimRow("light_rebounds", L, "The pieces rebound on the supports.", _c("light_rebounds"),
             _from_claims("light_rebounds", [("light", v) for v in paper.LIGHT_VELOCITIES], _light_rebound),
             _LIGHT),
    ClaimRow("light_central_crack", L, "The central crack is caused by the rebound of the central part.",
             "per case [≥ 2 pieces and a piece touching only the central support rebounds]; light 6.25 and 12.5 m/s, "
             "mean; that the rebound causes the crack is judged from the pictures",
             _per_case([("light", 6.25), ("light", 12.5)], light_central_rebound, _central_text),
             _LIGHT),
    ClaimRow("light_6.25_four_pieces", L, "At 6.25 m/s the light bar breaks into four pieces.",
             _c("light_6.25_four_pieces"), _from_claims("light_6.25_four_pieces", [("light", 6.25)]),
             _LIGHT),
    ClaimRow("light_12.5_four_pieces", L, "At 12.5 m/s the light bar breaks into four pieces.",
             _c("light_12.5_four_pieces"), _from_claims("light_12.5_four_pieces", [("light", 12.5)]),
             _LIGHT),
    ClaimRow("light_more_parts_at_high_velocity", L,
             "At high velocity the light bar breaks into several parts where the heavy one is cut in two.",
             _c("light_more_parts_at_high_velocity"),
             _from_claims("light_more_parts_at_high_velocity", [(b, v) for v in (25.0, 50.0) for b in ("light", "heavy")],
                          _heavy_vs_light),
             _LIGHT),
    ClaimRow("ring_fragmented_above_contact", "ring",
             "A fragmented zone above the contact through the whole thickness of the ring.",
             "a diffuse zone that runs through (meets the boundary along ≥ 2 stretches) with its centroid within 30° of "
             "the downward vertical through the centre; its reaching the inner circle is judged from the picture",
             _single("ring", ring_fragmented_above_contact),
             {"printed": ("ring choices",)}, sets=("printed",)),
    ClaimRow("ring_vertical_fracture_top", "ring", "A well-defined vertical fracture at the top, opposite the contact.",
             "a band zone that runs through with its centroid above the centre, within 20° of the upward vertical",
             _single("ring", ring_vertical_fracture_top),
             {"printed": ("ring choices",)}, sets=("printed",)),
    ClaimRow("slab_minor_and_major", "slab", "Minor and major cracks, as in the drop-hammer tests.",
             "0.5 [the largest band runs through: major] + 0.5 [another band at most half as large: minor]; the "
             "likeness to the tests is judged from the picture", _single("slab", slab_minor_and_major),
             {"printed": ("slab choices",)}, sets=("printed",)),
]


def evaluate(results: Results, rows: Sequence[ClaimRow] = ROWS) -> list[dict]:
    """One dict per row: ``key``, ``subject``, ``paper``, ``rule``, and per parameter set
    (``printed``, ``calibrated``) ``term``, ``observed``, ``verdict``, ``notes`` (the keys
    of :data:`NOTES` that bear on a claim that does not agree; [] when it agrees or was
    not run) and ``reason`` (those notes' texts, computed from ``results``, joined)."""
    table = []
    for row in rows:
        entry = {"key": row.key, "subject": row.subject, "paper": row.paper, "rule": row.rule}
        for parameters in ("printed", "calibrated"):
            if parameters not in row.sets:
                entry[parameters] = {"term": None, "observed": "no calibrated set for this scenario",
                                     "verdict": "—", "notes": [], "reason": ""}
                continue
            v = row.decide(results, parameters)
            notes = list(row.notes.get(parameters, ())) if v.word in ("differs", "partly") else []
            entry[parameters] = {"term": v.term, "observed": v.observed, "verdict": v.word, "notes": notes}
        table.append(entry)
    texts = note_texts(results, table)
    for entry in table:
        for parameters in ("printed", "calibrated"):
            e = entry[parameters]
            e["notes"] = [k for k in e["notes"] if texts.get((parameters, k))]
            e["reason"] = "; ".join(texts[(parameters, k)] for k in e["notes"])
    return table


def note_texts(results: Results, table: list[dict]) -> dict[tuple[str, str], str]:
    """``{(parameters, note key): text}`` of every note the table's rows name, computed
    from ``results`` (and, for the trade-off, from the table's verdicts); a note with
    nothing to say is ''."""
    wanted = {(p, k) for e in table for p in ("printed", "calibrated") for k in e[p].get("notes", [])}
    return {(p, k): NOTES[k](results, p, table) for p, k in sorted(wanted)}
