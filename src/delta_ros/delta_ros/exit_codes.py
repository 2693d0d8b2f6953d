"""Exit codes of the project's nodes and bring-up, beyond 0 (clean) and 1 (failed). Pure data."""

EXIT_CONFIG = 2
"""Refused at start: a parameter out of range, an unknown key, a missing file."""
EXIT_INTRUDER = 3
"""Stopped because a foreign publisher joined one of the node's input topics."""
EXIT_INVALID = 4
"""The run completed but is invalid: the plant received non-finite commands."""
