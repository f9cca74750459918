"""The documentation site: the user guides (docs/*.md) and the API reference generated
from the docstrings (docs/api/*.md, mkdocstrings) build with ``mkdocs build --strict``,
so a broken link between the guides, a page missing from ``nav``, a ``::: module`` that
does not import or a docstring mkdocstrings cannot parse fails the suite.

Mutations seen to fail: a link in docs/solver.md to a page that does not exist
(``performance.md`` → ``performanc.md``); a link to an anchor that does not exist
(``solver.md#which-start-win``); ``::: percussion.api`` → ``::: percussion.apii`` (the
module cannot be collected); docs/api/api.md left out of ``nav`` (``validation:
omitted_files: warn`` in mkdocs.yml makes it a warning, strict an error).
"""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _mkdocs_or_skip():
    if importlib.util.find_spec("mkdocs") is None or importlib.util.find_spec("mkdocstrings_handlers") is None:
        if os.environ.get("CI"):
            pytest.fail("mkdocs and mkdocstrings[python] are in the test extra: pip install '.[test]'")
        pytest.skip("mkdocs / mkdocstrings[python] not installed (pip install '.[test]')")


@pytest.mark.slow
def test_mkdocs_build_strict(tmp_path):
    _mkdocs_or_skip()
    site = tmp_path / "site"
    env = dict(os.environ, PYTHONPATH=str(ROOT / "src") + os.pathsep + os.environ.get("PYTHONPATH", ""))
    proc = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--config-file",
                           str(ROOT / "mkdocs.yml"), "--site-dir", str(site)],
                          cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)
    log = proc.stdout + proc.stderr
    assert proc.returncode == 0, f"mkdocs build --strict failed:\n{log}"
    assert "WARNING" not in log, log
    # the reference is really generated from the docstrings, not an empty page
    api = (site / "api" / "api" / "index.html").read_text(encoding="utf-8")
    assert 'id="percussion.api.solve"' in api and 'id="percussion.api.load"' in api
    solver = (site / "api" / "solver" / "index.html").read_text(encoding="utf-8")
    assert 'id="percussion.solver.kkt.kkt_residual"' in solver
    # every guide of the nav is built
    for page in ("paper-claims", "scenarios", "outputs", "solver", "sweep", "calibration", "reproduction",
                 "thermal", "performance", "troubleshooting"):
        assert (site / page / "index.html").is_file(), page
