"""A scenario's one-line ``description`` and ``percussion scenarios``, which lists the
built-ins with theirs.

Mutations checked (each made in ``src/``, seen to make the named tests fail, undone):

- ``scenario.schema._description``: the blank check removed, the line-break check
  removed: test_a_bad_description_is_refused;
- ``scenario.checks``: the description not passed to the scenario:
  test_every_builtin_says_what_it_is, test_the_listing_is_one_line_each;
- ``scenario.toml_io.to_toml``: the description left out: test_the_description_round_trips;
  ``to_dict`` with the description: test_the_description_is_not_a_parameter;
- ``scenario.model.Scenario``: ``description`` compared (``compare=False`` dropped):
  test_the_description_is_not_a_parameter;
- ``cli`` ``scenarios``: the names only: test_the_listing_is_one_line_each.
"""

from __future__ import annotations

import tomllib

import pytest

from percussion.cli import main
from percussion.output.report import check_output_folder
from percussion.scenario import ScenarioError, builtin_names, builtin_text, load, to_dict, to_toml


def test_every_builtin_says_what_it_is():
    """Each built-in's ``description`` is the one its file gives, one line of at most 70
    characters (so the listing fits 100 columns)."""
    for name in builtin_names():
        given = tomllib.loads(builtin_text(name))["description"]
        s = load(name)
        assert s.description == given and "\n" not in given and 20 <= len(given) <= 70, name
    assert load("falling-bar").description == "heavy bar at 12.5 m/s on three supports, the paper's values (Fig. 1-7)"


def test_the_listing_is_one_line_each(capsys):
    assert main(["scenarios"]) == 0
    lines = capsys.readouterr().out.splitlines()
    names = builtin_names()
    assert [line.split()[0] for line in lines] == names  # in the paper's order
    width = max(map(len, names))
    for name, line in zip(names, lines):
        assert line == f"{name:<{width}}  {load(name).description}"
        assert len(line) <= 100
    assert lines[0] == ("falling-bar                   heavy bar at 12.5 m/s on three supports, the paper's "
                        "values (Fig. 1-7)")


SCENARIO = """\
name = "block"
{description}
[geometry]
kind = "rectangle"
length = 100.0
height = 50.0
[mesh]
nx = 2
ny = 1
[material]
rho = 1e-3
mu = 1e4
lambda = 0.0
r = 0.5
q = 1.0
c = 1000.0
k = 0.1
w = 1e12
[[obstacles]]
segment = [[0.0, 0.0], [100.0, 0.0]]
normal = [0.0, 1.0]
lambda_s = 1.0
[before]
velocity = [0.0, -1000.0]
"""


@pytest.mark.parametrize("line, named", [
    ('description = ""', 'description = "" is blank'),
    ('description = "   "', "is blank: give one line"),
    ('description = "two\\nlines"', "has a line break: the description is one line"),
    ("description = 3", "description = 3 has the wrong type: expected a string"),
    ('descriptoin = "x"', "unknown key descriptoin; did you mean 'description'?"),
])
def test_a_bad_description_is_refused(line, named, tmp_path, capsys):
    path = tmp_path / "block.toml"
    path.write_text(SCENARIO.format(description=line))
    with pytest.raises(ScenarioError, match="block.toml") as caught:
        load(path)
    assert named in str(caught.value)
    assert main(["run", str(path), "--out", str(tmp_path / "out"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert named in err and "Traceback" not in err and not (tmp_path / "out").exists()


def test_the_description_round_trips(tmp_path):
    path = tmp_path / "block.toml"
    path.write_text(SCENARIO.format(description='description = "  a block on the floor "'))
    s = load(path)
    assert s.description == "a block on the floor"  # stripped
    (tmp_path / "again.toml").write_text(to_toml(s))
    assert load(tmp_path / "again.toml").description == "a block on the floor"
    assert load(path, ['description=a heavier block']).description == "a heavier block"  # --set, bare text
    path.write_text(SCENARIO.format(description=""))
    assert load(path).description is None and "description" not in to_toml(load(path))


def test_the_description_is_not_a_parameter(tmp_path):
    """Two scenarios that differ only in their description are the same collision: equal,
    the same ``to_dict`` (``summary.json → parameters``), and one's results folder takes the
    other's run."""
    a = load("falling-bar")
    b = load("falling-bar", ["description=another text"])
    assert a == b and to_dict(a) == to_dict(b) and "description" not in to_dict(a)
    out = tmp_path / "out"
    out.mkdir()
    (out / "summary.json").write_text('{"parameters": %s}' % __import__("json").dumps(to_dict(a)))
    check_output_folder(out, to_dict(b))  # not refused
