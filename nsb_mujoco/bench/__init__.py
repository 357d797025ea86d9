"""The benchmark: scenarios × controllers × seeds (× sweep values), run in parallel, tabulated.

:func:`plan` validates everything and lists the work before any run starts (:mod:`.plan`);
:func:`run_bench` runs it and writes ``results.csv`` (:mod:`.results`), ``summary.json`` and
``report.md`` (:mod:`.report`), the figures (:mod:`.figures`) and videos (:mod:`.execute`).
"""

from .execute import (EXECUTORS, BenchResult, bench_videos, connect_ray, plant_groups, run_bench, run_unit,
                      run_units)
from .plan import RunUnit, figure_tag, grid_text, parse_grid, plan, resolve_controllers
from .report import (HIGHER_IS_BETTER, REPORT_COLUMNS, best_row, comparison_tables, header, format_value,
                     summarize, write_report)
from .results import BASE_COLUMNS, TAIL_COLUMNS, columns, prepare_output, read_results, write_results

__all__ = ["BASE_COLUMNS", "EXECUTORS", "HIGHER_IS_BETTER", "REPORT_COLUMNS", "TAIL_COLUMNS",
           "BenchResult", "RunUnit", "bench_videos", "best_row", "columns", "comparison_tables",
           "connect_ray", "figure_tag", "format_value", "grid_text", "header", "parse_grid", "plan", "plant_groups",
           "prepare_output", "read_results", "resolve_controllers", "run_bench", "run_unit", "run_units",
           "summarize", "write_report", "write_results"]
