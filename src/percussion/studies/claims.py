"""The falling-bar sequence of the paper (docs/paper-claims.md) as a score on ``summary.json`` values.

Each claim of the paper about the heavy and the light falling bar is one **term** in
``[0, 1]`` (1 = the claim is met), computed by a stated rule from the ``summary.json``
of the cases it is about (``n_fragments``, ``damaged_area_fraction``, ``fragments[]``
with ``motion``, ``rotates``, ``touches_obstacles``, ``normal_velocity``,
``reference_speed``, and ``regime.zones[]`` with ``kind``, ``through``, ``centroid``,
``area_fraction``). The terms are graded where the claim allows it (a piece count off by
one scores 2/3), so that an optimizer sees a slope, not a cliff. The score is the mean
of the terms; a term counts as **met** when it is ≥ :data:`MET` (0.999).

The cases are keyed ``(bar, U-)``: ``bar`` is ``"heavy"`` or ``"light"``, ``U-`` the
falling speed in m/s (0.5, 1, 1.5625, 3.125, 6.25, 12.5, 25, 50); a case that is
missing (it failed, or was not run) gives 0 to every rule that needs it.

The rules (:data:`CLAIMS` holds each one's text, as printed in ``trials.csv`` and
``docs/calibration.md``):

* **pieces(n, target)** = ``max(0, 1 - |n - target| / 3)`` (off by one 0.67, by two 0.33,
  by three or more 0);
* **over a support**: a damaged zone (``regime.zones[]``) lies over obstacle ``i`` when
  its centroid's ``x`` is within the obstacle's segment widened by the bar's height on
  each side (the damage over a support spreads about a height sideways); the supports
  are read from ``parameters.obstacles`` (the falling bar's three, by default);
* **fragmented zone** = a zone of kind ``diffuse`` (wider than a band: the classifier of
  ``percussion.post.regime``); **fracture** = a zone of kind ``band`` that runs through
  (``through``), or at least two pieces.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Mapping

__all__ = ["CLAIMS", "MET", "HEAVY_VELOCITIES", "LIGHT_VELOCITIES", "Score", "score", "pieces"]

MET = 0.999
HEAVY_VELOCITIES = (0.5, 1.0, 1.5625, 3.125, 6.25, 12.5, 25.0, 50.0)  # m/s, the paper's Fig. 2
LIGHT_VELOCITIES = (6.25, 12.5, 25.0, 50.0)  # m/s, the paper's Fig. 8-12
BOUNCES = ("rebounds", "moves away")

# The falling bar's supports (falling-bar.toml) and height: used when a summary has no parameters.
_DEFAULT_SUPPORTS = ((0.0, 160.0), (1920.0, 2080.0), (3840.0, 4000.0))
_DEFAULT_HEIGHT = 200.0

Cases = Mapping[tuple[str, float], dict | None]


def pieces(n, target: int) -> float:
    """``max(0, 1 - |n - target| / 3)``; 0 for a missing count."""
    if n is None:
        return 0.0
    return max(0.0, 1.0 - abs(int(n) - target) / 3.0)


def _case(cases: Cases, bar: str, v: float) -> dict | None:
    for (b, u), s in cases.items():
        if b == bar and math.isclose(float(u), v, rel_tol=1e-9):
            return s
    return None


def _supports(s: dict) -> tuple[list[tuple[float, float]], float]:
    p = s.get("parameters") or {}
    obstacles = p.get("obstacles")
    if not obstacles:
        return list(_DEFAULT_SUPPORTS), _DEFAULT_HEIGHT
    spans = []
    for o in obstacles:
        (x0, _), (x1, _) = o["segment"]
        spans.append((min(x0, x1), max(x0, x1)))
    height = float((p.get("geometry") or {}).get("height", _DEFAULT_HEIGHT))
    return spans, height


def _central(s: dict) -> int:
    """The index of the support nearest the middle of the supports (the falling bar's 1)."""
    spans, _ = _supports(s)
    mids = [(a + b) / 2 for a, b in spans]
    centre = (min(mids) + max(mids)) / 2
    return min(range(len(mids)), key=lambda i: (abs(mids[i] - centre), i))


def _zones(s: dict) -> list[dict]:
    return list((s.get("regime") or {}).get("zones") or [])


def _over(s: dict, zone: dict) -> int | None:
    """The support a zone lies over (its centroid's x within the segment ± the height), or None."""
    spans, height = _supports(s)
    x = float(zone["centroid"][0])
    for i, (a, b) in enumerate(spans):
        if a - height <= x <= b + height:
            return i
    return None


def _diffuse_coverage(s: dict) -> float:
    """The fraction of the supports with a fragmented (diffuse) zone over them."""
    spans, _ = _supports(s)
    covered = {_over(s, z) for z in _zones(s) if z.get("kind") == "diffuse"} - {None}
    return len(covered) / len(spans)


def _has_fracture(s: dict) -> bool:
    return any(z.get("kind") == "band" and z.get("through") for z in _zones(s)) or (s.get("n_fragments") or 0) >= 2


def _intact(s: dict | None) -> float:
    """0.5 for one piece, plus 0.5 × (1 at a damaged area ≤ 0.001, linearly 0 at ≥ 0.05)."""
    if s is None:
        return 0.0
    daf = float(s.get("damaged_area_fraction") or 0.0)
    no_damage = min(1.0, max(0.0, (0.05 - daf) / (0.05 - 0.001)))
    return 0.5 * (s.get("n_fragments") == 1) + 0.5 * no_damage


def heavy_intact_below_1(c: Cases) -> float:
    return (_intact(_case(c, "heavy", 0.5)) + _intact(_case(c, "heavy", 1.0))) / 2


def heavy_1p5625_five_pieces(c: Cases) -> float:
    s = _case(c, "heavy", 1.5625)
    return pieces(s and s.get("n_fragments"), 5)


def heavy_1p5625_no_bounce(c: Cases) -> float:
    s = _case(c, "heavy", 1.5625)
    if s is None or not s.get("fragments"):
        return 0.0
    frags = s["fragments"]
    total = sum(f["area"] for f in frags)
    return sum(f["area"] for f in frags if f.get("motion") not in BOUNCES) / total if total else 0.0


def heavy_1p5625_central_stops(c: Cases) -> float:
    s = _case(c, "heavy", 1.5625)
    if s is None:
        return 0.0
    mid = _central(s)
    on = [f for f in s.get("fragments") or [] if (f.get("touches_obstacles") or []) == [mid]]
    if any(f.get("motion") == "stops on the obstacle" for f in on):
        return 1.0
    best = 0.0
    for f in on:
        vn, ref = f.get("normal_velocity"), f.get("reference_speed")
        if vn is not None and ref:
            best = max(best, 0.5 * max(0.0, 1.0 - abs(vn) / ref))
    return best


def heavy_1p5625_others_rotate(c: Cases) -> float:
    s = _case(c, "heavy", 1.5625)
    if s is None:
        return 0.0
    mid = _central(s)
    others = [f for f in s.get("fragments") or [] if mid not in (f.get("touches_obstacles") or [])]
    if len(s.get("fragments") or []) < 2 or not others:
        return 0.0
    return sum(bool(f.get("rotates")) for f in others) / len(others)


def heavy_3p125_seven_pieces(c: Cases) -> float:
    s = _case(c, "heavy", 3.125)
    return pieces(s and s.get("n_fragments"), 7)


def _mean_over(c: Cases, bar: str, velocities, term: Callable[[dict], float]) -> float:
    """The mean of ``term(summary)`` over the cases of ``bar`` at ``velocities`` (0 for a
    missing or failed case)."""
    values = [0.0 if (s := _case(c, bar, v)) is None else term(s) for v in velocities]
    return sum(values) / len(values)


def heavy_6p25_12p5_fractures_and_fragmented(c: Cases) -> float:
    return _mean_over(c, "heavy", (6.25, 12.5), lambda s: 0.5 * _has_fracture(s) + 0.5 * _diffuse_coverage(s))


def _only_over_supports(s: dict) -> float:
    """The fraction of the damaged zones' area that lies over a support (0 without damage)."""
    zones = _zones(s)
    total = sum(float(z.get("area_fraction", 0.0)) for z in zones)
    if total <= 0:
        return 0.0
    return sum(float(z.get("area_fraction", 0.0)) for z in zones if _over(s, z) is not None) / total


def heavy_25_50_only_fragmentation(c: Cases) -> float:
    return _mean_over(c, "heavy", (25.0, 50.0), lambda s: 0.5 * _diffuse_coverage(s) + 0.5 * _only_over_supports(s))


def _diffuse_area(s: dict) -> float:
    return sum(float(z.get("area_fraction", 0.0)) for z in _zones(s) if z.get("kind") == "diffuse")


def heavy_25_50_zones_stable(c: Cases) -> float:
    a, b = _case(c, "heavy", 25.0), _case(c, "heavy", 50.0)
    if a is None or b is None:
        return 0.0
    da, db = _diffuse_area(a), _diffuse_area(b)
    if da <= 0 or db <= 0:
        return 0.0
    d = abs(math.log(db / da))
    lo, hi = math.log(1.25), math.log(2.0)
    return 1.0 if d <= lo else max(0.0, (hi - d) / (hi - lo))


def light_rebounds(c: Cases) -> float:
    terms = []
    for v in LIGHT_VELOCITIES:
        s = _case(c, "light", v)
        touching = [f for f in (s or {}).get("fragments") or [] if f.get("touches_obstacles")]
        area = sum(f["area"] for f in touching)
        terms.append(sum(f["area"] for f in touching if f.get("motion") == "rebounds") / area if area else 0.0)
    return sum(terms) / len(terms)


def light_6p25_four_pieces(c: Cases) -> float:
    s = _case(c, "light", 6.25)
    return pieces(s and s.get("n_fragments"), 4)


def light_12p5_four_pieces(c: Cases) -> float:
    s = _case(c, "light", 12.5)
    return pieces(s and s.get("n_fragments"), 4)


def light_more_parts_at_high_velocity(c: Cases) -> float:
    terms = []
    for v in (25.0, 50.0):
        h, l = _case(c, "heavy", v), _case(c, "light", v)
        terms.append(float(h is not None and l is not None and l["n_fragments"] > h["n_fragments"]))
    return sum(terms) / 2


CLAIMS: dict[str, tuple[str, Callable[[Cases], float]]] = {
    "heavy_intact_below_1": (
        "heavy 0.5 and 1 m/s: one piece, no damage. Per case 0.5 [n = 1] + 0.5 x (1 at damaged area "
        "<= 0.001, linearly 0 at >= 0.05); mean of the two", heavy_intact_below_1),
    "heavy_1.5625_five_pieces": ("heavy 1.5625 m/s: five pieces. pieces(n, 5)", heavy_1p5625_five_pieces),
    "heavy_1.5625_no_bounce": (
        "heavy 1.5625 m/s: the pieces do not bounce. Area fraction of the pieces whose motion is not "
        "'rebounds' or 'moves away'", heavy_1p5625_no_bounce),
    "heavy_1.5625_central_stops": (
        "heavy 1.5625 m/s: the central piece stops on the central support. 1 if a piece touching the "
        "central support and no other has motion 'stops on the obstacle', else 0.5 x max(0, 1 - |normal "
        "velocity| / U-) of the best such piece (0 if none: a whole bar is not the central piece)", heavy_1p5625_central_stops),
    "heavy_1.5625_others_rotate": (
        "heavy 1.5625 m/s: the other pieces rotate. Fraction of the pieces not touching the central "
        "support with rotates = true (0 for one piece)", heavy_1p5625_others_rotate),
    "heavy_3.125_seven_pieces": ("heavy 3.125 m/s: seven pieces. pieces(n, 7)", heavy_3p125_seven_pieces),
    "heavy_6.25_12.5_fractures_and_fragmented": (
        "heavy 6.25 and 12.5 m/s: fractures with fragmented zones over the supports. Per case 0.5 [a "
        "through band or >= 2 pieces] + 0.5 x (fraction of the supports with a diffuse zone over them); "
        "mean of the two", heavy_6p25_12p5_fractures_and_fragmented),
    "heavy_25_50_only_fragmentation": (
        "heavy 25 and 50 m/s: only fragmentation, over the supports. Per case 0.5 x (fraction of the "
        "supports with a diffuse zone over them) + 0.5 x (fraction of the damaged zones' area over a "
        "support); mean of the two", heavy_25_50_only_fragmentation),
    "heavy_25_50_zones_stable": (
        "heavy 25 -> 50 m/s: the fragmented zones barely change. d = |ln(diffuse area 50 / diffuse area "
        "25)|: 1 for d <= ln 1.25, linearly 0 at d >= ln 2; 0 without diffuse zones", heavy_25_50_zones_stable),
    "light_rebounds": (
        "light 6.25, 12.5, 25, 50 m/s: the pieces rebound on the supports. Per case the area fraction of "
        "the pieces touching a support whose motion is 'rebounds'; mean over the cases", light_rebounds),
    "light_6.25_four_pieces": ("light 6.25 m/s: four pieces. pieces(n, 4)", light_6p25_four_pieces),
    "light_12.5_four_pieces": ("light 12.5 m/s: four pieces. pieces(n, 4)", light_12p5_four_pieces),
    "light_more_parts_at_high_velocity": (
        "light vs heavy at 25 and 50 m/s: more pieces than the heavy bar. Per velocity [n light > n "
        "heavy]; mean of the two", light_more_parts_at_high_velocity),
}


@dataclass
class Score:
    """``value``: the mean of the ``terms`` (claim -> [0, 1]); ``met``: the claims whose
    term is >= :data:`MET`, ``missed`` the others."""

    value: float
    terms: dict[str, float]

    @property
    def met(self) -> list[str]:
        return [k for k, t in self.terms.items() if t >= MET]

    @property
    def missed(self) -> list[str]:
        return [k for k, t in self.terms.items() if t < MET]


def score(cases: Cases) -> Score:
    """The score of the falling-bar cases ``{(bar, U- in m/s): summary dict or None}``."""
    terms = {}
    for name, (_, rule) in CLAIMS.items():
        t = float(rule(cases))
        if not 0.0 <= t <= 1.0 or math.isnan(t):
            raise AssertionError(f"claim {name} gave {t}, outside [0, 1]")
        terms[name] = t
    return Score(value=sum(terms.values()) / len(terms), terms=terms)
