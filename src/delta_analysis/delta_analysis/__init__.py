"""Analysis of runs (offline results or bags): metrics, figures, reports."""
