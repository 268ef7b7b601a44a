"""Validation reports: every method against certified ground truth, in tables and figures."""

from .render import render_report
from .validate import PAPER_REFERENCE, validate

__all__ = ["PAPER_REFERENCE", "render_report", "validate"]
