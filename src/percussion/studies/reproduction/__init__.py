"""``percussion reproduce``: the paper's studies run again and written up as one report.

One module per job: :mod:`.results` (the plan of the cases and what they gave),
:mod:`.claims_table` (every claim of docs/paper-claims.md: rule, verdict, reason),
:mod:`.figures` (the damage strips, small copies of the cases' pictures),
:mod:`.document` (the document model, written as Markdown and as one HTML page),
:mod:`.report` (the report's content from the results) and :mod:`.run` (the sweeps,
the timing, the files). See ``docs/reproduction.md``.
"""

from .results import FULL, QUICK, Case, Plan, Results
from .run import ReproduceError, Reproduction, reproduce

__all__ = ["reproduce", "ReproduceError", "Reproduction", "Plan", "FULL", "QUICK", "Case", "Results"]
