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
"""A joint answered with stamps of no pending (lockstep) or published (realtime) step: in
lockstep the step timed out, in realtime the joint's last admitted command went stale."""
EXIT_PARTICIPANT_LEFT = 8
"""A node of the graph left during the run: a controller's publisher vanished from its effort
topic (the plant's verdict), or a node's process exited with an error (the bring-up's)."""
EXIT_SUITE_FAILED = 7
"""``scripts/evaluate``: the controller failed at least one test of the suite (not a node's
code)."""

EXIT_MEANINGS = {
    0: "completed",
    1: "failed (a step timeout, a start-up timeout, a non-finite state or a crash: see its log)",
    EXIT_CONFIG: "refused at start (configuration)",
    EXIT_INTRUDER: "intruder (a foreign publisher on a control topic)",
    EXIT_INVALID: "invalid (non-finite commands)",
    EXIT_STALE_COMMAND: "stale_command (a realtime command older than command_timeout_periods)",
    EXIT_WRONG_STAMP: "wrong_stamp (a controller answering no pending or published step)",
    EXIT_PARTICIPANT_LEFT: "participant_left (a node of the graph left or failed during the run)",
}
"""What each exit code of a node says (docs/verdicts.md), for launchers that print verdicts."""


def describe_exit(code: int | None) -> str:
    """``'exit code 5: stale_command (...)'``; a negative code is the signal that ended it."""
    if code is None:
        return "still running"
    if code < 0:
        return f"exit code {code}: killed by signal {-code}"
    return f"exit code {code}: {EXIT_MEANINGS.get(code, 'failed')}"


class FirstExit:
    """A launcher's verdict among its processes' exits: the first non-zero exit. The processes
    that exit non-zero after it were stopped by the shutdown it began (or died of the same
    cause): they are named, not judged again."""

    def __init__(self) -> None:
        self.given = ""
        """The verdict's text (``'NAME exit code C: ...'``), empty while every exit was 0."""

    def judge(self, name: str, returncode: int) -> tuple[str, bool]:
        """The line to print for ``name``'s non-zero exit, and whether it is the verdict."""
        exit_text = f"{name} {describe_exit(returncode)}"
        if self.given:
            return f"[delta] after the verdict: {exit_text}", False
        self.given = exit_text
        return f"[delta] VERDICT: {exit_text}", True
