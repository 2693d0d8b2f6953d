"""``--limit`` says what it leaves out (the README's example cut the user's controller silently)."""

from __future__ import annotations

from delta_studies import experiment

MINE = "mine=python3 examples/pd_controller.py --joint {joint}"


def plan(argv, tmp_path, capsys):
    parser = experiment._parser()
    args = parser.parse_args(argv)
    tasks, _extras, _table, _what = experiment._matrix_plan(
        args, tmp_path, experiment._selection(parser, args)
    )
    return tasks, capsys.readouterr().out


def test_a_limit_that_cuts_a_controller_says_so(tmp_path, capsys):
    tasks, out = plan(["--limit", "2", "--controllers", f"pid,ladrc,{MINE}"], tmp_path, capsys)
    assert [t.key[3] for t in tasks] == ["pid", "ladrc"]
    assert "[experiment] --limit 2: 2 of " in out and "no run of mine" in out
    tasks, out = plan(["--limit", "3", "--controllers", f"pid,ladrc,{MINE}"], tmp_path, capsys)
    assert [t.key[3] for t in tasks] == ["pid", "ladrc", "mine"]
    assert "no run of" not in out
