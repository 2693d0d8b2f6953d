"""Exit codes of the project's nodes and bring-up, beyond 0 (clean) and 1 (failed). Pure data."""

EXIT_CONFIG = 2
"""Refused at start: a parameter out of range, an unknown key, a missing file."""
EXIT_INTRUDER = 3
"""Stopped because a foreign publisher joined one of the node's input topics."""
EXIT_INVALID = 4
"""The run completed but is invalid: the plant received non-finite commands."""
EXIT_STALE_COMMAND = 5
"""Realtime: a joint's command went stale (``command_timeout_periods``) under
``stale_command_action=stop``; the run ended before the stale command was applied."""
EXIT_WRONG_STAMP = 6
"""Lockstep: a step timed out while a missing joint was answering with stamps of no pending
step."""
