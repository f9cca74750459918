"""``python -m percussion.studies.child PARENT_PID SOURCE [--set KEY=VALUE ...] [--restart
FILE]``: one sweep case as its own process (:mod:`.runner`), run in its case folder (the
working directory, which is the output folder ``.``): :func:`percussion.api.run`, the
function ``percussion run`` calls, so that a case writes exactly the files and says
exactly the lines of the command.

The child asks the kernel to kill it when the thread that started it dies
(:func:`percussion.solver.processes.die_with_parent`, Linux ``PR_SET_PDEATHSIG``;
elsewhere nothing), so that a lost Dask worker leaves no case computing on.
``PARENT_PID`` is the worker's process id: a worker gone before the request took effect
ends the child at once."""

from __future__ import annotations

import argparse
import os
import sys

from ..solver.processes import die_with_parent


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m percussion.studies.child")
    p.add_argument("parent", type=int, help="the process id of the Dask worker that started this case")
    p.add_argument("source", help="the scenario: a built-in name or a TOML file")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    p.add_argument("--restart", metavar="FILE")
    return p


def main(argv: list[str]) -> int:
    args = _parser().parse_args(argv)
    die_with_parent()
    if os.getppid() != args.parent:  # the worker died before the request took effect
        os._exit(1)
    from ..api import run

    return run(args.source, args.set, ".", restart=args.restart, quiet=True)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
