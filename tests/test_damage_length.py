"""The damage length against the mesh (``plausibility.damage_length_warning``): a run
says when ``sqrt(k/w)`` or ``sqrt(k/c)`` is below the mean element size, once in
``summary.json → warnings`` and once on stderr.

The independent truths: the lengths by hand (``sqrt(0.1/2000) = 0.00707 mm``), the rule's
edge on both sides, and a run's files.

Mutations checked (each made in ``src/``, seen to make the named tests fail, undone):

- ``plausibility.damage_lengths``: ``k / v`` without the square root:
  test_the_damage_lengths_by_hand; ``sqrt(k/c)`` left out (only ``w``):
  test_either_length_below_the_element_size_is_warned;
- ``plausibility.damage_length_warning``: ``v < h`` as ``v > h``:
  test_either_length_below_the_element_size_is_warned; the ``k = 0`` case worded as the
  others (``sqrt(k/w) = 0 mm``): test_no_gradient_term_is_warned;
- ``api.solve``: the warning not added: test_a_run_says_it_once; added twice (once more
  after the coarse start's): the same test.
"""

from __future__ import annotations

import json
import math

import pytest

from conftest import TINY_BAR_TOML

from percussion.cli import main
from percussion.plausibility import damage_length_warning, damage_lengths
from percussion.scenario import Material, load

PRINTED = Material(rho=3e-5, mu=500.0, lam=100.0, r=0.5, q=1.01, c=1000.0, k=0.1, w=2000.0)


def material(**changes) -> Material:
    values = {**PRINTED.__dict__, **changes}
    return Material(**values)


def test_the_damage_lengths_by_hand():
    """The printed bar: ``sqrt(0.1/2000) = 0.0070711 mm``, ``sqrt(0.1/1000) = 0.01 mm``; a
    zero constant gives no length."""
    assert damage_lengths(PRINTED) == {"sqrt(k/w)": pytest.approx(0.0070710678, rel=1e-8),
                                       "sqrt(k/c)": pytest.approx(0.01, rel=1e-12)}
    assert damage_lengths(material(c=0.0)) == {"sqrt(k/w)": pytest.approx(0.0070710678, rel=1e-8)}
    assert damage_lengths(material(c=0.0, w=0.0)) == {}
    assert damage_lengths(load("falling-bar").material) == damage_lengths(PRINTED)


def test_the_printed_bar_is_warned_against_its_20_mm_elements():
    said = damage_length_warning(PRINTED, 20.0)
    assert said == (
        "the damage lengths sqrt(k/w) = 0.0071 mm and sqrt(k/c) = 0.01 mm are below the mean element size 20 mm: "
        "the damage bands will be one element wide, and the damaged area will change with the mesh "
        "(docs/mesh_objectivity.md)"
    )


@pytest.mark.parametrize("w_length, c_length, named", [
    (19.9, 30.0, ["sqrt(k/w) = 20 mm"]),  # just below h = 20: warned, rounded to 2 digits
    (30.0, 19.9, ["sqrt(k/c) = 20 mm"]),
    (20.1, 30.0, None),  # both above: not warned
    (30.0, 20.1, None),
    (20.0, 20.0, None),  # at h: not below
])
def test_either_length_below_the_element_size_is_warned(w_length, c_length, named):
    k = 1000.0
    m = material(k=k, w=k / w_length**2, c=k / c_length**2)
    assert damage_lengths(m)["sqrt(k/w)"] == pytest.approx(w_length, rel=1e-12)
    said = damage_length_warning(m, 20.0)
    if named is None:
        assert said is None
    else:
        assert said.startswith(f"the damage length {named[0]} is below the mean element size 20 mm:")


def test_no_gradient_term_is_warned():
    said = damage_length_warning(material(k=0.0), 20.0)
    assert said.startswith("k = 0: the damage has no length (no gradient term) to set against the mean element "
                           "size 20 mm: the damage bands will be one element wide")
    assert damage_length_warning(material(k=0.0, w=0.0, c=0.0), 20.0) is None  # no damage at all


TINY = TINY_BAR_TOML


@pytest.mark.parametrize("k, warned", [(0.1, True), pytest.param(4.5e7, False, marks=pytest.mark.slow)])
def test_a_run_says_it_once(k, warned, tmp_path, capsys):
    """The tiny bar (20 × 2 cells, ``h̄ = sqrt(200 × 100) = 141 mm``): with the printed
    ``k`` one warning line in summary.json and on stderr; with ``k = 4.5e7``
    (``sqrt(k/w) = 150 mm``, ``sqrt(k/c) = 212 mm``) none."""
    (tmp_path / "tiny.toml").write_text(TINY)
    code = main(["run", str(tmp_path / "tiny.toml"), "--out", str(tmp_path / "out"), "--quiet",
                 "--set", f"material.k={k}"])
    assert code == 0
    err = capsys.readouterr().err
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    h = math.sqrt(200 * 100)
    assert summary["mesh"]["h"] == pytest.approx(h)
    told = [w for w in summary["warnings"] if "damage length" in w]
    lines = [line for line in err.splitlines() if "damage length" in line]
    if warned:
        assert told == [f"the damage lengths sqrt(k/w) = 0.0071 mm and sqrt(k/c) = 0.01 mm are below the mean "
                        f"element size {h:.3g} mm: the damage bands will be one element wide, and the damaged "
                        f"area will change with the mesh (docs/mesh_objectivity.md)"]
        assert lines == [f"percussion: warning: {told[0]}"]
    else:
        assert told == [] and lines == []
