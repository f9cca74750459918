"""Studies: many collisions at once, on top of everything else (``load``, ``percussion
run``, the outputs). :func:`sweep` runs every combination of varied scenario keys on
Dask (``dask.distributed``, the ``sweep`` extra), resumable, into one table and one
regime map; see ``docs/sweep.md``.

One module per job: :mod:`.cases` (the ``--vary`` values, checked, multiplied out,
named), :mod:`.runner` (one case: ``percussion run`` in a child process, published
atomically), :mod:`.child` (that child's launcher), :mod:`.table` (``sweep.csv``,
``sweep.json`` from the case folders), :mod:`.regime_map` (the picture),
:mod:`.display` (progress on stderr) and :mod:`.sweep` (the lock, the folder's state,
the Dask cluster).
"""

from .sweep import NEEDS_DISTRIBUTED, SweepError, SweepTable, sweep

__all__ = ["sweep", "SweepError", "SweepTable", "NEEDS_DISTRIBUTED"]
