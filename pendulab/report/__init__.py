"""The verification report: every analysis, design, loop and study as one static HTML page."""
from pendulab.report.build import build_report

__all__ = ["build_report"]
