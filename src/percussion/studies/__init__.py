"""Studies: many collisions at once, on top of everything else (``load``, ``percussion
run``, the outputs). :func:`sweep` runs every combination of varied scenario keys on
Dask (``dask.distributed``, the ``sweep`` extra), resumable, into one table and one
regime map; see ``docs/sweep.md``.

One module per job: :mod:`.cases` (the ``--vary`` values, checked, multiplied out,
named), :mod:`.runner` (one case: ``percussion run`` in a child process, published
atomically), :mod:`.child` (that child: :func:`percussion.api.run` in the case's
folder), :mod:`.table` (``sweep.csv``, ``sweep.json`` from the case folders),
:mod:`.regime_map` (the picture), :mod:`.display` (progress on stderr),
:mod:`.cluster` (the Dask cluster of ``sweep``, ``calibrate`` and ``reproduce``),
:mod:`.folders` (an output folder created, locked, and left as it was by a refused
command) and :mod:`.sweep` (the folder's state, the cases on Dask, the table). Above
them: :mod:`.calibrate`, :mod:`.objectivity` and :mod:`.reproduction`.
"""

from .sweep import NEEDS_DISTRIBUTED, SweepError, SweepTable, sweep

__all__ = ["sweep", "SweepError", "SweepTable", "NEEDS_DISTRIBUTED"]
