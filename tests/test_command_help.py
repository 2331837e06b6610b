"""Every command's --help opens with a whole sentence of what it does (a description cut at
the docstring's first line break read "written as run folders the report reads beside the")."""

from __future__ import annotations

import importlib

import pytest

from options_rl.zoo.console import COMMANDS, command_summary


def test_command_summary_joins_the_first_paragraph():
    doc = "Baselines of any env, written as run folders the report reads beside the\nlearned methods.\n\nMore."
    assert (
        command_summary(doc)
        == "Baselines of any env, written as run folders the report reads beside the learned methods."
    )
    assert command_summary(None) == ""


@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_every_command_describes_itself_in_whole_sentences(command, capsys):
    module = importlib.import_module(f"options_rl.zoo.{COMMANDS[command][0]}")
    with pytest.raises(SystemExit) as exit_info:
        module.main(["--help"])
    assert exit_info.value.code == 0
    help_text = capsys.readouterr().out
    paragraphs = [p for p in help_text.split("\n\n") if p.strip()]
    assert paragraphs[0].startswith("usage:")
    description = " ".join(paragraphs[1].split())
    assert description.endswith((".", ".)")), f"{command} --help: {description!r} stops mid-sentence"
    if module.__doc__ and "command_summary" in vars(module):
        assert description == command_summary(module.__doc__)
