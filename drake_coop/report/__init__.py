"""Results folders: ``results.json`` (plain JSON, no pickle), PNG figures and ``index.html``.

Every file is written atomically (temporary file in the same folder, then ``os.replace``).
Figures are drawn with matplotlib's Agg backend in one shared style; use :func:`new_figure` to make
one (:mod:`drake_coop.report.style`). Long loops show their progress on stderr through
:func:`progress` and :func:`say` (:mod:`drake_coop.report.progress`).
"""

from drake_coop.report.atomic import atomic_write_bytes, atomic_write_text
from drake_coop.report.html import format_value, render_index
from drake_coop.report.jsonable import dumps, from_jsonable_float, to_jsonable
from drake_coop.report.progress import ProgressExecutor, progress, say
from drake_coop.report.style import STYLE, StyledFigure, overlapping_labels, style_context, tidy_log_axis
from drake_coop.report.writer import ResultsFolder, format_summary, new_figure, read_results, write_results

__all__ = [
    "atomic_write_bytes", "atomic_write_text", "format_value", "render_index",
    "dumps", "from_jsonable_float", "to_jsonable",
    "ResultsFolder", "format_summary", "new_figure", "read_results", "write_results",
    "ProgressExecutor", "progress", "say",
    "STYLE", "StyledFigure", "overlapping_labels", "style_context", "tidy_log_axis",
]
