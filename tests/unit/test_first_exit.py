"""The launch file's one verdict (issue 30, item 6): the first non-zero exit is the verdict and
the exits after it are named, not judged again. The launch file itself needs ``ros2 launch``,
which is not installable from the package index: delta_protocol.exit_codes.FirstExit is its
rule, tested here without it."""

from delta_protocol.exit_codes import EXIT_STALE_COMMAND, FirstExit


def test_the_first_non_zero_exit_is_the_verdict_and_later_ones_are_named_after_it():
    verdict = FirstExit()
    assert verdict.given == ""
    line, first = verdict.judge("joint1_controller", 7)
    assert first
    assert line == "[delta] VERDICT: joint1_controller exit code 7: failed"
    assert verdict.given == "joint1_controller exit code 7: failed"
    later = [verdict.judge(name, code) for name, code in (("plant", -2), ("recorder", 1))]
    assert later == [
        ("[delta] after the verdict: plant exit code -2: killed by signal 2", False),
        (
            "[delta] after the verdict: recorder exit code 1: failed (a step timeout, a start-up "
            "timeout, a non-finite state or a crash: see its log)",
            False,
        ),
    ]
    assert verdict.given == "joint1_controller exit code 7: failed", "the verdict stays the first"


def test_the_plants_own_code_is_named_in_the_verdict():
    line, first = FirstExit().judge("plant", EXIT_STALE_COMMAND)
    assert first and line.startswith("[delta] VERDICT: plant exit code 5: stale_command")
