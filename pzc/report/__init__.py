"""Solution -> checked Result -> text, JSON and plots, for every kind of task.

``result.py`` assembles the one :class:`Result` from the solution and the data of the
independent check (it runs neither), ``text.py`` renders it, ``figure.py`` draws it
(matplotlib is imported only there, on use).
"""
from pzc.report.result import (Checked, Lowering, Result, build_result, check_failure_message,
                               plain_info, unverified_status)
from pzc.report.figure import plot
from pzc.report.text import format_si, render_text, warning_lines

__all__ = ["Checked", "Lowering", "Result", "build_result", "check_failure_message", "format_si",
           "plain_info", "plot", "render_text", "unverified_status", "warning_lines"]
