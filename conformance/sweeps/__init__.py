"""The extremes suite: seeded scene generators that each sweep one parameter to a numerical limit,
run through every backend pair in every precision mode, charted (``conform sweep``)."""

from .generators import SWEEPS, Sweep
from .runner import PRECISIONS, read_records, run_point, run_sweep
from .summary import SweepSummary, summarize, summarize_file

__all__ = ["PRECISIONS", "SWEEPS", "Sweep", "read_records", "run_point", "run_sweep", "summarize", "summarize_file",
           "SweepSummary"]
