"""Exceptions of delta_analysis.

:class:`AnalysisError` means a run cannot be analysed as asked: a bag without a topic the
metrics need, an empty or inconsistent series, or an analysis option outside its range. The
message names the topic, field or option.
"""

from __future__ import annotations

__all__ = ["AnalysisError"]


class AnalysisError(ValueError):
    """A bag or a run that cannot be analysed (missing topic, empty, inconsistent, bad option)."""
