"""What a command leaves on disk: output folders, run files, JSON and TOML.

- :mod:`.folders`: output folders written under a temporary name and renamed
  when complete, never replacing a user's files (``--force`` included);
- :mod:`.files`: JSON, TOML and figures written whole or not at all;
- :mod:`.runs`: a run's recorded signals as Parquet or CSV, and its summary.
"""
from __future__ import annotations

from .files import save_figure, toml_text, versions, write_json, write_text, write_toml
from .folders import (INCOMPLETE_MARKER, MARKER, OutputDir, OutputError, check_replaceable, critical,
                      default_out, looks_like_output, mark, swap_in)
from .runs import (FORMATS, is_run_csv, kept_signals, read_csv, read_parquet,
                   read_run, run_description, run_file_name, run_summary, save_run, write_csv,
                   write_parquet, write_run)

__all__ = ["OutputError", "OutputDir", "default_out", "MARKER", "mark", "looks_like_output",
           "critical", "INCOMPLETE_MARKER", "swap_in", "check_replaceable",
           "write_text", "write_json", "write_toml", "toml_text", "save_figure", "versions",
           "FORMATS", "run_file_name", "kept_signals", "save_run", "write_run",
           "write_csv", "write_parquet", "read_run", "read_csv", "read_parquet", "is_run_csv",
           "run_description", "run_summary"]
