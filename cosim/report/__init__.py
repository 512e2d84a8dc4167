"""The report a person keeps: one self-contained ``report.html`` per output
folder of ``quadcosim run``, ``compare``, ``ensemble`` and ``tune``, with the
tables and the interactive figures (plotly, embedded once, offline).

- :mod:`.pages`: what each command's page shows, read from its folder;
  :func:`write_report_html`, the one call a command makes;
- :mod:`.html`: the page (sections, tables, figure divs, one plotly.js);
- :mod:`.tables`: the tables as HTML, from the summaries;
- :mod:`.figures`: the figures of runs; :mod:`.studies`: those of
  ensembles and tunings;
- :mod:`.recorded`: a run file read and reduced for display;
- :mod:`.traces`: long traces reduced for display (each bin's extremes).
"""
from __future__ import annotations

from .pages import KINDS, REPORT, write_report_html

__all__ = ["write_report_html", "KINDS", "REPORT"]
