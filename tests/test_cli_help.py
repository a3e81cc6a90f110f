"""``--help`` is complete and consistent: every command, every argument, plain text."""

from __future__ import annotations

import argparse

import pytest

from spo_des.cli import main
from spo_des.tools.arguments import SET_HELP, parser

COMMANDS = ("run", "validate", "list", "report", "snapshot", "replay", "collect", "train",
            "serve", "live", "bench")  # fmt: skip


def _subparsers() -> dict[str, argparse.ArgumentParser]:
    (action,) = [a for a in parser()._actions if isinstance(a, argparse._SubParsersAction)]
    return dict(action.choices)


def _help(capsys, argv: list[str]) -> str:
    with pytest.raises(SystemExit) as stop:
        main(argv)
    assert stop.value.code == 0
    return capsys.readouterr().out


def test_the_top_level_help_names_every_command_in_plain_text(capsys):
    assert sorted(_subparsers()) == sorted(COMMANDS)
    text = _help(capsys, ["--help"])
    assert "``" not in text and "`" not in text
    for command in COMMANDS:
        assert f"\n    {command} " in text, command


@pytest.mark.parametrize("command", [c for c in COMMANDS if c != "bench"])
def test_every_argument_of_every_command_has_help(command, capsys):
    sub = _subparsers()[command]
    assert sub.description, command
    for action in sub._actions:
        if isinstance(action, argparse._HelpAction):
            continue
        assert action.help, f"{command} {action.dest}"
        if action.dest == "overrides":
            assert (action.metavar, action.help) == ("PATH=VALUE", SET_HELP), command
    text = _help(capsys, [command, "--help"])
    assert "``" not in text and "OVERRIDES" not in text
    positionals = [a for a in sub._actions if not a.option_strings]
    for action in positionals:
        assert f"  {action.metavar} " in text, (command, action.dest)


def test_bench_help_is_the_benchs_own_under_its_command_name(capsys):
    text = _help(capsys, ["bench", "--help"])
    assert text.startswith("usage: spo-des bench ")
    assert "``" not in text and "--only-network" in text
